"""Evaluation: test points over the target's reachable task space, reaching rate, mean error.

Test points (METHOD.md, Evaluation): forward kinematics of a dense regular joint grid, snapped to
square cells of ``spacing`` metres, one point per occupied cell (the reachable point nearest the
cell's centre). They depend on the robot only, never on the run's seed, and exploration never sees
them.

A test point is reached when the model's command, executed without noise, lands within
``tolerance`` metres (0.01 m in the paper).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from kt.models import NearestNeighbourInverse
from kt.robots import PlanarArm


@lru_cache(maxsize=16)
def _evaluation_points(arm: PlanarArm, spacing: float, per_joint: int) -> np.ndarray:
    positions = arm.forward(arm.joint_grid(per_joint))
    cells = np.floor(positions / spacing).astype(np.int64)
    centre_distance = np.linalg.norm(positions - (cells + 0.5) * spacing, axis=1)
    order = np.lexsort((centre_distance, cells[:, 1], cells[:, 0]))
    first = np.ones(order.size, dtype=bool)
    first[1:] = np.any(np.diff(cells[order], axis=0) != 0, axis=1)
    points = positions[order[first]]
    points.setflags(write=False)
    return points


def evaluation_points(arm: PlanarArm, spacing: float = 0.02, per_joint: int | None = None) -> np.ndarray:
    """Evenly spread reachable positions (n, 2) of ``arm``, one per ``spacing``-metre cell."""
    if not spacing > 0:
        raise ValueError(f"evaluation spacing must be > 0 metres, got {spacing!r}")
    per_joint = per_joint or {1: 4000, 2: 400, 3: 80}.get(arm.n_joints, 24)
    return _evaluation_points(arm, float(spacing), int(per_joint))


def reaching_errors(arm: PlanarArm, model: NearestNeighbourInverse, points: np.ndarray) -> np.ndarray:
    """Distance (n,) between each test point and where the model's command puts the hand.

    An empty model holds the home posture (the centre of every joint range).
    """
    if model.n_active == 0:
        home = arm.limits_array.mean(axis=1)
        q = np.broadcast_to(home, (points.shape[0], arm.n_joints))
    else:
        q = arm.clip(model.predict(points))
    return np.linalg.norm(arm.forward(q) - points, axis=1)


def reaching_rate(errors: np.ndarray, tolerance: float = 0.01) -> float:
    """Fraction of test points reached within ``tolerance`` metres."""
    return float(np.mean(errors < tolerance))
