"""Free-space Gaussians of depth frames against Monte Carlo and brute-force references."""

import numpy as np
import pytest

from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.maps.free_space import free_space_gaussians, slab_edges

# pixel (0, 0) sees along d = ((0 - cx) / fx, (0 - cy) / fy, 1) = (0.5, -1/6, 1)
ONE_RAY = Intrinsics(fx=2.0, fy=3.0, cx=-1.0, cy=0.5, depth_scale=1.0)
D = np.array([0.5, -1.0 / 6.0, 1.0])


def _mc_moments(points):
    return points.mean(axis=0), np.cov(points.T, bias=True)


def test_one_ray_segment_length_weighting_matches_uniform_points_on_it(rng):
    # one pixel at depth 3 m, slabs [0, 1) and [1, 10): segments z in [0, 1] and [1, 3]
    masses, means, covs = free_space_gaussians(
        [[3.0]], ONE_RAY, stride=1, slabs=[0.0, 1.0, 10.0], tolerance=None,
        weighting="length", margin=0.0, weight=1.0, near_surface=None,
    )  # fmt: skip
    assert masses.shape == (2,)
    for k, (z0, z1) in enumerate([(0.0, 1.0), (1.0, 3.0)]):
        assert masses[k] == pytest.approx(np.linalg.norm(D) * (z1 - z0), rel=1e-12)
        points = rng.uniform(z0, z1, 400_000)[:, None] * D  # uniform points on the segment
        mean, cov = _mc_moments(points)
        np.testing.assert_allclose(means[k], mean, atol=3e-3 * (z1 - z0))
        # a line: the covariance is rank one, floored at (1 mm)^2 across
        np.testing.assert_allclose(covs[k], cov, atol=1e-5 + 3e-3 * (z1 - z0) ** 2)


def test_one_pixel_frustum_volume_weighting_matches_uniform_points_in_it(rng):
    stride, z0, z1 = 3, 1.0, 2.5
    masses, means, covs = free_space_gaussians(
        [[z1]], ONE_RAY, stride=stride, slabs=[0.0, z0, 10.0], tolerance=None,
        voxel_size=1.0, margin=0.0, weight=1.0, near_surface=None,
    )  # fmt: skip
    fx, fy, cx, cy = ONE_RAY.fx, ONE_RAY.fy, ONE_RAY.cx, ONE_RAY.cy
    # the frustum of pixel (0, 0) standing for a stride x stride block, z in [z0, z1]:
    # uniform in volume, so z has density z^2 and (u, v) is uniform in the block
    n = 400_000
    z = (z0**3 + rng.uniform(size=n) * (z1**3 - z0**3)) ** (1 / 3)
    u = stride * (rng.uniform(size=n) - 0.5)
    v = stride * (rng.uniform(size=n) - 0.5)
    points = np.c_[z * (u - cx) / fx, z * (v - cy) / fy, z]
    mean, cov = _mc_moments(points)
    volume = stride**2 / (fx * fy) * (z1**3 - z0**3) / 3
    assert masses[1] == pytest.approx(volume, rel=1e-12)
    np.testing.assert_allclose(means[1], mean, atol=3e-3)
    np.testing.assert_allclose(covs[1], cov, atol=1e-2 * np.abs(cov).max())  # MC: ~0.2 %


def _brute_force_free_voxels(z, cam, size, deepest):
    """Centres of the voxels (camera frame) whose centre projects onto a return beyond it."""
    h, w = z.shape
    g = np.arange(-deepest, deepest, size) + size / 2
    X, Y, Z = np.meshgrid(g, g, np.arange(size / 2, deepest, size), indexing="ij")
    P = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    u = np.floor(cam.fx * P[:, 0] / P[:, 2] + cam.cx + 0.5).astype(int)
    v = np.floor(cam.fy * P[:, 1] / P[:, 2] + cam.cy + 0.5).astype(int)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    P, u, v = P[inside], u[inside], v[inside]
    return P[P[:, 2] < z[v, u]]


@pytest.mark.parametrize("near_surface", [None, 0.25])
@pytest.mark.parametrize("stride, rel", [(1, 0.02), (3, 0.05)])
def test_synthetic_frame_matches_brute_force_free_voxels(stride, rel, near_surface):
    # a wall at 2.5 m with a box at 1.2 m in front of it and a hole with no return
    cam = Intrinsics(fx=60.0, fy=60.0, cx=39.5, cy=29.5, depth_scale=1.0)
    z = np.full((60, 80), 2.5)
    z[20:40, 30:55] = 1.2
    z[5:15, 5:20] = 0.0  # no return: carves nothing
    size = 0.02
    free = _brute_force_free_voxels(z, cam, size, 2.6)
    masses, means, covs = free_space_gaussians(
        z, cam, stride=stride, tile=20, voxel_size=size, margin=0.0, weight=1.0,
        near_surface=near_surface, near_tile=40,
    )  # fmt: skip
    total = masses.sum()
    mean = masses @ means / total
    scatter = np.einsum("k,kij->ij", masses, covs + means[:, :, None] * means[:, None, :])
    cov = scatter / total - np.outer(mean, mean)
    # volume (in voxels), mean and covariance of the union of the free Gaussians
    assert total == pytest.approx(len(free), rel=rel)
    ref_mean, ref_cov = _mc_moments(free)
    np.testing.assert_allclose(mean, ref_mean, atol=0.5 * rel)
    np.testing.assert_allclose(cov, ref_cov, atol=0.5 * rel * np.abs(ref_cov).max())
    assert len(masses) < 40  # fused: far fewer than the 12 tiles x 4 slabs


def test_near_surface_layer_is_the_last_part_of_each_ray(rng):
    # one pixel at 3 m, margin 0.1, layer 0.5: slab [0, 1) carries z in [0, 1], slab
    # [1, 10) z in [1, 2.4], the layer z in [2.4, 2.9] (uniform points on each segment)
    margin, near = 0.1, 0.5
    masses, means, covs = free_space_gaussians(
        [[3.0]], ONE_RAY, stride=1, slabs=[0.0, 1.0, 10.0], tolerance=None,
        weighting="length", margin=margin, weight=1.0, near_surface=near,
    )  # fmt: skip
    segments = [(0.0, 1.0), (1.0, 3.0 - margin - near), (3.0 - margin - near, 3.0 - margin)]
    assert masses.shape == (3,)
    for k, (z0, z1) in enumerate(segments):
        assert masses[k] == pytest.approx(np.linalg.norm(D) * (z1 - z0), rel=1e-12)
        mean, cov = _mc_moments(rng.uniform(z0, z1, 400_000)[:, None] * D)
        np.testing.assert_allclose(means[k], mean, atol=3e-3 * (z1 - z0))
        np.testing.assert_allclose(covs[k], cov, atol=1e-5 + 3e-3 * (z1 - z0) ** 2)
    # a ray shorter than the layer is all layer; no return carves no layer
    masses, means, _ = free_space_gaussians(
        [[0.4]], ONE_RAY, stride=1, weighting="length", margin=margin, weight=1.0,
        near_surface=near, no_return_depth=1.0,
    )  # fmt: skip
    assert masses.shape == (1,) and masses[0] == pytest.approx(0.3 * np.linalg.norm(D))
    masses, _, _ = free_space_gaussians(
        [[0.0]], ONE_RAY, stride=1, slabs=[0.0, 10.0], near_surface=near, no_return_depth=1.0
    )
    assert masses.shape == (1,)  # the slab only


def test_no_return_carves_only_up_to_the_given_depth():
    cam = Intrinsics(fx=60.0, fy=60.0, cx=39.5, cy=29.5, depth_scale=1.0)
    empty = np.zeros((60, 80))
    masses, _, _ = free_space_gaussians(empty, cam)
    assert masses.shape == (0,)
    masses, means, covs = free_space_gaussians(
        empty, cam, no_return_depth=1.0, voxel_size=1.0, weight=1.0
    )
    frustum = (80 / 60) * (60 / 60) / 3  # pyramid of depth 1: base area x height / 3
    assert masses.sum() == pytest.approx(frustum, rel=0.02)
    assert np.all(means[:, 2] < 1.0)
    beyond = np.full((60, 80), 5.0)
    masses2, _, _ = free_space_gaussians(
        beyond, cam, max_depth=4.0, no_return_depth=1.0, weight=1.0
    )
    assert masses2.sum() == pytest.approx(masses.sum() * 1e3, rel=1e-9)  # voxel 0.1 m


def test_slab_edges_grow_with_depth():
    edges = slab_edges(20.0, start=0.5, longest=2.0, slope=0.5)
    np.testing.assert_allclose(np.diff(edges)[:3], 0.5)
    assert np.diff(edges).max() == 2.0 and edges[-1] >= 20.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"depth": np.zeros((2, 2, 3))}, "colour image"),
        ({"stride": 0}, "stride must be an integer >= 1"),
        ({"margin": -1.0}, "margin"),
        ({"near_surface": -0.1}, "near_surface"),
        ({"near_tile": 0}, "near_tile must be an integer >= 1"),
        ({"no_return_depth": np.nan}, "no_return_depth"),
        ({"weighting": "area"}, "weighting must be one of"),
        ({"slabs": [0.5, 1.0]}, "slabs must be a 1-D array of increasing depths starting at 0"),
        ({"pose": np.ones((4, 4))}, "pose"),
    ],
)
def test_bad_input_is_refused_clearly(kwargs, match):
    args = {"depth": np.ones((4, 4)), **kwargs}
    depth = args.pop("depth")
    with pytest.raises(ValueError, match=match):
        free_space_gaussians(depth, ONE_RAY, **args)


def test_intrinsics_must_be_a_camera():
    with pytest.raises(TypeError, match="intrinsics must be an Intrinsics or a preset name"):
        free_space_gaussians(np.ones((4, 4)), 5.0)
