"""Warnings for a camera that does not fit the image (wrong depth scale, wrong image size)."""

import json
import warnings

import numpy as np
import pytest

from sklearn_ihgmm._plausible import ImplausibleSettingWarning, implausible_settings
from sklearn_ihgmm._rgbd_folders import read_rgbd_folder
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.depth import DepthMapTransformer
from sklearn_ihgmm.io import read_depth_png

from .conftest import shared_data_dir

DATA = shared_data_dir()
needs_data = pytest.mark.skipif(DATA is None, reason="shared data not found (set IHGMM_DATA)")


def shared_sets():
    """(folder, Intrinsics) of every shared data set, from its datasets.json."""
    spec = json.loads((DATA / "datasets.json").read_text())
    for key, s in spec.items():
        folder = DATA / s.get("dir", key)
        yield folder, Intrinsics(s["fx"], s["fy"], s["cx"], s["cy"], s["depth_units_per_metre"])


def fit_warnings(depth, camera):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        DepthMapTransformer.from_intrinsics(camera).fit(depth)
    return [str(w.message) for w in caught if issubclass(w.category, UserWarning)]


@needs_data
def test_no_warning_on_any_shared_frame():
    n = 0
    for folder, camera in shared_sets():
        for png in sorted((folder / "depth").glob("*.png")):
            assert fit_warnings(read_depth_png(png), camera) == [], png
            n += 1
    assert n == 40  # 30 TUM, 5 ICL-NUIM, 5 Redwood


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_warning_on_the_synthetic_scenes(seed):
    for width, height in ((640, 480), (320, 240), (160, 120)):
        seq = make_depth_sequence(3, width=width, height=height, seed=seed)
        camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
        for depth in seq.depth:
            assert fit_warnings(depth, camera) == []


@needs_data
def test_redwood_millimetres_read_with_the_tum_preset():
    png = sorted((DATA / "synthetic_redwood_livingroom1_open3d" / "depth").glob("*.png"))[0]
    depth = read_depth_png(png)
    messages = fit_warnings(depth, Intrinsics.preset("tum_fr1"))
    assert len(messages) == 1
    # the true median (plain numpy on the whole image) is what the message reports
    median = np.median(depth[depth > 0]) / 5000
    assert f"median depth is {median:.2g}" in messages[0]
    assert "depth_scale=5000" in messages[0] and "depth_scale=1000 it would be" in messages[0]


@needs_data
def test_half_size_image_with_full_size_intrinsics():
    png = sorted((DATA / "tum_fr1_xyz" / "depth").glob("*.png"))[0]
    small = read_depth_png(png)[::2, ::2]  # 320x240
    assert small.shape == (240, 320)
    messages = fit_warnings(small, Intrinsics.preset("tum_fr1"))
    assert len(messages) == 1
    assert "outside the 320x240 depth image" in messages[0]
    assert "another image size (they look like those of a 638x512 image)" in messages[0]
    # the Kinect preset's principal point (319.5, 239.5) is the corner: inside, far off centre
    messages = fit_warnings(small, Intrinsics.preset("kinect"))
    assert len(messages) == 1 and "far from the centre of the 320x240" in messages[0]
    assert "640x480 image" in messages[0]


def test_depth_scale_thresholds():
    depth = np.full((48, 64), 2000, np.uint16)  # 2 m in millimetres
    cam = dict(fx=50.0, fy=50.0, cx=31.5, cy=23.5)
    assert fit_warnings(depth, Intrinsics(**cam, depth_scale=1000)) == []
    # metres read as millimetres, and millimetres as metres: a factor 1000 either way
    (msg,) = fit_warnings(depth, Intrinsics(**cam, depth_scale=1e6))
    assert "0.002 m" in msg and "depth_scale=1000 it would be 2 m" in msg
    (msg,) = fit_warnings(depth, Intrinsics(**cam, depth_scale=1))
    assert "2e+03 m" in msg and "depth_scale=1000 it would be 2 m" in msg
    # 5000 units per metre on millimetres: 0.4 m is still typical, 0.3 m is not
    mm = np.full((48, 64), 2000, np.uint16)
    assert fit_warnings(mm, Intrinsics(**cam, depth_scale=5000)) == []
    (msg,) = fit_warnings(np.full((48, 64), 1500, np.uint16), Intrinsics(**cam, depth_scale=5000))
    assert "0.3 m" in msg and "depth_scale=1000 it would be 1.5 m" in msg
    # a close-range camera at 0.3 m in millimetres: unusual, but 5000 would be worse
    close = np.full((48, 64), 300, np.uint16)
    assert fit_warnings(close, Intrinsics(**cam, depth_scale=1000)) == []
    # another scale than the common two: only the hard range counts
    other = np.full((48, 64), 3000, np.uint16)
    assert fit_warnings(other, Intrinsics(**cam, depth_scale=10000)) == []
    # the median ignores min_depth / max_depth (a deliberate crop is no sign of a wrong scale)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        DepthMapTransformer(**cam, depth_scale=1000, max_depth=0.3).fit(
            np.where(np.arange(64) < 8, 250, 2000).astype(np.uint16)[None].repeat(48, 0)
        )


def test_principal_point_thresholds():
    depth = np.full((480, 640), 2000, np.uint16)
    ok = dict(fx=525.0, fy=525.0, depth_scale=1000)
    for cx, cy in ((319.5, 239.5), (160.0, 120.0), (480.0, 360.0)):
        assert fit_warnings(depth, Intrinsics(cx=cx, cy=cy, **ok)) == []
    for cx, cy in ((100.0, 239.5), (319.5, 400.0), (-5.0, 239.5), (700.0, 500.0)):
        (msg,) = fit_warnings(depth, Intrinsics(cx=cx, cy=cy, **ok))
        assert f"({cx:g}, {cy:g})" in msg and "another image size" in msg
    # tiny images (unit tests, thumbnails) are not judged
    tiny = np.full((4, 4), 2000, np.uint16)
    assert fit_warnings(tiny, Intrinsics(cx=100.0, cy=100.0, **ok)) == []


# ------------------------------------------------- once per sequence, by sensor
def tail_depths(n, median_m, scale, seed=0, shape=(48, 64)):
    """Stored images whose depths have the given median and a long far tail (x 3)."""
    rng = np.random.default_rng(seed)
    metres = median_m * np.exp(rng.normal(0.0, 0.45, (n, *shape)))
    return np.clip(np.rint(metres * scale), 1, 65535).astype(np.uint16)


CAM = dict(fx=50.0, fy=50.0, cx=31.5, cy=23.5)


def test_far_scale_warns_by_the_sensor_range_where_the_median_rule_is_silent():
    # TUM-like frames (5000 units per metre, median 1.1 m) read as millimetres: a median
    # of 5.5 m is typical of a room, but a Kinect returns nothing beyond 10 m
    stored = tail_depths(6, 1.1, 5000)
    wrong = Intrinsics(**CAM, depth_scale=1000)
    assert implausible_settings(stored, wrong) == []  # no sensor named: no range known
    (msg,) = implausible_settings(stored, wrong, sensor="kinect_v1")
    p95 = [np.percentile(d[d > 0], 95) / 1000 for d in stored]
    assert min(p95) > 10  # plain numpy on the whole images: all beyond the range
    assert "farthest 5 % of the valid pixels lie beyond 10 m" in msg and "Kinect v1" in msg
    assert "With depth_scale=5000 they would be within it" in msg
    assert "(frames 0-5: 6 of 6)" in msg
    assert implausible_settings(stored, Intrinsics(**CAM, depth_scale=5000), "kinect_v1") == []


def test_near_scale_warns_by_the_sensor_range():
    # millimetres (median 2.2 m) read with TUM's 5000: 0.44 m, typical, but the nearest
    # pixels at 0.2 m are nearer than a PrimeSense camera can measure
    stored = tail_depths(3, 2.2, 1000)
    wrong = Intrinsics(**CAM, depth_scale=5000)
    assert implausible_settings(stored, wrong) == []
    (msg,) = implausible_settings(stored, wrong, sensor="primesense")
    assert "nearest 5 % of the valid pixels lie nearer than 0.3 m" in msg
    assert "With depth_scale=1000 they would be within it" in msg
    assert implausible_settings(stored, Intrinsics(**CAM, depth_scale=1000), "primesense") == []


def test_each_setting_once_for_the_sequence_with_the_frames_it_concerns():
    stored = tail_depths(10, 2.0, 1000)
    stored[[2, 5, 6]] = tail_depths(3, 2.0, 5000, seed=1)  # three frames in TUM units
    names = [f"depth/{i}.png" for i in range(10)]
    cam = Intrinsics(fx=50.0, fy=50.0, cx=5.0, cy=23.5, depth_scale=1000)  # cx off too
    messages = implausible_settings(stored, cam, sensor="kinect_v1", names=names)
    assert len(messages) == 2  # the principal point, and the depth scale: once each
    assert "principal point" in messages[0] and "(frames 0-9: 10 of 10" in messages[0]
    assert "beyond 10 m" in messages[1]
    assert "(frames 2, 5-6: 3 of 10, the first depth/2.png)" in messages[1]
    # the median rule and the range rule on the same frames: one message, not two
    (msg,) = implausible_settings(tail_depths(2, 3.0, 5000), Intrinsics(**CAM), "kinect_v1")
    assert "beyond 10 m" in msg


def test_focal_lengths_that_do_not_fit_the_image():
    depth = np.full((480, 640), 2000, np.uint16)
    for fx, fy in ((525.0, 525.0), (250.0, 250.0), (1500.0, 1500.0), (525.0, 400.0)):
        assert fit_warnings(depth, Intrinsics(fx, fy, 319.5, 239.5, 1000)) == []
    for fx, fy in ((5.0, 5.0), (3000.0, 3000.0), (525.0, 262.0)):  # 178, 12 degrees; 2:1
        (msg,) = fit_warnings(depth, Intrinsics(fx, fy, 319.5, 239.5, 1000))
        fov = np.degrees(2 * np.arctan([320 / fx, 240 / fy]))
        assert f"fx={fx:g}, fy={fy:g}" in msg
        assert f"field of view of {fov[0]:.0f} x {fov[1]:.0f} degrees" in msg


def test_the_warnings_have_their_own_category():
    depth = np.full((480, 640), 2000, np.uint16)
    with pytest.warns(ImplausibleSettingWarning, match="principal point"):
        DepthMapTransformer.from_intrinsics(Intrinsics(525, 525, 10, 10, 1000)).fit(depth)


@needs_data
def test_no_warning_on_any_shared_folder_read_with_its_own_settings():
    """Every shared folder, its camera and sensor from its own files (the reader's),
    and from datasets.json: no message."""
    spec = json.loads((DATA / "datasets.json").read_text())
    for key, s in spec.items():
        folder = read_rgbd_folder(DATA / s.get("dir", key))
        assert folder.depth_scale == s["depth_units_per_metre"], key
        cam = folder.camera
        assert (cam.fx, cam.fy, cam.cx, cam.cy) == (s["fx"], s["fy"], s["cx"], s["cy"]), key
        depths = [f.depth for f in folder.frames]
        names = [f.path for f in folder.frames]
        for sensor in {folder.sensor, "kinect_v1"}:
            assert implausible_settings(depths, cam, sensor, names) == [], (key, sensor)


@needs_data
def test_tum_read_as_millimetres_warns_once_naming_its_frames():
    folder = read_rgbd_folder(DATA / "tum_fr1_xyz")
    depths = [f.depth for f in folder.frames]
    wrong = Intrinsics.preset("tum_fr1")
    wrong = Intrinsics(wrong.fx, wrong.fy, wrong.cx, wrong.cy, depth_scale=1000)
    (msg,) = implausible_settings(depths, wrong, folder.sensor, [f.path for f in folder.frames])
    far = [i for i, d in enumerate(depths) if np.percentile(d[d > 0], 95) / 1000 > 10]
    assert f": {len(far)} of 30" in msg and "beyond 10 m" in msg
