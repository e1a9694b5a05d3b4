"""Does a goal-babbling step at 10^6 samples gain from transparent huge pages?

numpy asks Linux for huge pages for its large arrays (madvise), so kt's model arrays get them
where the kernel's THP mode is ``madvise`` or ``always``. This builds the two-link model of
``make bench`` to 10^6 samples with numpy's request on and off, alternately (``--repeats``
builds each), and prints the median step cost of each build (2000-step blocks less one call's
fixed cost, as ``make bench`` times them) and how much of the process was in huge pages while it ran.

    python scripts/huge_pages.py [--repeats 3] [--arm two_link]

Not a test: a measurement, as noisy as the machine; compare the two within one run.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench  # noqa: E402  (the bench's model builder and timer)

multiarray = (getattr(np, "_core", None) or np.core).multiarray  # numpy 2 / numpy 1.x


def huge_kb() -> int:
    """AnonHugePages of this process (kB); -1 where /proc does not say."""
    try:
        for line in Path("/proc/self/smaps_rollup").read_text().splitlines():
            if line.startswith("AnonHugePages"):
                return int(line.split()[1])
    except OSError:
        pass
    return -1


def step_us(arm: str, seed: int, n: int = 1_000_000, block: int = 2000) -> tuple[float, int]:
    """Median us per step of a model of ``n`` samples, and the process's huge pages (kB) then."""
    _, model, explorer, _ = bench.make_explorer(arm, seed)
    if not bench.fill(explorer, n, time.perf_counter() + 300):
        raise SystemExit(f"{n} samples not reached within 300 s")
    explorer.explore(block)  # settle
    one = float(np.median([bench.timed(explorer.explore, 1) for _ in range(21)]))
    cost = float(np.median([(bench.timed(explorer.explore, block) - one) / (block - 1) * 1e6
                            for _ in range(5)]))
    return cost, huge_kb()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="builds with each setting")
    parser.add_argument("--arm", default="two_link", choices=bench.ARMS)
    args = parser.parse_args()
    print(f"Linux THP mode: {bench.huge_pages_mode()}")
    print("| build | numpy's huge-page request | us/step at 10^6 | AnonHugePages (kB) |\n|---|---|---|---|")
    results = {True: [], False: []}
    for repeat in range(args.repeats):
        for request in (True, False):
            multiarray._set_madvise_hugepage(request)
            cost, huge = step_us(args.arm, repeat)
            results[request].append(cost)
            print(f"| {repeat} | {'on' if request else 'off'} | {cost:.2f} | {huge} |", flush=True)
            gc.collect()
    on, off = np.median(results[True]), np.median(results[False])
    print(f"\nmedian: {on:.2f} us/step with, {off:.2f} without (ratio {off / on:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
