"""The commands on data sets' folders as distributed: layouts read, cameras from the
folder, wrong settings said once before the work."""

import warnings

import pytest
from PIL import Image

from sklearn_ihgmm._plausible import ImplausibleSettingWarning
from sklearn_ihgmm._wire import from_bytes

from .conftest import run_cli, shared_data_dir

DATA = shared_data_dir()
needs_data = pytest.mark.skipif(DATA is None, reason="shared data not found (set IHGMM_DATA)")


@pytest.fixture(scope="module")
def seven_scenes(tmp_path_factory):
    """A 7-Scenes folder of three rendered frames: poses, camera file, 65535 holes."""
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(3, width=160, height=120, seed=3, fps=3.0)
    root = tmp_path_factory.mktemp("seq-01")
    for i, (depth, pose) in enumerate(zip(seq.depth, seq.poses)):
        stored = depth.copy()
        stored[:, :8] = 65535  # no return
        Image.fromarray(stored).save(root / f"frame-{i:06d}.depth.png")
        (root / f"frame-{i:06d}.pose.txt").write_text(
            "\n".join(" ".join(repr(float(v)) for v in row) for row in pose) + "\n"
        )
    k = [[seq.fx, 0, seq.cx], [0, seq.fy, seq.cy], [0, 0, 1]]
    (root / "camera-intrinsics.txt").write_text("\n".join(" ".join(map(str, r)) for r in k))
    return root, seq


def implausible(record):
    return [str(w.message) for w in record if issubclass(w.category, ImplausibleSettingWarning)]


def test_compress_reads_a_seven_scenes_folder_with_its_camera(capsys, tmp_path, seven_scenes):
    root, seq = seven_scenes
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        code, out, err = run_cli(capsys, "compress", str(root), "-o", str(tmp_path / "out"))
    assert code == 0, err
    assert implausible(record) == []
    assert out.startswith("3 frames -> ")
    assert (
        "read: 7-Scenes folder, 3 frames; poses from frame-*.pose.txt, camera from "
        "camera-intrinsics.txt"
    ) in out
    blobs = sorted((tmp_path / "out").glob("*.ihgm"))
    assert [b.stem for b in blobs] == [f"frame-{i:06d}.depth" for i in range(3)]
    *_, header = from_bytes(blobs[0].read_bytes(), return_header=True)
    c = header.camera.intrinsics  # the folder's camera, stored with each frame
    assert (c.fx, c.fy, c.cx, c.cy, c.depth_scale) == (seq.fx, seq.fy, seq.cx, seq.cy, 1000)


def test_map_takes_the_folders_poses(capsys, tmp_path, seven_scenes):
    root, _ = seven_scenes
    argv = ("map", str(root), "-o", str(tmp_path / "m.ihgm"), "--picture", "", "--no-refit")
    code, out, err = run_cli(capsys, *argv)
    assert code == 0, err
    assert "found by registration" not in out  # the folder's poses, not tracked ones
    assert "read: 7-Scenes folder, 3 frames; poses from frame-*.pose.txt" in out
    assert (tmp_path / "m.ihgm").stat().st_size > 0


def test_a_wrong_depth_scale_is_said_once_before_the_work(capsys, tmp_path, seven_scenes):
    root, _ = seven_scenes
    argv = ("map", str(root), "-o", str(tmp_path / "m.ihgm"), "--picture", "", "--no-refit")
    with pytest.warns(ImplausibleSettingWarning) as record:
        code, out, err = run_cli(capsys, *argv, "--depth-scale", "5000")
    assert code == 0, err
    (message,) = implausible(record)  # three frames, each transformed twice: one warning
    assert "nearer than 0.3 m" in message and "Kinect v1" in message  # 7-Scenes' camera
    assert "(frames 0-2: 3 of 3, the first " in message
    assert "camera from the command line: --depth-scale" in out


def test_skip_bad_skips_exactly_the_frame_without_a_pose(capsys, tmp_path, seven_scenes):
    import shutil

    root = tmp_path / "seq"
    shutil.copytree(seven_scenes[0], root)
    (root / "frame-000001.pose.txt").unlink()
    code, _, err = run_cli(capsys, "compress", str(root), "-o", str(tmp_path / "o"))
    assert code == 1 and "frame-000001.depth.png: no frame-000001.pose.txt" in err
    code, out, err = run_cli(capsys, "compress", str(root), "-o", str(tmp_path / "o"), "--skip-bad")
    assert code == 3
    assert [ln for ln in err.splitlines() if ln.startswith("ihgmm: skipped ")] == [
        f"ihgmm: skipped {root / 'frame-000001.depth.png'}: {root / 'frame-000001.depth.png'}: "
        "no frame-000001.pose.txt beside it (every frame of a 7-Scenes folder has its "
        "camera-to-world pose in frame-<N>.pose.txt)."
    ]
    assert sorted(p.stem for p in (tmp_path / "o").glob("*.ihgm")) == [
        "frame-000000.depth",
        "frame-000002.depth",
    ]


def test_a_folder_of_no_layout_lists_them(capsys, tmp_path):
    (tmp_path / "notes.txt").write_text("nothing here")
    code, _, err = run_cli(capsys, "compress", str(tmp_path), "-o", str(tmp_path / "o"))
    assert code == 1
    assert "no known layout matches" in err and "ScanNet: depth/<N>.png with pose/<N>.txt" in err


@needs_data
def test_shared_redwood_folder_maps_with_its_own_poses_and_camera(capsys, tmp_path):
    root = DATA / "synthetic_redwood_livingroom1_open3d"
    argv = ("map", str(root), "-o", str(tmp_path / "m.ihgm"), "--picture", "", "--no-refit")
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        code, out, err = run_cli(capsys, *argv)
    assert code == 0, err
    assert implausible(record) == []
    assert (
        "read: Open3D / Redwood folder, 5 frames; frames from rgbd.match, poses from "
        "trajectory.log, camera from camera_primesense.json"
    ) in out


@needs_data
@pytest.mark.parametrize(
    "folder, option, expect",
    [
        ("tum_fr1_xyz", ("--depth-scale", "1000"), "beyond 10 m"),
        ("synthetic_iclnuim_slambook2", ("--intrinsics", "kinect"), "beyond 10 m"),
    ],
)
def test_shared_folders_with_a_wrong_scale_warn_once(capsys, tmp_path, folder, option, expect):
    """TUM read as millimetres (median 5.9 m, typical of a room, but beyond a Kinect's
    range), ICL-NUIM with the Kinect preset: one warning each, naming the frames."""
    argv = ("compress", str(DATA / folder), "-o", str(tmp_path / "o"), *option)
    with pytest.warns(ImplausibleSettingWarning) as record:
        code, _, err = run_cli(capsys, *argv)
    assert code == 0, err
    (message,) = implausible(record)
    assert expect in message and "Kinect v1" in message and " of " in message


def shared_folders():
    import json

    if DATA is None:
        return []
    spec = json.loads((DATA / "datasets.json").read_text())
    return [s.get("dir", key) for key, s in spec.items()]


@needs_data
@pytest.mark.parametrize("folder", shared_folders())
def test_every_shared_folder_compresses_with_its_own_camera_and_no_warning(
    capsys, tmp_path, folder
):
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        code, out, err = run_cli(capsys, "compress", str(DATA / folder), "-o", str(tmp_path / "o"))
    assert code == 0, err
    assert implausible(record) == []
    assert "camera" in out.splitlines()[-1]  # read from the folder (or its name): said
