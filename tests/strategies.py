"""Hypothesis strategies shared by the property-based tests (one module, as attrs does), the
brute-force references the k-d tree is checked against, and an explorer set up for a transfer
during motor babbling (tests/test_experiment.py, and tests/warm_kernels.py compiling its loops).

Everything here draws plain numbers or numpy arrays; tests build kt objects from them. Array
strategies that need many random values draw a seed and use a ``numpy.random.Generator``: the
examples stay cheap to generate and shrink towards small sizes and seed 0.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from kt import kdtree
from kt.models import NearestNeighbourInverse

# Modest example counts and no deadline: numba-compiled code and the first BLAS call of a
# process have one-off costs that a per-example deadline would report as flaky.
PROPERTY = settings(max_examples=50, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FEW = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])

seeds = st.integers(min_value=0, max_value=2**32 - 1)
angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
link_lengths = st.floats(min_value=0.05, max_value=2.0, allow_nan=False)
scales = st.floats(min_value=0.1, max_value=10.0, allow_nan=False)


@st.composite
def arms(draw, min_joints: int = 1, max_joints: int = 4):
    """``(lengths (d,), joint_limits (d, 2))`` of a valid planar arm: positive metres, lower < upper."""
    d = draw(st.integers(min_joints, max_joints))
    lengths = draw(st.lists(link_lengths, min_size=d, max_size=d))
    lower = draw(st.lists(st.floats(-math.pi, math.pi - 0.1), min_size=d, max_size=d))
    width = draw(st.lists(st.floats(0.1, math.pi), min_size=d, max_size=d))
    limits = [[lo, lo + w] for lo, w in zip(lower, width)]
    return np.array(lengths), np.array(limits)


@st.composite
def joint_configurations(draw, d: int, max_rows: int = 16):
    """Joint angles ``q`` (n, d) in radians, anywhere in [-2 pi, 2 pi] (forward kinematics
    does not care about limits)."""
    n = draw(st.integers(1, max_rows))
    rng = np.random.default_rng(draw(seeds))
    return rng.uniform(-2 * math.pi, 2 * math.pi, size=(n, d))


@st.composite
def affine_problems(draw, max_dim: int = 6):
    """A planted, well-conditioned affine map ``z_t = z_s @ M.T + b`` and generic sources.

    Returns ``(z_source (n, D), z_target (n, D), M (D, D), b (D,))`` with ``n >= D + 2`` points
    in general position (singular values of M and of the source spread in [0.3, 3]).
    """
    D = draw(st.integers(1, max_dim))
    n = draw(st.integers(D + 2, 6 * D + 12))
    rng = np.random.default_rng(draw(seeds))

    def well_conditioned():
        u, _ = np.linalg.qr(rng.normal(size=(D, D)))
        v, _ = np.linalg.qr(rng.normal(size=(D, D)))
        return u @ np.diag(rng.uniform(0.3, 3.0, size=D)) @ v

    offset = draw(st.floats(-100.0, 100.0))
    z_source = rng.normal(size=(n, D)) @ well_conditioned() + offset
    M, b = well_conditioned(), rng.uniform(-5.0, 5.0, size=D)
    return z_source, z_source @ M.T + b, M, b


@st.composite
def point_clouds(draw, dim: int = 2, max_points: int = 300):
    """Points (n, dim): either floats, or a small integer grid full of duplicates and ties."""
    n = draw(st.integers(1, max_points))
    rng = np.random.default_rng(draw(seeds))
    kind = draw(st.sampled_from(["float", "grid", "line"]))
    if kind == "float":
        return rng.normal(size=(n, dim))
    if kind == "grid":
        side = draw(st.integers(1, 5))
        return rng.integers(0, side, size=(n, dim)).astype(float)
    t = np.sort(rng.uniform(0.0, 1.0, size=n))  # sorted points on a line: the tree's worst case
    return np.outer(t, rng.normal(size=dim))


@st.composite
def training_sets(draw, d: int = 2, m: int = 2, max_points: int = 200):
    """``(q (n, d), x (n, m))`` with pairwise distinct positions ``x`` (no two rows equal)."""
    n = draw(st.integers(1, max_points))
    rng = np.random.default_rng(draw(seeds))
    x = np.unique(rng.uniform(-1.0, 1.0, size=(n, m)).round(6), axis=0)
    x = x[rng.permutation(len(x))]
    return rng.uniform(-3.0, 3.0, size=(len(x), d)), x


# ----------------------------------------------------------------------------- references
# Brute-force references for the k-d tree (kt.kdtree), used by test_models and test_properties.
def filled(points, capacity=16):
    """A model whose tree holds ``points`` (n, m), inserted one row at a time in order."""
    model = NearestNeighbourInverse(k=1, capacity=capacity)
    for row in points:  # one at a time: the insertion path exploration uses
        model.partial_fit(np.zeros((1, 1)), row[None, :])
    return model


def tree_knn(model, query, k):
    """``kdtree.knn`` on the model's arrays: (indices, squared distances) nearest first."""
    stack_node, stack_bound = kdtree.new_stack()
    best_d2, best_i = np.empty((2, k)), np.empty((2, k), dtype=np.int64)
    found = kdtree.knn(model.tree_, model.active_, np.ascontiguousarray(query, dtype=float), k,
                       stack_node, stack_bound, best_d2, best_i, 1)  # row 1 of 2: rows are honoured
    return best_i[1, :found].copy(), best_d2[1, :found].copy()


def squared_distances(points, query):
    d2 = np.zeros(len(points))
    for c in range(points.shape[1]):  # the same operations, in the same order, as kdtree.knn
        d2 = d2 + (points[:, c] - query[c]) ** 2
    return d2


def brute_knn(points, active, query, k):
    """The k nearest active points by brute force; equal distances go to the smaller index."""
    idx = np.flatnonzero(active)
    d2 = squared_distances(points[idx], query)
    order = np.lexsort((idx, d2))[:k]
    return idx[order], d2[order]


def tree_knn_many(model, queries, k):
    """``kdtree.knn_many`` on all ``queries`` at once: a list of (indices, squared distances)."""
    queries = np.ascontiguousarray(queries, dtype=float)
    best_d2, best_i = np.empty((len(queries), k)), np.empty((len(queries), k), dtype=np.int64)
    found = np.empty(len(queries), dtype=np.int64)
    kdtree.knn_many(model.tree_, model.active_, queries, k, best_d2, best_i, found)
    return [(best_i[r, :found[r]], best_d2[r, :found[r]]) for r in range(len(queries))]


def assert_knn_matches_brute_force(model, points, active, queries, ks):
    """``knn`` per query and ``knn_many`` on the whole batch (its lanes interleaved, a batch
    that is not a multiple of the lanes included) both return the brute-force answer."""
    for k in ks:
        for query, (many_i, many_d2) in zip(queries, tree_knn_many(model, queries, k)):
            got_i, got_d2 = tree_knn(model, query, k)
            want_i, want_d2 = brute_knn(points, active, query, k)
            np.testing.assert_array_equal(got_i, want_i, err_msg=f"k={k}, query={query}")
            np.testing.assert_array_equal(got_d2, want_d2)
            np.testing.assert_array_equal(many_i, want_i, err_msg=f"knn_many, k={k}, query={query}")
            np.testing.assert_array_equal(many_d2, want_d2)


def tree_within(model, query, radius):
    out = np.empty(model.n_stored, dtype=np.int64)
    count = kdtree.within(model.tree_, model.active_, np.ascontiguousarray(query, dtype=float),
                          radius, kdtree.new_stack()[0], out)
    return np.sort(out[:count])


def assert_tree_invariants(model):
    """The k-d tree's structure is what ``kt.kdtree`` says it is.

    Every stored point sits in exactly one leaf, in a block slot that holds its coordinates; a
    leaf's count matches its blocks; every block is in one leaf or on the free list; each node's
    axis-aligned box holds the points below it and its oriented box holds their projections;
    every node row is in the tree or on the free list, once.
    """
    coords, bxy, bid, nodes, split, state, _ = model.tree_
    n, n_blocks = int(state[kdtree.N_POINTS]), int(state[kdtree.N_BLOCKS])
    dim = coords.shape[1]
    r = 1 + 2 * dim
    seen = np.zeros(n, dtype=int)
    block_owner = np.full(n_blocks, -1)

    def points_below(node):
        if nodes[node, kdtree.LEFT] == -1:
            block, count, found = nodes[node, kdtree.HEAD], nodes[node, kdtree.COUNT], []
            for j in range(count):
                if j % kdtree.LEAF_SIZE == 0:
                    assert block_owner[block] == -1, "a block in two leaves"
                    block_owner[block] = node
                p = bid[block, j % kdtree.LEAF_SIZE]
                np.testing.assert_array_equal(bxy[block, j % kdtree.LEAF_SIZE], coords[p])
                found.append(p)
                if j % kdtree.LEAF_SIZE == kdtree.LEAF_SIZE - 1 and j < count - 1:
                    block = bid[block, kdtree.NEXT]
            assert count == 0 or block == nodes[node, kdtree.TAIL]
            below = np.array(found, dtype=int)
            flags = nodes[node, kdtree.FLAGS]
            if flags & kdtree.SAME:
                assert np.all(coords[below] == coords[below[:1]]), "SAME on a leaf of distinct points"
            if not flags & kdtree.UNSORTED:
                assert np.all(np.diff(below) > 0), "a leaf out of index order without UNSORTED"
        else:
            below = np.concatenate([points_below(nodes[node, kdtree.LEFT]),
                                    points_below(nodes[node, kdtree.RIGHT])])
        if below.size:
            pts = coords[below]
            assert np.all(split[node, 1:1 + dim] <= pts.min(axis=0))
            assert np.all(split[node, 1 + dim:r] >= pts.max(axis=0))
            cos, sin = split[node, r], split[node, r + 1]
            assert abs(cos * cos + sin * sin - 1.0) < 1e-12
            x, y = pts[:, 0], (pts[:, 1] if dim > 1 else np.zeros(len(pts)))
            u, w = cos * x + sin * y, cos * y - sin * x
            assert np.all(split[node, r + 2] <= u) and np.all(split[node, r + 4] >= u)
            assert np.all(split[node, r + 3] <= w) and np.all(split[node, r + 5] >= w)
        return below

    seen_points = points_below(0)
    np.add.at(seen, seen_points, 1)
    assert np.all(seen == 1), "a point missing from the leaves, or in two of them"
    free = int(state[kdtree.FREE])
    while free != -1:
        assert block_owner[free] == -1, "a block both free and in a leaf"
        block_owner[free] = -2
        free = bid[free, kdtree.NEXT]
    assert np.all(block_owner != -1), "a block lost: neither in a leaf nor free"
    # Every node row in use is in the tree or, with its pair, on the free list of a rebuilt subtree.
    node_owner = np.zeros(int(state[kdtree.N_NODES]), dtype=int)
    stack = [0]
    while stack:
        node = stack.pop()
        node_owner[node] += 1
        if nodes[node, kdtree.LEFT] != -1:
            assert nodes[node, kdtree.RIGHT] == nodes[node, kdtree.LEFT] + 1, "children not a pair"
            stack += [nodes[node, kdtree.LEFT], nodes[node, kdtree.RIGHT]]
    pair = int(state[kdtree.FREE_NODES])
    while pair != -1:
        node_owner[pair:pair + 2] += 1
        pair = nodes[pair, kdtree.HEAD]
    assert np.all(node_owner == 1), "a node row lost, or both free and in the tree"
    assert n_blocks <= bxy.shape[0] and state[kdtree.N_NODES] <= nodes.shape[0]


# ----------------------------------------------------------------------------- explorers
def transfer_during_motor_babbling(arm, motor_babbling, own, transferred, decay_steps, radius):
    """A k-NN model (k=3, transferred weight 0.5) and its explorer, seeded: ``own`` steps of
    motor babbling (``motor_babbling`` in all), then ``transferred`` random samples transferred
    with weight decay over ``decay_steps`` steps and forgetting within ``radius``. Returns
    ``(explorer, model, first)``, ``first`` the first transferred row. Motor babbling outlasts
    the transfer when ``own < motor_babbling``."""
    from kt.explore import Forgetting, GoalBabbling
    from kt.models import TRANSFERRED

    limits = arm.limits_array
    model = NearestNeighbourInverse(k=3, transfer_weight=0.5)
    explorer = GoalBabbling.create(arm, model, np.random.default_rng(0), motor_babbling=motor_babbling)
    explorer.explore(own)
    q = arm.sample_joints(transferred, np.random.default_rng(1))
    first = model.n_stored
    model.partial_fit(q, arm.forward(q), group=TRANSFERRED)
    explorer.after_transfer(weight_decay_steps=decay_steps, forgetting=Forgetting(
        q, np.arange(first, model.n_stored), limits[:, 0], limits[:, 1], radius))
    return explorer, model, first
