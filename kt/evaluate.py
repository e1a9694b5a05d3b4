"""Evaluation: test points over the target's reachable task space, reaching rate, mean error.

Test points (METHOD.md, Evaluation): forward kinematics of a dense regular joint grid, snapped to
square cells of ``spacing`` metres, one point per occupied cell (the reachable point nearest the
cell's centre). They depend on the robot only, never on the run's seed, and exploration never sees
them.

A test point is reached when the model's command, executed without noise, lands within
``tolerance`` metres (error <= tolerance) (0.01 m in the paper).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

from kt import kdtree
from kt.models import NearestNeighbourInverse, weighted_commands
from kt.robots import PlanarArm, grid_per_joint, planar_forward_one
from kt.threads import split_rows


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


def evaluation_grid_per_joint(n_joints: int) -> int:
    """Joint values per joint of the grid the test points come from (at most one test point per
    grid position, whatever the spacing; fewer values for many joints: ``kt.robots.GRID_POINTS``)."""
    return grid_per_joint({1: 4000, 2: 400, 3: 80}.get(n_joints, 24), n_joints)


def evaluation_grid_positions(n_joints: int) -> int:
    """Positions of that grid: no spacing gives more test points."""
    return evaluation_grid_per_joint(n_joints) ** n_joints


def evaluation_points(arm: PlanarArm, spacing: float = 0.02, per_joint: int | None = None) -> np.ndarray:
    """Evenly spread reachable positions (n, 2) of ``arm``, one per ``spacing``-metre cell."""
    if not spacing > 0:
        raise ValueError(f"evaluation spacing must be > 0 metres, got {spacing!r}")
    per_joint = per_joint or evaluation_grid_per_joint(arm.n_joints)
    return _evaluation_points(arm, float(spacing), int(per_joint))


def reaching_errors(arm: PlanarArm, model: NearestNeighbourInverse, points: np.ndarray) -> np.ndarray:
    """Distance (n,) between each test point and where the model's command puts the hand.

    The command is clipped to the joint limits and executed without noise. An empty model holds
    the home posture (the centre of every joint range).
    """
    return Evaluator(arm, model, points).errors()


def reaching_rate(errors: np.ndarray, tolerance: float = 0.01) -> float:
    """Fraction of test points reached within ``tolerance`` metres."""
    return float(np.mean(errors <= tolerance))


@njit(cache=True)
def _retired_neighbour(best_i, found, active, out):
    """``out[r] = 1`` for the test points one of whose cached neighbours has been retired since
    it was found (their neighbourhoods must be searched again); returns how many."""
    count = 0
    for r in range(found.shape[0]):
        out[r] = 0
        for j in range(found[r]):
            if not active[best_i[r, j]]:
                out[r] = 1
                count += 1
                break
    return count


@njit(cache=True)
def _kth(best_d2, found, out):
    """Each test point's squared k-th neighbour distance (inf while it has fewer than k)."""
    k = best_d2.shape[1]
    for r in range(found.shape[0]):
        out[r] = np.inf if found[r] < k else best_d2[r, k - 1]


@njit(cache=True, inline="always")
def _mark(x, y, sorted_x, sorted_y, sorted_kth, i, out):
    dx = x - sorted_x[i]
    dy = y - sorted_y[i]
    out[i] |= dx * dx + dy * dy <= sorted_kth[i]


@njit(cache=True, inline="always")
def _mark_all(x, y, xs, ys, kth, out):
    """``_mark`` over whole arrays: indices from ``range(len)`` let the loop compile to SIMD."""
    for i in range(xs.shape[0]):
        _mark(x, y, xs, ys, kth, i, out)


@njit(cache=True)
def _candidates(coords, active, start, end, sorted_x, sorted_y, sorted_kth, wide, reach, out):
    """``out[i] = 1`` for the test points (in x order) some sample of ``start..end-1`` is at least
    as near to as their k-th neighbour (``sorted_kth``, squared; inf while fewer than k): a
    superset of the points ``_merge_new`` changes.

    A test point whose k-th neighbour is within ``reach`` can only be that near to a sample whose
    x is within ``reach`` of its own: per sample, those are one slice of the x-sorted points,
    found by bisection. The others (``wide``, indices) are checked against every sample.
    """
    for p in range(start, end):
        if not active[p]:
            continue
        x, y = coords[p, 0], coords[p, 1]
        for i in wide:
            _mark(x, y, sorted_x, sorted_y, sorted_kth, i, out)
        pad = 1.001 * reach + 1e-12 * abs(x)  # wider than reach by far more than any rounding
        near = slice(np.searchsorted(sorted_x, x - pad), np.searchsorted(sorted_x, x + pad))
        _mark_all(x, y, sorted_x[near], sorted_y[near], sorted_kth[near], out[near])


@njit(cache=True)
def _merge_new(coords, active, start, end, points, best_d2, best_i, found, rows, changed):
    """Fold samples ``start..end-1`` into the cached k nearest of the test points ``rows`` (same
    tie rule); ``changed[r]`` is set for every test point whose neighbours changed."""
    k = best_d2.shape[1]
    dim = coords.shape[1]
    for r in rows:
        for p in range(start, end):
            if not active[p]:
                continue
            d2 = 0.0
            for c in range(dim):
                delta = coords[p, c] - points[r, c]
                d2 += delta * delta
            n = found[r]
            if n < k or d2 < best_d2[r, k - 1]:  # p is newer, so it loses every tie
                j = n if n < k else k - 1
                while j > 0 and best_d2[r, j - 1] > d2:
                    best_d2[r, j] = best_d2[r, j - 1]
                    best_i[r, j] = best_i[r, j - 1]
                    j -= 1
                best_d2[r, j] = d2
                best_i[r, j] = p
                changed[r] = True
                if n < k:
                    found[r] = n + 1


@njit(cache=True, nogil=True)
def _errors(q_store, group, group_weights, best_d2, best_i, found, distance_weighted, points,
            lower, upper, lengths, rows, out):
    """For the test points ``rows``: the weighted mean command of the cached neighbourhood,
    executed; its distance to the test point into ``out``."""
    commands = np.empty((rows.shape[0], q_store.shape[1]))
    weighted_commands(q_store, group, group_weights, best_d2, best_i, found, distance_weighted,
                      rows, commands)
    q = np.empty(q_store.shape[1])
    x = np.empty(2)
    for j in range(rows.shape[0]):
        r = rows[j]
        for c in range(q.shape[0]):
            q[c] = min(max(commands[j, c], lower[c]), upper[c])
        planar_forward_one(q, lengths, x)
        out[r] = np.sqrt((x[0] - points[r, 0]) ** 2 + (x[1] - points[r, 1]) ** 2)


class Evaluator:
    """Reaching errors of a growing model on fixed test points, updated incrementally.

    Between two evaluations a run adds a few samples; each test point's k nearest neighbours are
    kept and only the new samples are folded in (a fresh search when many arrived; a search again
    for the test points that lost a neighbour to retirement), and only the test points whose
    neighbours changed are executed again (all of them when the group weights changed). The
    answer is exactly that of ``reaching_errors``: same neighbours, same tie rule, the same
    arithmetic per test point.
    """

    FRESH_SEARCH = 256  # new samples beyond which a tree search per test point is cheaper

    def __init__(self, arm: PlanarArm, model: NearestNeighbourInverse, points: np.ndarray):
        self.arm, self.model, self.points = arm, model, np.ascontiguousarray(points)
        n = points.shape[0]
        self.order = None  # the x order of the test points, made by the first merge (_by_x)
        self.best_d2 = np.empty((n, model.k))
        self.best_i = np.full((n, model.k), -1, dtype=np.int64)
        self.found = np.zeros(n, dtype=np.int64)
        self.seen = 0
        self.out = np.empty(n)  # the last errors, valid for the neighbours and weights cached
        self.weights_seen = None
        self.parametric = None  # set when a parametric model takes over prediction
        limits = arm.limits_array
        self.lower, self.upper = limits[:, 0].copy(), limits[:, 1].copy()

    def _by_x(self) -> None:
        """For ``_candidates``: the test points in x order and a reach of three typical spacings
        (made on first use: ``reaching_errors`` searches afresh and never needs them)."""
        self.order = np.argsort(self.points[:, 0], kind="stable")
        self.sorted_x = np.ascontiguousarray(self.points[self.order, 0])
        self.sorted_y = np.ascontiguousarray(self.points[self.order, 1])
        n = len(self.points)
        self.reach = 3.0 * float(np.ptp(self.points, axis=0).max()) / np.sqrt(n) if n else 0.0

    def errors(self) -> np.ndarray:
        model = self.model
        if not model.has_active():  # before the first sample every model commands the same
            home = self.arm.limits_array.mean(axis=1, keepdims=True).T
            return np.linalg.norm(self.arm.forward(home) - self.points, axis=1)
        if self.parametric is not None:
            q = np.clip(self.parametric.predict(self.points), self.lower, self.upper)
            return np.linalg.norm(self.arm.forward(q) - self.points, axis=1)
        n = model.n_stored
        fresh = self.seen == 0 or n - self.seen > self.FRESH_SEARCH
        changed = np.zeros(self.points.shape[0], dtype=np.bool_)
        k = self.best_d2.shape[1]
        if fresh:
            kdtree.knn_many_threaded(model.tree_, model.active_, self.points, k, self.best_d2,
                                     self.best_i, self.found)
        else:
            # A test point that lost a neighbour to forgetting is searched again in the tree
            # (which holds the new samples too); the others keep their neighbours (only
            # retirement removes points) and fold the new samples in.
            retired = np.zeros(self.points.shape[0], dtype=np.uint8)
            again = np.flatnonzero(retired) if _retired_neighbour(
                self.best_i, self.found, model.active_, retired) else None
            if self.order is None:
                self._by_x()
            kth = np.empty(self.points.shape[0])
            _kth(self.best_d2, self.found, kth)
            sorted_kth = kth[self.order]
            wide = np.flatnonzero(sorted_kth > self.reach * self.reach)
            near = np.zeros(self.points.shape[0], dtype=np.uint8)
            _candidates(model.coords_, model.active_, self.seen, n, self.sorted_x, self.sorted_y,
                        sorted_kth, wide, self.reach, near)
            rows = self.order[np.flatnonzero(near)]
            if again is not None:
                rows = rows[retired[rows] == 0]
            _merge_new(model.coords_, model.active_, self.seen, n, self.points, self.best_d2,
                       self.best_i, self.found, rows, changed)
            if again is not None:
                best_d2, best_i = np.empty((again.size, k)), np.empty((again.size, k), dtype=np.int64)
                found = np.empty(again.size, dtype=np.int64)
                kdtree.knn_many_threaded(model.tree_, model.active_, self.points[again], k,
                                         best_d2, best_i, found)
                self.best_d2[again], self.best_i[again], self.found[again] = best_d2, best_i, found
                changed[again] = True
        self.seen = n
        weights = model.group_weights_
        if fresh or self.weights_seen is None or not np.array_equal(weights, self.weights_seen):
            rows = np.arange(self.points.shape[0])
        else:
            rows = np.flatnonzero(changed)
        self.weights_seen = weights.copy()
        lengths, distance_weighted = self.arm.lengths_array, model.weights == "distance"
        split_rows(lambda start, stop: _errors(
            model.q_, model.group_, weights, self.best_d2, self.best_i, self.found,
            distance_weighted, self.points, self.lower, self.upper, lengths, rows[start:stop],
            self.out), rows.shape[0])
        return self.out.copy()
