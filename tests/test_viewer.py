"""The 3-D viewer without a browser: geometry, colours, the exported file, the server.

What viser receives is read back from its scene handles and checked against
independent references: ``numpy.linalg.eigh`` and the Mahalanobis distance for the
ellipsoids, the covariances themselves for the splats, matplotlib's viridis for the
colours by height. The pictures in a real browser are in ``test_viewer_browser.py``.
"""

import base64
import re
import socket
import sys
import threading
import time
from urllib.parse import urlparse

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import GaussianMixtureMap, IHGaussianMixture
from sklearn_ihgmm._mixture import fitted_from_params
from sklearn_ihgmm.viewer import colors_by, ellipsoid_axes, export_html, merge_to_budget, show

viser = pytest.importorskip("viser", reason='needs the viewer extra: pip install ".[viewer]"')


def random_covariances(rng, n):
    A = rng.normal(size=(n, 3, 3)) * rng.uniform(0.01, 0.5, size=(n, 1, 3))
    return A @ A.transpose(0, 2, 1) + 1e-4 * np.eye(3)


def mixture(means, covariances=None, weights=None):
    means = np.asarray(means, dtype=float)
    n = len(means)
    covariances = np.tile(0.01 * np.eye(3), (n, 1, 1)) if covariances is None else covariances
    weights = np.full(n, 1 / n) if weights is None else weights
    return fitted_from_params(IHGaussianMixture, weights, means, covariances)


class OccupancyStandIn:
    """A map with an occupancy method: occupied above ``y = 0``; records the heights asked."""

    def __init__(self, model):
        self.weights_, self.means_, self.covariances_ = (
            model.weights_,
            model.means_,
            model.covariances_,
        )
        self.heights = []

    def occupancy(self, X):
        self.heights.append(np.unique(X[:, 2]))
        return np.where(X[:, 1] > 0, 0.9, 0.1)


def embedded_payload(html):
    """The scene inside an exported page: viser's zstd-compressed recording, decompressed."""
    import zstandard

    data = base64.b64decode(re.search(r'__VISER_EMBED_DATA__="([^"]+)"', html).group(1))
    size = int.from_bytes(data[:8], "little")
    return zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=size)


# ---------------------------------------------------------------- geometry
def test_ellipsoid_axes_are_the_eigenvectors_scaled_by_n_sigma(rng):
    covs = random_covariances(rng, 20)
    R, s = ellipsoid_axes(covs, n_sigma=3.0)
    lam, _ = np.linalg.eigh(covs)
    np.testing.assert_allclose(np.sort(s, axis=1), 3.0 * np.sqrt(lam), rtol=1e-10)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)  # rotations
    np.testing.assert_allclose(
        R @ (s[:, :, None] ** 2 * R.transpose(0, 2, 1)), 9.0 * covs, atol=1e-12
    )


def test_drawn_ellipsoid_surface_is_at_n_sigma(rng):
    """The unit sphere, as viser places it per instance, lies at Mahalanobis distance n."""
    covs = random_covariances(rng, 6)
    means = rng.normal(size=(6, 3))
    with show(mixture(means, covs), style="ellipsoids", n_sigma=2.5) as viewer:
        node = viewer.server.scene.get_handle_by_name("/gaussians")
        R = Rotation.from_quat(np.roll(node.batched_wxyzs, -1, axis=1)).as_matrix()
        scales, positions, unit = node.batched_scales, node.batched_positions, node.vertices
    np.testing.assert_allclose(positions, means, rtol=1e-6)
    unit = unit / np.linalg.norm(unit, axis=1, keepdims=True)  # the icosphere's directions
    for k in range(6):
        surface = (R[k] @ (scales[k] * unit).T).T  # instance: rotate(scale(vertex))
        d2 = np.einsum("ij,jk,ik->i", surface, np.linalg.inv(covs[k]), surface)
        np.testing.assert_allclose(np.sqrt(d2), 2.5, rtol=1e-4)


def test_splats_carry_the_covariances(rng):
    """viser's splat buffer: float32 centres, float16 upper triangles of the covariances."""
    covs = random_covariances(rng, 5)
    means = rng.normal(size=(5, 3))
    with show(mixture(means, covs)) as viewer:
        buffer = viewer.server.scene.get_handle_by_name("/gaussians").buffer
    centres = buffer[:, :3].copy().view(np.float32)
    triu = buffer[:, 4:7].copy().view(np.float16).astype(float)
    np.testing.assert_allclose(centres, means, rtol=1e-6)
    iu = np.triu_indices(3)
    np.testing.assert_allclose(triu, covs[:, iu[0], iu[1]], rtol=2e-3, atol=1e-6)


def test_colours_by_height_follow_viridis_from_low_to_high(rng):
    matplotlib = pytest.importorskip("matplotlib")
    means = rng.uniform(-1, 1, size=(50, 3))
    got = colors_by("height", means, np.full(50, 0.02))
    t = (means[:, 2] - means[:, 2].min()) / np.ptp(means[:, 2])
    reference = matplotlib.colormaps["viridis"](t)[:, :3]
    np.testing.assert_allclose(got, reference, atol=0.03)


def test_colours_by_weight_component_and_map():
    means = np.zeros((3, 3))
    by_weight = colors_by("weight", means, np.array([0.01, 0.1, 1.0]))
    viridis = pytest.importorskip("matplotlib").colormaps["viridis"]
    np.testing.assert_allclose(by_weight, viridis([0.0, 0.5, 1.0])[:, :3], atol=0.01)  # log10
    assert len({tuple(c) for c in colors_by("component", np.zeros((10, 3)), None)}) == 10
    maps = colors_by("map", means, None, map_index=np.array([0, 0, 1]))
    assert (maps[0] == maps[1]).all() and not (maps[0] == maps[2]).all()


# ----------------------------------------------------------------- scene
def test_exported_page_holds_the_scene_and_fetches_nothing(tmp_path):
    means = np.array([[-1.0, 0.5, 0.25], [1.0, -0.5, 0.75]])
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, 0, 3] = [-1, 0, 1]
    path = export_html(mixture(means), tmp_path / "map.html", poses=poses)
    html = path.read_text()
    payload = embedded_payload(html)
    for centre in np.float32(means):
        assert centre.tobytes() in payload  # the splats' centres
    for name in ("/gaussians", "/cameras/path", "/cameras/frame0", "/cameras/frame2"):
        assert name.encode() in payload
    # every http(s) URL in the page is an XML namespace name, which is never fetched
    urls = set(re.findall(r"https?://[^\s\"'<>()\\]+", html))
    assert urls <= {"http://www.w3.org/2000/svg", "http://www.w3.org/1999/xlink"}, urls
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically: no temporary left


def test_export_refuses_a_folder_and_leaves_nothing(tmp_path):
    from sklearn_ihgmm._atomic import WriteError

    with pytest.raises(WriteError, match="must be a file name"):
        export_html(mixture([[0, 0, 0]]), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_show_leaves_no_thread_or_port_after_stop():
    before = set(threading.enumerate())
    viewer = show(mixture([[0, 0, 0], [1, 0, 0]]), port=0)
    url = urlparse(viewer.url)
    assert url.hostname == "127.0.0.1" and url.port > 0  # localhost, a port the system chose
    with socket.create_connection((url.hostname, url.port), timeout=5):
        pass
    viewer.stop()
    with pytest.raises(OSError):
        socket.create_connection((url.hostname, url.port), timeout=5).close()
    deadline = time.monotonic() + 5
    while set(threading.enumerate()) - before and time.monotonic() < deadline:
        time.sleep(0.05)
    assert set(threading.enumerate()) - before == set()
    viewer.stop()  # twice: a no-op


def test_without_the_extra_the_error_names_it(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "viser", None)  # import viser raises ImportError
    model = mixture([[0, 0, 0]])
    with pytest.raises(ImportError, match=re.escape('pip install "sklearn-ihgmm[viewer]"')):
        show(model)
    with pytest.raises(ImportError, match=re.escape('pip install "sklearn-ihgmm[viewer]"')):
        export_html(model, tmp_path / "map.html")
    assert not (tmp_path / "map.html").exists()


def test_only_the_command_line_imports_the_viewer_and_only_when_asked():
    """The library never imports the viewer; the ``ihgmm`` commands do inside functions."""
    import pathlib
    import subprocess

    import sklearn_ihgmm

    root = pathlib.Path(sklearn_ihgmm.__file__).parent
    imports = re.compile(r"from \.+viewer import|from \.+ import [^\n]*\bviewer\b|\.viewer\b")
    users = [
        str(p.relative_to(root))
        for p in root.rglob("*.py")
        if p.name != "viewer.py" and "cli" not in p.parts and imports.search(p.read_text())
    ]
    assert users == []
    code = (
        "import sys, sklearn_ihgmm.cli, sklearn_ihgmm.maps, sklearn_ihgmm.plotting; "
        "sklearn_ihgmm.cli.build_parser(); "
        "print(sorted(m for m in sys.modules if m.startswith(('viser', 'sklearn_ihgmm.viewer'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_level_of_detail_heaviest_draws_the_heaviest_components():
    weights = np.array([0.05, 0.4, 0.05, 0.3, 0.2])
    means = np.c_[np.arange(5.0), np.zeros(5), np.zeros(5)]
    model = mixture(means, weights=weights)
    with show(model, max_components=3, level_of_detail="heaviest") as viewer:
        buffer = viewer.server.scene.get_handle_by_name("/gaussians").buffer
    centres = buffer[:, :3].copy().view(np.float32)
    assert sorted(centres[:, 0].tolist()) == [1.0, 3.0, 4.0]


def brute_force_moments(weights, means, covariances):
    """One Gaussian with the mean and covariance of the mixture: sample moments of
    its exact second-moment expansion, summed term by term (no vectorised sums)."""
    total = sum(weights)
    mean = sum(w * m for w, m in zip(weights, means)) / total
    second = sum(w * (C + np.outer(m, m)) for w, m, C in zip(weights, means, covariances))
    return total, mean, second / total - np.outer(mean, mean)


def test_merge_to_budget_moment_matches_each_cell(rng):
    n = 3000
    means = rng.uniform([0, 0, 0], [6, 5, 3], size=(n, 3)) + 100.0  # far from the origin
    covs = random_covariances(rng, n) * 0.01
    weights = rng.uniform(0.1, 1.0, n)
    w, mu, cov, labels, size = merge_to_budget(weights, means, covs, 200)
    assert 0.5 * 200 <= len(w) <= 200 and size > 0
    np.testing.assert_allclose(w.sum(), weights.sum(), rtol=1e-12)  # the mass is kept
    # the children of a merged component share one grid cell of that size
    cells = np.floor((means - means.min(0)) / size)
    for j in rng.choice(len(w), 25, replace=False):
        mine = labels == j
        assert len(np.unique(cells[mine], axis=0)) == 1
        total, mean, covariance = brute_force_moments(weights[mine], means[mine], covs[mine])
        np.testing.assert_allclose(w[j], total, rtol=1e-12)
        np.testing.assert_allclose(mu[j], mean, rtol=1e-12)
        np.testing.assert_allclose(cov[j], covariance, rtol=1e-7, atol=1e-12)
    # the whole mixture's mean and covariance are those of the original
    _, mean_all, cov_all = brute_force_moments(weights, means, covs)
    _, mean_lod, cov_lod = brute_force_moments(w, mu, cov)
    np.testing.assert_allclose(mean_lod, mean_all, rtol=1e-12)
    np.testing.assert_allclose(cov_lod, cov_all, rtol=1e-7)


def test_merge_to_budget_keeps_a_small_map_and_groups_apart():
    means = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [5.0, 0, 0]])
    covs = np.tile(np.eye(3) * 1e-4, (4, 1, 1))
    w, mu, cov, labels, size = merge_to_budget(np.ones(4), means, covs, 4)
    assert size == 0 and labels.tolist() == [0, 1, 2, 3] and np.array_equal(mu, means)
    # two maps: their components never merge, even where they overlap
    w, mu, cov, labels, size = merge_to_budget(np.ones(4), means, covs, 2, groups=[0, 1, 0, 1])
    assert labels[0] == labels[2] != labels[1] == labels[3]
    with pytest.raises(ValueError, match="max_components must be at least the number of maps"):
        merge_to_budget(np.ones(4), means, covs, 1, groups=[0, 1, 0, 1])
    with pytest.raises(ValueError, match="max_components must be a positive integer"):
        merge_to_budget(np.ones(4), means, covs, 0)
    with pytest.raises(ValueError, match=r"must have shapes \(n,\), \(n, 3\)"):
        merge_to_budget(np.ones(3), means, covs, 2)


def test_live_level_of_detail_can_be_changed_from_the_panel(rng):
    model = mixture(rng.uniform(-1, 1, size=(1500, 3)))
    with show(model) as viewer:
        assert len(viewer.server.scene.get_handle_by_name("/gaussians").buffer) <= 1000
        assert viewer.controls["Drawn at most"].options == ("1,000", "all")
        viewer.controls["Drawn at most"].value = "all"
        time.sleep(0.2)
        assert len(viewer.server.scene.get_handle_by_name("/gaussians").buffer) == 1500
    with show(mixture(rng.uniform(-1, 1, size=(10, 3)))) as viewer:
        assert "Drawn at most" not in viewer.controls  # nothing to reduce


def test_level_of_detail_merge_draws_the_budget_with_colours_of_the_children(tmp_path, rng):
    n = 500
    means = rng.uniform(-1, 1, size=(n, 3))
    model = mixture(means, covariances=np.tile(1e-4 * np.eye(3), (n, 1, 1)))
    red_left = np.where(means[:, [0]] < 0, [[1.0, 0, 0]], [[0, 0, 1.0]])
    with show(model, max_components=50, color=red_left) as viewer:
        buffer = viewer.server.scene.get_handle_by_name("/gaussians").buffer
    assert 25 <= len(buffer) <= 50
    centres = buffer[:, :3].copy().view(np.float32)
    rgb = np.stack([(buffer[:, 7] >> s) & 0xFF for s in (0, 8, 16)], 1)
    # cells of x < 0 hold only red children, of x > 0 only blue: one colour each side
    left = centres[:, 0] < -0.5
    right = centres[:, 0] > 0.5
    assert (rgb[left] == [255, 0, 0]).all() and (rgb[right] == [0, 0, 255]).all()
    everything = export_html(model, tmp_path / "all.html", max_components=None)
    merged = export_html(model, tmp_path / "lod.html", max_components=50)
    assert len(embedded_payload(merged.read_text())) < len(embedded_payload(everything.read_text()))


def test_several_maps_are_nodes_of_their_own_colours(rng):
    a, b = mixture([[0, 0, 0], [1, 0, 0]]), mixture([[0, 2, 0]])
    gmap = GaussianMixtureMap().add_components(
        [1.0, 3.0], [[5, 0, 0], [6, 0, 0]], [np.eye(3) * 0.01] * 2
    )
    with show([a, b, gmap]) as viewer:
        rgba = [
            viewer.server.scene.get_handle_by_name(f"/gaussians/map{i}").buffer[:, 7]
            for i in range(3)
        ]
    assert [len(x) for x in rgba] == [2, 1, 2]
    assert len({int(x[0]) & 0xFFFFFF for x in rgba}) == 3  # three colours


def test_frustum_picture_and_frame_points():
    depth = np.full((48, 64), 2000, dtype=np.uint16)
    depth[:, :8] = 0  # no measurement
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[1, :3, 3] = [0.0, 0.0, 1.0]
    model = mixture([[0, 0, 3.0]])
    with show(model, poses=poses, depth=depth, intrinsics="tum_fr1", frame=1) as viewer:
        scene = viewer.server.scene
        assert scene.get_handle_by_name("/cameras/frame1").image.shape == (48, 64, 3)
        assert scene.get_handle_by_name("/cameras/frame0").image is None
        points = scene.get_handle_by_name("/points").points
        assert set(viewer.controls) >= {"Gaussians", "Camera path", "Frame points"}
    assert len(points) == 48 * 56  # the valid pixels
    np.testing.assert_allclose(points[:, 2], 1.0 + 2000 / 5000, rtol=1e-6)  # the frame's pose


def test_occupancy_slice_moves_with_the_slider_and_static_slices(tmp_path):
    occ = OccupancyStandIn(mixture([[-1, -1, 0.0], [1, 1, 2.0]]))
    with show(occ, slice_cells=16) as viewer:
        assert "/occupancy" in viewer.server.scene._handle_from_node_name
        image = viewer.server.scene.get_handle_by_name("/occupancy").image
        viewer.controls["Slice height (m)"].value = 1.5
        time.sleep(0.2)
    assert occ.heights[-1].tolist() == [1.5]
    # rows go up in y: the occupied half (y > 0, red) is the image's later rows
    assert (
        image[-1, :, 0].min() > image[-1, :, 2].max()
        and image[0, :, 2].min() > image[0, :, 0].max()
    )
    occ.heights.clear()
    html = export_html(occ, tmp_path / "occ.html", n_slices=3, slice_cells=16).read_text()
    assert len(occ.heights) == 3 and b"/occupancy/z=" in embedded_payload(html)


def test_occupancy_slice_starts_hidden_for_a_map_without_free_space(tmp_path):
    from sklearn_ihgmm.camera import Intrinsics

    cam = Intrinsics(fx=120.0, fy=120.0, cx=79.5, cy=59.5, depth_scale=1000.0)
    wall = np.full((120, 160), 2000, dtype=np.uint16)  # a wall 2 m away
    known = GaussianMixtureMap(intrinsics=cam).add(wall, free_space={"margin": 0.05})
    surfaces = GaussianMixtureMap(intrinsics=cam).add(wall)
    assert known.n_free_components_ > 0 and surfaces.n_free_components_ == 0
    for gmap, shown in ((known, True), (surfaces, False)):
        with show(gmap, slice_cells=16) as viewer:
            assert viewer.controls["Occupancy slice"].value is shown
            assert viewer.server.scene.get_handle_by_name("/occupancy").visible is shown
            viewer.controls["Occupancy slice"].value = True  # the checkbox shows it
            time.sleep(0.2)
            assert viewer.server.scene.get_handle_by_name("/occupancy").visible
    # a stand-in without free-space bookkeeping keeps its slice on
    with show(OccupancyStandIn(mixture([[-1, -1, 0.0], [1, 1, 2.0]])), slice_cells=16) as v:
        assert v.controls["Occupancy slice"].value is True


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(style="dots"), "style must be 'splats' or 'ellipsoids'"),
        (dict(color="hue"), "color must be one of"),
        (dict(color=[1.0, 0.0]), r"color as RGB must be in \[0, 1\]"),
        (dict(poses=np.eye(4)), r"poses must have shape \(n_frames, 4, 4\)"),
        (dict(poses=np.tile(2 * np.eye(4), (1, 1, 1))), r"poses\[0\]"),
        (dict(depth=np.ones((4, 4))), "depth needs intrinsics"),
        (dict(depth=np.ones(4), intrinsics="tum_fr1"), r"depth must be one depth image"),
        (dict(frame=3), "frame must be an index into poses"),
        (dict(points=np.ones((4, 2))), r"points must have shape \(n, 3\)"),
        (dict(max_components=0), "max_components must be a positive integer or None"),
        (dict(level_of_detail="fine"), "level_of_detail must be one of 'merge', 'heaviest'"),
        (dict(n_sigma=-1), "n_sigma"),
        (dict(opacity=0), r"opacity must be in \(0, 1\]"),
        (dict(port=70000), r"port must be an integer in \[0, 65535\]"),
    ],
)
def test_bad_arguments_are_refused_by_name(kwargs, match):
    before = set(threading.enumerate())
    with pytest.raises(ValueError, match=match):
        show(mixture([[0, 0, 0]]), **kwargs)
    assert set(threading.enumerate()) - before == set()  # no server was left running


def test_a_2d_mixture_or_empty_list_is_refused():
    flat = fitted_from_params(IHGaussianMixture, [1.0], [[0.0, 0.0]], [np.eye(2)])
    with pytest.raises(ValueError, match="draws 3-D mixtures; obj"):
        show(flat)
    with pytest.raises(ValueError, match="non-empty list"):
        show([])
    with pytest.raises(TypeError, match="without weights_"):
        show(object())
