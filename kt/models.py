"""The inverse model L^-1: an incremental weighted nearest-neighbour regressor (paper, IV-A).

For a goal ``x_g`` (m,) it takes the k stored samples whose position is nearest and returns the
weighted mean of their commands. Samples arrive one at a time (``partial_fit``); the index is the
incremental k-d tree of ``kt.kdtree``, so insertion and prediction walk a few tree paths instead
of every sample (``make bench`` gives the cost at 10^3 to 10^6 samples).

Weights: ``"distance"`` is inverse distance, ``w_i = s_i / |x_i - x_g|`` (scikit-learn's
convention: if some neighbours sit exactly at the goal, only they count); ``"uniform"`` is
``w_i = s_i``. ``s_i`` is the weight of the sample's group: 1 for the robot's own samples,
``group_weights[1]`` for transferred ones (1 unless down-weighting is asked for).

Samples can be retired (``retire``): they stay stored but no query sees them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from kt import kdtree

OWN, TRANSFERRED = 0, 1
WEIGHTS = ("distance", "uniform")


@njit(cache=True)
def weighted_commands(q_store, group, group_weights, best_d2, best_i, found, distance_weighted,
                      rows, out):
    """For the j-th row r of ``rows``: the weighted mean (d,) into ``out[j]`` of the commands of
    the ``found[r]`` neighbours in row r of ``best_d2``/``best_i``, nearest first (a row without
    neighbours leaves ``out[j]`` as it is).

    One call for many rows: a call per row made the call, not the arithmetic, most of the cost.
    """
    d = q_store.shape[1]
    q = np.empty(d)
    for j_out in range(rows.shape[0]):
        r = rows[j_out]
        if found[r] == 0:
            continue
        for c in range(d):
            q[c] = 0.0
        exact = distance_weighted and best_d2[r, 0] == 0.0
        total = 0.0
        for j in range(found[r]):
            if exact and best_d2[r, j] != 0.0:
                break
            p = best_i[r, j]
            w = group_weights[group[p]]
            if distance_weighted and not exact:
                w = w / np.sqrt(best_d2[r, j])
            total += w
            for c in range(d):
                q[c] += w * q_store[p, c]
        if total == 0.0:  # every squared distance overflowed (a goal ~1e154 m away): weigh alike
            for j in range(found[r]):
                w = group_weights[group[best_i[r, j]]]
                total += w
                for c in range(d):
                    q[c] += w * q_store[best_i[r, j], c]
        for c in range(d):
            out[j_out, c] = q[c] / total


@njit(cache=True)
def predict_many(q_store, tree, group, active, goals, k, distance_weighted, group_weights, out):
    n = goals.shape[0]
    best_d2 = np.empty((n, k))
    best_i = np.empty((n, k), dtype=np.int64)
    found = np.empty(n, dtype=np.int64)
    kdtree.knn_many(tree, active, goals, k, best_d2, best_i, found)
    weighted_commands(q_store, group, group_weights, best_d2, best_i, found, distance_weighted,
                      np.arange(n), out)


@njit(cache=True)
def insert_many(q_store, tree, group, active, q, x, group_id):
    coords, state = tree[0], tree[5]
    n = state[kdtree.N_POINTS]
    for r in range(q.shape[0]):
        q_store[n + r] = q[r]
        coords[n + r] = x[r]
        group[n + r] = group_id
        active[n + r] = 1
        kdtree.insert(tree, n + r)


class NearestNeighbourInverse:
    """Incremental weighted k-nearest-neighbour inverse model: positions (n, m) -> commands (n, d).

    Parameters
    ----------
    k : neighbours averaged (at least 1).
    weights : ``"distance"`` (inverse distance) or ``"uniform"``.
    transfer_weight : weight of transferred samples relative to the robot's own (0 < w).
    capacity : samples to allocate for at first; the arrays double as needed.
    """

    def __init__(self, k: int = 3, weights: str = "distance", transfer_weight: float = 1.0,
                 capacity: int = 1024):
        if int(k) != k or k < 1:
            raise ValueError(f"k must be an integer >= 1, got {k!r}")
        if weights not in WEIGHTS:
            raise ValueError(f"weights must be one of {WEIGHTS}, got {weights!r}")
        if not transfer_weight > 0:
            raise ValueError(f"transfer_weight must be > 0, got {transfer_weight!r}")
        self.k = int(k)
        self.weights = weights
        self.transfer_weight = float(transfer_weight)
        self.capacity = int(capacity)
        self._d = None

    # -- storage -------------------------------------------------------------------------------
    def _allocate(self, d: int, m: int) -> None:
        self._d, self._m = d, m
        self.tree_ = kdtree.new_tree(self.capacity, m)
        capacity = self.coords_.shape[0]
        self.q_ = np.zeros((capacity, d))
        self.group_ = np.zeros(capacity, dtype=np.int8)
        self.active_ = np.zeros(capacity, dtype=np.uint8)
        self.group_weights_ = np.array([1.0, self.transfer_weight])

    def reserve(self, n_more: int) -> None:
        """Make room for ``n_more`` further samples (amortised doubling)."""
        n = self.n_stored
        capacity = self.q_.shape[0]
        node_capacity = self.tree_[3].shape[0]
        nodes_needed = int(self.state_[kdtree.N_NODES]) + n_more // 2 + 64
        if n + n_more <= capacity and nodes_needed <= node_capacity:
            return  # room enough (explore() reserves before every 60-step interval of a run)
        if n + n_more > capacity:
            capacity = max(2 * capacity, n + n_more)
            self.q_ = _grown(self.q_, capacity)
            self.group_ = _grown(self.group_, capacity)
            self.active_ = _grown(self.active_, capacity)
        if nodes_needed > node_capacity:
            node_capacity = max(2 * node_capacity, nodes_needed)
        self.tree_ = kdtree.grown(self.tree_, capacity, node_capacity)

    @property
    def coords_(self) -> np.ndarray:
        """Stored positions (capacity, m), rows ``0..n_stored-1`` in use."""
        return self.tree_[0]

    @property
    def state_(self) -> np.ndarray:
        return self.tree_[5]

    @property
    def n_stored(self) -> int:
        """Samples stored, retired ones included."""
        return 0 if self._d is None else int(self.state_[kdtree.N_POINTS])

    @property
    def n_active(self) -> int:
        """Samples a query can see."""
        return 0 if self._d is None else int(np.count_nonzero(self.active_[: self.n_stored]))

    def has_active(self) -> bool:
        """Whether a query can see any sample; stops at the first active flag."""
        if self._d is None or self.n_stored == 0:
            return False
        active = self.active_[: self.n_stored].view(bool)
        return bool(active[active.argmax()])

    def count(self, group: int) -> int:
        """Active samples of a group (``OWN`` or ``TRANSFERRED``)."""
        if self._d is None:
            return 0
        n = self.n_stored
        return int(np.count_nonzero((self.group_[:n] == group) & self.active_[:n].view(bool)))

    # -- learning ------------------------------------------------------------------------------
    def partial_fit(self, q, x, group: int = OWN):
        """Append samples ``q`` (n, d) radians and ``x`` (n, m) metres, in row order."""
        q = np.ascontiguousarray(q, dtype=float)
        x = np.ascontiguousarray(x, dtype=float)
        if q.ndim != 2 or x.ndim != 2 or q.shape[0] != x.shape[0]:
            raise ValueError(f"q (n, d) and x (n, m) must have the same rows, got {q.shape} and {x.shape}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(x))):
            raise ValueError("q and x must be finite (no NaN or inf)")
        if group not in (OWN, TRANSFERRED):  # an index into the two group weights, unchecked in numba
            raise ValueError(f"group must be OWN ({OWN}) or TRANSFERRED ({TRANSFERRED}), got {group!r}")
        if self._d is None:
            self._allocate(q.shape[1], x.shape[1])
        elif (q.shape[1], x.shape[1]) != (self._d, self._m):
            raise ValueError(f"expected q (n, {self._d}) and x (n, {self._m}), got {q.shape} and {x.shape}")
        if q.shape[0] == 0:
            return self
        self.reserve(q.shape[0])
        insert_many(self.q_, self.tree_, self.group_, self.active_, q, x, group)
        return self

    def fit(self, q, x):
        """Forget everything and learn from ``q`` (n, d), ``x`` (n, m)."""
        self._d = None
        return self.partial_fit(q, x)

    def retire(self, indices) -> None:
        """Hide stored samples (by insertion index) from every later query."""
        self.active_[np.asarray(indices, dtype=np.int64)] = 0

    def set_transfer_weight(self, weight: float) -> None:
        if not weight > 0:
            raise ValueError(f"transfer_weight must be > 0, got {weight!r}")
        self.transfer_weight = float(weight)
        if self._d is not None:
            self.group_weights_[TRANSFERRED] = weight

    def predict(self, x) -> np.ndarray:
        """Commands (n, d) for goals ``x`` (n, m)."""
        if not self.has_active():
            raise RuntimeError("NearestNeighbourInverse has no samples: call partial_fit first")
        x = np.ascontiguousarray(x, dtype=float)
        if x.ndim != 2 or x.shape[1] != self._m:
            raise ValueError(f"goals must have shape (n, {self._m}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("goals must be finite (no NaN or inf)")
        out = np.empty((x.shape[0], self._d))
        predict_many(self.q_, self.tree_, self.group_, self.active_, x, self.k,
                     self.weights == "distance", self.group_weights_, out)
        return out

    def samples(self, active_only: bool = True):
        """Stored ``(q, x, group)`` arrays in insertion order."""
        n = self.n_stored
        if n == 0:
            return np.zeros((0, self._d or 0)), np.zeros((0, self._m if self._d else 0)), np.zeros(0, np.int8)
        keep = self.active_[:n] == 1 if active_only else slice(None)
        return self.q_[:n][keep], self.coords_[:n][keep], self.group_[:n][keep]


def _grown(array: np.ndarray, rows: int) -> np.ndarray:
    grown = np.zeros((rows,) + array.shape[1:], dtype=array.dtype)
    grown[: array.shape[0]] = array
    return grown


class MLPInverse:
    """A parametric inverse model: a small neural network x -> q, updated online.

    The paper's suggested future work: parameters warm-started by the transferred data and then
    updated by the robot's own samples only, so inaccurate transferred data is gradually
    forgotten. Inputs are scaled by the arm's reach, outputs to [0, 1] per joint range;
    scikit-learn's ``MLPRegressor`` with ``partial_fit`` does the learning.
    """

    def __init__(self, joint_limits, reach: float, hidden=(64, 64), learning_rate=1e-3,
                 random_state: int = 0):
        from sklearn.neural_network import MLPRegressor

        limits = np.asarray(joint_limits, dtype=float)
        self.lower, self.span, self.reach = limits[:, 0], limits[:, 1] - limits[:, 0], float(reach)
        self.network = MLPRegressor(hidden_layer_sizes=tuple(hidden), activation="tanh",
                                    learning_rate_init=learning_rate, random_state=random_state)
        self._fitted = False

    def partial_fit(self, q, x, epochs: int = 1, batch: int = 128, rng=None):
        """``epochs`` passes of mini-batch updates on ``q`` (n, d), ``x`` (n, m)."""
        q, x = np.asarray(q, dtype=float), np.asarray(x, dtype=float)
        targets, inputs = (q - self.lower) / self.span, x / self.reach
        order = np.arange(len(q))
        for _ in range(epochs):
            if rng is not None:
                order = rng.permutation(len(q))
            for start in range(0, len(q), batch):
                pick = order[start:start + batch]
                self.network.partial_fit(inputs[pick], targets[pick])
        self._fitted = True
        return self

    def predict(self, x) -> np.ndarray:
        if not self._fitted:
            raise RuntimeError("MLPInverse has not been trained: call partial_fit first")
        out = self.network.predict(np.asarray(x, dtype=float) / self.reach)
        return self.lower + np.asarray(out).reshape(len(x), -1) * self.span


class OwnInverse:
    """An inverse model of one's own (``explorer.model_class``) as a run calls it.

    The class has ``predict(x)`` -> commands (n, d) for positions (n, m) and ``partial_fit(q, x)``
    for new samples in row order: the robot's own as they come (a batch of
    ``explorer.model_batch``), and the transferred ones at the transfer, with ``group=1`` if its
    ``partial_fit`` names a ``group`` parameter (own samples then come with ``group=0``). A
    failure in either, a prediction of the wrong shape or with NaN, ends the run with one
    ConfigError naming the class and where it failed.
    """

    def __init__(self, instance, name: str, n_joints: int):
        from kt.plugins import accepts

        self.instance, self.name, self.n_joints = instance, name, n_joints
        self._group = accepts(instance.partial_fit, "group")

    def _failed(self, call: str, error: Exception):
        from kt.config import ConfigError
        from kt.plugins import failure

        return ConfigError(f"explorer.model_class={self.name}: {call} failed: {failure(error)}")

    def partial_fit(self, q, x, group: int = OWN):
        if len(q) == 0:
            return self
        try:
            if self._group:
                self.instance.partial_fit(q, x, group=group)
            else:
                self.instance.partial_fit(q, x)
        except Exception as error:  # noqa: BLE001 - the class is the user's: say where it failed
            raise self._failed("partial_fit", error) from None
        return self

    def predict(self, x) -> np.ndarray:
        from kt.config import ConfigError

        try:
            q = self.instance.predict(x)
        except Exception as error:  # noqa: BLE001
            raise self._failed("predict", error) from None
        try:
            q = np.asarray(q, dtype=float)
        except (TypeError, ValueError) as error:  # strings, a ragged list
            raise ConfigError(f"explorer.model_class={self.name}: predict returned {type(q).__name__} "
                              f"that is not an array of numbers ({error})") from None
        if q.shape != (len(x), self.n_joints):
            positions = f"{len(x)} position{'' if len(x) == 1 else 's'}"
            raise ConfigError(f"explorer.model_class={self.name}: predict returned shape {q.shape} "
                              f"for {positions}; it must return one row of {self.n_joints} "
                              "joint angles per position")
        if not np.isfinite(q).all():
            bad = int((~np.isfinite(q).all(axis=1)).sum())
            raise ConfigError(f"explorer.model_class={self.name}: predict returned NaN or infinite "
                              f"commands for {bad} of {len(x)} positions")
        return q
