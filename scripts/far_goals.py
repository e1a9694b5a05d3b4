"""Why a step at 10^6 samples costs more than at 10^3: the leaves an exact query must read.

The k-d tree's search expands a node only while the node's bound (the distance to its boxes) is
within the k-th distance found so far, which is never below the final k-th distance. So a leaf
whose path from the root has every bound within the final k-th distance is read by this search,
whatever order it visits nodes in: those are the "must-read" leaves (a lower bound on what it
reads; it reads more while its k-th distance is still loose). This script explores the kt-run
default model (the same settings as ``make bench``) to each size and, for box goals within 1 cm
of a stored sample (near) and farther (far), prints how many leaves must be read and how many
samples lie less than 0.1 mm beyond the goal's k-th distance (how crowded the ball's edge is:
goal babbling piles samples up on the workspace's edge, where the far goals' neighbours are).

    python scripts/far_goals.py                       # two_link, 10^3 .. 10^6 samples
    python scripts/far_goals.py --arm three_link --sizes 1e3,1e5

Not a test and not a timing: counts, the same for the same seed on every machine.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from numba import njit

from bench import make_explorer  # scripts/bench.py, beside this file
from kt import kdtree


@njit(cache=True)
def must_read(tree, queries, kth_d2, counts):
    """Per query: the non-empty leaves whose path from the root has every bound within its k-th
    squared distance, and the points they hold, into ``counts[:, 0]`` and ``counts[:, 1]``."""
    nodes, split, dim = tree[3], tree[4], len(tree[6])
    stack = np.empty(kdtree.STACK_SIZE, dtype=np.int64)
    for r in range(queries.shape[0]):
        query = queries[r]
        slack = kdtree._slack(split, query, dim)
        x, y = kdtree._plane(query, dim)
        stack[0] = 0
        top = 1
        while top > 0:
            top -= 1
            node = stack[top]
            if kdtree._bound(split, node, query, x, y, slack, dim) > kth_d2[r]:
                continue
            left = nodes[node, kdtree.LEFT]
            if left != -1:
                stack[top] = left
                stack[top + 1] = left + 1
                top += 2
            elif nodes[node, kdtree.COUNT] > 0:
                counts[r, 0] += 1
                counts[r, 1] += nodes[node, kdtree.COUNT]


def crowding(model, queries, kth, margin):
    """Samples within ``margin`` metres beyond each query's k-th distance."""
    stack, _ = kdtree.new_stack()
    out = np.empty(1 << 20, dtype=np.int64)
    counts = np.empty(len(queries), dtype=np.int64)
    for r, query in enumerate(queries):
        inside = kdtree.within(model.tree_, model.active_, query, kth[r], stack, out)
        edge = kdtree.within(model.tree_, model.active_, query, kth[r] + margin, stack, out)
        counts[r] = edge - inside
    return counts


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--arm", default="two_link", choices=["two_link", "three_link"])
    parser.add_argument("--sizes", default="1e3,1e4,1e5,1e6", help="stored samples, comma separated")
    parser.add_argument("--goals", type=int, default=1000, help="box goals drawn per size")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    sizes = sorted(int(float(s)) for s in args.sizes.split(","))
    arm, model, explorer, cfg = make_explorer(args.arm, args.seed)
    k = model.k
    print(f"{args.arm}, kt-run's explorer (k={k}, goal_region={cfg.goal_region}), seed {args.seed}, "
          f"{args.goals} box goals per size; leaves of {kdtree.LEAF_SIZE} points")
    print("| samples | far goals (> 1 cm) | far: must-read leaves, mean (median) | far: points in them, "
          "mean | far: samples < 0.1 mm beyond the k-th distance, mean | near: must-read leaves, mean |")
    print("|---|---|---|---|---|---|")
    for n in sizes:
        while model.n_stored < n:
            explorer.explore(min(n - model.n_stored, 1 << 16))
        goals = explorer.region.goals(np.random.default_rng(1000 + args.seed).random((args.goals, 3)))
        best_d2 = np.empty((len(goals), k))
        best_i = np.empty((len(goals), k), dtype=np.int64)
        found = np.empty(len(goals), dtype=np.int64)
        kdtree.knn_many(model.tree_, model.active_, goals, k, best_d2, best_i, found)
        kth_d2 = best_d2[np.arange(len(goals)), found - 1]
        counts = np.zeros((len(goals), 2), dtype=np.int64)
        must_read(model.tree_, goals, kth_d2, counts)
        far = np.sqrt(best_d2[:, 0]) >= 0.01
        edge = crowding(model, goals[far], np.sqrt(kth_d2[far]), 1e-4)
        leaves = counts[far, 0]
        print(f"| {model.n_stored:,} | {far.mean():.0%} | {leaves.mean():.1f} ({np.median(leaves):.0f}) | "
              f"{counts[far, 1].mean():.0f} | {edge.mean():.0f} | {counts[~far, 0].mean():.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
