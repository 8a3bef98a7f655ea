"""Numba kernels against independent references (scipy, scikit-learn)."""

import warnings

import numpy as np
import pytest
from scipy import linalg, stats
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from sklearn_ihgmm._kernels.em import e_step, em_from_labels, m_step
from sklearn_ihgmm._kernels.gaussian import (
    gather_mixture,
    labelled_moments,
    log_gaussian_and_mahalanobis,
    mixture_log_prob,
    precision_cholesky,
    precisions_cholesky,
    precisions_of,
)
from sklearn_ihgmm._kernels.kmeans import init_kmeanspp, init_pca, two_means


def random_spd(rng, d, scale=1.0):
    A = rng.normal(size=(d, d))
    return scale * (A @ A.T + 0.1 * np.eye(d))


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_precision_cholesky_matches_scipy(rng, d):
    cov = random_spd(rng, d)
    U = precision_cholesky(cov.copy(), 1e-6)
    L = linalg.cholesky(cov, lower=True)
    expected = linalg.solve_triangular(L, np.eye(d), lower=True).T
    np.testing.assert_allclose(U, expected, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(U @ U.T, np.linalg.inv(cov), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_precisions_are_the_inverse_covariances(rng, d):
    covs = np.stack([random_spd(rng, d, scale) for scale in (1e-4, 1.0, 30.0)])
    U = precisions_cholesky(covs.copy(), 1e-6)
    P = precisions_of(U)
    np.testing.assert_allclose(P, np.linalg.inv(covs), rtol=1e-8)
    # each entry the sum of the factors' products in order, from 0 (plain Python)
    for c, i, m in np.ndindex(P.shape):
        s = 0.0
        for j in range(d):
            s += float(U[c, i, j]) * float(U[c, m, j])
        assert P[c, i, m] == s


def test_gather_mixture_is_numpy_fancy_indexing(rng):
    covs = np.stack([random_spd(rng, 3, 0.01) for _ in range(20)])
    masses, means = rng.uniform(1, 9, 20), rng.normal(size=(20, 3))
    before = covs.copy()
    rows = np.array([3, 0, 17, 17], dtype=np.int64)
    m, w, mu, c, U, P = gather_mixture(rows, masses, means, covs, 1e-6)
    np.testing.assert_array_equal(m, masses[rows])
    np.testing.assert_array_equal(mu, means[rows])
    np.testing.assert_array_equal(c, covs[rows])
    np.testing.assert_array_equal(w, masses[rows] / (((0.0 + m[0]) + m[1]) + m[2] + m[3]))
    np.testing.assert_array_equal(U, precisions_cholesky(covs[rows], 1e-6))
    np.testing.assert_array_equal(P, precisions_of(U))
    np.testing.assert_array_equal(covs, before)  # the given rows untouched
    empty = gather_mixture(rows[:0], masses, means, covs, 1e-6)
    assert [a.shape for a in empty] == [(0,), (0,), (0, 3), (0, 3, 3), (0, 3, 3), (0, 3, 3)]


def test_precision_cholesky_repairs_singular_covariance():
    cov = np.zeros((3, 3))  # a single point: no spread at all
    U = precision_cholesky(cov, 1e-6)
    assert np.all(np.isfinite(U))
    assert np.all(np.linalg.eigvalsh(cov) > 0)  # raised in place, stays in step with U
    np.testing.assert_allclose(U @ U.T, np.linalg.inv(cov), rtol=1e-8)


@pytest.mark.parametrize("d", [1, 3, 4])
def test_log_density_matches_scipy(rng, d):
    X = rng.normal(size=(50, d))
    means = rng.normal(size=(2, d))
    covs = np.stack([random_spd(rng, d, 0.5) for _ in range(2)])
    prec = np.stack([precision_cholesky(c.copy(), 0.0) for c in covs])
    log_prob, maha = log_gaussian_and_mahalanobis(X, means, prec)
    for k in range(2):
        ref = stats.multivariate_normal(means[k], covs[k]).logpdf(X)
        np.testing.assert_allclose(log_prob[:, k], ref, rtol=1e-10)
        diff = X - means[k]
        ref_maha = np.einsum("ij,jk,ik->i", diff, np.linalg.inv(covs[k]), diff)
        np.testing.assert_allclose(maha[:, k], ref_maha, rtol=1e-9)


def test_mixture_log_prob_matches_scipy(rng):
    X = rng.normal(size=(40, 3))
    weights = np.array([0.3, 0.7])
    means = rng.normal(size=(2, 3))
    covs = np.stack([random_spd(rng, 3) for _ in range(2)])
    prec = np.stack([precision_cholesky(c.copy(), 0.0) for c in covs])
    log_p, log_resp = mixture_log_prob(X, weights, means, prec)
    dens = np.stack(
        [w * stats.multivariate_normal(m, c).pdf(X) for w, m, c in zip(weights, means, covs)],
        axis=1,
    )
    np.testing.assert_allclose(log_p, np.log(dens.sum(1)), rtol=1e-10)
    np.testing.assert_allclose(np.exp(log_resp), dens / dens.sum(1, keepdims=True), rtol=1e-9)


@pytest.mark.parametrize(
    ("d", "n_labels", "general"),
    [(3, 2, None), (3, 2, True), (2, 2, True), (5, 3, True), (3, 3, True)],
)
def test_labelled_moments_match_numpy(rng, d, n_labels, general):
    X = rng.normal(size=(40, d))
    labels = rng.integers(0, n_labels, 40).astype(np.int64)
    counts, means, covs, _ = labelled_moments(X, labels, n_labels, 1e-6, general)
    for k in range(n_labels):
        Xk = X[labels == k]
        assert counts[k] == len(Xk)
        np.testing.assert_allclose(means[k], Xk.mean(0))
        np.testing.assert_allclose(covs[k], np.cov(Xk.T, bias=True) + 1e-6 * np.eye(d))


def test_the_3d_only_kernels_refuse_other_inputs(rng):
    # general=None compiles only the 3-D code: anything else must fail, not be misread
    X2 = rng.normal(size=(20, 2))
    labels = (np.arange(20) % 2).astype(np.int64)
    with pytest.raises(ValueError, match="general=None needs 3-D points"):
        labelled_moments(X2, labels, 2, 1e-6)
    with pytest.raises(ValueError, match="general=None needs 3-D points, <= 2 groups"):
        labelled_moments(rng.normal(size=(20, 3)), labels % 3, 3, 1e-6)
    with pytest.raises(ValueError, match="general=None needs 3-D points, two components"):
        em_from_labels(X2, labels, 2, 1e-6, 10, 1e-3)
    with pytest.raises(ValueError, match="general=None needs 3-D points"):
        two_means(X2, X2[:2].copy(), 10, 1e-4)


def test_one_em_iteration_matches_sklearn(rng):
    X = np.vstack([rng.normal(0, 1, (60, 3)), rng.normal(2, 0.5, (40, 3))])
    weights = np.array([0.5, 0.5])
    means = np.array([[0.5, 0.0, 0.0], [1.5, 2.0, 2.0]])
    covs = np.stack([np.eye(3), 0.5 * np.eye(3)])
    prec = np.stack([precision_cholesky(c.copy(), 0.0) for c in covs])
    log_resp = np.empty((100, 2))
    e_step(X, weights, means, prec, log_resp)
    w1, m1, c1, _ = m_step(X, log_resp, 1e-6)

    gm = GaussianMixture(
        2,
        covariance_type="full",
        max_iter=1,
        reg_covar=1e-6,
        weights_init=weights,
        means_init=means,
        precisions_init=np.linalg.inv(covs),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm.fit(X)
    np.testing.assert_allclose(w1, gm.weights_, rtol=1e-10)
    np.testing.assert_allclose(m1, gm.means_, rtol=1e-10)
    np.testing.assert_allclose(c1, gm.covariances_, rtol=1e-9)


@pytest.mark.parametrize(("d", "general"), [(3, None), (3, True), (2, True), (4, True)])
def test_em_from_labels_matches_sklearn_fit(rng, d, general):
    X = np.vstack([rng.normal(0, 1, (80, d)), rng.normal(3, 0.5, (50, d))])
    labels0 = (X[:, 0] > 1.0).astype(np.int64)
    labels, n_iter, converged = em_from_labels(X, labels0, 2, 1e-6, 100, 1e-3, general)
    counts, means, covs, prec = labelled_moments(X, labels0, 2, 1e-6, True)
    gm = GaussianMixture(
        2,
        covariance_type="full",
        tol=1e-3,
        reg_covar=1e-6,
        weights_init=counts / counts.sum(),
        means_init=means,
        precisions_init=np.linalg.inv(covs),
    ).fit(X)
    assert converged and gm.converged_
    assert n_iter == gm.n_iter_
    np.testing.assert_array_equal(labels, gm.predict(X))


@pytest.mark.parametrize(("d", "general"), [(3, None), (3, True), (2, True)])
def test_two_means_matches_sklearn_kmeans(rng, d, general):
    X = np.vstack([rng.normal(0, 1, (70, d)), rng.normal(2.5, 1, (50, d))])
    init = init_pca(X)
    labels, centres, n_iter, converged = two_means(X, init, 300, 1e-4, general)
    km = KMeans(2, init=init, n_init=1, tol=1e-4, algorithm="lloyd").fit(X)
    assert converged
    np.testing.assert_array_equal(labels, km.labels_)
    np.testing.assert_allclose(centres, km.cluster_centers_, rtol=1e-10)


def test_pca_init_is_on_the_principal_axis(rng):
    X = rng.normal(size=(200, 3)) * [3.0, 1.0, 0.2] + [5.0, 0.0, 0.0]
    c = init_pca(X)
    axis = c[1] - c[0]
    axis /= np.linalg.norm(axis)
    vals, vecs = np.linalg.eigh(np.cov(X.T, bias=True))
    assert abs(axis @ vecs[:, -1]) > 1 - 1e-12
    np.testing.assert_allclose(c.mean(0), X.mean(0))
    np.testing.assert_allclose(np.linalg.norm(c[1] - c[0]) / 2, np.sqrt(vals[-1]))


def test_kmeanspp_picks_distinct_points(rng):
    X = rng.normal(size=(50, 3))
    c = init_kmeanspp(X, 0.1, 0.9)
    assert not np.allclose(c[0], c[1])
    assert any(np.allclose(c[0], x) for x in X) and any(np.allclose(c[1], x) for x in X)
    same = np.zeros((5, 3))
    c = init_kmeanspp(same, 0.3, 0.3)  # all points equal: one centre twice
    np.testing.assert_array_equal(c[0], c[1])


def test_one_pass_3d_iteration_equals_e_step_plus_m_step(rng):
    from sklearn_ihgmm._kernels.em import _em_3d_two

    X = np.vstack([rng.normal(0, 1, (70, 3)), rng.normal(1.5, 0.3, (30, 3))]) + 1e3
    weights = np.array([0.6, 0.4])
    means = np.array([[1e3, 1e3, 1e3], [1e3 + 1.0, 1e3 + 1.0, 1e3 + 2.0]])
    covs = np.stack([random_spd(rng, 3), random_spd(rng, 3, 0.2)])
    prec = np.stack([precision_cholesky(c.copy(), 0.0) for c in covs])
    log_resp = np.empty((100, 2))
    lower = e_step(X, weights, means, prec, log_resp)
    w_ref, m_ref, c_ref, p_ref = m_step(X, log_resp, 1e-6)
    w, m, p = weights.copy(), means.copy(), prec.copy()
    c = np.empty((2, 3, 3))
    x, y, z = (np.ascontiguousarray(X[:, j]) for j in range(3))
    lower2, n_iter, _ = _em_3d_two(
        x,
        y,
        z,
        w,
        m,
        c,
        p,
        1e-6,
        np.empty((3, 100)),
        np.empty(100, dtype=np.int64),
        np.empty(10),
        np.empty((3, 3)),
        1,
        0.0,
    )  # one iteration
    assert n_iter == 1
    assert lower2 == pytest.approx(lower, rel=1e-13)
    np.testing.assert_allclose(w, w_ref, rtol=1e-12)
    np.testing.assert_allclose(m, m_ref, rtol=1e-13)
    np.testing.assert_allclose(c, c_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(p, p_ref, rtol=1e-8)


FIRST_RUN_MODULES = (
    "checks",
    "em",
    "gaussian",
    "grid",
    "hierarchy",
    "kmeans",
    "node",
    "raster",
    "segment",
    "sort",
    "voxel",
)


def _kernels_of(module):
    """The numba kernels defined in ``module`` (not those it imports)."""
    from numba.extending import is_jitted

    return [
        obj
        for obj in vars(module).values()
        if is_jitted(obj) and obj.py_func.__module__ == module.__name__
    ]


@pytest.mark.parametrize("name", FIRST_RUN_MODULES)
def test_first_run_kernels_call_no_numpy_that_compiles_helpers_of_its_own(name):
    """The kernels of a first demo allocate with np.empty and fill, read numpy's limits
    as module constants and sum in loops (``_kernels/_jit.py``): np.zeros, np.ones,
    np.full, np.finfo, np.iinfo and .sum() compile numba helpers of their own."""
    import importlib
    import inspect
    import re

    kernels = _kernels_of(importlib.import_module(f"sklearn_ihgmm._kernels.{name}"))
    assert kernels
    banned = re.compile(r"np\.(zeros|ones|full|finfo|iinfo)\(|\.sum\(")
    for kernel in kernels:
        source = inspect.getsource(kernel.py_func)
        assert not banned.search(source), (kernel.py_func.__name__, banned.findall(source))


def test_every_kernel_has_the_one_set_of_compile_flags():
    """One set of flags for all (``_kernels/_jit.py``): numba then compiles each of its
    own helpers once, and no kernel compiles a C entry point nobody calls."""
    import importlib
    import pkgutil

    import sklearn_ihgmm._kernels as package

    kernels = []
    for info in pkgutil.iter_modules(package.__path__):
        kernels += _kernels_of(importlib.import_module(f"{package.__name__}.{info.name}"))
    assert len(kernels) > 100
    for kernel in kernels:
        options = kernel.targetoptions
        assert options.get("nogil") and options.get("no_cfunc_wrapper"), kernel
        assert type(kernel._cache).__name__ == "FunctionCache", kernel  # cache=True
