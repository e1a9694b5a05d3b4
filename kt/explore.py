"""Random goal babbling (paper Fig. 1, Section IV-A) with a short motor-babbling start.

Each step: draw a goal ``x_g`` in the sensory region, predict ``q = L^-1(x_g)``, add Gaussian
exploratory noise (standard deviation ``noise`` x joint range, per joint), clip to the joint
limits, execute (forward kinematics), store ``(q, x)``. The first ``motor_babbling`` samples of an
empty model are random commands, uniform within the joint limits.

Random numbers come from buffered streams drawn in fixed blocks, so the sequence a run sees does
not depend on how the schedule cuts exploration into pieces: a run with a transfer at 180 s
explores exactly as its scratch twin does up to 180 s (and, with the same seed, after it too).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from kt import kdtree
from kt.models import OWN, NearestNeighbourInverse, insert_many, weighted_commands
from kt.robots import PlanarArm, grid_per_joint, planar_forward_one

GOAL_REGIONS = ("box", "workspace")
MAX_CHUNK = 1 << 16  # steps per compiled call: bounds the node space reserved ahead
MOTOR_BLOCK = 4096  # motor-babbling commands drawn and executed together (at most)


class Stream:
    """Rows of random numbers from ``rng``, drawn in blocks of ``block`` rows.

    ``take(a)`` then ``take(b)`` returns the same rows as ``take(a + b)``.
    """

    def __init__(self, rng: np.random.Generator, width: int, kind: str = "uniform", block: int = 4096):
        self.rng, self.width, self.kind, self.block = rng, width, kind, block
        self._buffer = np.empty((0, width))
        self._position = 0

    def _refill(self) -> None:
        shape = (self.block, self.width)
        self._buffer = self.rng.random(shape) if self.kind == "uniform" else self.rng.standard_normal(shape)
        self._position = 0

    def take(self, n: int) -> np.ndarray:
        out = np.empty((n, self.width))
        filled = 0
        while filled < n:
            if self._position == self._buffer.shape[0]:
                self._refill()
            count = min(n - filled, self._buffer.shape[0] - self._position)
            out[filled:filled + count] = self._buffer[self._position:self._position + count]
            self._position += count
            filled += count
        return out


class _Block:
    """Commands and their positions computed together, handed out as steps come. How the schedule
    cuts exploration then changes no result: numpy's forward kinematics of one row and of many
    rows can differ in the last bit."""

    def __init__(self, q: np.ndarray, x: np.ndarray):
        self.q, self.x, self.used = q, x, 0

    @property
    def left(self) -> int:
        return len(self.q) - self.used

    def take(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        rows = slice(self.used, self.used + n)
        self.used += n
        return self.q[rows], self.x[rows]


class GoalRegion:
    """Where goals are drawn: the bounding box of the reachable positions, or the reachable set.

    The reachable positions are the forward kinematics of a regular joint grid (fewer values per
    joint for many joints: ``kt.robots.grid_per_joint``).

    ``workspace`` rasterises the reachable positions (forward kinematics of a joint grid) into
    square cells of ``cell`` metres and draws a cell uniformly, then a point uniformly inside it.
    """

    def __init__(self, arm: PlanarArm, kind: str = "box", cell: float = 0.02, per_joint: int | None = None):
        if kind not in GOAL_REGIONS:
            raise ValueError(f"goal_region must be one of {GOAL_REGIONS}, got {kind!r}")
        self.kind, self.cell = kind, cell
        reachable = reachable_positions(arm, per_joint)
        self.positions = len(reachable)
        self.low = reachable.min(axis=0)
        self.high = reachable.max(axis=0)
        if kind == "workspace":
            self.cells = workspace_cells(reachable, cell)
            self.cell_corners = self.cells * cell

    def gap_fraction(self) -> float:
        """``gap_fraction`` of the workspace region's cells (0 for the box)."""
        return gap_fraction(self.cells) if self.kind == "workspace" else 0.0

    def goals(self, uniforms: np.ndarray) -> np.ndarray:
        """Map rows of m+1 uniforms in [0, 1) to goals (n, m)."""
        if self.kind == "box":
            return self.low + uniforms[:, 1:] * (self.high - self.low)
        pick = np.minimum((uniforms[:, 0] * len(self.cell_corners)).astype(np.int64), len(self.cell_corners) - 1)
        return self.cell_corners[pick] + uniforms[:, 1:] * self.cell


def reachable_positions(arm: PlanarArm, per_joint: int | None = None) -> np.ndarray:
    """The forward kinematics of the joint grid a goal region comes from, (n, 2)."""
    per_joint = per_joint or grid_per_joint({1: 2000, 2: 300}.get(arm.n_joints, 64), arm.n_joints)
    return arm.forward(arm.joint_grid(per_joint))


def workspace_cells(reachable: np.ndarray, cell: float) -> np.ndarray:
    """The square cells of ``cell`` metres that reachable positions fall in: unique (i, j)."""
    return np.unique(np.floor(reachable / cell).astype(np.int64), axis=0)


def gap_fraction(cells: np.ndarray) -> float:
    """Empty cells with all four neighbours among ``cells`` (gaps inside the region), per cell:
    about 0 when a joint grid fills its cells, more when they are finer than its positions lie
    apart. Memory grows with the cells, not with the region's extent in cells (a dense grid of
    a fine cell over a long arm took terabytes)."""
    if len(cells) == 0:
        return 0.0
    steps = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]])
    xs = np.unique(np.concatenate([cells[:, 0] - 1, cells[:, 0], cells[:, 0] + 1]))
    ys = np.unique(np.concatenate([cells[:, 1] - 1, cells[:, 1], cells[:, 1] + 1]))

    def keys(ij):  # a number per cell, -1 for one whose row or column holds no cell near any
        i = np.minimum(np.searchsorted(xs, ij[:, 0]), len(xs) - 1)
        j = np.minimum(np.searchsorted(ys, ij[:, 1]), len(ys) - 1)
        known = (xs[i] == ij[:, 0]) & (ys[j] == ij[:, 1])
        return np.where(known, i * len(ys) + j, -1)

    drawn = np.unique(keys(cells))
    empty = np.setdiff1d(keys((cells[:, None, :] + steps[None]).reshape(-1, 2)), drawn)
    empty = np.stack([xs[empty // len(ys)], ys[empty % len(ys)]], axis=1)
    around = keys((empty[:, None, :] + steps[None]).reshape(-1, 2)).reshape(-1, 4)
    inside = np.isin(around, drawn).all(axis=1)
    return float(inside.sum() / len(cells))


@njit(cache=True)
def _goal_babbling(q_store, tree, group, active, goals, noise, lower, upper, lengths, k,
                   distance_weighted, group_weights, weight0, decay_steps, since_transfer,
                   f_tree, f_active, f_index, f_radius):
    """The exploration loop: one goal-babbling step per row of ``goals`` and ``noise``.

    Down-weighting: after a transfer (``since_transfer >= 0``) transferred samples weigh
    ``weight0 * exp(-since_transfer / decay_steps)`` (no decay when ``decay_steps <= 0``).
    Forgetting: ``f_tree`` is a k-d tree over the transferred samples' commands, scaled by the
    joint ranges; every own command retires the transferred samples within ``f_radius`` of it.
    """
    coords, state = tree[0], tree[5]
    d = q_store.shape[1]
    stack_node = np.empty((1, kdtree.STACK_SIZE), dtype=np.int64)
    stack_bound = np.empty((1, kdtree.STACK_SIZE))
    best_d2 = np.empty((1, k))  # one row: the step's neighbours
    best_i = np.empty((1, k), dtype=np.int64)
    found = np.zeros(1, dtype=np.int64)
    row = np.zeros(1, dtype=np.int64)
    q = np.zeros((1, d))
    scaled = np.empty(d)
    hits = np.empty(256, dtype=np.int64)
    forgetting = f_radius > 0.0 and f_tree[5][kdtree.N_POINTS] > 0
    for s in range(goals.shape[0]):
        if since_transfer >= 0:
            _decay(group_weights, weight0, decay_steps, since_transfer)
            since_transfer += 1
        n = state[kdtree.N_POINTS]
        # Row np.int64(0), not a literal 0: one signature of knn for every caller (_descend_and_add).
        found[0] = kdtree.knn(tree, active, goals[s], k, stack_node, stack_bound, best_d2, best_i,
                              np.int64(0))
        weighted_commands(q_store, group, group_weights, best_d2, best_i, found, distance_weighted,
                          row, q)
        for c in range(d):
            value = q[0, c] + noise[s, c]
            q_store[n, c] = min(max(value, lower[c]), upper[c])
        planar_forward_one(q_store[n], lengths, coords[n])
        group[n] = 0
        active[n] = 1
        kdtree.insert(tree, n)
        if forgetting:
            _forget(q_store, n, lower, upper, active, f_tree, f_active, f_index, f_radius, scaled,
                    hits, stack_node)
    if since_transfer >= 0:  # the weight at the end of these steps, where an evaluation may come
        _decay(group_weights, weight0, decay_steps, since_transfer)
    return since_transfer


@njit(cache=True)
def _random_steps_after_transfer(q_store, active, first, stop, lower, upper, group_weights, weight0,
                                 decay_steps, since_transfer, f_tree, f_active, f_index, f_radius):
    """What an own step after the transfer does besides being stored, for the random commands
    (motor babbling that outlasts the transfer) in rows ``first..stop-1``: the weight ages, and
    each command retires the transferred samples it lands near. Returns ``since_transfer``."""
    d = q_store.shape[1]
    stack_node = np.empty((1, kdtree.STACK_SIZE), dtype=np.int64)
    scaled = np.empty(d)
    hits = np.empty(256, dtype=np.int64)
    forgetting = f_radius > 0.0 and f_tree[5][kdtree.N_POINTS] > 0
    for n in range(first, stop):
        since_transfer += 1
        if forgetting:
            _forget(q_store, n, lower, upper, active, f_tree, f_active, f_index, f_radius, scaled,
                    hits, stack_node)
    _decay(group_weights, weight0, decay_steps, since_transfer)
    return since_transfer


@njit(cache=True, inline="always")
def _forget(q_store, n, lower, upper, active, f_tree, f_active, f_index, f_radius, scaled, hits,
            stack_node):
    """Retire the transferred samples whose commands lie within ``f_radius`` of own command ``n``
    (joint ranges scaled to [0, 1])."""
    for c in range(q_store.shape[1]):
        scaled[c] = (q_store[n, c] - lower[c]) / (upper[c] - lower[c])
    count = hits.shape[0]
    while count == hits.shape[0]:
        count = kdtree.within(f_tree, f_active, scaled, f_radius, stack_node, hits)
        for j in range(count):
            f_active[hits[j]] = 0
            active[f_index[hits[j]]] = 0


@njit(cache=True, inline="always")
def _decay(group_weights, weight0, decay_steps, since_transfer):
    """The transferred samples' weight ``since_transfer`` steps after the transfer."""
    if decay_steps > 0:
        group_weights[1] = max(weight0 * np.exp(-since_transfer / decay_steps), 1e-300)


class Forgetting:
    """The transferred samples' commands, scaled to [0, 1] per joint, in a k-d tree of their own."""

    def __init__(self, q_transferred: np.ndarray, model_index: np.ndarray, lower, upper, radius: float):
        n, d = q_transferred.shape
        self.tree = kdtree.new_tree(max(n, 1), d)
        capacity = self.tree[0].shape[0]
        self.active = np.zeros(capacity, dtype=np.uint8)
        self.index = np.zeros(capacity, dtype=np.int64)
        self.radius = float(radius)
        if n:  # the empty tree of no_forgetting: no call, so making it compiles nothing
            _fill_tree(self.tree, self.active, (q_transferred - lower) / (upper - lower))
        self.index[:n] = model_index


@njit(cache=True)
def _fill_tree(tree, active, points):
    for i in range(points.shape[0]):
        tree[0][i] = points[i]
        active[i] = 1
        kdtree.insert(tree, i)


@functools.lru_cache(maxsize=None)
def no_forgetting(n_joints: int) -> Forgetting:
    """An empty ``Forgetting`` (nothing is retired) over commands of ``n_joints`` joints: a tree of
    the dimension forgetting's would have, so a run with forgetting and one without call the same
    compiled loop (a tree of another dimension is another signature, seconds of compiling)."""
    d = int(n_joints)
    return Forgetting(np.zeros((0, d)), np.zeros(0, dtype=np.int64), np.zeros(d), np.ones(d), 0.0)


@dataclass
class GoalBabbling:
    """Random goal babbling of ``arm`` into ``model``; ``explore(n)`` runs n steps."""

    arm: PlanarArm
    model: NearestNeighbourInverse
    region: GoalRegion
    noise: float
    motor_babbling: int
    goal_stream: Stream
    noise_stream: Stream
    motor_stream: Stream
    n_own: int = 0
    since_transfer: int = -1  # steps since the transfer; -1 before it
    weight_decay_steps: float = 0.0
    forgetting: Forgetting | None = None  # none: no_forgetting(arm.n_joints)
    parametric: object = None  # an MLPInverse that takes over prediction after the transfer
    window: int = 256  # own samples (the newest) each online update of ``parametric`` uses
    # An inverse model of one's own (kt.models.OwnInverse, explorer.model_class): it predicts
    # every goal from the start, ``learner_batch`` goals at a time, and learns each batch's
    # samples after its last step. ``model`` still stores every sample (for the transfer and
    # the counts) but predicts nothing.
    learner: object = None
    learner_batch: int = 1
    _motor: _Block | None = field(default=None, repr=False)  # motor babbling's commands
    _batch: _Block | None = field(default=None, repr=False)  # the batch of the MLP or of a model of one's own

    def __post_init__(self) -> None:
        # The arm's arrays, made once: kt-run calls explore() for every evaluation interval.
        limits = self.arm.limits_array
        self._lower, self._upper = limits[:, 0].copy(), limits[:, 1].copy()
        self._lengths = self.arm.lengths_array
        if self.forgetting is None:
            self.forgetting = no_forgetting(self.arm.n_joints)

    def after_transfer(self, weight_decay_steps: float = 0.0, forgetting: Forgetting | None = None) -> None:
        """Start the transferred samples' weight decay and/or forgetting from this step on."""
        self.since_transfer = 0
        self.weight_decay_steps = float(weight_decay_steps)
        self.forgetting = forgetting or no_forgetting(self.arm.n_joints)

    @classmethod
    def create(cls, arm, model, rng: np.random.Generator, noise=0.05, goal_region="box",
               goal_cell=0.02, motor_babbling=10, learner=None, learner_batch=1):
        goal_rng, noise_rng, motor_rng = rng.spawn(3)
        return cls(
            arm=arm, model=model, region=GoalRegion(arm, goal_region, goal_cell), noise=noise,
            motor_babbling=motor_babbling,
            goal_stream=Stream(goal_rng, arm.n_sensory + 1),
            noise_stream=Stream(noise_rng, arm.n_joints, kind="normal"),
            motor_stream=Stream(motor_rng, arm.n_joints),
            learner=learner, learner_batch=learner_batch,
        )

    def explore(self, n_steps: int) -> None:
        """Run ``n_steps`` exploration steps (motor babbling first while the model is young)."""
        lower, upper = self._lower, self._upper
        babble = min(n_steps, max(0, self.motor_babbling - self.n_own))
        if self.model.n_stored == 0 and babble == 0 and n_steps > 0:
            babble = 1  # an empty model cannot predict: the first command is random
        remaining = n_steps - babble
        while babble > 0:
            if self._motor is None or self._motor.left == 0:  # motor babbling in whole blocks
                rows = min(MOTOR_BLOCK, max(babble, self.motor_babbling - self.n_own))
                q = lower + self.motor_stream.take(rows) * (upper - lower)
                self._motor = _Block(q, self.arm.forward(q))
            steps = min(babble, self._motor.left)
            first = self.model.n_stored
            q, x = self._motor.take(steps)
            self.model.partial_fit(q, x, group=OWN)
            if self.learner is not None:
                self.learner.partial_fit(q, x, group=OWN)
            self.n_own += steps
            babble -= steps
            if self.since_transfer >= 0:
                model, f = self.model, self.forgetting
                self.since_transfer = _random_steps_after_transfer(
                    model.q_, model.active_, first, model.n_stored, lower, upper,
                    model.group_weights_, model.transfer_weight, self.weight_decay_steps,
                    self.since_transfer, f.tree, f.active, f.index, f.radius)
        sigma = self.noise * (upper - lower)
        if self.learner is not None:
            self._explore_batches(remaining, lower, upper, sigma, self.learner, self.learner_batch,
                                  lambda block: self.learner.partial_fit(block.q, block.x, group=OWN))
            return
        if self.parametric is not None:
            self._explore_batches(remaining, lower, upper, sigma, self.parametric, 64,
                                  self._update_parametric)
            return
        lengths = self._lengths
        model = self.model
        while remaining > 0:
            steps = min(remaining, MAX_CHUNK)
            goals = self.region.goals(self.goal_stream.take(steps))
            noise = self.noise_stream.take(steps) * sigma
            model.reserve(steps)
            f = self.forgetting
            self.since_transfer = _goal_babbling(
                model.q_, model.tree_, model.group_, model.active_, goals, noise, lower, upper,
                lengths, model.k, model.weights == "distance", model.group_weights_,
                model.transfer_weight, self.weight_decay_steps, self.since_transfer, f.tree,
                f.active, f.index, f.radius)
            self.n_own += steps
            remaining -= steps

    def _explore_batches(self, n_steps, lower, upper, sigma, predictor, batch, update) -> None:
        """Goal babbling with a model other than kt's compiled one: predict a batch of goals,
        execute, store the samples as the batch's steps come, and call ``update(block)`` after
        its last step. An evaluation inside a batch then changes nothing."""
        model = self.model
        while n_steps > 0:
            if self._batch is None or self._batch.left == 0:
                goals = self.region.goals(self.goal_stream.take(batch))
                q = np.clip(predictor.predict(goals) + self.noise_stream.take(batch) * sigma, lower, upper)
                self._batch = _Block(q, self.arm.forward(q))
            steps = min(n_steps, self._batch.left)
            q, x = self._batch.take(steps)  # finite, of the model's shapes: stored unchecked
            model.reserve(steps)
            insert_many(model.q_, model.tree_, model.group_, model.active_, q, x, OWN)
            self.n_own += steps
            n_steps -= steps
            if self._batch.left == 0:
                update(self._batch)

    def _update_parametric(self, block: _Block) -> None:
        """The MLP's online update: the newest ``window`` own samples (the transferred data is
        never replayed)."""
        n = self.model.n_stored
        recent = slice(max(0, n - self.window), n)
        own = self.model.group_[recent] == OWN
        self.parametric.partial_fit(self.model.q_[recent][own], self.model.coords_[recent][own])
