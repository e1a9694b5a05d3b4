"""Domain maps between two robots: Procrustes Analysis (PA) and Local Procrustes Analysis (LPA).

A map is learned from paired samples ``z = [q; x]`` of a source and a target robot, one row per
pair, and then carries new source samples into the target's domain (METHOD.md, "Guided
exploration", step 3-4).

| quantity | shape | unit |
|---|---|---|
| ``z_source``, ``z_target`` | ``(n, D)``, ``D = d + m`` | rad for the first ``d`` columns, m after |
| ``z_new_source`` -> ``z_hat`` | ``(k, D)`` -> ``(k, D)`` | same |

Both maps follow the scikit-learn pattern: ``__init__`` stores hyperparameters, ``fit(z_source,
z_target)`` returns ``self``, learned state ends in ``_``, ``transform`` maps new source rows.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.exceptions import ConvergenceWarning, NotFittedError
from sklearn.mixture import GaussianMixture
from threadpoolctl import ThreadpoolController  # a scikit-learn dependency


# ----------------------------------------------------------------------------- validation
def _as_rows(z, name: str) -> np.ndarray:
    """``z`` as a finite float64 ``(n, D)`` array, or a ValueError naming ``name``."""
    z = np.asarray(z, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array of shape (n, D), got shape {z.shape}")
    if not np.all(np.isfinite(z)):
        raise ValueError(f"{name} contains NaN or infinite values; remove or repair those rows")
    return z


def _check_pairs(z_source, z_target) -> tuple[np.ndarray, np.ndarray]:
    """Validate paired rows: same shape ``(n, D)``, ``n >= 2``, finite."""
    zs, zt = _as_rows(z_source, "z_source"), _as_rows(z_target, "z_target")
    if zs.shape[0] != zt.shape[0]:
        raise ValueError(f"z_source and z_target must hold the same number of paired rows, "
                         f"got {zs.shape[0]} and {zt.shape[0]}")
    if zs.shape[1] != zt.shape[1]:
        raise ValueError(f"z_source and z_target must have the same dimension D, "
                         f"got {zs.shape[1]} and {zt.shape[1]}")
    if zs.shape[0] < 2:
        raise ValueError(f"a domain map needs at least 2 paired rows, got {zs.shape[0]}")
    return zs, zt


def _check_new(estimator, z) -> np.ndarray:
    """Validate rows for ``transform``: fitted estimator, finite ``(k, D)`` with the fit's D."""
    if not hasattr(estimator, "n_features_in_"):
        name = type(estimator).__name__
        raise NotFittedError(f"This {name} instance is not fitted yet; "
                             f"call fit(z_source, z_target) first.")
    z = _as_rows(z, "z_new_source")
    if z.shape[1] != estimator.n_features_in_:
        raise ValueError(f"z_new_source must have {estimator.n_features_in_} columns "
                         f"(the D seen in fit), got {z.shape[1]}")
    return z


def _check_number(name, value, low, integer=False, allow_none=False, high=None):
    """One clear sentence if a hyperparameter is not a number in ``[low, high]``."""
    if value is None and allow_none:
        return
    kind = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    bad_type = not isinstance(value, kind) or isinstance(value, bool)
    if bad_type or not np.isfinite(value) or value < low or (high is not None and value > high):
        allowed = f"{'an integer' if integer else 'a number'} >= {low}"
        allowed += f" and <= {high}" if high is not None else ""
        raise ValueError(f"{name} must be {allowed}{' or None' if allow_none else ''}, "
                         f"got {value!r}")


@functools.lru_cache(maxsize=1)
def _threadpools() -> ThreadpoolController:
    return ThreadpoolController()


def _one_blas_thread(method):
    """Run ``method`` with BLAS on one thread, as sklearn's KMeans does.

    LPA multiplies many small matrices (n x 13 by 13 x K); on a shared 2-core machine
    multi-threaded BLAS made its fits 5-7 times slower than one thread.
    """
    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        with _threadpools().limit(limits=1, user_api="blas"):
            return method(*args, **kwargs)
    return wrapper


# ----------------------------------------------------------------------------- PA numerics
def _whitening(z: np.ndarray, eps: float, n_components: int | None):
    """Centre and whiten one domain: ``s = B (z - w)`` with ``B = Lambda^-1/2 U^T``.

    ``z`` (n, D). Returns ``w`` (D,), ``B`` (k, D), its Moore-Penrose inverse
    ``B^# = U Lambda^1/2`` (D, k), the ridge ``R`` (k,) that the floored directions need in
    ``Sigma_ss`` (0 where nothing was floored) and whether anything kept was floored.
    Eigenvalues below ``eps * max_eigenvalue`` are floored at that value.
    """
    w = z.mean(axis=0)
    zc = z - w
    lam, U = np.linalg.eigh(zc.T @ zc / z.shape[0])
    lam, U = lam[::-1], U[:, ::-1]  # descending: the principal directions first
    k = z.shape[1] if n_components is None else n_components
    lam, U = lam[:k], U[:, :k]
    floor = eps * lam[0] if lam[0] > 0 else 1.0  # all points equal: any scale will do
    lam_f = np.maximum(lam, floor)
    ridge = np.where(lam < floor, 1.0 - np.maximum(lam, 0.0) / lam_f, 0.0)
    root = np.sqrt(lam_f)
    return w, (U / root).T, U * root, ridge, bool(np.any(lam < floor))


def _affine_pa(zs, zt, eps=1e-10, n_components=None):
    """PA as one affine map, without warnings: returns ``(M, b, degenerate_domains)``.

    ``zs``, ``zt`` (n, D) paired rows. In whitened coordinates ``s``, ``t`` the alignment is
    ``A = Sigma_ts Sigma_ss^-1`` (column vectors, ``t ~ A s``; Sigma_ss = I up to rounding and
    up to the floored directions, where a ridge makes it I). The PA map
    ``z_t^ = B_t^# A B_s (z_s - w_s) + w_t`` is returned as ``M = B_t^# A B_s`` (D, D) and
    ``b = w_t - M w_s`` (D,), so ``z_t^ = z_s @ M.T + b``.
    """
    w_s, B_s, _, ridge, deg_s = _whitening(zs, eps, n_components)
    w_t, B_t, B_t_pinv, _, deg_t = _whitening(zt, eps, n_components)
    s, t = (zs - w_s) @ B_s.T, (zt - w_t) @ B_t.T
    n = zs.shape[0]
    sigma_ts, sigma_ss = t.T @ s / n, s.T @ s / n + np.diag(ridge)
    A = np.linalg.solve(sigma_ss, sigma_ts.T).T  # Sigma_ss symmetric: A = Sigma_ts Sigma_ss^-1
    M = B_t_pinv @ A @ B_s
    degenerate = [name for name, flag in (("source", deg_s), ("target", deg_t)) if flag]
    return M, w_t - M @ w_s, degenerate


def _warn_degenerate(degenerate, n, D, eps, where="", stacklevel=3):
    if degenerate:
        warnings.warn(f"the {' and '.join(degenerate)} covariance{where} is degenerate "
                      f"({n} points in {D} dimensions); eigenvalues below eps={eps:g} times "
                      f"the largest were floored (regularised)", RuntimeWarning,
                      stacklevel=stacklevel)


def _fit_affine_pa(zs, zt, eps=1e-10, n_components=None):
    """PA on paired rows ``zs``, ``zt`` (n, D) as ``(M, b)``: ``z_hat = z @ M.T + b``.

    Warns (RuntimeWarning) when a covariance had to be regularised.
    """
    M, b, degenerate = _affine_pa(zs, zt, eps, n_components)
    _warn_degenerate(degenerate, zs.shape[0], zs.shape[1], eps)
    return M, b


def _rmse(z_hat: np.ndarray, z: np.ndarray) -> float:
    """Root mean square over rows of the Euclidean row error, in the units of ``z``."""
    return float(np.sqrt(np.mean(np.sum((z_hat - z) ** 2, axis=1))))


class ProcrustesAnalysis(BaseEstimator):
    """Procrustes Analysis (Bocsi et al. 2013): one global affine map between two domains.

    ``z_t^ = B_t^# A B_s (z_s - w_s) + w_t`` with ``w`` the domain means, ``B = Lambda^-1/2 U^T``
    the whitening from each domain's covariance and ``A = Sigma_ts Sigma_ss^-1`` the linear
    alignment ``t ~ A s`` of the whitened domains (METHOD.md, "Procrustes Analysis"). With
    full-rank whitening this is exactly affine least squares from ``z_s`` to ``z_t``.

    Parameters
    ----------
    eps : float
        Eigenvalues below ``eps`` times the largest are floored at that value (with a
        RuntimeWarning): few, duplicated or collinear points never give NaN.
    n_components : int or None
        Keep the top ``n_components`` principal directions of each domain (a common latent
        dimension, ICRA 2018); None keeps all D.

    Attributes
    ----------
    M_ : (D, D) and b_ : (D,)
        The whole map as one affine function: ``z_hat = z @ M_.T + b_``.
    residual_rmse_ : float
        RMSE of the fitted pairs, in the (mixed rad/m) units of z.
    n_features_in_ : int
        D.
    """

    def __init__(self, eps=1e-10, n_components=None):
        self.eps = eps
        self.n_components = n_components

    def fit(self, z_source, z_target):
        """Learn the map from paired rows ``z_source``, ``z_target`` (n, D); returns self."""
        zs, zt = _check_pairs(z_source, z_target)
        _check_number("eps", self.eps, 0.0, high=1.0)
        _check_number("n_components", self.n_components, 1, integer=True, allow_none=True,
                      high=zs.shape[1])
        M, b, degenerate = _affine_pa(zs, zt, self.eps, self.n_components)
        _warn_degenerate(degenerate, zs.shape[0], zs.shape[1], self.eps)
        self.M_, self.b_ = M, b
        self.n_features_in_ = zs.shape[1]
        self.residual_rmse_ = _rmse(zs @ M.T + b, zt)
        return self

    def transform(self, z_new_source):
        """Map source rows (k, D) to estimated target rows (k, D)."""
        z = _check_new(self, z_new_source)
        return z @ self.M_.T + self.b_


# ----------------------------------------------------------------------------- LPA numerics
def _two_means(q: np.ndarray, rng: np.random.Generator, max_iter: int = 100) -> np.ndarray:
    """k-means with k = 2 on ``q`` (n, d): k-means++ seeding, Lloyd steps; labels (n,) in {0, 1}.

    A small stand-in for sklearn's KMeans(n_clusters=2, n_init=1): the splits run hundreds of
    times per fit, and sklearn's per-call overhead (about 1-3 ms) dominated the fit time.
    """
    first = q[rng.integers(q.shape[0])]
    d2 = np.sum((q - first) ** 2, axis=1)
    if d2.sum() == 0.0:  # all points equal: no split
        return np.zeros(q.shape[0], dtype=np.intp)
    centres = np.stack([first, q[rng.choice(q.shape[0], p=d2 / d2.sum())]])
    labels = np.full(q.shape[0], -1, dtype=np.intp)
    for _ in range(max_iter):
        dist = ((q[:, None, :] - centres[None]) ** 2).sum(axis=2)  # (n, 2)
        new = (dist[:, 1] < dist[:, 0]).astype(np.intp)
        if np.array_equal(new, labels) or new.all() or not new.any():
            return new
        labels = new
        centres = np.stack([q[labels == 0].mean(axis=0), q[labels == 1].mean(axis=0)])
    return labels


def _split_clusters(zs, zt, q, c_min, n_min, max_components, eps, rng):
    """initEM (Humanoids 2015): split clusters with 2-means until each PA is good enough.

    Starting from one cluster, the cluster with the largest PA correspondence RMSE above
    ``c_min`` is split in two by 2-means on ``q`` (n, d), if both halves keep ``n_min`` points.
    Stops when no cluster can be split or ``max_components`` are reached. Returns labels (n,).
    """
    clusters = [np.arange(q.shape[0])]
    scores = [_cluster_rmse(zs, zt, clusters[0], eps)]  # RMSE, or -inf once unsplittable
    while len(clusters) < max_components:
        i = int(np.argmax(scores))
        if scores[i] <= c_min:  # every cluster is good enough or unsplittable
            break
        idx = clusters[i]
        if idx.size < 2 * n_min:
            scores[i] = -np.inf
            continue
        split = _two_means(q[idx], rng)
        halves = [idx[split == 0], idx[split == 1]]
        if min(h.size for h in halves) < n_min:
            scores[i] = -np.inf
            continue
        clusters[i:i + 1] = halves
        scores[i:i + 1] = [_cluster_rmse(zs, zt, h, eps) for h in halves]
    labels = np.empty(q.shape[0], dtype=np.intp)
    for k, idx in enumerate(clusters):
        labels[idx] = k
    return labels


def _cluster_rmse(zs, zt, idx, eps):
    M, b, _ = _affine_pa(zs[idx], zt[idx], eps)
    return _rmse(zs[idx] @ M.T + b, zt[idx])


def _quadratic_features(q: np.ndarray) -> np.ndarray:
    """``[vec(q q^T), q, 1]`` (n, d*d + d + 1): a Gaussian log-density is linear in these."""
    n, d = q.shape
    outer = (q[:, :, None] * q[:, None, :]).reshape(n, d * d)
    return np.hstack([outer, q, np.ones((n, 1))])


def _precision_cholesky(covariances: np.ndarray) -> np.ndarray:
    """(K, d, d) covariances -> P with ``P P^T = Sigma^-1`` (sklearn's precisions_cholesky_)."""
    try:
        chol = np.linalg.cholesky(covariances)
    except np.linalg.LinAlgError:
        raise ValueError("a Gaussian mixture component has an ill-defined covariance; try a "
                         "larger reg_covar, a larger n_min or fewer max_components") from None
    return np.linalg.inv(chol).transpose(0, 2, 1)


def _log_prob_coefficients(weights, means, prec_chol) -> np.ndarray:
    """Theta (d*d + d + 1, K): ``log(w_k N(q | mu_k, Sigma_k)) = _quadratic_features(q) @ Theta``.

    One matmul then evaluates all K components; centre q near the means first (cancellation).
    """
    K, d = means.shape
    precisions = prec_chol @ prec_chol.transpose(0, 2, 1)
    lam_mu = np.einsum("kde,ke->kd", precisions, means)
    log_det = np.log(np.diagonal(prec_chol, axis1=1, axis2=2)).sum(axis=1)
    const = log_det + np.log(weights) - 0.5 * (d * np.log(2 * np.pi) + (means * lam_mu).sum(1))
    return np.vstack([-0.5 * precisions.reshape(K, d * d).T, lam_mu.T, const])


def _normalise_log(log_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise log-sum-exp of (n, K): (log responsibilities (n, K), log normaliser (n,))."""
    top = log_p.max(axis=1, keepdims=True)
    log_norm = top + np.log(np.exp(log_p - top).sum(axis=1, keepdims=True))
    return log_p - log_norm, log_norm[:, 0]


def _m_step(features, resp, reg_covar, d):
    """sklearn's full-covariance M-step from moments: weights (K,), means (K, d), covs (K, d, d)."""
    nk = resp.sum(axis=0) + 10 * np.finfo(np.float64).eps
    moments = resp.T @ features[:, :d * d + d] / nk[:, None]  # E[q q^T], E[q] per component
    means = moments[:, d * d:]
    covs = moments[:, :d * d].reshape(-1, d, d) - means[:, :, None] * means[:, None, :]
    covs += reg_covar * np.eye(d)
    return nk / nk.sum(), means, _precision_cholesky(covs), covs


def _em(q, labels, reg_covar, max_iter, tol=1e-3):
    """EM on ``q`` (n, d) for a full-covariance mixture initialised from hard ``labels`` (n,).

    The steps, stopping rule (change of the mean log-likelihood below ``tol``) and
    ConvergenceWarning of sklearn's GaussianMixture.fit, vectorised over components (sklearn
    loops over them: about 0.7 s per restart at K = 50, n = 2700). Returns a fitted
    GaussianMixture and its mean log-likelihood on ``q`` (its ``score``).
    """
    centre = q.mean(axis=0)
    d, features = q.shape[1], _quadratic_features(q - centre)
    weights, means, prec_chol, covs = _m_step(features, np.eye(labels.max() + 1)[labels],
                                              reg_covar, d)
    lower_bound, converged, n_iter = -np.inf, False, 0
    for n_iter in range(1, max_iter + 1):
        log_p = features @ _log_prob_coefficients(weights, means, prec_chol)
        log_resp, log_norm = _normalise_log(log_p)
        previous, lower_bound = lower_bound, log_norm.mean()
        weights, means, prec_chol, covs = _m_step(features, np.exp(log_resp), reg_covar, d)
        if abs(lower_bound - previous) < tol:
            converged = True
            break
    if not converged:
        warnings.warn(f"EM did not converge in max_iter={max_iter} iterations; try a larger "
                      f"max_iter or reg_covar", ConvergenceWarning, stacklevel=3)
    score = _normalise_log(features @ _log_prob_coefficients(weights, means, prec_chol))[1]
    gmm = GaussianMixture(n_components=weights.size, covariance_type="full",
                          reg_covar=reg_covar, max_iter=max_iter, tol=tol)
    gmm.weights_, gmm.means_, gmm.covariances_ = weights, means + centre, covs
    gmm.precisions_cholesky_ = prec_chol
    gmm.precisions_ = prec_chol @ prec_chol.transpose(0, 2, 1)
    gmm.converged_, gmm.n_iter_, gmm.lower_bound_ = converged, n_iter, lower_bound
    gmm.n_features_in_ = d
    return gmm, float(score.mean())


def _responsibilities(gmm: GaussianMixture, q: np.ndarray) -> np.ndarray:
    """gamma_k(q) (n, K) of a full-covariance GaussianMixture; equals ``gmm.predict_proba``."""
    centre = gmm.weights_ @ gmm.means_
    theta = _log_prob_coefficients(gmm.weights_, gmm.means_ - centre, gmm.precisions_cholesky_)
    return np.exp(_normalise_log(_quadratic_features(q - centre) @ theta)[0])


def _fit_cluster_maps(zs, zt, labels, n_clusters, eps):
    """One PA per cluster on all D dimensions: ``(maps, cluster_rmse)``.

    A cluster with fewer than 2 pairs cannot define a PA: it uses the global PA fitted on all
    pairs (and its RMSE), with a RuntimeWarning naming the clusters.
    """
    maps, rmse, fallback, regularised = [], np.empty(n_clusters), [], []
    global_map = None
    for k in range(n_clusters):
        idx = np.flatnonzero(labels == k)
        if idx.size < 2:
            if global_map is None:
                M, b, _ = _affine_pa(zs, zt, eps)
                global_map = (M, b, _rmse(zs @ M.T + b, zt))
            fallback.append(k)
            maps.append(global_map[:2])
            rmse[k] = global_map[2]
            continue
        M, b, degenerate = _affine_pa(zs[idx], zt[idx], eps)
        if degenerate:
            regularised.append(k)
        maps.append((M, b))
        rmse[k] = _rmse(zs[idx] @ M.T + b, zt[idx])
    if regularised:
        # One warning per fit: small clusters are expected to be rank deficient (z = [q; x]
        # lies near a d-dimensional manifold, so a local cluster is nearly flat in x).
        warnings.warn(f"{len(regularised)} of {n_clusters} clusters had degenerate covariances "
                      f"(clusters {regularised}: too few or nearly flat points in {zs.shape[1]} "
                      f"dimensions); eigenvalues below eps={eps:g} times the largest were floored "
                      f"(regularised)", RuntimeWarning, stacklevel=4)
    if fallback:
        warnings.warn(f"clusters {fallback} hold fewer than 2 correspondences; they use the "
                      f"global PA map", RuntimeWarning, stacklevel=4)
    return maps, rmse


class LocalProcrustesAnalysis(BaseEstimator):
    """Local Procrustes Analysis (Makondo et al., Humanoids 2015): a mixture of local PA maps.

    A Gaussian mixture on the source motor space ``q_s`` (the first ``motor_dims`` columns of
    ``z_source``) weights K local PA maps (METHOD.md, "Local Procrustes Analysis"):
    ``z_t^ = sum_k gamma_k(q_s) (B_k^t# A_k B_k^s (z_s - w_k^s) + w_k^t)``.
    K comes from initEM: split clusters by 2-means on ``q_s`` while their own PA RMSE exceeds
    ``c_min`` and both halves keep ``n_min`` pairs; ``n_restarts`` such splittings, each
    followed by EM on ``q_s``, and the best mean log-likelihood wins. EM reproduces sklearn's
    GaussianMixture steps, vectorised (about 10x faster at K = 50); ``gmm_`` is a fitted
    GaussianMixture. Each pair joins its most responsible component and each component gets
    a PA on all D dimensions of its pairs; one with fewer than D + 1 pairs gets the
    regularised PA (RuntimeWarning), one with fewer than 2 the global PA (RuntimeWarning).

    Parameters
    ----------
    c_min : float
        Split a cluster while its PA correspondence RMSE (units of z) exceeds this.
    n_min : int or None
        Fewest pairs a cluster may keep after a split. None means D + 1, the fewest points
        with a full-rank D-dimensional covariance.
    max_components : int
        Upper bound on K.
    n_restarts : int
        Splittings (each with its own 2-means seeds) followed by EM; the best likelihood wins.
    reg_covar : float
        Added to the diagonal of every GMM covariance.
    motor_dims : int or None
        d, the columns of z that are motor commands (z = [q; x]). None means D - 2, right for
        planar arms (x in R^2) such as the paper's robots.
    random_state : int, numpy Generator or None
        Seeds the 2-means splits (EM starts from them and draws nothing); the same integer
        gives identical output. A Generator is consumed: refits then differ.
    eps : float
        PA eigenvalue floor, as in ProcrustesAnalysis.
    max_iter : int
        EM iterations per restart; non-convergence is a ConvergenceWarning.

    Attributes
    ----------
    n_components_ : int (K); gmm_ : GaussianMixture on q_s; maps_ : list of K (M (D, D), b (D,));
    cluster_rmse_ : (K,) per-cluster PA residual RMSE; labels_ : (n,) cluster of each pair;
    residual_rmse_ : float, RMSE of the blended map on the fitted pairs; n_features_in_ : D.
    """

    def __init__(self, c_min=0.001, n_min=None, max_components=50, n_restarts=3,
                 reg_covar=1e-6, motor_dims=None, random_state=0, eps=1e-10, max_iter=100):
        self.c_min = c_min
        self.n_min = n_min
        self.max_components = max_components
        self.n_restarts = n_restarts
        self.reg_covar = reg_covar
        self.motor_dims = motor_dims
        self.random_state = random_state
        self.eps = eps
        self.max_iter = max_iter

    def _check_params(self, D):
        _check_number("c_min", self.c_min, 0.0)
        _check_number("n_min", self.n_min, 2, integer=True, allow_none=True)
        _check_number("max_components", self.max_components, 1, integer=True)
        _check_number("n_restarts", self.n_restarts, 1, integer=True)
        _check_number("reg_covar", self.reg_covar, 0.0)
        _check_number("eps", self.eps, 0.0, high=1.0)
        _check_number("max_iter", self.max_iter, 1, integer=True)
        _check_number("motor_dims", self.motor_dims, 1, integer=True, allow_none=True, high=D)
        motor_dims = D - 2 if self.motor_dims is None else int(self.motor_dims)
        if motor_dims < 1:
            raise ValueError(f"motor_dims=None means D - 2, which is {motor_dims} for D={D}; "
                             f"pass motor_dims=d explicitly")
        return motor_dims, D + 1 if self.n_min is None else int(self.n_min)

    @_one_blas_thread
    def fit(self, z_source, z_target):
        """Learn K local maps from paired rows ``z_source``, ``z_target`` (n, D); returns self."""
        zs, zt = _check_pairs(z_source, z_target)
        motor_dims, n_min = self._check_params(zs.shape[1])
        q = zs[:, :motor_dims]
        rng = np.random.default_rng(self.random_state)
        best, best_score = None, -np.inf
        for _ in range(self.n_restarts):
            labels = _split_clusters(zs, zt, q, self.c_min, n_min, self.max_components,
                                     self.eps, rng)
            gmm, score = _em(q, labels, self.reg_covar, self.max_iter)
            if best is None or score > best_score:
                best, best_score = gmm, score
        self.gmm_, self.n_components_ = best, best.n_components
        self.motor_dims_, self.n_features_in_ = motor_dims, zs.shape[1]
        self.labels_ = np.argmax(_responsibilities(best, q), axis=1)
        self.maps_, self.cluster_rmse_ = _fit_cluster_maps(zs, zt, self.labels_,
                                                           self.n_components_, self.eps)
        self._M = np.stack([M for M, _ in self.maps_])  # (K, D, D)
        self._b = np.stack([b for _, b in self.maps_])  # (K, D)
        self.residual_rmse_ = _rmse(self.transform(zs), zt)
        return self

    @_one_blas_thread
    def responsibilities(self, z_new_source):
        """gamma_k(q_s) (k, K) of the source GMM for source rows (k, D)."""
        z = _check_new(self, z_new_source)
        return _responsibilities(self.gmm_, z[:, :self.motor_dims_])

    @_one_blas_thread
    def transform(self, z_new_source):
        """Map source rows (k, D) to ``sum_k gamma_k(q_s) (M_k z + b_k)`` (k, D)."""
        z = _check_new(self, z_new_source)
        gamma = _responsibilities(self.gmm_, z[:, :self.motor_dims_])  # (k, K)
        K, D = self._b.shape
        local = (z @ self._M.transpose(2, 0, 1).reshape(D, K * D)).reshape(-1, K, D)
        return np.einsum("nk,nkd->nd", gamma, local) + gamma @ self._b

    def local_residual(self, z_new_source):
        """Responsibility-weighted cluster RMSE ``sum_k gamma_k(q_s) rmse_k`` (k,), units of z.

        A confidence that needs no ground truth: large where the local maps fitted badly.
        """
        return self.responsibilities(z_new_source) @ self.cluster_rmse_

    @_one_blas_thread
    def log_density(self, z_new_source):
        """log p(q_s) (k,) under the source GMM fitted on the correspondences' commands.

        A confidence that needs no ground truth: low where the map would extrapolate.
        """
        z = _check_new(self, z_new_source)
        return self.gmm_.score_samples(z[:, :self.motor_dims_])


# ----------------------------------------------------------------------------- helpers
def transfer_accuracy(x_true, x_hat, tolerance=0.01) -> float:
    """Fraction of rows of ``x_hat`` (n, m) within ``tolerance`` (Euclidean, <=) of ``x_true``.

    METHOD.md "Evaluation": the fraction of transferred points whose position is within
    0.01 m of the target's true position for that command.
    """
    x_true, x_hat = _as_rows(x_true, "x_true"), _as_rows(x_hat, "x_hat")
    if x_true.shape != x_hat.shape:
        raise ValueError(f"x_true and x_hat must have the same shape, "
                         f"got {x_true.shape} and {x_hat.shape}")
    if x_true.shape[0] == 0:
        raise ValueError("transfer_accuracy needs at least one row, got none")
    _check_number("tolerance", tolerance, 0.0)
    return float(np.mean(np.linalg.norm(x_hat - x_true, axis=1) <= tolerance))


MAPS = {"pa": ProcrustesAnalysis, "lpa": LocalProcrustesAnalysis}


def map_class(name: str, path: str | None = None) -> type:
    """The domain-map class of ``transfer.method=name``: kt's (``MAPS``), or, for a method of
    one's own, the class at the import path ``path`` (``transfer.map_class``: ``package.module.Class``).
    A map class takes its parameters as keyword arguments and has ``fit(z_source, z_target)``
    (returning itself) and ``transform(z)``, z rows ``[q, x]``; ``log_density(z)`` if the density
    filter is to use it. ValueError in one sentence if ``path`` gives no such class."""
    from kt.plugins import import_class

    if path is None:
        if name not in MAPS:
            valid = ", ".join(repr(k) for k in MAPS)
            raise ValueError(f"unknown transfer map {name!r}; valid names are {valid} (or a class "
                             f"of one's own as transfer.map_class)")
        return MAPS[name]
    methods = ("fit(z_source, z_target)", "transform(z)")
    return import_class(path, methods, "the map class")


def make_map(name: str, path: str | None = None, **params):
    """The domain map a config names: 'pa' -> ProcrustesAnalysis, 'lpa' -> LPA, or the class at
    ``path`` (a method of one's own), made with ``params``."""
    return map_class(name, path)(**params)
