"""Time inserting 2x10^5 points in orders that deepen the k-d tree, against random order.

Goal babbling inserts points in random order; an explorer of one's own may not: a sweep along a
line or a spiral sends every point to the same edge of the tree, and paths between goals do so
for a while. The tree then rebuilds the subtree that grew too deep (kt/kdtree.py _rebalance).

    python scripts/sorted_input.py [--n 200000] [--repeats 3]

Prints the median seconds over the repeats per order, with the ratio to random order.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from kt import kdtree
from kt.models import NearestNeighbourInverse


def orders(n: int, rng) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, 1.0, n)
    goals = rng.uniform(-1.0, 1.0, (n // 100 + 1, 2))
    paths = np.concatenate([np.linspace(goals[i], goals[i + 1], 100, endpoint=False) for i in range(n // 100)])
    return {"random": rng.uniform(-1.0, 1.0, (n, 2)),
            "paths of 100 steps": paths[:n],
            "spiral outwards": np.c_[t * np.cos(40 * t), t * np.sin(40 * t)],
            "sorted line": np.c_[t, 2 * t]}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    NearestNeighbourInverse().partial_fit(np.zeros((40, 1)), np.random.default_rng(0).random((40, 2)))  # compile
    rows, base = [], None
    for name, points in orders(args.n, np.random.default_rng(0)).items():
        times = []
        for _ in range(args.repeats):
            model = NearestNeighbourInverse()
            start = time.perf_counter()
            for s in range(0, args.n, 1000):  # as explore() does: a batch per interval
                batch = points[s:s + 1000]
                model.partial_fit(np.zeros((len(batch), 1)), batch)
            times.append(time.perf_counter() - start)
        median = float(np.median(times))
        base = base or median
        rows.append((name, median, median / base, int(model.state_[kdtree.MAX_DEPTH])))
    print(f"{args.n} points inserted, median of {args.repeats}")
    print(f"{'order':<20} {'seconds':>8} {'x random':>9} {'max depth':>10}")
    for name, median, ratio, depth in rows:
        print(f"{name:<20} {median:8.2f} {ratio:9.1f} {depth:10d}")


if __name__ == "__main__":
    main()
