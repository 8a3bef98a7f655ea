"""Estimators from parameters, and rigid poses of mixtures."""

import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation
from scipy.special import logsumexp
from sklearn.mixture import GaussianMixture

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._checks import check_mixture as validate_params
from sklearn_ihgmm._checks import check_rigid_pose
from sklearn_ihgmm._mixture import fitted_from_params, floor_eigenvalues, transform_params


def mixture(rng, k=4, d=3):
    w = rng.uniform(0.2, 1.0, k)
    w /= w.sum()
    m = rng.normal(0, 1.0, (k, d))
    A = rng.normal(0, 0.2, (k, d, d))
    return w, m, np.einsum("kij,klj->kil", A, A) + 1e-3 * np.eye(d)


def random_pose(rng):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    T[:3, 3] = rng.normal(0, 2.0, 3)
    return T


def reference_logpdf(X, w, m, c):
    logs = [np.log(wk) + stats.multivariate_normal(mk, ck).logpdf(X) for wk, mk, ck in zip(w, m, c)]
    return logsumexp(np.stack(logs), axis=0)


# ------------------------------------------------------------- validate_params
def test_validate_params_normalises_and_copies(rng):
    w, m, c = mixture(rng)
    w_in = w * (1 + 5e-7)
    w2, m2, c2 = validate_params(w_in, m, c)
    assert w2.sum() == pytest.approx(1.0, abs=1e-15)
    assert m2 is not m and c2 is not c
    assert m2.dtype == np.float64 and m2.flags.c_contiguous and c2.flags.writeable
    c_asym = c.copy()
    c_asym[0, 0, 1] += 1e-12
    _, _, c3 = validate_params(w, m, c_asym)
    np.testing.assert_array_equal(c3, np.swapaxes(c3, 1, 2))  # symmetrised exactly


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda w, m, c: ([], m, c), "weights must be a non-empty 1-D"),
        (lambda w, m, c: (w[:, None], m, c), "weights must be a non-empty 1-D"),
        (lambda w, m, c: (w, m[:2], c), r"means must have shape \(n_components, n_features\)"),
        (lambda w, m, c: (w, m, c[:, :2]), "covariances must have shape"),
        (lambda w, m, c: (np.r_[np.nan, w[1:]], m, c), "weights must be finite"),
        (lambda w, m, c: (np.r_[-0.1, w[1:] + 0.1 / 3], m, c), "weights must be non-negative"),
        (lambda w, m, c: (w * 1.1, m, c), "weights must sum to one"),
        (lambda w, m, c: (w, np.where(m > 0, np.inf, m), c), "means must be finite"),
        (lambda w, m, c: (w, m, c * np.nan), "covariances must be finite"),
        (lambda w, m, c: (w, m, c + np.triu(np.ones((3, 3)), 1)), r"covariances\[0\] is not symm"),
        (lambda w, m, c: (w, m, np.r_[c[:1], -c[1:]]), r"covariances\[1\] is not positive def"),
        (lambda w, m, c: (w, m, np.zeros_like(c)), "not positive definite"),
        (lambda w, m, c: (w, "abc", c), "means must be an array of real numbers"),
    ],
)
def test_validate_params_errors(rng, change, match):
    with pytest.raises(ValueError, match=match):
        validate_params(*change(*mixture(rng)))


# ---------------------------------------------------------- fitted_from_params
def test_fitted_from_params_supports_every_method(rng):
    w, m, c = mixture(rng)
    gmm = fitted_from_params(IHGaussianMixture, w, m, c, random_state=0)
    X = rng.normal(0, 1, (50, 3))
    np.testing.assert_allclose(gmm.score_samples(X), reference_logpdf(X, w, m, c), rtol=1e-10)
    assert gmm.score(X) == pytest.approx(reference_logpdf(X, w, m, c).mean())
    proba = gmm.predict_proba(X)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    np.testing.assert_array_equal(gmm.predict(X), proba.argmax(axis=1))
    S, y = gmm.sample(100)
    assert S.shape == (100, 3) and y.shape == (100,)
    n = 50
    n_params = 4 * 3 + 4 * 6 + 3
    assert gmm.bic(X) == pytest.approx(-2 * gmm.score_samples(X).sum() + n_params * np.log(n))
    assert gmm.aic(X) < gmm.bic(X)
    gm = gmm.to_gaussian_mixture()
    assert isinstance(gm, GaussianMixture)
    np.testing.assert_allclose(gm.score_samples(X), gmm.score_samples(X), rtol=1e-10)
    np.testing.assert_allclose(
        np.einsum("kij,kjl->kil", gmm.covariances_, gmm.precisions_),
        np.broadcast_to(np.eye(3), (4, 3, 3)),
        atol=1e-8,
    )
    assert gmm.n_components_ == 4 and gmm.n_features_in_ == 3
    assert gmm.converged_ and gmm.n_iter_ == 0
    assert not hasattr(gmm, "leaf_sizes_")


def test_fitted_from_params_matches_a_fit(rng):
    X = np.vstack([rng.normal(cen, 0.05, (200, 3)) for cen in ((0, 0, 0), (1, 0, 0))])
    fit = IHGaussianMixture().fit(X)
    rebuilt = fitted_from_params(IHGaussianMixture, fit.weights_, fit.means_, fit.covariances_)
    np.testing.assert_allclose(rebuilt.precisions_cholesky_, fit.precisions_cholesky_, rtol=1e-10)
    np.testing.assert_allclose(rebuilt.score_samples(X), fit.score_samples(X), rtol=1e-12)


def test_fitted_from_params_sets_reg_covar_without_adding_it(rng):
    w, m, c = mixture(rng)
    gmm = fitted_from_params(IHGaussianMixture, w, m, c, reg_covar=1e-3)
    assert gmm.reg_covar == 1e-3
    np.testing.assert_allclose(gmm.covariances_, c)
    with pytest.raises(ValueError, match="weights must sum"):
        fitted_from_params(IHGaussianMixture, w * 2, m, c)


def test_fitted_from_params_other_dimensions(rng):
    w, m, c = mixture(rng, k=2, d=2)
    gmm = fitted_from_params(IHGaussianMixture, w, m, c)
    X = rng.normal(size=(5, 2))
    np.testing.assert_allclose(gmm.score_samples(X), reference_logpdf(X, w, m, c), rtol=1e-10)
    with pytest.raises(ValueError, match="features"):
        gmm.score_samples(rng.normal(size=(5, 3)))


# ------------------------------------------------------------ transform_params
def test_transform_preserves_the_density_of_moved_points(rng):
    w, m, c = mixture(rng)
    T = random_pose(rng)
    w2, m2, c2 = transform_params(w, m, c, T)
    X = rng.normal(0, 1, (200, 3))
    Y = X @ T[:3, :3].T + T[:3, 3]
    # rigid: |det| = 1, so the moved density equals the original at the moved point
    np.testing.assert_allclose(
        reference_logpdf(Y, w2, m2, c2), reference_logpdf(X, w, m, c), rtol=1e-9
    )
    np.testing.assert_array_equal(w2, w)
    np.testing.assert_array_equal(c2, np.swapaxes(c2, 1, 2))


def test_transform_matches_moments_of_moved_samples(rng):
    mean = np.array([0.5, -1.0, 2.0])
    cov = np.diag([0.3, 0.05, 0.001])
    T = random_pose(rng)
    S = rng.multivariate_normal(mean, cov, 200_000) @ T[:3, :3].T + T[:3, 3]
    _, m2, c2 = transform_params([1.0], [mean], [cov], T)
    np.testing.assert_allclose(S.mean(axis=0), m2[0], atol=5e-3)
    np.testing.assert_allclose(np.cov(S.T), c2[0], atol=5e-3)


def test_transform_identity_and_inverse(rng):
    w, m, c = mixture(rng)
    _, m1, c1 = transform_params(w, m, c, np.eye(4))
    np.testing.assert_array_equal(m1, m)
    T = random_pose(rng)
    _, m2, c2 = transform_params(*transform_params(w, m, c, T), np.linalg.inv(T))
    np.testing.assert_allclose(m2, m, atol=1e-12)
    np.testing.assert_allclose(c2, c, atol=1e-12)


@pytest.mark.parametrize(
    "pose, match",
    [
        (np.eye(3), r"4x4 homogeneous transform .* got shape \(3, 3\)"),
        (np.diag([1.0, 1.0, 1.0, 2.0]), "last row"),
        (np.diag([1.0, 1.0, 1.001, 1.0]), "not orthonormal"),
        (np.diag([2.0, 2.0, 2.0, 1.0]), "scaling and shear"),
        (np.array([[1, 0.1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]), "not orthonormal"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
        (np.full((4, 4), np.nan), "finite"),
        ("pose", "numeric"),
    ],
)
def test_transform_rejects_non_rigid_poses(rng, pose, match):
    with pytest.raises(ValueError, match=match):
        transform_params(*mixture(rng), pose)


def test_check_rigid_pose_tolerance(rng):
    T = random_pose(rng)
    T[:3, :3] += 1e-8  # rounding of a pose file
    R, t = check_rigid_pose(T)
    np.testing.assert_array_equal(t, T[:3, 3])
    with pytest.raises(ValueError, match=r"3x3 .* 2-D"):
        check_rigid_pose(np.eye(4), n_features=2)


def test_to_camera_frame_inverts_the_pose(rng):
    from sklearn_ihgmm._mixture import to_camera_frame

    w, m, c = mixture(rng, 3, 3)
    pose = np.eye(4)
    pose[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0] * [1, 1, 1]
    if np.linalg.det(pose[:3, :3]) < 0:
        pose[:3, 0] *= -1
    pose[:3, 3] = rng.normal(size=3)
    world = transform_params(w, m, c, pose)
    _, m2, c2 = to_camera_frame(*world, pose)
    np.testing.assert_allclose(m2, m, atol=1e-12)
    np.testing.assert_allclose(c2, c, atol=1e-12)


def test_floor_eigenvalues_raises_only_the_thin_axes_and_keeps_the_rest_as_given():
    rng = np.random.default_rng(3)
    R = Rotation.random(30, random_state=3).as_matrix()
    lam = rng.uniform(0.01, 1.0, (30, 3))
    lam[::3, 0] = 1e-9  # every third one thin along one axis
    covs = np.einsum("kij,kj,klj->kil", R, lam, R)
    out = floor_eigenvalues(covs, 1e-4)
    ref = np.einsum("kij,kj,klj->kil", R, np.maximum(lam, 1e-4), R)
    np.testing.assert_allclose(out, ref, atol=1e-12)
    thick = np.arange(30) % 3 != 0
    np.testing.assert_array_equal(out[thick], covs[thick])  # bit for bit
    np.testing.assert_array_equal(floor_eigenvalues(covs[thick], 1e-4), covs[thick])
    assert floor_eigenvalues(np.zeros((0, 3, 3)), 1.0).shape == (0, 3, 3)
