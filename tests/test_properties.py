"""Property-based tests (Hypothesis): kinematic invariants, PA on random affine maps, LPA with one
cluster equal to PA, the inverse model on its training points, the k-d tree against brute force,
and PA/LPA on degenerate data beyond what tests/test_transfer.py covers (never NaN silently)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from kt.models import NearestNeighbourInverse
from kt.robots import PlanarArm
from kt.transfer import LocalProcrustesAnalysis, ProcrustesAnalysis
from strategies import (
    FEW,
    PROPERTY,
    affine_problems,
    angles,
    arms,
    assert_knn_matches_brute_force,
    assert_tree_invariants,
    filled,
    joint_configurations,
    point_clouds,
    scales,
    seeds,
    training_sets,
)


def rotation(a):
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def quietly(fit, *args):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return fit(*args)


# ----------------------------------------------------------------------------- kinematics
@PROPERTY
@given(data=st.data(), arm=arms(), a=angles)
def test_rotating_the_first_joint_rotates_the_hand(data, arm, a):
    lengths, limits = arm
    robot = PlanarArm(lengths, limits)
    q = data.draw(joint_configurations(len(lengths)))
    turned = q.copy()
    turned[:, 0] += a
    np.testing.assert_allclose(robot.forward(turned), robot.forward(q) @ rotation(a).T,
                               atol=1e-12 * robot.reach)


@PROPERTY
@given(data=st.data(), arm=arms(), s=scales)
def test_scaling_every_length_scales_the_hand(data, arm, s):
    lengths, limits = arm
    q = data.draw(joint_configurations(len(lengths)))
    np.testing.assert_allclose(PlanarArm(s * lengths, limits).forward(q),
                               s * PlanarArm(lengths, limits).forward(q),
                               rtol=1e-12, atol=1e-12 * s * lengths.sum())


@PROPERTY
@given(data=st.data(), arm=arms(), joint=st.integers(0, 3), turns=st.integers(-3, 3))
def test_the_hand_stays_within_reach_and_full_turns_change_nothing(data, arm, joint, turns):
    lengths, limits = arm
    robot = PlanarArm(lengths, limits)
    q = data.draw(joint_configurations(len(lengths)))
    x = robot.forward(q)
    assert np.all(np.linalg.norm(x, axis=1) <= robot.reach * (1 + 1e-12))
    shifted = q.copy()
    shifted[:, joint % len(lengths)] += 2 * math.pi * turns
    np.testing.assert_allclose(robot.forward(shifted), x, atol=1e-11 * robot.reach)


# ----------------------------------------------------------------------------- PA and LPA
@PROPERTY
@given(problem=affine_problems())
def test_pa_recovers_random_affine_maps(problem):
    zs, zt, M, b = problem
    pa = ProcrustesAnalysis().fit(zs, zt)
    scale = 1.0 + np.abs(zt).max()
    np.testing.assert_allclose(pa.M_, M, atol=1e-7)
    np.testing.assert_allclose(pa.transform(zs), zt, atol=1e-8 * scale)
    z_new = zs[:3] + 0.5
    np.testing.assert_allclose(pa.transform(z_new), z_new @ M.T + b, atol=1e-8 * scale)


@FEW
@given(problem=affine_problems(max_dim=5), noise=st.floats(0.0, 0.5), seed=seeds)
def test_lpa_with_one_cluster_is_pa(problem, noise, seed):
    zs, zt, _, _ = problem
    zt = zt + noise * np.random.default_rng(seed).normal(size=zt.shape)
    motor_dims = max(1, zs.shape[1] - 2)
    pa = ProcrustesAnalysis().fit(zs, zt)
    for lpa in (LocalProcrustesAnalysis(c_min=1e12, motor_dims=motor_dims, random_state=seed),
                LocalProcrustesAnalysis(max_components=1, motor_dims=motor_dims)):
        lpa.fit(zs, zt)
        assert lpa.n_components_ == 1
        scale = 1.0 + np.abs(zt).max()
        np.testing.assert_allclose(lpa.transform(zs), pa.transform(zs), atol=1e-9 * scale)
        assert lpa.cluster_rmse_[0] == pytest.approx(pa.residual_rmse_, rel=1e-9, abs=1e-12)


@PROPERTY
@given(problem=affine_problems(max_dim=4), copies=st.integers(1, 5))
def test_duplicated_rows_do_not_change_a_full_rank_pa(problem, copies):
    zs, zt, M, _ = problem
    pa = ProcrustesAnalysis().fit(np.vstack([zs] + [zs[:2]] * copies),
                                  np.vstack([zt] + [zt[:2]] * copies))
    np.testing.assert_allclose(pa.M_, M, atol=1e-7)


@FEW
@given(n=st.integers(2, 12), D=st.integers(3, 6), seed=seeds)
def test_lpa_never_returns_nan_on_small_integer_grids(n, D, seed):
    """Few, repeated, collinear points: LPA regularises (warning) and stays finite."""
    rng = np.random.default_rng(seed)
    zs, zt = rng.integers(-1, 2, size=(n, D)).astype(float), rng.integers(-1, 2, size=(n, D))
    lpa = quietly(LocalProcrustesAnalysis(random_state=seed).fit, zs, zt)
    assert np.all(np.isfinite(lpa.transform(rng.normal(size=(5, D)))))
    assert np.isfinite(lpa.residual_rmse_)


# ----------------------------------------------------------------------------- degenerate data
def test_pa_with_a_constant_source_maps_to_the_target_mean():
    rng = np.random.default_rng(30)
    zs, zt = np.tile([[0.2, -0.1, 0.5, 0.3]], (12, 1)), rng.normal(size=(12, 4))
    with pytest.warns(RuntimeWarning, match="source covariance is degenerate"):
        pa = ProcrustesAnalysis().fit(zs, zt)
    np.testing.assert_allclose(pa.transform(zs[:3]), np.tile(zt.mean(axis=0), (3, 1)), atol=1e-12)


def test_pa_keeps_a_joint_that_never_moved():
    """A joint pinned at its limit in every correspondence: a constant column in both domains."""
    rng = np.random.default_rng(31)
    moving = rng.normal(size=(40, 3))
    zs = np.hstack([moving, np.full((40, 1), 2.9)])
    zt = np.hstack([moving @ rng.normal(size=(3, 3)) + 1.0, np.full((40, 1), 2.9)])
    with pytest.warns(RuntimeWarning, match="degenerate"):
        pa = ProcrustesAnalysis().fit(zs, zt)
    np.testing.assert_allclose(pa.transform(zs), zt, atol=1e-8)


@pytest.mark.parametrize("cls", [ProcrustesAnalysis, LocalProcrustesAnalysis])
@pytest.mark.parametrize("bad", [np.inf, -np.inf])
def test_infinite_rows_to_transform_are_a_clear_error(cls, bad):
    rng = np.random.default_rng(32)
    zs = rng.normal(size=(30, 4))
    f = cls(**({"motor_dims": 2} if cls is LocalProcrustesAnalysis else {})).fit(zs, zs + 1.0)
    with pytest.raises(ValueError, match="NaN or infinite"):
        f.transform(np.array([[0.0, bad, 0.0, 0.0]]))


def test_lpa_on_collinear_commands_stays_finite():
    t = np.linspace(-1.0, 1.0, 60)[:, None]
    q = np.hstack([t, 2 * t])  # the commands lie on a line: a singular GMM covariance
    zs = np.hstack([q, np.cos(q), ])
    zt = np.hstack([q, 1.5 * np.cos(q)])
    lpa = quietly(LocalProcrustesAnalysis(motor_dims=2, random_state=0).fit, zs, zt)
    assert np.all(np.isfinite(lpa.transform(zs)))
    np.testing.assert_allclose(lpa.transform(zs)[:, :2], q, atol=1e-6)


def test_lpa_on_commands_clipped_to_a_joint_limit_stays_finite():
    """Exploration clips to the limits: many correspondences share a joint value exactly."""
    rng = np.random.default_rng(33)
    q = np.clip(rng.normal(0.0, 1.0, size=(200, 2)), -0.5, 0.5)
    x_s = np.stack([np.cos(q).sum(1), np.sin(q).sum(1)], axis=1)
    x_t = np.stack([1.2 * np.cos(q[:, 0]) + 0.8 * np.cos(q.sum(1)),
                    1.2 * np.sin(q[:, 0]) + 0.8 * np.sin(q.sum(1))], axis=1)
    zs, zt = np.hstack([q, x_s]), np.hstack([q, x_t])
    lpa = quietly(LocalProcrustesAnalysis(motor_dims=2, random_state=0).fit, zs, zt)
    assert np.all(np.isfinite(lpa.transform(zs))) and np.isfinite(lpa.residual_rmse_)


def test_lpa_with_an_isolated_point_stays_finite():
    """One correspondence far from the rest can end up alone in a component."""
    rng = np.random.default_rng(34)
    q = np.vstack([rng.uniform(-0.2, 0.2, size=(60, 2)), [[3.0, 3.0]]])
    zs = np.hstack([q, np.sin(q)])
    zt = np.hstack([q, 2.0 * np.sin(q)])
    lpa = quietly(LocalProcrustesAnalysis(motor_dims=2, c_min=1e-6, random_state=0).fit, zs, zt)
    assert np.all(np.isfinite(lpa.transform(zs)))
    assert np.all(np.isfinite(lpa.transform(zs + 10.0)))  # far outside every component


# ----------------------------------------------------------------------------- inverse model
@PROPERTY
@given(data=training_sets(), k=st.integers(1, 8), uniform_k1=st.booleans())
def test_inverse_model_returns_training_commands_on_training_positions(data, k, uniform_k1):
    q, x = data
    model = (NearestNeighbourInverse(k=1, weights="uniform") if uniform_k1
             else NearestNeighbourInverse(k=k)).fit(q, x)
    np.testing.assert_array_equal(model.predict(x), q)


@PROPERTY
@given(seed=seeds, n=st.integers(1, 120), side=st.integers(1, 4), k=st.integers(1, 10))
def test_inverse_model_on_duplicated_positions_averages_the_first_k_copies(seed, n, side, k):
    """Exact hits: only neighbours at distance 0 count, the k of smallest index (tie rule)."""
    rng = np.random.default_rng(seed)
    x = rng.integers(0, side, size=(n, 2)).astype(float)
    q = rng.normal(size=(n, 2))
    prediction = NearestNeighbourInverse(k=k).fit(q, x).predict(x)
    for i in range(n):
        same = np.flatnonzero((x == x[i]).all(axis=1))[:k]
        np.testing.assert_allclose(prediction[i], q[same].mean(axis=0), rtol=1e-12, atol=1e-12)


@PROPERTY
@given(data=st.data(), dim=st.integers(1, 3), k=st.integers(1, 16))
def test_knn_equals_brute_force(data, dim, k):
    points = data.draw(point_clouds(dim=dim))
    model = filled(points)
    assert_tree_invariants(model)
    rng = np.random.default_rng(data.draw(seeds))
    active = np.ones(len(points))
    if data.draw(st.booleans()):
        retired = rng.choice(len(points), size=rng.integers(0, len(points) + 1), replace=False)
        model.retire(retired)
        active[retired] = 0
    queries = np.vstack([points[rng.integers(0, len(points), size=3)],
                         rng.normal(size=(3, dim)) * (1 + np.abs(points).max())])
    assert_knn_matches_brute_force(model, points, active, queries, [k])
