"""Two processes saving different signatures of one numba kernel at once: how often numba's cache
index loses an entry, without and with kt's lock (kt/numba_cache.py).

    python scripts/cache_race.py [--trials 40]

Each trial: an empty NUMBA_CACHE_DIR, two fresh processes that start compiling the same small
cached function at the same moment, one for int64 arrays and one for float64; then the index is
read. A lost entry means one signature's work was thrown away (and, in the worse interleaving,
that one signature's entry names the other's machine code). Prints the counts; not a test.
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

KERNEL = '''
from numba import njit

@njit(cache=True)
def f(x):
    s = x[0] * 0
    for v in x:
        s += v * v
    return s
'''

WORKER = '''
import sys, time
sys.path.insert(0, sys.argv[3])
if sys.argv[4] == "locked":
    import kt.kdtree  # installs kt's lock on numba's index
import numpy as np
start = float(sys.argv[2])
while time.time() < start:
    pass
import race_kernel
dtype = np.int64 if sys.argv[1] == "int" else np.float64
print(race_kernel.f(np.arange(5, dtype=dtype)))
'''


def entries(cache: Path) -> tuple[int, int]:
    """(signatures in the kernel's index, distinct machine-code files they name)."""
    index = next(cache.rglob("race_kernel.f-*.nbi"))
    with open(index, "rb") as handle:
        pickle.load(handle)  # numba's version
        _, overloads = pickle.loads(handle.read())
    return len(overloads), len(set(overloads.values()))


def trial(folder: Path, locked: bool) -> bool:
    """True if the index kept both signatures, each with its own file."""
    cache = folder / "cache"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    start = str(time.time() + 1.5)
    mode = "locked" if locked else "plain"
    workers = [subprocess.Popen([sys.executable, "-c", WORKER, kind, start, str(folder), mode], env=env,
                                stdout=subprocess.DEVNULL) for kind in ("int", "float")]
    for worker in workers:
        worker.wait()
    return entries(cache) == (2, 2)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=40)
    args = parser.parse_args(argv)
    for locked in (False, True):
        lost = 0
        for _ in range(args.trials):
            with tempfile.TemporaryDirectory() as tmp:
                folder = Path(tmp)
                (folder / "race_kernel.py").write_text(KERNEL)
                lost += not trial(folder, locked)
        print(f"{'with kt lock' if locked else 'numba alone '}: {lost} of {args.trials} trials lost an index entry",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
