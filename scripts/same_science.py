"""Whether two `make reproduce` outputs hold the same results, byte for byte.

After a change that should not change the science (a faster index, a refactor), run
`make reproduce OUT=<dir>` before and after (for example in a clone at the old commit) and
compare:

    python scripts/same_science.py OLD_OUT NEW_OUT

Every `results.csv` below OLD_OUT/runs must exist below NEW_OUT/runs with the same bytes. A
new file may add columns the old one lacks (a kt that records more): then every cell of the old
file's columns must be the same text, row for row, and the added columns are named. Prints one
line per difference and a summary; exits 1 if anything differs or is missing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from kt.results import same_cells


def compare(old: Path, new: Path) -> tuple[int, list[str], set[str]]:
    files = sorted(p.relative_to(old) for p in (old / "runs").rglob("results.csv"))
    problems, added = [], set()
    for rel in files:
        other = new / rel
        if not other.is_file():
            problems.append(f"missing: {other}")
            continue
        old_bytes, new_bytes = (old / rel).read_bytes(), other.read_bytes()
        if new_bytes == old_bytes:
            continue
        same, columns = same_cells(old_bytes, new_bytes)
        added.update(columns)
        if not same or not columns:
            problems.append(f"differs: {rel}")
    return len(files), problems, added


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    args = parser.parse_args(argv)
    count, problems, added = compare(args.old, args.new)
    if count == 0:
        print(f"same_science: no results.csv below {args.old / 'runs'}", file=sys.stderr)
        return 1
    for line in problems:
        print(line)
    if added:
        print(f"same_science: {count - len(problems)} of {count} results.csv identical in the old "
              f"files' columns, every cell; the new files add {', '.join(sorted(added))}")
    else:
        print(f"same_science: {count - len(problems)} of {count} results.csv byte-identical")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
