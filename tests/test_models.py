"""kt.kdtree and kt.models: exact neighbours against brute force, and the inverse model's
known answers and edge cases (no sample, one sample, goals outside the workspace)."""

from __future__ import annotations

import numpy as np
import pytest

from kt import kdtree
from kt.models import OWN, TRANSFERRED, NearestNeighbourInverse
from strategies import (
    assert_knn_matches_brute_force,
    assert_tree_invariants,
    filled,
    squared_distances,
    tree_knn,
    tree_within,
)


# ----------------------------------------------------------------------------- k-d tree
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_knn_equals_brute_force_on_random_points(dim):
    rng = np.random.default_rng(dim)
    points = rng.normal(size=(1500, dim))
    model = filled(points)
    queries = np.vstack([rng.normal(size=(40, dim)), 5 * rng.normal(size=(10, dim)), points[:5]])
    assert_knn_matches_brute_force(model, points, np.ones(len(points)), queries, [1, 3, 12, 40])


def test_knn_breaks_ties_by_the_smaller_index_on_duplicates():
    rng = np.random.default_rng(10)
    points = rng.integers(0, 3, size=(600, 2)).astype(float)  # 9 distinct points, ~67 copies each
    model = filled(points)
    grid = np.array([[a, b] for a in np.arange(-1.0, 3.5, 0.5) for b in np.arange(-1.0, 3.5, 0.5)])
    assert_knn_matches_brute_force(model, points, np.ones(len(points)), grid, [1, 5, 70, 200])


def test_knn_on_identical_points_returns_the_first_inserted():
    points = np.tile([[0.3, -0.2]], (300, 1))  # a leaf that can never split
    model = filled(points)
    idx, d2 = tree_knn(model, np.array([1.0, 1.0]), 7)
    np.testing.assert_array_equal(idx, np.arange(7))
    assert np.all(d2 == d2[0])


def test_knn_on_sorted_line_input_that_triggers_the_rebuild():
    t = np.linspace(0.0, 1.0, 3000)
    points = np.stack([t, 0.5 * t], axis=1)  # sorted along a line: each insert deepens one path
    model = filled(points)
    assert model.state_[kdtree.REBUILD_DEPTH] > 48, "the tree was never rebuilt"
    assert model.state_[kdtree.MAX_DEPTH] < kdtree.STACK_SIZE - 8
    rng = np.random.default_rng(11)
    queries = np.vstack([rng.uniform(-0.2, 1.2, size=(40, 2)), points[::500]])
    assert_knn_matches_brute_force(model, points, np.ones(len(points)), queries, [1, 4, 25])


def test_a_rebuild_shuffles_whatever_the_number_of_points():
    """The rebuild reinserted in the order j * p mod n, the identity or the reversal for n with
    p mod n near 1 or n - 1 (7901): sorted input then built a tree 482 levels deep, which
    overflowed the 256-entry search stack (an abort, double free)."""
    for n in (1, 2, 7901, 4196, 10007):
        order = kdtree._shuffled(n)
        np.testing.assert_array_equal(np.sort(order), np.arange(n))
        if n > 100:
            assert abs(np.corrcoef(order, np.arange(n))[0, 1]) < 0.05  # no sorted run left
    np.testing.assert_array_equal(kdtree._shuffled(500), kdtree._shuffled(500))  # fixed
    duplicates, line, n = 200, 20000, 7901
    points = np.zeros((n, 2))
    points[:duplicates, 0] = -1.0
    points[duplicates:, 0] = np.arange(n - duplicates) / line
    model = filled(points)
    assert model.state_[kdtree.REBUILD_DEPTH] > 48, "the sorted line never triggered a rebuild"
    assert model.state_[kdtree.MAX_DEPTH] < kdtree.STACK_SIZE // 2
    assert_tree_invariants(model)
    queries = np.array([[0.0, 0.0], [0.1, 0.0], [-1.0, 0.0], [0.2, 0.3]])
    assert_knn_matches_brute_force(model, points, np.ones(n), queries, [1, 3, 40])


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_sorted_input_rebuilds_a_subtree_not_the_whole_tree(dim):
    """A sorted line deepens one path; rebuilding the whole tree there cost O(n) every thousand
    inserts (2x10^5 points 15-26 s, scripts/sorted_input.py). The subtree that grew too deep is
    rebuilt instead: the root's first split stays, the subtree's old nodes are reused (the free
    list), and the tree stays exact and whole."""
    rng = np.random.default_rng(30 + dim)
    spread = rng.normal(size=(2000, dim))
    t = 5.0 + np.linspace(0.0, 1.0, 12000)[:, None] * np.ones((1, dim))  # beyond the rest, sorted
    model = NearestNeighbourInverse(k=1, capacity=16)
    model.partial_fit(np.zeros((len(spread), 1)), spread)
    nodes = model.tree_[3]
    first_split = (int(nodes[0, kdtree.DIM]), float(model.tree_[4][0, 0]))
    model.partial_fit(np.zeros((len(t), 1)), t)
    nodes, state = model.tree_[3], model.state_
    assert state[kdtree.REBUILD_DEPTH] > 48, "the sorted line never went deeper than the limit"
    assert (int(nodes[0, kdtree.DIM]), float(model.tree_[4][0, 0])) == first_split, "the whole tree was rebuilt"
    assert state[kdtree.MAX_DEPTH] <= state[kdtree.REBUILD_DEPTH] + 1 < kdtree.STACK_SIZE // 2
    assert_tree_invariants(model)
    points = np.vstack([spread, t])
    more = np.vstack([rng.normal(size=(200, dim)), 5.5 + rng.normal(size=(100, dim))])  # reuses free rows
    model.partial_fit(np.zeros((len(more), 1)), more)
    assert_tree_invariants(model)
    points = np.vstack([points, more])
    queries = np.vstack([rng.normal(size=(20, dim)), 5.0 + rng.uniform(-0.5, 1.5, size=(20, dim))])
    assert_knn_matches_brute_force(model, points, np.ones(len(points)), queries, [1, 3, 40])


def test_a_leaf_of_duplicates_is_in_index_order_after_a_rebuild():
    """A rebuild left the leaf of 300 identical points out of index order, so a query read all
    of it instead of its first k (0.4 us became 354 us near 10^5 duplicates)."""
    t = np.linspace(1.0, 2.0, 3000)
    points = np.vstack([np.zeros((300, 2)), np.stack([t, t], axis=1)])
    model = filled(points)
    assert model.state_[kdtree.REBUILD_DEPTH] > 48, "the sorted line never triggered a rebuild"
    nodes, leaves, stack = model.tree_[3], [], [0]
    while stack:  # the tree's leaves (rows on the free list are no leaves)
        node = stack.pop()
        if nodes[node, kdtree.LEFT] == -1:
            leaves.append(node)
        else:
            stack += [nodes[node, kdtree.LEFT], nodes[node, kdtree.RIGHT]]
    assert any(nodes[i, kdtree.FLAGS] == kdtree.SAME and nodes[i, kdtree.COUNT] >= 300 for i in leaves)
    assert_tree_invariants(model)
    idx, _ = tree_knn(model, np.array([-0.5, 0.0]), 5)
    np.testing.assert_array_equal(idx, np.arange(5))


def test_knn_after_retire_sees_only_active_points():
    rng = np.random.default_rng(12)
    points = np.vstack([rng.normal(size=(800, 2)), rng.integers(0, 2, size=(200, 2))])
    model = filled(points)
    retired = rng.choice(len(points), size=450, replace=False)
    model.retire(retired)
    active = np.ones(len(points))
    active[retired] = 0
    assert model.n_active == len(points) - 450
    queries = np.vstack([rng.normal(size=(40, 2)), points[retired[:10]]])
    assert_knn_matches_brute_force(model, points, active, queries, [1, 3, 20])
    model.retire(np.arange(len(points)))
    assert tree_knn(model, np.zeros(2), 3)[0].size == 0


def test_knn_stays_exact_while_the_arrays_grow():
    rng = np.random.default_rng(13)
    model = NearestNeighbourInverse(k=1, capacity=16)
    points = np.empty((0, 2))
    for size in (1, 5, 17, 100, 700):  # batches through partial_fit's reserve/grow path
        batch = rng.normal(size=(size, 2))
        model.partial_fit(np.zeros((size, 1)), batch)
        points = np.vstack([points, batch])
        assert_knn_matches_brute_force(model, points, np.ones(len(points)),
                                       rng.normal(size=(10, 2)), [1, 6])


def test_knn_on_arcs_of_clipped_samples_with_far_goals():
    """Clipping to a joint limit puts many samples exactly on an arc; a goal outside the workspace
    has its neighbours there, and a goal at the arc's centre is at one distance from all of them
    (ties the oriented boxes must not break differently from brute force)."""
    rng = np.random.default_rng(15)
    angle = rng.uniform(-1.2, 1.4, size=2500)
    inner = np.stack([0.3 * np.cos(angle), 0.3 * np.sin(angle)], axis=1)  # on a circle
    outer = np.stack([1.1 * np.cos(angle), 1.1 * np.sin(angle)], axis=1)
    band = rng.uniform(0.3, 1.1, size=(2500, 1)) * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    points = np.vstack([inner, outer, band])[rng.permutation(7500)]
    model = filled(points)
    assert_tree_invariants(model)
    far = rng.uniform(-2.0, 2.0, size=(40, 2))
    queries = np.vstack([far, np.zeros((1, 2)), [[0.0, 1e-9]], points[:5] * 1.5])
    assert_knn_matches_brute_force(model, points, np.ones(len(points)), queries, [1, 3, 20])


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_tree_structure_after_growth_duplicates_retirement_and_rebuild(dim):
    rng = np.random.default_rng(16 + dim)
    t = 5.0 + np.linspace(0.0, 1.0, 3000)[:, None]  # beyond the rest: one path deepens
    batches = [rng.normal(size=(700, dim)), np.tile(rng.normal(size=(1, dim)), (100, 1)),
               rng.integers(0, 3, size=(400, dim)).astype(float), t * np.ones((1, dim))]
    model = NearestNeighbourInverse(k=1, capacity=16)
    for batch in batches:  # random, a pile of duplicates, a few distinct points, a sorted line
        model.partial_fit(np.zeros((len(batch), 1)), batch)
        assert_tree_invariants(model)
    assert model.state_[kdtree.REBUILD_DEPTH] > 48, "the sorted line never triggered a rebuild"
    points = np.vstack(batches)
    model.retire(np.arange(0, len(points), 3))
    active = np.ones(len(points))
    active[::3] = 0
    queries = np.vstack([rng.normal(size=(30, dim)), 4 * rng.normal(size=(10, dim))])
    assert_knn_matches_brute_force(model, points, active, queries, [1, 3, 30])


def test_within_equals_brute_force():
    rng = np.random.default_rng(14)
    points = np.vstack([rng.normal(size=(900, 2)), np.tile([[0.1, 0.1]], (40, 1))])
    model = filled(points)
    model.retire(np.arange(0, 900, 7))
    active = np.ones(len(points), dtype=bool)
    active[np.arange(0, 900, 7)] = False
    for query, radius in [(np.zeros(2), 0.3), (np.array([0.1, 0.1]), 0.0), (np.ones(2), 1.5)]:
        want = np.flatnonzero(active & (squared_distances(points, query) <= radius * radius))
        np.testing.assert_array_equal(tree_within(model, query, radius), want)


# ----------------------------------------------------------------------------- inverse model
def test_training_positions_return_their_training_commands():
    rng = np.random.default_rng(20)
    q, x = rng.uniform(-2.0, 2.0, size=(500, 3)), rng.uniform(-1.0, 1.0, size=(500, 2))
    for k in (1, 3, 10):
        model = NearestNeighbourInverse(k=k).fit(q, x)
        np.testing.assert_array_equal(model.predict(x), q)
    np.testing.assert_array_equal(NearestNeighbourInverse(k=1, weights="uniform").fit(q, x).predict(x), q)


def test_duplicated_training_positions_return_the_mean_command():
    x = np.array([[0.5, 0.5], [0.5, 0.5], [0.9, 0.1]])
    q = np.array([[0.0, 1.0], [1.0, 3.0], [7.0, 7.0]])
    model = NearestNeighbourInverse(k=3).fit(q, x)
    np.testing.assert_allclose(model.predict([[0.5, 0.5]]), [[0.5, 2.0]])


def test_distance_weights_known_answer():
    """Neighbours at distances 1 and 3 with commands 0 and 4: (0/1 + 4/3) / (1/1 + 1/3) = 1."""
    model = NearestNeighbourInverse(k=2).fit(np.array([[0.0], [4.0]]), np.array([[1.0, 0.0], [-3.0, 0.0]]))
    np.testing.assert_allclose(model.predict([[0.0, 0.0]]), [[1.0]])
    uniform = NearestNeighbourInverse(k=2, weights="uniform").fit(model.samples()[0], model.samples()[1])
    np.testing.assert_allclose(uniform.predict([[0.0, 0.0]]), [[2.0]])


def test_transferred_samples_are_weighted_by_the_transfer_weight():
    model = NearestNeighbourInverse(k=2, weights="uniform", transfer_weight=3.0)
    model.partial_fit([[0.0]], [[1.0, 0.0]], group=OWN)
    model.partial_fit([[1.0]], [[-1.0, 0.0]], group=TRANSFERRED)
    np.testing.assert_allclose(model.predict([[0.0, 0.0]]), [[0.75]])
    model.set_transfer_weight(1.0)
    np.testing.assert_allclose(model.predict([[0.0, 0.0]]), [[0.5]])
    assert (model.count(OWN), model.count(TRANSFERRED)) == (1, 1)


def test_an_empty_model_cannot_predict():
    model = NearestNeighbourInverse()
    with pytest.raises(RuntimeError, match="no samples: call partial_fit first"):
        model.predict([[0.0, 0.0]])
    model.partial_fit(np.zeros((0, 2)), np.zeros((0, 2)))  # zero rows: still empty
    assert model.n_stored == 0
    with pytest.raises(RuntimeError, match="no samples"):
        model.predict([[0.0, 0.0]])


def test_retiring_every_sample_is_the_same_clear_error():
    model = NearestNeighbourInverse().fit([[0.1, 0.2]], [[0.5, 0.5]])
    model.retire([0])
    with pytest.raises(RuntimeError, match="no samples"):
        model.predict([[0.5, 0.5]])


def test_one_sample_answers_every_goal_with_its_command():
    model = NearestNeighbourInverse(k=3).fit([[0.1, 0.2]], [[0.5, 0.5]])
    goals = np.array([[0.5, 0.5], [0.0, 0.0], [10.0, -10.0], [-1e6, 3.0]])
    np.testing.assert_array_equal(model.predict(goals), np.tile([[0.1, 0.2]], (4, 1)))


def test_goals_outside_the_workspace_get_the_nearest_commands():
    rng = np.random.default_rng(21)
    q, x = rng.uniform(-1.0, 1.0, size=(300, 2)), rng.uniform(-1.0, 1.0, size=(300, 2))
    model = NearestNeighbourInverse(k=1).fit(q, x)
    goals = np.array([[50.0, 0.0], [0.0, -1e3], [1e9, 1e9]])
    prediction = model.predict(goals)
    nearest = [np.argmin(((x - g) ** 2).sum(axis=1)) for g in goals]
    np.testing.assert_array_equal(prediction, q[nearest])


def test_more_neighbours_than_samples_uses_them_all():
    model = NearestNeighbourInverse(k=10, weights="uniform").fit([[1.0], [3.0]], [[0.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(model.predict([[0.2, 0.0]]), [[2.0]])


def test_samples_come_back_in_insertion_order_and_fit_forgets():
    model = NearestNeighbourInverse()
    q0, x0, g0 = model.samples()
    assert q0.shape[0] == x0.shape[0] == g0.shape[0] == 0
    model.partial_fit([[1.0, 2.0]], [[0.1, 0.2]]).partial_fit([[3.0, 4.0]], [[0.3, 0.4]], group=TRANSFERRED)
    q, x, group = model.samples()
    np.testing.assert_array_equal(q, [[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(group, [OWN, TRANSFERRED])
    model.retire([0])
    np.testing.assert_array_equal(model.samples()[0], [[3.0, 4.0]])
    assert model.samples(active_only=False)[0].shape == (2, 2)
    model.fit([[5.0, 6.0]], [[0.5, 0.6]])
    assert model.n_stored == 1


@pytest.mark.parametrize("kwargs, message", [
    ({"k": 0}, "k must be an integer >= 1"),
    ({"k": 2.5}, "k must be an integer >= 1"),
    ({"weights": "gaussian"}, "weights must be one of"),
    ({"transfer_weight": 0.0}, "transfer_weight must be > 0"),
])
def test_bad_hyperparameters_are_one_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NearestNeighbourInverse(**kwargs)


def test_bad_training_data_and_goals_are_clear_errors():
    model = NearestNeighbourInverse()
    with pytest.raises(ValueError, match="same rows"):
        model.partial_fit(np.zeros((3, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        model.partial_fit([[0.0, np.nan]], [[0.0, 0.0]])
    with pytest.raises(ValueError, match="finite"):
        model.partial_fit([[0.0, 0.0]], [[np.inf, 0.0]])
    for group in (2, -3, 200):  # an unchecked index into the two group weights in numba
        with pytest.raises(ValueError, match=r"group must be OWN \(0\) or TRANSFERRED \(1\)"):
            model.partial_fit([[0.0, 0.0]], [[0.0, 0.0]], group=group)
    model.partial_fit([[0.0, 0.0]], [[0.0, 0.0]])
    with pytest.raises(ValueError, match=r"expected q \(n, 2\) and x \(n, 2\)"):
        model.partial_fit([[0.0, 0.0, 0.0]], [[0.0, 0.0]])
    with pytest.raises(ValueError, match=r"goals must have shape \(n, 2\)"):
        model.predict(np.zeros(2))
    assert model.predict(np.zeros((0, 2))).shape == (0, 2)


def test_nan_goal_is_a_clear_error():
    model = NearestNeighbourInverse().fit([[0.1, 0.2], [0.3, 0.4]], [[0.5, 0.5], [0.6, 0.5]])
    with pytest.raises(ValueError, match="finite"):
        model.predict([[np.nan, 0.0]])


def test_infinite_goal_is_a_clear_error():
    model = NearestNeighbourInverse().fit([[0.1, 0.2], [0.3, 0.4]], [[0.5, 0.5], [0.6, 0.5]])
    with pytest.raises(ValueError, match="finite"):
        model.predict([[np.inf, 0.0]])


def test_a_very_far_finite_goal_still_gets_a_command():
    model = NearestNeighbourInverse(k=2).fit([[0.1, 0.2], [0.3, 0.4]], [[0.5, 0.5], [0.6, 0.5]])
    prediction = model.predict([[1e200, 0.0]])
    assert np.all(np.isfinite(prediction))
    assert np.all((prediction >= [0.1, 0.2]) & (prediction <= [0.3, 0.4]))


@pytest.mark.parametrize("threads", [2, 3])
def test_knn_many_threaded_equals_knn_many(threads):
    """Rows split over threads (uneven ranges with 3), retired points included: the same answers."""
    rng = np.random.default_rng(21)
    model = filled(rng.normal(size=(3000, 2)))
    model.active_[rng.choice(3000, 300, replace=False)] = 0
    queries = rng.normal(size=(5000, 2)) * 1.5  # at least kt.threads.MIN_ROWS: really split
    k = 4
    one = [np.empty((len(queries), k)), np.empty((len(queries), k), dtype=np.int64),
           np.empty(len(queries), dtype=np.int64)]
    split = [np.full_like(a, -7) for a in one]
    kdtree.knn_many(model.tree_, model.active_, queries, k, *one)
    kdtree.knn_many_threaded(model.tree_, model.active_, queries, k, *split, threads=threads)
    for a, b in zip(one, split):
        np.testing.assert_array_equal(a, b)


def test_split_rows_covers_every_row_once_and_raises_a_helpers_error():
    from kt.threads import split_rows

    seen = np.zeros(10_000, dtype=np.int64)

    def mark(start, stop):
        seen[start:stop] += 1

    split_rows(mark, len(seen), threads=3)
    assert np.all(seen == 1)

    def fail_late(start, stop):
        if stop == len(seen):
            raise ValueError("the last range")

    with pytest.raises(ValueError, match="the last range"):
        split_rows(fail_late, len(seen), threads=3)


def test_kt_threads_sets_the_thread_count(monkeypatch):
    from kt.threads import cpus

    monkeypatch.setenv("KT_THREADS", "1")
    assert cpus() == 1
    for bad in ("many", "0", "-2"):
        monkeypatch.setenv("KT_THREADS", bad)
        with pytest.raises(ValueError, match=f"KT_THREADS='{bad}' is not allowed"):
            cpus()
    monkeypatch.delenv("KT_THREADS")
    assert 1 <= cpus() <= 8
