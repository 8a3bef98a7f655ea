"""The estimator's public exchange methods: to_bytes, from_bytes, from_params, apply_pose."""

import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import IHGaussianMixture


@pytest.fixture
def fitted(rng):
    X = np.vstack([rng.normal(c, 0.08, (250, 3)) for c in ((0, 0, 1), (0.6, 0.2, 1.5))])
    return X, IHGaussianMixture(random_state=0).fit(X)


def test_bytes_round_trip_keeps_the_model(fitted):
    X, gmm = fitted
    blob = gmm.to_bytes()
    assert len(blob) == 16 + 40 * gmm.n_components_
    back = IHGaussianMixture.from_bytes(blob)
    np.testing.assert_allclose(back.score_samples(X), gmm.score_samples(X), rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(back.predict(X), gmm.predict(X))
    assert len(gmm.to_bytes("float16")) == 16 + 20 * gmm.n_components_
    exact = IHGaussianMixture.from_bytes(gmm.to_bytes("float64"))
    np.testing.assert_allclose(exact.covariances_, gmm.covariances_, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(
    "blob, match",
    [
        (b"", "header"),
        (b"XXXX" + bytes(52), "magic"),
    ],
)
def test_from_bytes_refuses_bad_blobs(blob, match):
    with pytest.raises(ValueError, match=match):
        IHGaussianMixture.from_bytes(blob)


def test_truncated_and_corrupted_blobs_are_refused(fitted):
    _, gmm = fitted
    blob = gmm.to_bytes()
    with pytest.raises(ValueError):
        IHGaussianMixture.from_bytes(blob[:-3])
    flipped = bytearray(blob)
    flipped[20] ^= 0xFF
    with pytest.raises(ValueError, match="CRC"):
        IHGaussianMixture.from_bytes(bytes(flipped))


def test_from_params_builds_a_fitted_estimator_and_validates():
    w, m = [0.25, 0.75], [[0, 0, 0], [1, 1, 1]]
    c = [np.eye(3) * 0.1, np.diag([0.2, 0.1, 1e-4])]
    gmm = IHGaussianMixture.from_params(w, m, c, random_state=0)
    ref = 0.25 * stats.multivariate_normal(m[0], c[0]).pdf(m[1]) + 0.75 * stats.multivariate_normal(
        m[1], c[1]
    ).pdf(m[1])
    assert gmm.score_samples([m[1]])[0] == pytest.approx(np.log(ref))
    assert gmm.sample(10)[0].shape == (10, 3)
    with pytest.raises(ValueError, match="sum to one"):
        IHGaussianMixture.from_params([0.5, 0.7], m, c)
    with pytest.raises(ValueError, match="positive definite"):
        IHGaussianMixture.from_params(w, m, [np.eye(3), -np.eye(3)])


def test_apply_pose_moves_the_density_exactly(fitted, rng):
    X, gmm = fitted
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec([0.3, -0.5, 1.1]).as_matrix()
    pose[:3, 3] = [2.0, -1.0, 0.5]
    moved = gmm.apply_pose(pose)
    Y = X @ pose[:3, :3].T + pose[:3, 3]
    # a rigid motion has unit Jacobian: log-densities are equal point for point
    np.testing.assert_allclose(moved.score_samples(Y), gmm.score_samples(X), rtol=1e-10)
    np.testing.assert_array_equal(moved.leaf_sizes_, gmm.leaf_sizes_)
    assert moved is not gmm and gmm.means_[0, 0] != moved.means_[0, 0]


@pytest.mark.parametrize(
    "pose, match",
    [
        (np.diag([2.0, 1.0, 1.0, 1.0]), "rigid|rotation|orthonormal"),
        (np.diag([-1.0, 1.0, 1.0, 1.0]), "reflection|det"),
        (np.eye(3), "4x4|shape"),
    ],
)
def test_apply_pose_refuses_non_rigid_transforms(fitted, pose, match):
    _, gmm = fitted
    with pytest.raises(ValueError, match=match):
        gmm.apply_pose(pose)
