"""Depth-image pretreatment against independent references."""

import pickle

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import cdist
from scipy.spatial.transform import Rotation
from sklearn.base import clone
from sklearn.utils._param_validation import InvalidParameterError
from sklearn.utils.estimator_checks import parametrize_with_checks

from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.depth import (
    DepthMapTransformer,
    depth_to_points,
    euclidean_segments,
    voxel_filter,
)
from sklearn_ihgmm.io import read_depth_png

from .conftest import shared_data_dir

TUM = dict(fx=517.3, fy=516.5, cx=318.6, cy=255.3, depth_scale=5000.0)

DATA = shared_data_dir()
needs_tum = pytest.mark.skipif(
    DATA is None or not (DATA / "tum_fr1_xyz").is_dir(),
    reason="shared TUM frames not found (set IHGMM_DATA)",
)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def tum_depths():
    paths = sorted((DATA / "tum_fr1_xyz" / "depth").glob("*.png"))
    assert len(paths) == 30
    return [read_depth_png(p) for p in paths]


# ---------------------------------------------------------------- references


def points_reference(
    depth, fx, fy, cx, cy, depth_scale, min_depth=0.0, max_depth=np.inf, pose=None
):
    """Pixel by pixel, straight from the pinhole formula."""
    rows = []
    for v in range(depth.shape[0]):
        for u in range(depth.shape[1]):
            value = float(depth[v, u])
            z = value / depth_scale
            if value == 0 or not np.isfinite(z) or not (min_depth < z <= max_depth):
                continue
            p = np.array([(u - cx) * z / fx, (v - cy) * z / fy, z])
            if pose is not None:
                p = pose[:3, :3] @ p + pose[:3, 3]
            rows.append(p)
    return np.array(rows).reshape(-1, 3)


def voxel_reference(points, size):
    """np.floor + np.unique + bincount: the mean of each occupied cell, cells sorted."""
    cells = np.floor(points / size) + 0.0  # + 0.0 turns -0.0 into 0.0
    _, inv = np.unique(cells, axis=0, return_inverse=True)
    inv = inv.ravel()
    counts = np.bincount(inv)
    return np.stack([np.bincount(inv, points[:, j]) for j in range(3)], axis=1) / counts[:, None]


def segments_reference(X, distance):
    """Brute force: the full distance matrix, strictly below the distance."""
    _, labels = connected_components(cdist(X, X) < distance, directed=False)
    _, first = np.unique(labels, return_index=True)
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first)] = np.arange(first.size)
    return rank[labels]


def random_depth(rng, shape=(37, 53), scale=1000.0, invalid=0.2):
    depth = rng.uniform(0.3, 6.0, size=shape) * scale
    depth[rng.random(shape) < invalid] = 0
    return depth


def random_pose(rng):
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    pose[:3, 3] = rng.uniform(-5, 5, size=3)
    return pose


# ---------------------------------------------------------------- depth_to_points


@pytest.mark.parametrize("dtype", [np.uint16, np.int32, np.float32, np.float64])
def test_back_projection_matches_the_per_pixel_formula(rng, dtype):
    depth = rng.integers(0, 20000, size=(9, 13)).astype(dtype)
    depth[rng.random(depth.shape) < 0.3] = 0
    cam = dict(fx=500.0, fy=480.0, cx=6.3, cy=3.9, depth_scale=5000.0)
    points = depth_to_points(depth, **cam)
    assert points.dtype == np.float64 and points.flags.c_contiguous
    np.testing.assert_allclose(points, points_reference(depth, **cam), rtol=1e-14, atol=1e-15)
    # z is exactly value / depth_scale; rows in row-major pixel order
    np.testing.assert_array_equal(points[:, 2], depth[depth > 0].astype(float) / 5000.0)


def test_back_projection_axes_follow_the_camera_convention():
    depth = np.zeros((3, 4), dtype=np.uint16)
    depth[0, 3] = 2000  # top right: x > 0 (right), y < 0 (up)
    points = depth_to_points(depth, 100.0, 100.0, 1.5, 1.0)
    np.testing.assert_allclose(points, [[1.5 * 2 / 100, -1.0 * 2 / 100, 2.0]])


def test_pose_is_applied_as_R_p_plus_t(rng):
    depth = random_depth(rng)
    pose = random_pose(rng)
    cam = dict(fx=400.0, fy=410.0, cx=26.0, cy=18.0, depth_scale=1000.0)
    camera_frame = depth_to_points(depth, **cam)
    world = depth_to_points(depth, **cam, pose=pose)
    np.testing.assert_allclose(world, camera_frame @ pose[:3, :3].T + pose[:3, 3], atol=1e-12)
    np.testing.assert_allclose(world, points_reference(depth, **cam, pose=pose), atol=1e-12)
    np.testing.assert_allclose(depth_to_points(depth, **cam, pose=pose.tolist()), world)


def test_invalid_pixels_are_dropped_never_put_at_the_camera_centre():
    depth = np.array(
        [[0.0, np.nan, np.inf, -np.inf, -1.0], [0.5, 1.0, 2.0, 3.0, 4.0]], dtype=np.float64
    )
    points = depth_to_points(depth, 1.0, 1.0, 0.0, 0.0, depth_scale=1.0)
    np.testing.assert_array_equal(points[:, 2], [0.5, 1.0, 2.0, 3.0, 4.0])
    assert not np.any(np.all(points == 0, axis=1))
    # min_depth is strict (z == min_depth dropped), max_depth inclusive (z == max_depth kept)
    kept = depth_to_points(depth, 1.0, 1.0, 0.0, 0.0, 1.0, min_depth=1.0, max_depth=3.0)
    np.testing.assert_array_equal(kept[:, 2], [2.0, 3.0])
    # a zero stays invalid even with min_depth = 0 and in integer images
    ints = np.array([[0, 1, 0], [0, 0, 7]], dtype=np.int32)
    np.testing.assert_array_equal(depth_to_points(ints, 1.0, 1.0, 0.0, 0.0, 1.0)[:, 2], [1, 7])


def test_all_invalid_image_gives_no_points():
    assert depth_to_points(np.zeros((4, 5), np.uint16), 1.0, 1.0, 0.0, 0.0).shape == (0, 3)


def test_non_contiguous_and_read_only_images(rng):
    base = random_depth(rng, shape=(40, 60))
    view = base[::2, 1::3]
    assert not view.flags.c_contiguous
    frozen = np.ascontiguousarray(view)
    frozen.setflags(write=False)
    cam = dict(fx=300.0, fy=300.0, cx=10.0, cy=10.0)
    expected = points_reference(np.ascontiguousarray(view), depth_scale=1000.0, **cam)
    np.testing.assert_allclose(depth_to_points(view, **cam), expected, rtol=1e-14)
    np.testing.assert_allclose(depth_to_points(frozen, **cam), expected, rtol=1e-14)
    np.testing.assert_allclose(depth_to_points(view.T.T.tolist(), **cam), expected, rtol=1e-14)


@pytest.mark.parametrize(
    "depth, match",
    [
        (np.zeros((4, 5, 3)), r"shape \(4, 5, 3\), which looks like a colour image \(RGB\)"),
        (np.zeros((4, 5, 4)), r"looks like a colour image \(RGBA\)"),
        (np.zeros(5), r"one depth image of shape \(H, W\); got an array of shape \(5,\).*Reshape"),
        (np.zeros((2, 4, 5)), r"\(3-D\). Pass the frames one at a time"),
        (np.zeros((4, 5, 1)), r"Drop the channel axis"),
        (np.zeros((0, 5)), r"depth is empty"),
        (np.zeros((2, 2), dtype=bool), r"integer or floating-point depth values; got dtype bool"),
        (np.zeros((2, 2), dtype=complex), r"got dtype complex128"),
    ],
)
def test_bad_images_raise_clear_errors(depth, match):
    with pytest.raises(ValueError, match=match):
        depth_to_points(depth, 525.0, 525.0, 319.5, 239.5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(fx=-525.0), r"fx \(focal length in pixels\) must be positive, got -525.0"),
        (dict(fy=0), r"fy \(focal length in pixels\) must be positive"),
        (dict(cx=np.nan), r"cx \(principal point column\) must be finite"),
        (dict(depth_scale=-1), r"depth_scale \(stored depth units per metre.*must be positive"),
        (dict(fx="525"), r"fx \(focal length in pixels\) must be a real number"),
        (dict(min_depth=-0.1), r"min_depth \(metres\) must be >= 0"),
        (dict(max_depth=0.0), r"max_depth \(metres\) must be positive"),
        (dict(min_depth=2.0, max_depth=1.0), r"max_depth=1.0 must be greater than min_depth=2.0"),
        (dict(pose=np.eye(3)), r"pose must be a 4x4 camera-to-world matrix.*shape \(3, 3\)"),
        (dict(pose=np.full((4, 4), np.nan)), r"pose must hold finite values"),
        (dict(pose=np.ones((4, 4))), r"last row \[0, 0, 0, 1\]"),
    ],
)
def test_bad_parameters_raise_clear_errors(kwargs, match):
    params = dict(fx=525.0, fy=525.0, cx=319.5, cy=239.5) | kwargs
    with pytest.raises(ValueError, match=match):
        depth_to_points(np.ones((3, 3)), **params)


# ---------------------------------------------------------------- voxel_filter


@pytest.mark.parametrize("size", [0.05, 0.1, 0.37, 2.0])
def test_voxel_filter_matches_the_numpy_reference(rng, size):
    points = rng.normal(scale=[2.0, 1.0, 3.0], size=(5000, 3)) + [0.0, -1.0, 4.0]
    out = voxel_filter(points, size)
    expected = voxel_reference(points, size)
    assert out.shape == expected.shape and out.dtype == np.float64
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)  # same rows, same order


def test_voxel_filter_output_is_sorted_by_cell_index(rng):
    points = rng.uniform(-3, 3, size=(2000, 3))
    cells = np.floor(voxel_filter(points, 0.5) / 0.5)
    assert np.array_equal(np.lexsort(cells.T[::-1]), np.arange(len(cells)))
    assert len(np.unique(cells, axis=0)) == len(cells)


def test_voxel_filter_points_on_cell_faces_use_floor_of_the_division(rng):
    # p = k * size: floor(p / size) decides, which a multiply by 1 / size can get wrong
    size = 0.1
    k = rng.integers(-50, 50, size=(3000, 3))
    points = k * size
    points[::2] += rng.choice([-1e-17, 0.0, 1e-17], size=points[::2].shape)
    expected = voxel_reference(points, size)
    np.testing.assert_allclose(voxel_filter(points, size), expected, atol=1e-12)
    faces = np.nextafter(points, np.inf)
    np.testing.assert_allclose(voxel_filter(faces, size), voxel_reference(faces, size), atol=1e-12)


@pytest.mark.parametrize("offset, size", [(1e6, 0.1), (1e6, 1e-3), (-3e7, 1.0), (0.0, 1e-9)])
def test_voxel_filter_huge_coordinates_and_tiny_sizes(rng, offset, size):
    points = offset + rng.normal(scale=1e3 * size, size=(3000, 3))
    points[:1000] = points[1000:2000] + rng.normal(scale=size / 10, size=(1000, 3))
    expected = voxel_reference(points, size)
    out = voxel_filter(points, size)
    assert out.shape == expected.shape
    np.testing.assert_allclose(out, expected, rtol=1e-15, atol=0)


def test_voxel_filter_with_many_voxels_grows_its_table(rng):
    points = rng.uniform(0, 100, size=(60000, 3))  # about 60000 distinct voxels
    np.testing.assert_allclose(voxel_filter(points, 1.0), voxel_reference(points, 1.0), atol=1e-12)


def test_voxel_filter_edge_cases(rng):
    assert voxel_filter(np.empty((0, 3))).shape == (0, 3)
    np.testing.assert_array_equal(voxel_filter([[1.0, 2.0, 3.0]], 10.0), [[1.0, 2.0, 3.0]])
    ints = rng.integers(-10, 10, size=(100, 3))
    np.testing.assert_allclose(voxel_filter(ints, 3), voxel_reference(ints.astype(float), 3))
    points = rng.normal(size=(300, 6))[:, ::2]  # not contiguous
    points.setflags(write=False)
    np.testing.assert_allclose(voxel_filter(points, 0.5), voxel_reference(points, 0.5), atol=1e-14)


@pytest.mark.parametrize(
    "points, size, match",
    [
        (np.zeros((4, 2)), 0.1, r"points must have 3 columns \(x, y, z\); got shape \(4, 2\)"),
        (np.zeros(3), 0.1, r"points must be a 2-D array"),
        (np.array([[0.0, np.nan, 0.0]]), 0.1, r"points must be finite"),
        (np.array([[0.0, np.inf, 0.0]]), 0.1, r"points must be finite"),
        (np.zeros((4, 3)), 0.0, r"voxel_size must be positive, got 0.0"),
        (np.zeros((4, 3)), -1, r"voxel_size must be positive"),
        (np.zeros((4, 3)), np.nan, r"voxel_size must be finite"),
        (np.zeros((4, 3)), None, r"voxel_size must be a real number"),
    ],
)
def test_voxel_filter_errors(points, size, match):
    with pytest.raises(ValueError, match=match):
        voxel_filter(points, size)


# ---------------------------------------------------------------- euclidean_segments


def clustered(rng, n_features, n=600):
    centres = rng.uniform(-10, 10, size=(12, n_features))
    X = centres[rng.integers(0, 12, size=n)] + rng.normal(scale=0.4, size=(n, n_features))
    return np.concatenate([X, rng.uniform(-12, 12, size=(n // 10, n_features))])


@pytest.mark.parametrize("distance", [0.2, 0.5, 1.3])
def test_segments_3d_match_brute_force(rng, distance):
    X = clustered(rng, 3)
    labels = euclidean_segments(X, distance)
    assert labels.dtype == np.int64 and labels.shape == (X.shape[0],)
    np.testing.assert_array_equal(labels, segments_reference(X, distance))


@pytest.mark.parametrize("n_features", [1, 2, 5, 10])
def test_segments_in_other_dimensions_match_brute_force(rng, n_features):
    X = clustered(rng, n_features, n=400)
    for distance in (0.3, 1.0):
        expected = segments_reference(X, distance)
        np.testing.assert_array_equal(euclidean_segments(X, distance), expected)


def test_segments_of_a_dense_cloud_match_brute_force(rng):
    X = rng.uniform(0, 1, size=(3000, 3)) * [3.0, 3.0, 0.05]  # thin slab, many points per cell
    X[1500:, 2] += 0.31  # a second slab just beyond the distance
    np.testing.assert_array_equal(euclidean_segments(X, 0.3), segments_reference(X, 0.3))


def test_segments_use_a_strict_less_than():
    X = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [5.0, 0.0, 0.0]])
    np.testing.assert_array_equal(euclidean_segments(X, 0.5), [0, 1, 2])
    np.testing.assert_array_equal(euclidean_segments(X, np.nextafter(0.5, 1)), [0, 0, 1])
    np.testing.assert_array_equal(euclidean_segments(X[:, :2], 0.5), [0, 1, 2])
    X5 = np.zeros((2, 5))
    X5[1, 4] = 0.5
    np.testing.assert_array_equal(euclidean_segments(X5, 0.5), [0, 1])
    np.testing.assert_array_equal(euclidean_segments(X5, 0.50001), [0, 0])


def test_segments_are_numbered_by_their_lowest_point_index(rng):
    X = np.array([[9.0, 0, 0], [0.0, 0, 0], [9.1, 0, 0], [4.0, 0, 0], [0.1, 0, 0]])
    np.testing.assert_array_equal(euclidean_segments(X, 0.3), [0, 1, 0, 2, 1])
    labels = euclidean_segments(clustered(rng, 3), 0.5)
    _, first = np.unique(labels, return_index=True)
    assert labels[0] == 0 and np.all(np.diff(first) > 0)


def test_segments_with_huge_coordinates_take_the_general_path(rng):
    X = 1e9 + clustered(rng, 3, n=300)  # |X| / distance beyond the grid kernel's range
    np.testing.assert_array_equal(euclidean_segments(X, 0.5), segments_reference(X, 0.5))


def test_segments_edge_cases(rng):
    assert euclidean_segments(np.empty((0, 3))).shape == (0,)
    np.testing.assert_array_equal(euclidean_segments([[1.0, 2.0, 3.0]]), [0])
    X = clustered(rng, 3, n=200)
    view = np.repeat(X, 2, axis=1)[:, ::2]
    view.setflags(write=False)
    np.testing.assert_array_equal(euclidean_segments(view, 0.5), segments_reference(X, 0.5))
    np.testing.assert_array_equal(euclidean_segments(np.zeros((4, 3))), [0, 0, 0, 0])


@pytest.mark.parametrize(
    "X, distance, match",
    [
        (np.array([[0.0, np.nan]]), 0.3, r"X must be finite"),
        (np.zeros(4), 0.3, r"X must be a 2-D array"),
        (np.zeros((4, 0)), 0.3, r"X must have at least one feature"),
        (np.zeros((4, 3)), 0.0, r"distance must be positive, got 0.0"),
        (np.zeros((4, 3)), np.inf, r"distance must be finite"),
        (np.array([["a", "b"]]), 0.3, r"X must be numeric"),
    ],
)
def test_segments_errors(X, distance, match):
    with pytest.raises(ValueError, match=match):
        euclidean_segments(X, distance)


# ---------------------------------------------------------------- fused path and transformer


@pytest.mark.parametrize("with_pose", [False, True])
@pytest.mark.parametrize("size", [0.03, 0.1, 0.5])
def test_fused_path_equals_the_two_step_path(rng, with_pose, size):
    depth = random_depth(rng, shape=(120, 160))
    pose = random_pose(rng) if with_pose else None
    cam = dict(fx=200.0, fy=210.0, cx=80.0, cy=60.0, depth_scale=1000.0)
    two_step = voxel_filter(depth_to_points(depth, **cam, pose=pose), size)
    fused = DepthMapTransformer(**cam, voxel_size=size, pose=pose).fit_transform(depth)
    np.testing.assert_array_equal(fused, two_step)  # same voxels, order and sums
    reference = voxel_reference(depth_to_points(depth, **cam, pose=pose), size)
    np.testing.assert_allclose(fused, reference)


def test_fused_path_with_depth_limits_and_huge_translation(rng):
    depth = random_depth(rng, shape=(60, 80))
    pose = np.eye(4)
    pose[:3, 3] = [2e6, -1e6, 5e5]  # beyond +-2**20 voxels: the sort fallback
    cam = dict(fx=100.0, fy=100.0, cx=40.0, cy=30.0, min_depth=1.0, max_depth=4.0)
    for p, size in ((None, 0.1), (pose, 0.1), (pose, 1e-3)):
        points = depth_to_points(depth, **cam, pose=p)
        fused = DepthMapTransformer(**cam, voxel_size=size, pose=p).fit_transform(depth)
        np.testing.assert_allclose(fused, voxel_filter(points, size), rtol=1e-15)
        np.testing.assert_allclose(fused, voxel_reference(points, size), rtol=1e-15)


@pytest.mark.parametrize("dtype", [np.uint16, np.int32, np.float32, np.float64])
def test_transformer_accepts_the_dtype_the_image_was_read_with(rng, dtype):
    depth = rng.integers(0, 30000, size=(48, 64)).astype(dtype)
    depth[:5] = 0
    tr = DepthMapTransformer(60.0, 60.0, 32.0, 24.0, 5000.0)
    out = tr.fit(depth).transform(depth)
    expected = voxel_reference(points_reference(depth, 60.0, 60.0, 32.0, 24.0, 5000.0), 0.1)
    np.testing.assert_allclose(out, expected, atol=1e-12)
    assert tr.image_shape_ == (48, 64) and tr.n_features_in_ == 64


def test_transformer_metres_image_read_only_and_non_contiguous(rng):
    metres = random_depth(rng, shape=(50, 70), scale=1.0)
    metres[0, 0] = np.nan
    tr = DepthMapTransformer(70.0, 70.0, 35.0, 25.0, depth_scale=1.0).fit(metres)
    expected = tr.transform(metres.copy())
    frozen = metres.copy()
    frozen.setflags(write=False)
    np.testing.assert_array_equal(tr.transform(frozen), expected)
    fortran = np.asfortranarray(metres)
    np.testing.assert_array_equal(tr.transform(fortran), expected)
    assert not frozen.flags.writeable  # input untouched


def test_transformer_unfiltered_and_from_intrinsics(rng):
    depth = random_depth(rng, shape=(30, 40), scale=5000.0).astype(np.uint16)
    tr = DepthMapTransformer.from_intrinsics(Intrinsics.preset("tum_fr1"), voxel_size=None)
    np.testing.assert_array_equal(tr.fit_transform(depth), depth_to_points(depth, **TUM))
    by_name = DepthMapTransformer.from_intrinsics("tum_fr1", max_depth=3.0)
    assert (by_name.fx, by_name.depth_scale, by_name.max_depth) == (517.3, 5000.0, 3.0)
    with pytest.raises(TypeError, match=r"intrinsics must be an Intrinsics or a preset name"):
        DepthMapTransformer.from_intrinsics((517.3, 516.5, 318.6, 255.3))
    with pytest.raises(ValueError, match=r"Unknown camera preset"):
        DepthMapTransformer.from_intrinsics("nope")


def test_transformer_empty_image_at_transform_gives_zero_points(rng):
    depth = random_depth(rng, shape=(20, 30))
    tr = DepthMapTransformer(30.0, 30.0, 15.0, 10.0).fit(depth)
    out = tr.transform(np.zeros((20, 30)))
    assert out.shape == (0, 3) and out.dtype == np.float64
    assert tr.transform(np.zeros((5, 30), np.uint16)).shape == (0, 3)  # another height is fine


def test_transformer_errors(rng):
    depth = random_depth(rng, shape=(20, 30))
    cam = (30.0, 30.0, 15.0, 10.0)
    with pytest.raises(ValueError, match=r"no valid pixel.*Check depth_scale"):
        DepthMapTransformer(*cam).fit(np.zeros((20, 30)))
    with pytest.raises(ValueError, match=r"no valid pixel"):
        DepthMapTransformer(*cam, max_depth=0.1).fit(depth)
    with pytest.raises(ValueError, match=r"looks like a colour image \(RGB\)"):
        DepthMapTransformer(*cam).fit(np.zeros((20, 30, 3), np.uint8))
    with pytest.raises(ValueError, match=r"Pass the frames one at a time"):
        DepthMapTransformer(*cam).fit(np.stack([depth, depth]))
    with pytest.raises(InvalidParameterError, match=r"'fx' parameter of DepthMapTransformer"):
        DepthMapTransformer(-30.0, 30.0, 15.0, 10.0).fit(depth)
    with pytest.raises(InvalidParameterError, match=r"'depth_scale' parameter.*\(0.0, inf\)"):
        DepthMapTransformer(*cam, depth_scale=-1).fit(depth)
    with pytest.raises(InvalidParameterError, match=r"'fx' parameter.*Got inf instead"):
        DepthMapTransformer(np.inf, 30.0, 15.0, 10.0).fit(depth)
    with pytest.raises(InvalidParameterError, match=r"'cy' parameter.*Got nan instead"):
        DepthMapTransformer(30.0, 30.0, 15.0, np.nan).fit(depth)
    with pytest.raises(ValueError, match=r"max_depth=1.0 must be greater than min_depth=2.0"):
        DepthMapTransformer(*cam, min_depth=2.0, max_depth=1.0).fit(depth)
    with pytest.raises(ValueError, match=r"pose must be a 4x4"):
        DepthMapTransformer(*cam, pose=np.eye(3)).fit(depth)
    tr = DepthMapTransformer(*cam).fit(depth)
    with pytest.raises(ValueError, match=r"X has 31 features, but DepthMapTransformer is expect"):
        tr.transform(np.ones((20, 31)))
    with pytest.raises(ValueError, match=r"looks like a colour image"):
        tr.transform(np.zeros((20, 30, 4)))


def test_transformer_takes_its_parameters_at_fit_and_clones(rng):
    depth = random_depth(rng, shape=(40, 50))
    tr = DepthMapTransformer(50.0, 50.0, 25.0, 20.0, voxel_size=0.2).fit(depth)
    before = tr.transform(depth)
    tr.set_params(voxel_size=0.5)  # not refitted: the fitted parameters stay in use
    np.testing.assert_array_equal(tr.transform(depth), before)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(tr)).transform(depth), before)
    assert clone(tr).get_params()["voxel_size"] == 0.5
    np.testing.assert_array_equal(tr.get_feature_names_out(), ["x", "y", "z"])


def occupied_cells(points, size):
    """Number of distinct cells floor(p / size), by np.unique of mixed-radix integer keys."""
    cells = np.floor(points / size).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    return np.unique((cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]).size


@needs_tum
def test_real_frames_fused_equals_two_step_and_counts_match_numpy(tum_depths):
    tr = DepthMapTransformer(**TUM).fit(tum_depths[0])
    ours, reference = [], []
    for k, depth in enumerate(tum_depths):
        points = depth_to_points(depth, **TUM)
        assert points.shape[0] == np.count_nonzero(depth)
        two_step = voxel_filter(points, 0.1)
        np.testing.assert_array_equal(tr.transform(depth), two_step)
        if k % 10 == 0:  # the full reference is slow: a few frames
            np.testing.assert_allclose(two_step, voxel_reference(points, 0.1), atol=1e-12)
        ours.append(len(two_step))
        reference.append(occupied_cells(points, 0.1))
    ours, reference = np.array(ours), np.array(reference)
    assert np.all(np.abs(ours - reference) <= 0.01 * reference)
    assert 300 < ours.mean() < 3000


@needs_tum
def test_real_frame_back_projection_and_segments(tum_depths):
    depth = tum_depths[0]
    v, u = np.nonzero(depth)
    z = depth[v, u] / 5000.0
    expected = np.stack([(u - 318.6) * z / 517.3, (v - 255.3) * z / 516.5, z], axis=1)
    points = depth_to_points(depth, **TUM)
    np.testing.assert_allclose(points, expected, rtol=1e-13)
    filtered = voxel_filter(points, 0.1)
    expected = segments_reference(filtered, 0.3)
    np.testing.assert_array_equal(euclidean_segments(filtered, 0.3), expected)


@parametrize_with_checks(
    [DepthMapTransformer(525.0, 525.0, 319.5, 239.5)],
    expected_failed_checks=lambda est: {
        "check_transformer_general": "one output row per occupied voxel, not per image row",
        "check_transformer_data_not_an_array": "runs check_transformer_general",
        "check_methods_subset_invariance": "a subset of image rows is another point cloud",
        "check_methods_sample_order_invariance": "permuting image rows moves the pixels",
    },
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


# ------------------------------------------------------------------- pixel_stride
@pytest.mark.parametrize("stride", [2, 3, 7])
@pytest.mark.parametrize("with_pose", [False, True])
@pytest.mark.parametrize("dtype", [np.uint16, np.float64])
def test_pixel_stride_reads_every_s_th_pixel_exactly(rng, stride, with_pose, dtype):
    depth = rng.integers(0, 20000, size=(61, 83)).astype(dtype)
    depth[rng.random(depth.shape) < 0.2] = 0
    pose = random_pose(rng) if with_pose else None
    cam = dict(fx=80.0, fy=82.0, cx=40.5, cy=30.2, depth_scale=5000.0)
    # reference: the pixels read, left in their place in the full image
    read = np.zeros_like(depth)
    read[::stride, ::stride] = depth[::stride, ::stride]
    points = depth_to_points(read, **cam, pose=pose)
    tr = DepthMapTransformer(**cam, pose=pose, pixel_stride=stride).fit(depth)
    np.testing.assert_array_equal(tr.transform(depth), voxel_filter(points, 0.1))
    raw = DepthMapTransformer(**cam, pose=pose, pixel_stride=stride, voxel_size=None)
    np.testing.assert_array_equal(raw.fit_transform(depth), points)
    assert tr.image_shape_ == depth.shape  # the image as given, not the pixels read


def test_pixel_stride_beyond_the_image_reads_the_first_pixel():
    depth = np.zeros((5, 4), dtype=np.uint16)
    depth[0, 0], depth[0, 1], depth[1, 0] = 1000, 2000, 3000
    cam = dict(fx=10.0, fy=10.0, cx=2.0, cy=2.0)
    for stride in (5, 2**70):
        got = DepthMapTransformer(**cam, pixel_stride=stride, voxel_size=None).fit_transform(depth)
        np.testing.assert_array_equal(got, [[-0.2, -0.2, 1.0]])
    depth[0, 0] = 0
    with pytest.raises(ValueError, match="no valid pixel"):
        DepthMapTransformer(**cam, pixel_stride=5).fit(depth)


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", None])
def test_pixel_stride_must_be_a_positive_integer(bad):
    depth = np.full((4, 4), 1000, dtype=np.uint16)
    with pytest.raises(InvalidParameterError, match="pixel_stride"):
        DepthMapTransformer(10.0, 10.0, 2.0, 2.0, pixel_stride=bad).fit(depth)


@pytest.mark.parametrize("size", [1e-12, 1e-15])
def test_transform_beyond_the_packed_voxel_key_matches_the_reference(rng, size):
    """Voxel indices too large for the one-pass kernel's packed key take the sorted
    path (from Python): the same voxels as the plain numpy reference."""
    depth = rng.integers(500, 5000, size=(24, 32)).astype(np.uint16)
    cam = dict(fx=30.0, fy=30.0, cx=16.0, cy=12.0, depth_scale=1000.0)
    out = DepthMapTransformer(**cam, voxel_size=size).fit_transform(depth)
    # the pixels' points as the kernels compute them (checked against the pinhole
    # formula above): at 1e-12 m a last-bit difference moves a point to another voxel
    points = DepthMapTransformer(**cam, voxel_size=None).fit_transform(depth)
    np.testing.assert_allclose(points, points_reference(depth, **cam), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(out, voxel_reference(points, size), rtol=1e-15, atol=0)
