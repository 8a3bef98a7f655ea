"""Re-fitting a fitted transformer or estimator (a Pipeline's, every frame) still validates."""

import numpy as np
import pytest
from sklearn.pipeline import make_pipeline

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.depth import depth_to_points, voxel_filter

CAMERA = dict(fx=525.0, fy=525.0, cx=31.5, cy=23.5, depth_scale=1000.0)


def wall(shape=(48, 64), value=2000):
    depth = np.full(shape, value, dtype=np.uint16)
    depth[:, :5] = 0
    return depth


def reference(depth, voxel_size=0.1, **camera):
    return voxel_filter(depth_to_points(depth, **{**CAMERA, **camera}), voxel_size)


def test_refit_takes_changed_parameters():
    t = DepthMapTransformer(**CAMERA).fit(wall())
    np.testing.assert_array_equal(t.transform(wall()), reference(wall()))
    t.set_params(voxel_size=0.05, depth_scale=500.0).fit(wall())
    np.testing.assert_array_equal(t.transform(wall()), reference(wall(), 0.05, depth_scale=500.0))


def test_refit_validates_changed_parameters_and_leaves_the_fit_usable():
    t = DepthMapTransformer(**CAMERA).fit(wall())
    t.fx = -1.0
    with pytest.raises(ValueError, match="'fx' parameter"):
        t.fit(wall())
    t.fx = CAMERA["fx"]
    t.max_depth = 0.5  # valid, but no pixel is then kept
    with pytest.raises(ValueError, match="no valid pixel"):
        t.fit(wall())


def test_refit_checks_every_image():
    t = DepthMapTransformer(**CAMERA).fit(wall())
    with pytest.raises(ValueError, match="no valid pixel"):
        t.fit(np.zeros((48, 64), np.uint16))
    with pytest.raises(ValueError, match="colour image"):
        t.fit(np.zeros((48, 64, 3), np.uint16))
    # another shape: the rays are checked again (huge for a tiny focal length)
    t.set_params(fx=1e-305, cx=0.0).fit(np.full((2, 1), 2000, np.uint16))  # its ray is 0
    with pytest.raises(ValueError, match="pixel rays too large"):
        t.fit(np.full((2, 2), 2000, np.uint16))


def test_refit_sets_the_fitted_attributes_of_the_image():
    t = DepthMapTransformer(**CAMERA).fit(wall())
    t.fit(wall((10, 32)))
    assert t.image_shape_ == (10, 32) and t.n_features_in_ == 32


def test_pipeline_refit_equals_fresh_fits():
    frames = [wall(value=v) for v in (1500, 2000, 2600)]
    pipe = make_pipeline(DepthMapTransformer(**CAMERA), IHGaussianMixture())
    for depth in frames:
        pipe.fit(depth)
        fresh = IHGaussianMixture().fit(reference(depth))
        np.testing.assert_array_equal(pipe[-1].means_, fresh.means_)
        np.testing.assert_array_equal(pipe[-1].covariances_, fresh.covariances_)
