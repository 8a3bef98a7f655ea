"""DepthMapTransformer.fit_transform (a Pipeline's call, every frame) against fit + transform."""

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklearn_ihgmm.depth import DepthMapTransformer, depth_to_points, voxel_filter

CAMERA = dict(fx=60.0, fy=60.0, cx=26.0, cy=18.0, depth_scale=1000.0)


def random_depth(rng, shape=(37, 53), dtype=np.uint16):
    depth = rng.uniform(300, 6000, size=shape)
    depth[rng.random(shape) < 0.2] = 0
    return depth.astype(dtype)


def pose(rng):
    p = np.eye(4)
    p[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    p[:3, 3] = rng.uniform(-5, 5, size=3)
    return p


@pytest.mark.parametrize(
    "params",
    [
        {},
        {"voxel_size": None},
        {"voxel_size": 0.05, "pixel_stride": 2},
        {"min_depth": 1.0, "max_depth": 4.0},
        {"pose": "random"},
    ],
)
@pytest.mark.parametrize("dtype", [np.uint16, np.float32])
def test_fit_transform_equals_the_numpy_reference_and_fit_then_transform(params, dtype):
    rng = np.random.default_rng(3)
    depth = random_depth(rng, dtype=dtype)
    params = {**params, "pose": pose(rng)} if params.get("pose") else params
    got = DepthMapTransformer(**CAMERA, **params).fit_transform(depth)
    np.testing.assert_array_equal(
        got, DepthMapTransformer(**CAMERA, **params).fit(depth).transform(depth)
    )
    # independent reference: numpy back-projection of the pixels read, then voxel means
    stride = params.get("pixel_stride", 1)
    read = np.zeros_like(depth)
    read[::stride, ::stride] = depth[::stride, ::stride]
    camera = {k: v for k, v in params.items() if k in ("min_depth", "max_depth", "pose")}
    points = depth_to_points(read, **CAMERA, **camera)
    size = params.get("voxel_size", 0.1)
    np.testing.assert_array_equal(got, points if size is None else voxel_filter(points, size))


def test_fit_transform_fits_as_fit_does():
    rng = np.random.default_rng(0)
    depth = random_depth(rng)
    a = DepthMapTransformer(**CAMERA)
    a.fit_transform(depth)
    b = DepthMapTransformer(**CAMERA).fit(depth)
    assert a.image_shape_ == b.image_shape_ == depth.shape
    assert a.n_features_in_ == b.n_features_in_ == depth.shape[1]
    other = random_depth(rng, shape=(20, 53))
    np.testing.assert_array_equal(a.transform(other), b.transform(other))


def test_fit_transform_refuses_an_image_without_valid_pixels_and_keeps_the_fit():
    rng = np.random.default_rng(1)
    depth = random_depth(rng)
    t = DepthMapTransformer(**CAMERA)
    with pytest.raises(ValueError, match=r"no valid pixel.*Check depth_scale"):
        t.fit_transform(np.zeros((37, 53), np.uint16))
    assert not hasattr(t, "image_shape_")
    first = t.fit_transform(depth)
    with pytest.raises(ValueError, match="no valid pixel"):
        t.fit_transform(np.zeros((10, 53), np.uint16))
    with pytest.raises(ValueError, match="no valid pixel"):  # the stride reads none
        DepthMapTransformer(**CAMERA, pixel_stride=2).fit_transform(
            np.pad(np.ones((1, 1), np.uint16), ((1, 0), (1, 0))) * 2000
        )
    for method in ("fit", "fit_transform"):  # another width, refused: nothing changes
        with pytest.raises(ValueError, match="no valid pixel"):
            getattr(t, method)(np.zeros((37, 40), np.uint16))
    assert t.image_shape_ == depth.shape and t.n_features_in_ == depth.shape[1]
    np.testing.assert_array_equal(t.transform(depth), first)
    t.set_params(fx=-1.0)
    with pytest.raises(ValueError, match="'fx' parameter"):
        t.fit_transform(depth)


def test_fit_transform_warns_once_per_camera_like_fit():
    depth = np.full((480, 640), 2000, np.uint16)
    t = DepthMapTransformer(525.0, 525.0, 1279.5, 959.5)  # intrinsics of a larger image
    for method in ("fit", "fit_transform"):
        with pytest.warns(UserWarning, match="principal point") as caught:
            getattr(DepthMapTransformer(**t.get_params()), method)(depth)
        assert caught[0].filename == __file__  # points at the caller
    with pytest.warns(UserWarning, match="principal point"):
        t.fit_transform(depth)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t.fit_transform(depth)  # the same camera and image shape: checked once


def test_fit_transform_honours_set_output():
    pd = pytest.importorskip("pandas")
    rng = np.random.default_rng(2)
    depth = random_depth(rng)
    out = DepthMapTransformer(**CAMERA).set_output(transform="pandas").fit_transform(depth)
    assert isinstance(out, pd.DataFrame) and list(out.columns) == ["x", "y", "z"]
    np.testing.assert_array_equal(
        out.to_numpy(), DepthMapTransformer(**CAMERA).fit_transform(depth)
    )
