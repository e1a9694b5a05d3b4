"""Time kt-plot over a sweep of thousands of runs: reading, preparing, figures, report.

A sweep of thousands of results files is made from one that exists (by default `outputs/runs`,
which `make reproduce` writes): COPIES copies of every file, each copy's seeds shifted by 1000
and its results.json checksum made anew, so that kt-plot reads them as runs of their own.

    python scripts/plot_scale.py [--runs outputs/runs] [--copies 10] [--repeats 3] [--jobs N]
                                 [--keep DIR]

Prints the median seconds over the repeats of reading every file (kt.results.load_all) in one
process and in --jobs processes, of report.prepare and of report.build_report, and the seconds
of one whole kt-plot (figures included) with --jobs. --keep DIR writes the sweep there and
keeps it (to time another kt's `kt-plot DIR` on the same files).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import pandas as pd

from kt import plot, report
from kt.results import META_NAME, RESULTS_NAME, find_results, load_all, read_record
from kt.threads import usable_cores


def make_sweep(runs: Path, into: Path, copies: int) -> int:
    """Write ``copies`` copies of every results file under ``runs`` into ``into``; the count."""
    written = 0
    for path in find_results([runs]):
        record = read_record(path.parent)  # {} for a file without one: the copies get one
        rows = pd.read_csv(path, dtype=str, keep_default_na=False)
        for copy in range(copies):
            folder = into / f"copy{copy}" / path.parent.relative_to(runs)
            folder.mkdir(parents=True, exist_ok=True)
            shifted = rows.assign(seed=(rows["seed"].astype(int) + 1000 * copy).astype(str))
            data = shifted.to_csv(index=False, lineterminator="\n").encode()
            (folder / RESULTS_NAME).write_bytes(data)
            (folder / META_NAME).write_text(json.dumps(
                {**record, "seed": int(rows["seed"].iloc[0]) + 1000 * copy, "sha256": hashlib.sha256(data).hexdigest()}))
            written += 1
    return written


def seconds(function, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default="outputs/runs", help="an existing sweep to copy")
    parser.add_argument("--copies", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=usable_cores())
    parser.add_argument("--keep", metavar="DIR", help="write the sweep here and keep it (a new folder)")
    args = parser.parse_args(argv)
    runs = Path(args.runs)
    if not runs.is_dir() or not find_results([runs]):
        print(f"plot_scale: {runs} holds no results.csv; run `make reproduce` first or give "
              "--runs DIR", file=sys.stderr)
        return 2
    if args.keep and Path(args.keep).exists():
        print(f"plot_scale: --keep {args.keep} exists; give a new folder", file=sys.stderr)
        return 2
    warnings.simplefilter("ignore")  # a skipped file of the copied sweep is skipped in every copy
    with tempfile.TemporaryDirectory() as scratch:
        sweep = Path(args.keep) if args.keep else Path(scratch) / "runs"
        files = make_sweep(runs, sweep, args.copies)
        one = seconds(lambda: load_all([sweep]), args.repeats)
        many = seconds(lambda: load_all([sweep], workers=args.jobs), args.repeats)
        frame = load_all([sweep], workers=args.jobs)
        prepare = seconds(lambda: report.prepare(frame), args.repeats)
        prepared = report.prepare(frame)
        build = seconds(lambda: report.build_report(frame, prepared=prepared), args.repeats)
        started = time.perf_counter()
        code = plot.main([str(sweep), "--out", str(Path(scratch) / "out"), "--jobs", str(args.jobs)])
        whole = time.perf_counter() - started
    rows = [(f"read {files} files, 1 process", one), (f"read {files} files, {args.jobs} processes", many),
            ("report.prepare", prepare), ("report.build_report (prepared)", build),
            (f"kt-plot --jobs {args.jobs} (once, figures included)", whole)]
    print(f"\n{'step':<48} {'seconds':>8}")
    for name, value in rows:
        print(f"{name:<48} {value:8.2f}")
    print(f"(medians of {args.repeats} repeats but the last row; reading in {args.jobs} processes "
          f"{one / many:.2f}x as fast as in one)")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
