"""Compile, in the background while the first tests run, kernels the suite needs later.

numba compiles each signature of a kernel on first use, in whichever process needs it first, and
a process compiles one after the other. On a fresh checkout (or after an edit of a kernel source)
the suite's first kt-run compiles the two-dimensional family of every run (about two minutes),
and later tests the one- and three-dimensional trees, the forgetting loops, a three-link arm's
loop and the batch queries of a model of one's own: on a single core each, while the other core
mostly waits. conftest.py starts this script at the start of a session; it compiles those later
kernels meanwhile on the idle core (numba saves them to the cache every process loads). Once cached it only loads them
(a few seconds). Nothing depends on it: a kernel it has not saved yet is compiled by the test
that needs it, as without it (kt/numba_cache.py locks the cache index for processes saving
together).

``python tests/warm_kernels.py`` runs it alone.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))  # strategies.py, when run as a script

DIMS = (1, 3)  # the tree tests' dimensions besides the planar arms' two (tests/test_models.py)


def tree_queries(dim: int, predict: bool = False) -> None:
    """Insert, k nearest (one query, a batch) and radius search on a tree of ``dim`` dimensions,
    as tests/strategies.py calls them; with ``predict`` the model's batch prediction too, of goals
    writable and not (a model of one's own in tests/test_experiment.py)."""
    from strategies import filled, tree_knn, tree_knn_many, tree_within

    points = np.random.default_rng(dim).normal(size=(100, dim))
    model = filled(points)
    tree_knn(model, points[0], 3)
    tree_knn_many(model, points[:5], 3)
    tree_within(model, points[0], 0.5)
    if not predict:
        return
    goals = points[:5].copy()
    model.predict(goals)
    goals.setflags(write=False)  # as kt.evaluate's test points
    model.predict(goals)


def forgetting_after_motor_babbling(robot: str) -> None:
    """A transfer with forgetting while motor babbling lasts (a tree of the transferred commands,
    retired by random commands), then goal babbling, as tests/test_experiment.py runs them."""
    from strategies import transfer_during_motor_babbling

    from kt.robots import load_pair

    explorer, _, _ = transfer_during_motor_babbling(load_pair(robot).target, motor_babbling=50,
                                                    own=20, transferred=10, decay_steps=10.0,
                                                    radius=0.1)
    explorer.explore(40)


def main() -> None:
    for dim in DIMS:
        tree_queries(dim)
    # Last: by now the suite's first kt-run has saved the two-dimensional trees these build on.
    tree_queries(2, predict=True)
    for robot in ("two_link", "three_link"):
        forgetting_after_motor_babbling(robot)


if __name__ == "__main__":
    main()
