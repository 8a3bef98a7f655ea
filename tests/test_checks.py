"""The shared argument checks (sklearn_ihgmm._checks), above all rigid poses as stored.

Real pose files keep 4 to 8 digits: a rotation read from them is off by 1e-4 to 2e-4
(``max |R^T R - I|``). Those are accepted and replaced by the nearest rotation, which
scipy's polar decomposition gives independently; scaling and shear are refused.
"""

import numpy as np
import pytest
from scipy.linalg import polar
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import GaussianMixtureMap, IHGaussianMixture, datasets
from sklearn_ihgmm._checks import (
    ROTATION_TOL,
    check_affine_pose,
    check_real,
    check_rigid_pose,
    kernel_array,
)
from sklearn_ihgmm.io import read_tum_folder


def orthonormality(R):
    return float(np.max(np.abs(R.T @ R - np.eye(3))))


def unnormalised_quaternion_matrix(q):
    """The textbook unit-quaternion formula applied to q as given (no normalisation)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_of(R, t=(0.5, -1.0, 2.0)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


@pytest.fixture
def rng():
    return np.random.default_rng(14)


def rounded_poses(rng, n=20):
    """(name, 4x4) of poses as files store them: quaternions at 4 decimals, 4x4s at 6 digits."""
    out = []
    for q in Rotation.random(n, random_state=rng).as_quat():
        out.append(("tum", pose_of(unnormalised_quaternion_matrix(np.round(q, 4)))))
    for R in Rotation.random(n, random_state=rng).as_matrix():
        out.append(("4x4", np.round(pose_of(R), 6)))
    return out


def test_poses_stored_with_few_digits_give_the_nearest_rotation(rng):
    errors = []
    for _, T in rounded_poses(rng):
        errors.append(orthonormality(T[:3, :3]))
        R, t = check_rigid_pose(T)
        assert orthonormality(R) <= 1e-12
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R, polar(T[:3, :3])[0], atol=1e-13)  # independent
        np.testing.assert_array_equal(t, T[:3, 3])
    # the inputs are as far off as real files (quaternions 4 decimals: up to ~2e-4)
    assert 1e-5 < max(errors) <= ROTATION_TOL


def test_exact_rotations_are_used_bit_for_bit(rng):
    for R in Rotation.random(10, random_state=rng).as_matrix():
        got, _ = check_rigid_pose(pose_of(R))
        np.testing.assert_array_equal(got, R)
    poses = datasets.camera_path(5, seed=3)
    for T in poses:
        np.testing.assert_array_equal(check_rigid_pose(T)[0], T[:3, :3])


@pytest.mark.parametrize(
    "block, what",
    [
        (np.diag([1.002, 1.0, 1.0]), "scaled by 0.2 %"),
        (np.eye(3) * 0.999, "shrunk by 0.1 %"),
        (np.array([[1.0, 0.01, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "sheared by 0.01"),
    ],
)
def test_scaling_and_shear_beyond_the_tolerance_are_refused(block, what):
    with pytest.raises(
        ValueError,
        match=r"pose is not rigid: .* tolerance 0\.001\); scaling "
        r"and shear are not allowed",
    ):
        check_rigid_pose(pose_of(block))


def test_a_rounded_reflection_is_still_a_reflection(rng):
    R = Rotation.random(random_state=rng).as_matrix() @ np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match="reflection"):
        check_rigid_pose(np.round(pose_of(R), 6))


def test_every_pose_taker_accepts_stored_poses(rng, tmp_path):
    (_, tum), (_, matrix) = rounded_poses(rng, 1)
    X = rng.normal(size=(300, 3)) * [1.0, 0.5, 0.1] + [0.0, 0.0, 2.0]
    gmm = IHGaussianMixture().fit(X)
    for T in (tum, matrix):
        moved = gmm.apply_pose(T)
        R = polar(T[:3, :3])[0]
        np.testing.assert_allclose(moved.means_, gmm.means_ @ R.T + T[:3, 3], atol=1e-12)
        covs = moved.covariances_
        np.testing.assert_array_equal(covs, np.swapaxes(covs, 1, 2))  # exactly symmetric
        assert np.all(np.linalg.eigvalsh(covs) > 0)
        GaussianMixtureMap().add(gmm, pose=T)
    wall = datasets.make_indoor_scene(seed=0)
    cam = dict(fx=50.0, fy=50.0, cx=31.5, cy=23.5, width=64, height=48)
    start = datasets.camera_path(1, seed=0)[0]
    stored = np.round(start, 6)
    assert orthonormality(stored[:3, :3]) > 1e-12  # really rounded
    a = datasets.render_depth_image(wall, start, **cam)
    b = datasets.render_depth_image(wall, stored, **cam)
    assert np.mean(a == b) > 0.95  # the same view, to the rounding of the pose


def test_read_tum_folder_gives_rotations_from_4_decimal_quaternions(rng, tmp_path):
    from PIL import Image

    (tmp_path / "depth").mkdir()
    Image.fromarray(np.full((4, 4), 5000, np.uint16)).save(tmp_path / "depth" / "1.0.png")
    q = np.round(Rotation.random(random_state=rng).as_quat(), 4)
    (tmp_path / "groundtruth.txt").write_text(
        "# timestamp tx ty tz qx qy qz qw\n1.0 0.1 0.2 0.3 "
        + " ".join(f"{v:.4f}" for v in q)
        + "\n"
    )
    (frame,) = read_tum_folder(tmp_path)
    R = frame.pose[:3, :3]
    assert orthonormality(R) <= 1e-12
    expected = Rotation.from_quat(q).as_matrix()  # scipy normalises the quaternion too
    np.testing.assert_allclose(R, expected, atol=1e-12)


def test_affine_poses_are_taken_as_given():
    A = pose_of(np.diag([2.0, 1.0, 0.5]))
    np.testing.assert_array_equal(check_affine_pose(A), A)
    with pytest.raises(ValueError, match=r"last row \[0, 0, 0, 1\]"):
        check_affine_pose(np.ones((4, 4)))
    with pytest.raises(ValueError, match=r"pose must be a 4x4 camera-to-world matrix of real"):
        check_affine_pose("pose")


@pytest.mark.parametrize(
    "value, kwargs, match",
    [
        (True, {}, "must be a real number, got True"),
        ("3", {}, "must be a real number, got '3'"),
        (10**400, {}, r"must be finite, got 1000000000000000000000000\.\.\. \(beyond float64\)"),
        (float("nan"), {}, "must be finite, got nan"),
        (0.0, dict(positive=True), "must be positive, got 0.0"),
        (-1, dict(nonnegative=True), "must be >= 0, got -1.0"),
    ],
)
def test_check_real_names_the_problem(value, kwargs, match):
    with pytest.raises(ValueError, match=rf"^n_sigma {match}"):
        check_real(value, "n_sigma", **kwargs)


def test_check_real_and_kernel_array_values():
    assert check_real(np.float32(0.5), "x") == 0.5 and type(check_real(3, "x")) is float
    assert check_real(None, "x", allow_none=True) is None
    a = np.arange(6, dtype=np.int32).reshape(2, 3)[:, ::2]
    a.flags.writeable = False
    k = kernel_array(a)
    assert k.dtype == np.float64 and k.flags.c_contiguous and k.flags.writeable
    np.testing.assert_array_equal(k, a)


def test_former_module_names_still_import():
    from sklearn_ihgmm import _checks, _mixture, _params, cli, depth, segmentation

    assert _params.validate_params is _checks.check_mixture
    assert _params.fitted_from_params is _mixture.fitted_from_params
    assert _params.check_rigid_pose is _checks.check_rigid_pose
    assert depth.euclidean_segments is segmentation.euclidean_segments
    assert cli.compress_frame is cli.fit_demo_frame


def test_the_former_params_module_warns_on_import():
    import importlib
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from sklearn_ihgmm import _params
    with pytest.warns(DeprecationWarning, match=r"_params is deprecated: import .*_mixture"):
        importlib.reload(_params)
