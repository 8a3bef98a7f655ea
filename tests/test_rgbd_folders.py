"""RGB-D folders read in the layouts the data sets are distributed in.

Each test writes a small folder in one layout, with known depth values, poses
(random rotations from scipy) and camera, and checks that what is read is what was
written; the shared Redwood and ICL-NUIM folders are read with their own files.
"""

import json

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from sklearn_ihgmm._plausible import implausible_settings
from sklearn_ihgmm.depth import DepthMapTransformer
from sklearn_ihgmm.io import read_rgbd_folder, read_tum_folder

from .conftest import shared_data_dir

DATA = shared_data_dir()
needs_data = pytest.mark.skipif(DATA is None, reason="shared data not found (set IHGMM_DATA)")
M = np.diag([1.0, -1.0, 1.0, 1.0])  # ICL-NUIM's fy = -480, read with +480


def poses(n, seed=0):
    """``n`` random camera-to-world poses (scipy rotations, translations in metres)."""
    rng = np.random.default_rng(seed)
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    out[:, :3, 3] = rng.uniform(-2, 2, (n, 3))
    return out


def depths(n, seed=0, shape=(12, 16)):
    return np.random.default_rng(seed).integers(1, 60000, (n, *shape)).astype(np.uint16)


def save(path, depth):
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(depth).save(path)


def matrix_text(m):
    return "\n".join(" ".join(repr(float(v)) for v in row) for row in m) + "\n"


def write_seven_scenes(root, ds, ps, camera=None):
    for i, (d, p) in enumerate(zip(ds, ps)):
        save(root / f"frame-{i:06d}.depth.png", d)
        (root / f"frame-{i:06d}.pose.txt").write_text(matrix_text(p))
    if camera is not None:
        fx, fy, cx, cy = camera
        (root / "camera-intrinsics.txt").write_text(
            matrix_text([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])
        )


def write_scannet(root, ds, ps):
    (root / "pose").mkdir(parents=True)
    for i, (d, p) in enumerate(zip(ds, ps)):
        save(root / "depth" / f"{i}.png", d)
        (root / "pose" / f"{i}.txt").write_text(matrix_text(p))


def write_log(path, ps):
    path.write_text("".join(f"{i} {i} {i + 1}\n" + matrix_text(p) for i, p in enumerate(ps)))


def open3d_json(path, fx, fy, cx, cy, width=16, height=12):
    # PinholeCameraIntrinsic's JSON: the matrix column-major
    path.write_text(
        json.dumps(
            {
                "width": width,
                "height": height,
                "intrinsic_matrix": [fx, 0, 0, 0, fy, 0, cx, cy, 1],
            }
        )
    )


def assert_read_as_written(folder, ds, ps, invalid=None):
    assert len(folder.frames) == len(ds)
    for frame, d, p in zip(folder.frames, ds, ps):
        expected = d.copy()
        if invalid is not None:
            expected[expected == invalid] = 0
        np.testing.assert_array_equal(frame.depth, expected)
        np.testing.assert_array_equal(frame.pose, p)
        assert frame.camera is folder.camera


# ------------------------------------------------------------------ layouts
def test_tum_folder_reads_as_read_tum_folder(tmp_path):
    root = tmp_path / "rgbd_dataset_freiburg2_desk"
    ds, ps = depths(3), poses(3)
    lines = []
    for t, d, p in zip((1.0, 2.0, 3.0), ds, ps):
        save(root / "depth" / f"{t:.6f}.png", d)
        q = Rotation.from_matrix(p[:3, :3]).as_quat()
        lines.append(f"{t:.6f} " + " ".join(repr(float(v)) for v in (*p[:3, 3], *q)))
    (root / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    folder = read_rgbd_folder(root)
    assert folder.layout == "TUM RGB-D" and folder.depth_scale == 5000
    assert folder.sensor == "kinect_v1"
    # the camera of the sequence's name: freiburg2, TUM's published calibration
    assert (folder.camera.fx, folder.camera.fy, folder.camera.cx, folder.camera.cy) == (
        520.9,
        521.0,
        325.1,
        249.7,
    )
    assert "poses from groundtruth.txt (nearest time stamp)" in folder.read
    for a, b, p in zip(folder.frames, read_tum_folder(root), ps):
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_allclose(a.pose, p, atol=1e-12)
        assert a.timestamp == b.timestamp
    other = tmp_path / "mine"
    (root).rename(other)
    assert read_rgbd_folder(other).camera is None  # no camera named: the user gives it


def test_seven_scenes_folder(tmp_path):
    ds, ps = depths(11), poses(11)
    ds[:, 0, :4] = 65535  # 7-Scenes' "no return"
    write_seven_scenes(tmp_path, ds, ps, camera=(580.5, 581.25, 321.0, 239.75))
    folder = read_rgbd_folder(tmp_path)
    assert folder.layout == "7-Scenes" and folder.depth_scale == 1000
    assert_read_as_written(folder, ds, ps, invalid=65535)
    assert all(np.count_nonzero(f.depth[0, :4]) == 0 for f in folder.frames)
    assert [f.timestamp for f in folder.frames] == list(range(11))  # 10 after 9
    c = folder.camera
    assert (c.fx, c.fy, c.cx, c.cy, c.depth_scale) == (580.5, 581.25, 321.0, 239.75, 1000)
    assert folder.read == ("poses from frame-*.pose.txt", "camera from camera-intrinsics.txt")
    assert "7-Scenes folder, 11 frames" in folder.summary
    # without a camera file: the one 7-Scenes publishes (585, 585, 320, 240)
    (tmp_path / "camera-intrinsics.txt").unlink()
    c = read_rgbd_folder(tmp_path, max_frames=2).camera
    assert (c.fx, c.fy, c.cx, c.cy) == (585, 585, 320, 240)


@pytest.mark.parametrize("listing", ["rgbd.match", "depth/*.png"])
def test_open3d_folder_with_a_log_of_several_frames(tmp_path, listing):
    ds, ps = depths(4), poses(4)
    for i, d in enumerate(ds):
        save(tmp_path / "depth" / f"{i:05d}.png", d)
    if listing == "rgbd.match":
        (tmp_path / "rgbd.match").write_text(
            "".join(f"depth/{i:05d}.png color/{i:05d}.jpg\n" for i in range(4))
        )
    write_log(tmp_path / "trajectory.log", ps)
    write_log(tmp_path / "odometry.log", poses(4, seed=9))  # pairwise: not the poses
    open3d_json(tmp_path / "camera_primesense.json", 520.0, 530.0, 310.0, 250.0)
    folder = read_rgbd_folder(tmp_path)
    assert folder.layout == "Open3D / Redwood" and folder.depth_scale == 1000
    assert_read_as_written(folder, ds, ps)
    c = folder.camera  # column-major in the file
    assert (c.fx, c.fy, c.cx, c.cy) == (520.0, 530.0, 310.0, 250.0)
    assert folder.sensor == "primesense"
    assert folder.read[1:] == ("poses from trajectory.log", "camera from camera_primesense.json")


def test_icl_nuim_pose_txt_folder(tmp_path):
    ds, ps = depths(3), poses(3)
    rows = []
    for i, (d, p) in enumerate(zip(ds, ps), start=1):
        save(tmp_path / "depth" / f"{i}.png", d)
        q = Rotation.from_matrix(p[:3, :3]).as_quat()
        rows.append(" ".join(repr(float(v)) for v in (*p[:3, 3], *q)))
    (tmp_path / "pose.txt").write_text("\n".join(rows) + "\n")
    folder = read_rgbd_folder(tmp_path)
    assert folder.layout == "ICL-NUIM" and folder.depth_scale == 5000
    for frame, d, p in zip(folder.frames, ds, ps):
        np.testing.assert_array_equal(frame.depth, d)
        np.testing.assert_allclose(frame.pose, M @ p @ M, atol=1e-12)
    c = folder.camera
    assert (c.fx, c.fy, c.cx, c.cy) == (481.2, 480.0, 319.5, 239.5)


def test_icl_nuim_tum_format_folder(tmp_path):
    ds, ps = depths(3), poses(3)
    assoc, gt = [], []
    for i, (d, p) in enumerate(zip(ds, ps)):
        save(tmp_path / "depth" / f"{i}.png", d)
        assoc.append(f"{i} depth/{i}.png {i} rgb/{i}.png")
        q = Rotation.from_matrix(p[:3, :3]).as_quat()
        gt.append(f"{i} " + " ".join(repr(float(v)) for v in (*p[:3, 3], *q)))
    (tmp_path / "associations.txt").write_text("\n".join(assoc) + "\n")
    (tmp_path / "livingRoom0.gt.freiburg").write_text("\n".join(gt) + "\n")
    folder = read_rgbd_folder(tmp_path)
    assert folder.layout == "ICL-NUIM"
    assert "poses from livingRoom0.gt.freiburg (mirrored in y for fy = +480)" in folder.read
    for frame, d, p in zip(folder.frames, ds, ps):
        np.testing.assert_array_equal(frame.depth, d)
        np.testing.assert_allclose(frame.pose, M @ p @ M, atol=1e-12)


def test_scannet_folder(tmp_path):
    ds, ps = depths(11), poses(11)
    write_scannet(tmp_path, ds, ps)
    (tmp_path / "intrinsic").mkdir()
    k = [[577.5, 0, 319.25, 0], [0, 578.75, 239.5, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    (tmp_path / "intrinsic" / "intrinsic_depth.txt").write_text(matrix_text(k))
    folder = read_rgbd_folder(tmp_path)
    assert folder.layout == "ScanNet" and folder.depth_scale == 1000
    assert_read_as_written(folder, ds, ps)
    c = folder.camera
    assert (c.fx, c.fy, c.cx, c.cy) == (577.5, 578.75, 319.25, 239.5)
    assert "camera from intrinsic/intrinsic_depth.txt" in folder.read


def test_replica_folder(tmp_path):
    scene = tmp_path / "room0"
    ds, ps = depths(3), poses(3)
    for i, d in enumerate(ds):
        save(scene / "results" / f"depth{i:06d}.png", d)
    (scene / "traj.txt").write_text(
        "".join(" ".join(repr(float(v)) for v in p.ravel()) + "\n" for p in ps)
    )
    folder = read_rgbd_folder(scene)
    assert folder.layout == "Replica" and folder.depth_scale == 6553.5
    assert_read_as_written(folder, ds, ps)
    c = folder.camera  # NICE-SLAM's configs/Replica/replica.yaml
    assert (c.fx, c.fy, c.cx, c.cy, c.depth_scale) == (600, 600, 599.5, 339.5, 6553.5)
    cam = {
        "camera": {"w": 16, "h": 12, "fx": 8.5, "fy": 8.25, "cx": 7.5, "cy": 5.5, "scale": 6553.5}
    }
    (tmp_path / "cam_params.json").write_text(json.dumps(cam))  # beside the scenes
    folder = read_rgbd_folder(scene)
    assert (folder.camera.fx, folder.camera.fy, folder.camera.cx) == (8.5, 8.25, 7.5)
    assert "camera from ../cam_params.json" in folder.read


# ---------------------------------------------------------- the shared folders
@needs_data
def test_shared_redwood_folder_poses_and_camera_from_its_files():
    root = DATA / "synthetic_redwood_livingroom1_open3d"
    folder = read_rgbd_folder(root)
    assert folder.layout == "Open3D / Redwood"
    lines = [ln.split() for ln in (root / "trajectory.log").read_text().splitlines() if ln]
    expected = [np.array(lines[5 * k + 1 : 5 * k + 5], float) for k in range(5)]
    for frame, pose in zip(folder.frames, expected):
        np.testing.assert_array_equal(frame.pose, pose)
    spec = json.loads((DATA / "datasets.json").read_text())["synthetic_redwood_livingroom1"]
    c = folder.camera
    assert (c.fx, c.fy, c.cx, c.cy, c.depth_scale) == (
        spec["fx"],
        spec["fy"],
        spec["cx"],
        spec["cy"],
        spec["depth_units_per_metre"],
    )


@needs_data
def test_shared_icl_nuim_folder_agrees_with_its_negative_focal_length():
    """The package's world points are those of ICL-NUIM's fy = -480, mirrored in y."""
    root = DATA / "synthetic_iclnuim_slambook2"
    folder = read_rgbd_folder(root)
    rows = np.loadtxt(root / "pose.txt")
    c = folder.camera
    assert (c.fx, c.fy, c.cx, c.cy, c.depth_scale) == (481.2, 480.0, 319.5, 239.5, 5000)
    for frame, row in zip(folder.frames, rows):
        t = DepthMapTransformer.from_intrinsics(c, pose=frame.pose, voxel_size=None)
        ours = t.fit_transform(frame.depth)
        v, u = np.nonzero(frame.depth)  # row-major, as the transformer's pixels
        z = frame.depth[v, u] / 5000.0
        cam = np.stack([(u - 319.5) / 481.2 * z, (v - 239.5) / -480.0 * z, z], axis=1)
        r = Rotation.from_quat(row[3:]).as_matrix()
        world = cam @ r.T + row[:3]
        np.testing.assert_allclose(ours, world * [1, -1, 1], atol=1e-9)


# ------------------------------------------------------------- broken folders
def test_no_layout_lists_every_layout(tmp_path):
    (tmp_path / "seq-01").mkdir()
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(FileNotFoundError) as info:
        read_rgbd_folder(tmp_path)
    message = str(info.value)
    for name in ("TUM RGB-D", "7-Scenes", "Open3D / Redwood", "ICL-NUIM", "ScanNet", "Replica"):
        assert name in message
    assert "frame-<N>.pose.txt" in message and "traj.txt" in message
    assert "seq-01" in message  # a 7-Scenes scene: pass one of its sequences
    with pytest.raises(FileNotFoundError, match="No folder"):
        read_rgbd_folder(tmp_path / "absent")
    with pytest.raises(ValueError, match="layout must be one of"):
        read_rgbd_folder(tmp_path, layout="kitti")


def skipped_by_on_error(root):
    skipped = []
    folder = read_rgbd_folder(root, on_error=lambda path, exc: skipped.append((path, exc)))
    return folder, skipped


def test_a_missing_pose_file_names_the_frame_or_skips_it(tmp_path):
    write_seven_scenes(tmp_path, depths(3), poses(3))
    (tmp_path / "frame-000001.pose.txt").unlink()
    with pytest.raises(ValueError, match=r"frame-000001\.depth\.png: no frame-000001\.pose\.txt"):
        read_rgbd_folder(tmp_path)
    folder, skipped = skipped_by_on_error(tmp_path)
    assert [f.timestamp for f in folder.frames] == [0.0, 2.0]
    assert [p for p, _ in skipped] == [str(tmp_path / "frame-000001.depth.png")]


def test_a_truncated_log_names_its_line_and_skips_that_frame(tmp_path):
    ds, ps = depths(3), poses(3)
    for i, d in enumerate(ds):
        save(tmp_path / "depth" / f"{i:05d}.png", d)
    write_log(tmp_path / "trajectory.log", ps)
    lines = (tmp_path / "trajectory.log").read_text().splitlines()
    (tmp_path / "trajectory.log").write_text("\n".join(lines[:-2]) + "\n")  # 2 rows of entry 2
    with pytest.raises(ValueError, match=r"trajectory\.log:11: the matrix of entry 2 is truncated"):
        read_rgbd_folder(tmp_path)
    folder, skipped = skipped_by_on_error(tmp_path)
    assert_read_as_written(folder, ds[:2], ps[:2])
    assert [p for p, _ in skipped] == [str(tmp_path / "depth" / "00002.png")]


def test_a_non_rigid_pose_names_the_file_and_line(tmp_path):
    ps = poses(3)
    ps[1, :3, :3] *= 2.0  # a scaling, not a rotation
    write_seven_scenes(tmp_path, depths(3), ps)
    with pytest.raises(ValueError, match=r"frame-000001\.pose\.txt:1: not a rigid camera-to-world"):
        read_rgbd_folder(tmp_path)
    folder, skipped = skipped_by_on_error(tmp_path)
    assert [f.timestamp for f in folder.frames] == [0.0, 2.0] and len(skipped) == 1


def test_scannet_lost_tracking_pose_skips_that_frame(tmp_path):
    ds, ps = depths(3), poses(3)
    write_scannet(tmp_path, ds, ps)
    (tmp_path / "pose" / "1.txt").write_text(("-inf " * 4 + "\n") * 4)
    with pytest.raises(ValueError, match=r"pose[/\\]1\.txt:1: the pose holds NaN or inf"):
        read_rgbd_folder(tmp_path)
    folder, _ = skipped_by_on_error(tmp_path)
    assert [f.timestamp for f in folder.frames] == [0.0, 2.0]


def test_an_intrinsics_file_with_text_is_an_error_even_with_on_error(tmp_path):
    write_seven_scenes(tmp_path, depths(2), poses(2))
    (tmp_path / "camera-intrinsics.txt").write_text("585 0 320\n0 585 two-forty\n0 0 1\n")
    for on_error in (None, lambda path, exc: None):
        with pytest.raises(ValueError, match=r"camera-intrinsics\.txt:2: expected a row of"):
            read_rgbd_folder(tmp_path, on_error=on_error)
    (tmp_path / "camera-intrinsics.txt").write_text("585 0 320\n0 585 240\n")
    with pytest.raises(ValueError, match=r"camera-intrinsics\.txt:2: expected a 3x3"):
        read_rgbd_folder(tmp_path)


def test_a_camera_json_for_another_image_size_is_an_error(tmp_path):
    save(tmp_path / "depth" / "00000.png", depths(1)[0])
    open3d_json(tmp_path / "camera_kinect.json", 525, 525, 319.5, 239.5, width=640, height=480)
    with pytest.raises(ValueError, match=r"camera_kinect\.json is for 640x480 images"):
        read_rgbd_folder(tmp_path)
    open3d_json(tmp_path / "camera_kinect.json", 12.0, 12.0, 7.5, 5.5)
    folder = read_rgbd_folder(tmp_path)
    assert folder.sensor == "kinect_v1"  # the file's name says which camera
    assert implausible_settings([f.depth for f in folder.frames], folder.camera, folder.sensor)
    (tmp_path / "camera_kinect.json").write_text('{"width": 16,\n "height": }')
    with pytest.raises(ValueError, match=r"camera_kinect\.json:2: not valid JSON"):
        read_rgbd_folder(tmp_path)
