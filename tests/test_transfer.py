"""Tests for kt.transfer: Procrustes and Local Procrustes Analysis (known answers first)."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.exceptions import NotFittedError
from sklearn.mixture import GaussianMixture

from kt.transfer import (
    LocalProcrustesAnalysis,
    ProcrustesAnalysis,
    _em,
    _fit_affine_pa,
    _fit_cluster_maps,
    make_map,
    transfer_accuracy,
)

TWO_LINK_LIMITS = np.array([[-np.pi / 2, 0.0], [0.4, 2.9]])
SOURCE_LENGTHS, TARGET_LENGTHS = np.array([0.5, 0.5]), np.array([0.7, 0.4])


def forward(q, lengths):
    """Planar forward kinematics x = sum_i l_i [cos(q_1+..+q_i), sin(q_1+..+q_i)]: (n, d) -> (n, 2)."""
    angles = np.cumsum(q, axis=1)
    return np.stack([np.cos(angles) @ lengths, np.sin(angles) @ lengths], axis=1)


def uniform_q(rng, n, limits):
    return rng.uniform(limits[:, 0], limits[:, 1], size=(n, len(limits)))


def planted_affine(rng, n=60, D=5, noise=0.0):
    zs = rng.normal(size=(n, D)) @ rng.normal(size=(D, D)) + rng.normal(size=D)
    M, b = rng.normal(size=(D, D)), rng.normal(size=D)
    return zs, zs @ M.T + b + noise * rng.normal(size=(n, D)), M, b


def fit_quietly(f, zs, zt):
    """Fit ignoring RuntimeWarnings: a small cluster of smooth kinematics can be nearly flat."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return f.fit(zs, zt)


@pytest.fixture(scope="module")
def two_link():
    """200 uniform correspondences z = [q; x] and 2000 uniform source samples, two-link arms."""
    rng = np.random.default_rng(0)
    q = uniform_q(rng, 200, TWO_LINK_LIMITS)
    zs = np.hstack([q, forward(q, SOURCE_LENGTHS)])
    zt = np.hstack([q, forward(q, TARGET_LENGTHS)])
    q_new = uniform_q(rng, 2000, TWO_LINK_LIMITS)
    lpa = fit_quietly(LocalProcrustesAnalysis(motor_dims=2, random_state=0), zs, zt)
    return zs, zt, np.hstack([q_new, forward(q_new, SOURCE_LENGTHS)]), lpa


def two_link_accuracy(f, z_new):
    """Fraction of transferred points within 0.01 m of the target's FK of the transferred q."""
    z_hat = f.transform(z_new)
    return transfer_accuracy(forward(z_hat[:, :2], TARGET_LENGTHS), z_hat[:, 2:], 0.01)


# ----------------------------------------------------------------------------- PA
def test_pa_recovers_planted_affine_map():
    zs, zt, M, b = planted_affine(np.random.default_rng(1))
    pa = ProcrustesAnalysis().fit(zs, zt)
    np.testing.assert_allclose(pa.M_, M, atol=1e-8)
    np.testing.assert_allclose(pa.b_, b, atol=1e-8)
    z_new = np.random.default_rng(2).normal(size=(7, 5))
    np.testing.assert_allclose(pa.transform(z_new), z_new @ M.T + b, atol=1e-8)
    assert pa.residual_rmse_ < 1e-8


def test_pa_orientation_with_a_shear():
    """t = A s, not s = A t or t = A^T s: a non-symmetric map tells them apart."""
    M = np.array([[1.0, 3.0], [0.0, 1.0]])
    zs = np.random.default_rng(3).normal(size=(30, 2))
    pa = ProcrustesAnalysis().fit(zs, zs @ M.T)
    np.testing.assert_allclose(pa.transform(np.array([[0.0, 1.0]])), [[3.0, 1.0]], atol=1e-10)


def test_pa_is_affine_least_squares_on_noisy_data():
    zs, zt, _, _ = planted_affine(np.random.default_rng(4), noise=0.3)
    coef = np.linalg.lstsq(np.hstack([zs, np.ones((len(zs), 1))]), zt, rcond=None)[0]
    pa = ProcrustesAnalysis().fit(zs, zt)
    np.testing.assert_allclose(pa.M_, coef[:-1].T, atol=1e-9)
    np.testing.assert_allclose(pa.b_, coef[-1], atol=1e-9)
    rmse = np.sqrt(np.mean(np.sum((zs @ pa.M_.T + pa.b_ - zt) ** 2, axis=1)))
    assert pa.residual_rmse_ == pytest.approx(rmse)


def test_pa_truncation_keeps_a_common_latent_dimension():
    zs, zt, _, _ = planted_affine(np.random.default_rng(5))
    full = ProcrustesAnalysis(n_components=5).fit(zs, zt)
    np.testing.assert_allclose(full.M_, ProcrustesAnalysis().fit(zs, zt).M_, atol=1e-10)
    low = ProcrustesAnalysis(n_components=2).fit(zs, zt)
    assert np.linalg.matrix_rank(low.M_, tol=1e-8) == 2
    assert np.all(np.isfinite(low.transform(zs)))


def test_fit_affine_pa_helper_matches_the_class():
    zs, zt, _, _ = planted_affine(np.random.default_rng(6), noise=0.1)
    M, b = _fit_affine_pa(zs, zt)
    pa = ProcrustesAnalysis().fit(zs, zt)
    np.testing.assert_array_equal(M, pa.M_)
    np.testing.assert_array_equal(b, pa.b_)


# ----------------------------------------------------------------------------- degenerate input
def test_fewer_points_than_dimensions_warns_and_interpolates():
    rng = np.random.default_rng(7)
    zs, zt = rng.normal(size=(3, 5)), rng.normal(size=(3, 5))
    with pytest.warns(RuntimeWarning, match="degenerate"):
        pa = ProcrustesAnalysis().fit(zs, zt)
    assert np.all(np.isfinite(pa.M_)) and pa.residual_rmse_ < 1e-6
    assert np.all(np.isfinite(pa.transform(rng.normal(size=(4, 5)))))


def test_duplicated_points_map_to_the_target_mean():
    zs, zt = np.tile([[1.0, 2.0, 3.0]], (6, 1)), np.tile([[4.0, 5.0, 6.0]], (6, 1))
    with pytest.warns(RuntimeWarning, match="degenerate"):
        pa = ProcrustesAnalysis().fit(zs, zt)
    np.testing.assert_allclose(pa.transform([[0.0, 0.0, 0.0], [9.0, 9.0, 9.0]]),
                               [[4.0, 5.0, 6.0]] * 2)


def test_collinear_points_recover_the_map_along_their_line():
    t = np.linspace(0.0, 1.0, 10)[:, None]
    zs = np.hstack([t, 2 * t, -t])
    zt = zs @ np.array([[1.0, 0.0, 2.0], [0.0, 1.0, 0.0], [1.0, 1.0, 1.0]]).T + 1.0
    with pytest.warns(RuntimeWarning, match="degenerate"):
        pa = ProcrustesAnalysis().fit(zs, zt)
    np.testing.assert_allclose(pa.transform(zs), zt, atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 8), D=st.integers(1, 5), seed=st.integers(0, 2**16))
def test_pa_never_returns_nan_on_small_integer_grids(n, D, seed):
    """Few, repeated and collinear points (small integer values): finite output, always."""
    rng = np.random.default_rng(seed)
    zs, zt = rng.integers(-1, 2, size=(n, D)), rng.integers(-1, 2, size=(n, D))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        pa = ProcrustesAnalysis().fit(zs, zt)
    assert np.all(np.isfinite(pa.transform(rng.normal(size=(3, D)))))


BAD_PAIRS = {
    "different rows": (np.zeros((5, 3)), np.zeros((4, 3)), "same number of paired rows"),
    "different D": (np.zeros((5, 3)), np.zeros((5, 4)), "same dimension"),
    "one row": (np.zeros((1, 3)), np.zeros((1, 3)), "at least 2"),
    "1-D": (np.zeros(5), np.zeros(5), "2-D"),
    "NaN": (np.array([[0.0, np.nan], [1.0, 2.0]]), np.ones((2, 2)), "NaN"),
    "inf": (np.ones((2, 2)), np.array([[0.0, np.inf], [1.0, 2.0]]), "infinite"),
}


@pytest.mark.parametrize("cls", [ProcrustesAnalysis, LocalProcrustesAnalysis])
@pytest.mark.parametrize("case", list(BAD_PAIRS))
def test_bad_pairs_raise_value_error(cls, case):
    zs, zt, message = BAD_PAIRS[case]
    with pytest.raises(ValueError, match=message):
        cls().fit(zs, zt)


@pytest.mark.parametrize("cls", [ProcrustesAnalysis, LocalProcrustesAnalysis])
def test_transform_before_fit_and_bad_new_rows(cls):
    with pytest.raises(NotFittedError, match=f"{cls.__name__}.*call fit"):
        cls().transform(np.zeros((2, 4)))
    zs, zt, _, _ = planted_affine(np.random.default_rng(8), D=4)
    f = cls(**({"motor_dims": 2} if cls is LocalProcrustesAnalysis else {})).fit(zs, zt)
    with pytest.raises(ValueError, match="4 columns"):
        f.transform(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        f.transform(np.array([[0.0, np.nan, 0.0, 0.0]]))


@pytest.mark.parametrize("params", [{"c_min": -1.0}, {"motor_dims": 0}, {"motor_dims": 9},
                                    {"n_min": 1}, {"max_components": 0}, {"n_restarts": 1.5},
                                    {"reg_covar": -1e-6}])
def test_lpa_rejects_bad_hyperparameters(params):
    zs, zt, _, _ = planted_affine(np.random.default_rng(9), D=4)
    name = next(iter(params))
    with pytest.raises(ValueError, match=name):
        LocalProcrustesAnalysis(**params).fit(zs, zt)


def test_pa_rejects_bad_n_components():
    zs, zt, _, _ = planted_affine(np.random.default_rng(10), D=3)
    with pytest.raises(ValueError, match="n_components"):
        ProcrustesAnalysis(n_components=4).fit(zs, zt)


# ----------------------------------------------------------------------------- LPA
def test_lpa_with_one_cluster_is_pa(two_link):
    zs, zt, z_new, _ = two_link
    lpa = LocalProcrustesAnalysis(c_min=1e9, motor_dims=2).fit(zs, zt)
    pa = ProcrustesAnalysis().fit(zs, zt)
    assert lpa.n_components_ == 1
    np.testing.assert_allclose(lpa.transform(z_new), pa.transform(z_new), atol=1e-10)
    assert lpa.cluster_rmse_[0] == pytest.approx(pa.residual_rmse_, abs=1e-12)


def test_lpa_transfers_two_link_arms_better_than_pa(two_link):
    zs, zt, z_new, lpa = two_link
    assert lpa.n_components_ > 1
    lpa_accuracy = two_link_accuracy(lpa, z_new)
    assert lpa_accuracy >= 0.95
    assert lpa_accuracy > two_link_accuracy(ProcrustesAnalysis().fit(zs, zt), z_new)
    # the motor part is exactly linear (q_t = q_s), so every local map keeps it
    np.testing.assert_allclose(lpa.transform(z_new)[:, :2], z_new[:, :2], atol=1e-8)


def test_lpa_attributes_have_documented_shapes(two_link):
    zs, _, z_new, lpa = two_link
    K = lpa.n_components_
    assert len(lpa.maps_) == K and lpa.cluster_rmse_.shape == (K,)
    assert all(M.shape == (4, 4) and b.shape == (4,) for M, b in lpa.maps_)
    assert lpa.labels_.shape == (len(zs),) and set(lpa.labels_) <= set(range(K))
    np.testing.assert_allclose(lpa.gmm_.predict_proba(z_new[:, :2]),
                               lpa.responsibilities(z_new), atol=1e-9)
    residual = lpa.local_residual(z_new)
    assert residual.shape == (len(z_new),)
    assert np.all(residual >= lpa.cluster_rmse_.min() - 1e-12)
    assert np.all(residual <= lpa.cluster_rmse_.max() + 1e-12)


def test_lpa_is_deterministic(two_link):
    zs, zt, z_new, lpa = two_link
    again = fit_quietly(LocalProcrustesAnalysis(motor_dims=2, random_state=0), zs, zt)
    np.testing.assert_array_equal(again.transform(z_new), lpa.transform(z_new))
    np.testing.assert_array_equal(again.labels_, lpa.labels_)


def test_lpa_default_motor_dims_is_d_for_planar_arms():
    rng = np.random.default_rng(11)
    q = rng.uniform(-1.0, 1.0, size=(60, 3))
    z = np.hstack([q, forward(q, np.array([0.4, 0.3, 0.3]))])
    assert LocalProcrustesAnalysis(max_components=2).fit(z, z).motor_dims_ == 3


def test_em_reproduces_sklearn_gaussian_mixture():
    rng = np.random.default_rng(12)
    q = np.vstack([rng.normal(size=(80, 2)), rng.normal(size=(80, 2)) + 3.0])
    labels = (q.sum(axis=1) > 3.0).astype(int)
    gmm, score = _em(q, labels, reg_covar=1e-6, max_iter=100)
    init = [q[labels == k] for k in range(2)]
    covs = [np.cov(x, rowvar=False, bias=True) + 1e-6 * np.eye(2) for x in init]
    reference = GaussianMixture(2, reg_covar=1e-6, means_init=[x.mean(0) for x in init],
                                weights_init=[len(x) / len(q) for x in init],
                                precisions_init=[np.linalg.inv(c) for c in covs]).fit(q)
    np.testing.assert_allclose(gmm.means_, reference.means_, atol=1e-8)
    np.testing.assert_allclose(gmm.covariances_, reference.covariances_, atol=1e-8)
    assert gmm.n_iter_ == reference.n_iter_
    assert score == pytest.approx(reference.score(q), abs=1e-10)


def test_clusters_with_fewer_than_two_pairs_use_the_global_pa():
    zs, zt, _, _ = planted_affine(np.random.default_rng(13), noise=0.1)
    labels = np.zeros(len(zs), dtype=int)
    labels[0] = 1  # cluster 1 holds one pair, cluster 2 none
    with pytest.warns(RuntimeWarning, match=r"clusters \[1, 2\]"):
        maps, rmse = _fit_cluster_maps(zs, zt, labels, 3, 1e-10)
    pa = ProcrustesAnalysis().fit(zs, zt)
    for k in (1, 2):
        np.testing.assert_array_equal(maps[k][0], pa.M_)
        assert rmse[k] == pytest.approx(pa.residual_rmse_)


def test_lpa_on_degenerate_pairs_warns_and_stays_finite():
    rng = np.random.default_rng(14)
    few = rng.normal(size=(3, 5)), rng.normal(size=(3, 5))
    duplicated = np.tile(rng.normal(size=(1, 4)), (20, 1)), np.tile(rng.normal(size=(1, 4)), (20, 1))
    for zs, zt in (few, duplicated):
        with pytest.warns(RuntimeWarning, match="degenerate"):
            lpa = LocalProcrustesAnalysis().fit(zs, zt)
        assert np.all(np.isfinite(lpa.transform(zs)))


# ----------------------------------------------------------------------------- helpers
def test_transfer_accuracy_counts_rows_within_tolerance():
    x_true = np.zeros((4, 2))
    x_hat = np.array([[0.0, 0.0], [0.006, 0.008], [0.0, 0.0101], [1.0, 1.0]])
    assert transfer_accuracy(x_true, x_hat) == 0.5
    assert transfer_accuracy(x_true, x_hat, tolerance=0.02) == 0.75
    with pytest.raises(ValueError, match="same shape"):
        transfer_accuracy(x_true, x_hat[:3])


def test_make_map_builds_the_named_map():
    assert isinstance(make_map("pa"), ProcrustesAnalysis)
    lpa = make_map("lpa", c_min=0.005, n_min=12)
    assert isinstance(lpa, LocalProcrustesAnalysis) and lpa.n_min == 12
    with pytest.raises(ValueError, match="'pa', 'lpa'"):
        make_map("cca")


def test_lpa_blends_its_local_maps_by_the_responsibilities(two_link):
    _, _, z_new, lpa = two_link
    gamma = lpa.responsibilities(z_new)
    assert (gamma.max(axis=1) < 0.9).sum() > 10  # points between clusters, where the blend matters
    expected = sum(gamma[:, [k]] * (z_new @ M.T + b) for k, (M, b) in enumerate(lpa.maps_))
    np.testing.assert_allclose(lpa.transform(z_new), expected, atol=1e-10)


def test_lpas_smallest_cluster_is_d_plus_one_pairs_by_default():
    """n_min=None means D + 1 (METHOD.md): D + 2 gave other clusters and passed every test (a
    mutation audit). On 60 two-link pairs D + 1 = 5 splits into 9 clusters, 6 into 6."""
    import warnings

    from kt.robots import load_pair
    from kt.transfer import LocalProcrustesAnalysis

    pair = load_pair("two_link")
    q = pair.target.sample_joints(60, np.random.default_rng(0))
    zt, zs = np.hstack([q, pair.target.forward(q)]), np.hstack([q, pair.source.forward(q)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fits = {n: LocalProcrustesAnalysis(n_min=n, motor_dims=2, random_state=0).fit(zs, zt)
                for n in (None, 5, 6)}
    assert fits[None].n_components_ == fits[5].n_components_ == 9 and fits[6].n_components_ == 6
    assert np.array_equal(fits[None].transform(zs), fits[5].transform(zs))
