"""Depth images rendered from mixtures."""

import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._kernels.render import ellipsoid_boxes as _boxes
from sklearn_ihgmm._kernels.render import render_components as _render
from sklearn_ihgmm._mixture import fitted_from_params, transform_params
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.depth import DepthMapTransformer
from sklearn_ihgmm.render import render_depth

from .conftest import shared_data_dir

DATA = shared_data_dir()
CAM = dict(fx=40.0, fy=40.0, cx=16.0, cy=12.0, width=33, height=25)


def one_gaussian(mean, cov):
    return fitted_from_params(IHGaussianMixture, [1.0], [mean], [cov])


def random_model(rng, k=8, z=(1.0, 3.0), scale=(0.05, 0.4)):
    means = np.c_[rng.uniform(-0.8, 0.8, (k, 2)), rng.uniform(*z, k)]
    covs = []
    for _ in range(k):
        R = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
        covs.append(R @ np.diag(rng.uniform(*scale, 3) ** 2 * [1, 1, 0.05]) @ R.T)
    w = rng.uniform(0.5, 1, k)
    return fitted_from_params(IHGaussianMixture, w / w.sum(), means, covs)


def test_central_ray_of_one_gaussian_is_analytic(rng):
    R = Rotation.random(random_state=3).as_matrix()
    cov = R @ np.diag([0.04, 0.01, 0.0009]) @ R.T
    mu = np.array([0.0, 0.0, 2.5])
    gmm = one_gaussian(mu, cov)
    P = np.linalg.inv(cov)
    for n in (1.0, 2.0, 3.0):
        # along (0, 0, t): q(t) = P_zz (t - mu_z)^2
        entry = mu[2] - n / np.sqrt(P[2, 2])
        d = render_depth(gmm, **CAM, n_sigma=n, method="entry")
        assert d[12, 16] == pytest.approx(entry, rel=1e-12)
        for method in ("first", "mode"):
            d = render_depth(gmm, **CAM, n_sigma=n, method=method)
            assert d[12, 16] == pytest.approx(mu[2], rel=1e-12)


def test_off_axis_rays_match_dense_sampling(rng):
    gmm = random_model(rng, k=5)
    ts = np.linspace(0.01, 5, 100_001)
    for method in ("mode", "first", "entry"):
        depth = render_depth(gmm, **CAM, n_sigma=2.0, method=method)
        for v, u in [(3, 4), (12, 16), (20, 30), (8, 25), (18, 9)]:
            ray = np.array([(u - CAM["cx"]) / CAM["fx"], (v - CAM["cy"]) / CAM["fy"], 1.0])
            best_key, answer = np.inf, 0.0
            for k in range(gmm.n_components_):
                diff = ts[:, None] * ray - gmm.means_[k]
                q = np.einsum("ni,ij,nj->n", diff, gmm.precisions_[k], diff)
                if not np.any(q <= 4.0):
                    continue
                t_in, t_mode = ts[q <= 4.0][0], ts[np.argmin(q)]
                if method == "mode":
                    key = -(
                        np.log(gmm.weights_[k])
                        - 0.5 * np.linalg.slogdet(gmm.covariances_[k])[1]
                        - 0.5 * q.min()
                    )
                else:
                    key = t_in
                if key < best_key:
                    best_key, answer = key, (t_in if method == "entry" else t_mode)
            assert depth[v, u] == pytest.approx(answer, abs=1e-4), (method, v, u)


def test_bounding_boxes_lose_no_pixel(rng):
    """The pruned render equals the render with every component on every pixel."""
    for _ in range(5):
        gmm = random_model(rng, k=12, z=(-0.5, 3.0))  # some behind or around the camera
        means = np.ascontiguousarray(gmm.means_)
        covs = np.ascontiguousarray(gmm.covariances_)
        precs = np.ascontiguousarray(np.linalg.inv(covs))
        scores = np.log(gmm.weights_) - 0.5 * np.linalg.slogdet(covs)[1]
        args = (3.0, CAM["fx"], CAM["fy"], CAM["cx"], CAM["cy"], CAM["width"], CAM["height"])
        boxes = _boxes(means, covs, *args, 1e-3)
        full = np.tile([0, CAM["width"] - 1, 0, CAM["height"] - 1], (12, 1)).astype(np.int64)
        for code in (0, 1, 2):
            np.testing.assert_array_equal(
                _render(means, precs, scores, boxes, *args, 1e-3, np.inf, code),
                _render(means, precs, scores, full, *args, 1e-3, np.inf, code),
            )


def test_empty_pixels_are_zero_and_behind_camera_is_empty():
    gmm = one_gaussian([0.0, 0.0, 2.0], np.eye(3) * 0.01)
    d = render_depth(gmm, **CAM)
    assert d[0, 0] == 0.0 and d[12, 16] > 0
    behind = one_gaussian([0.0, 0.0, -2.0], np.eye(3) * 0.01)
    assert not render_depth(behind, **CAM).any()
    around = one_gaussian([0.0, 0.0, 0.0], np.eye(3))  # the camera is inside
    assert not render_depth(around, **CAM).any()


def test_pose_moves_the_camera(rng):
    gmm = random_model(rng)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("xyz", [5, -10, 20], degrees=True).as_matrix()
    pose[:3, 3] = [0.3, -0.2, 0.1]
    w, m, c = transform_params(gmm.weights_, gmm.means_, gmm.covariances_, pose)
    world = fitted_from_params(IHGaussianMixture, w, m, c)
    np.testing.assert_allclose(
        render_depth(world, **CAM, pose=pose), render_depth(gmm, **CAM), atol=1e-9
    )


def test_intrinsics_argument_and_errors(rng):
    gmm = random_model(rng)
    cam = Intrinsics(40.0, 40.0, 16.0, 12.0, 1000)
    np.testing.assert_array_equal(
        render_depth(gmm, intrinsics=cam, width=33, height=25), render_depth(gmm, **CAM)
    )
    assert render_depth(gmm, intrinsics="kinect").shape == (480, 640)
    with pytest.raises(ValueError, match="not both"):
        render_depth(gmm, 40.0, 40.0, 16.0, 12.0, intrinsics=cam)
    with pytest.raises(ValueError, match="Pass the camera"):
        render_depth(gmm, 40.0)
    with pytest.raises(ValueError, match="method must be one of"):
        render_depth(gmm, **CAM, method="max")
    with pytest.raises(ValueError, match="fx must be positive"):
        render_depth(gmm, -1.0, 40.0, 16.0, 12.0)
    with pytest.raises(ValueError, match="width must be a positive integer"):
        render_depth(gmm, 40.0, 40.0, 16.0, 12.0, width=0)
    with pytest.raises(ValueError, match="n_sigma must be positive"):
        render_depth(gmm, **CAM, n_sigma=0)
    with pytest.raises(ValueError, match="reflection"):
        render_depth(gmm, **CAM, pose=np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(TypeError, match="fitted Gaussian mixture"):
        render_depth(object(), **CAM)
    flat = fitted_from_params(IHGaussianMixture, [1.0], [[0.0, 0.0]], [np.eye(2)])
    with pytest.raises(ValueError, match="3-D model"):
        render_depth(flat, **CAM)


def test_synthetic_frames_render_with_bounded_error():
    from sklearn_ihgmm.datasets import make_depth_sequence

    data = make_depth_sequence(3, width=160, height=120, seed=1)
    cam = Intrinsics(data.fx, data.fy, data.cx, data.cy, data.depth_scale)
    for depth in data.depth:
        points = DepthMapTransformer.from_intrinsics(cam).fit_transform(depth)
        gmm = IHGaussianMixture().fit(points)
        rendered = render_depth(gmm, intrinsics=cam, width=160, height=120)
        z = depth / data.depth_scale
        both = (z > 0) & (rendered > 0)
        assert np.mean(np.abs(rendered[both] - z[both])) < 0.08
        assert np.mean(rendered[z > 0] == 0) < 0.05


def test_render_is_fast(rng):
    gmm = random_model(rng, k=50, scale=(0.05, 0.5))
    render_depth(gmm, intrinsics="kinect")  # compile (cached on disk)
    start = time.perf_counter()
    depth = render_depth(gmm, intrinsics="kinect")
    assert time.perf_counter() - start < 0.5
    assert depth.shape == (480, 640) and depth.dtype == np.float64 and depth.any()


@pytest.mark.skipif(
    DATA is None or not (DATA / "tum_fr1_xyz").is_dir(),
    reason="shared TUM frames not found (set IHGMM_DATA)",
)
def test_tum_frames_render_close_to_the_sensor():
    from sklearn_ihgmm.io import read_depth_png

    cam = Intrinsics.preset("tum_fr1")
    paths = sorted((DATA / "tum_fr1_xyz" / "depth").glob("*.png"))[::10]
    for path in paths:
        depth = read_depth_png(path)
        gmm = IHGaussianMixture().fit(DepthMapTransformer.from_intrinsics(cam).fit_transform(depth))
        rendered = render_depth(gmm, intrinsics=cam)
        z = depth / cam.depth_scale
        both = (z > 0) & (rendered > 0)
        assert np.mean(np.abs(rendered[both] - z[both])) < 0.06
        assert np.mean(rendered[z > 0] == 0) < 0.02


# ------------------------------------------------------------------ pictures
@pytest.fixture
def agg():
    mpl = pytest.importorskip("matplotlib")
    mpl.use("Agg")
    import matplotlib.pyplot as plt

    yield plt
    plt.close("all")


def wall_and_model():
    cam = Intrinsics(60.0, 60.0, 31.5, 23.5, depth_scale=1000)
    depth = np.full((48, 64), 2000, dtype=np.uint16)
    depth[:, 40:] = 3000
    depth[:5] = 0
    gmm = IHGaussianMixture().fit(DepthMapTransformer.from_intrinsics(cam).fit_transform(depth))
    return cam, depth, gmm


def test_plot_depth_and_model(agg):
    from sklearn_ihgmm.plotting import plot_depth_and_model, projected_ellipses

    cam, depth, gmm = wall_and_model()
    fig = plot_depth_and_model(depth, gmm, cam)
    assert len(fig.axes) == 3  # two panels and a colour bar
    ellipses = fig.axes[1].collections[0]
    assert len(ellipses.get_offsets()) == gmm.n_components_
    fig.canvas.draw()
    # one given Axes: overlay only
    fig2, ax = agg.subplots()
    assert plot_depth_and_model(depth, gmm, "kinect", ax=ax) is fig2
    # a world-frame model with its pose projects where the camera-frame one does
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 3.0]
    w, m, c = transform_params(gmm.weights_, gmm.means_, gmm.covariances_, pose)
    world = fitted_from_params(IHGaussianMixture, w, m, c)
    a = projected_ellipses(gmm, cam)
    b = projected_ellipses(world, cam, pose=pose)
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=1e-8)


def test_projected_ellipse_matches_projected_samples(rng):
    from sklearn_ihgmm.plotting import projected_ellipses

    cov = np.array([[0.002, 0.001, 0.0], [0.001, 0.003, 0.0005], [0.0, 0.0005, 0.001]])
    gmm = one_gaussian([0.3, -0.2, 2.0], cov)
    cam = Intrinsics(500.0, 500.0, 320.0, 240.0)
    (centre,), (w,), (h,), (angle,), _, _ = projected_ellipses(gmm, cam, n_sigma=1.0)
    S = rng.multivariate_normal(gmm.means_[0], cov, 100_000)
    uv = np.c_[500 * S[:, 0] / S[:, 2] + 320, 500 * S[:, 1] / S[:, 2] + 240]
    lam, V = np.linalg.eigh(np.cov(uv.T))
    np.testing.assert_allclose(centre, uv.mean(axis=0), atol=0.2)
    np.testing.assert_allclose([w / 2, h / 2], np.sqrt(lam[::-1]), rtol=0.02)
    major = np.degrees(np.arctan2(V[1, 1], V[0, 1]))
    assert (angle - major) % 180 == pytest.approx(0, abs=1.0) or (
        angle - major
    ) % 180 == pytest.approx(180, abs=1.0)


def test_plot_depth_comparison(agg):
    from sklearn_ihgmm.plotting import plot_depth_comparison

    cam, depth, gmm = wall_and_model()
    rendered = render_depth(gmm, intrinsics=cam, width=64, height=48)
    fig = plot_depth_comparison(depth, rendered, depth_scale=1000)
    titles = [a.get_title() for a in fig.axes[:3]]
    z = depth / 1000.0
    both = (z > 0) & (rendered > 0)
    assert titles[2] == (
        f"error: MAE {np.mean(np.abs(rendered - z)[both]):.3f} m, "
        f"RMSE {np.sqrt(np.mean((rendered - z)[both] ** 2)):.3f} m"
    )
    fig.canvas.draw()
    _, axes = agg.subplots(1, 3)
    plot_depth_comparison(depth, np.zeros((48, 64)), depth_scale=1000, ax=axes)
    with pytest.raises(ValueError, match="differ in shape"):
        plot_depth_comparison(depth, rendered[:10], depth_scale=1000)
    with pytest.raises(ValueError, match="three Axes"):
        plot_depth_comparison(depth, rendered, ax=axes[0])


def test_plotting_without_matplotlib_names_the_extra(monkeypatch):
    import sys

    from sklearn_ihgmm import plotting

    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r"pip install sklearn-ihgmm\[plot\]"):
        plotting._pyplot()
