"""ROS bags in: frames written with rosbags' own writers read back bit for bit."""

import numpy as np
import pytest

from sklearn_ihgmm.io import read_rosbag, read_tum_folder, rosbag_topics

from .conftest import shared_data_dir

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore  # noqa: E402

DATA = shared_data_dir()
TOPIC = "/camera/depth/image_raw"
TUM = dict(fx=517.3, fy=516.5, cx=318.6, cy=255.3)


@pytest.fixture(scope="module")
def frames():
    """Three shared TUM frames with their ground-truth poses, or a synthetic stand-in."""
    if DATA is not None:
        with pytest.warns(UserWarning, match="are missing"):  # a partial copy of fr1/xyz
            return read_tum_folder(DATA / "tum_fr1_xyz", max_frames=3)
    from sklearn_ihgmm.datasets import make_depth_sequence
    from sklearn_ihgmm.io import DepthFrame

    seq = make_depth_sequence(3, width=160, height=120, seed=1)
    return [DepthFrame(float(t), d, p, f"s{i}")
            for i, (t, d, p) in enumerate(zip(seq.timestamps, seq.depth, seq.poses))]


def stamp(ts, t):
    Time = ts.types["builtin_interfaces/msg/Time"]
    return Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))


def header(ts, ros1, t, frame):
    Header = ts.types["std_msgs/msg/Header"]
    extra = {"seq": 0} if ros1 else {}
    return Header(stamp=stamp(ts, t), frame_id=frame, **extra)


def image_msg(ts, ros1, t, pixels, encoding):
    Image = ts.types["sensor_msgs/msg/Image"]
    data = np.frombuffer(np.ascontiguousarray(pixels).tobytes(), np.uint8)
    return Image(header=header(ts, ros1, t, "camera_depth_optical_frame"),
                 height=pixels.shape[0], width=pixels.shape[1], encoding=encoding,
                 is_bigendian=0, step=pixels.shape[1] * pixels.itemsize, data=data)


def info_msg(ts, ros1, t, h, w):
    Info = ts.types["sensor_msgs/msg/CameraInfo"]
    Roi = ts.types["sensor_msgs/msg/RegionOfInterest"]
    k = np.array([TUM["fx"], 0, TUM["cx"], 0, TUM["fy"], TUM["cy"], 0, 0, 1.0])
    names = ("D", "K", "R", "P") if ros1 else ("d", "k", "r", "p")
    arrays = dict(zip(names, (np.zeros(5), k, np.eye(3).ravel(), np.zeros(12))))
    return Info(header=header(ts, ros1, t, "camera_depth_optical_frame"), height=h, width=w,
                distortion_model="plumb_bob", **arrays, binning_x=0, binning_y=0,
                roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


def tf_msg(ts, ros1, t, pose):
    from scipy.spatial.transform import Rotation

    T = ts.types
    q = Rotation.from_matrix(pose[:3, :3]).as_quat()
    tr = T["geometry_msgs/msg/TransformStamped"](
        header=header(ts, ros1, t, "world"), child_frame_id="camera_depth_optical_frame",
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=pose[0, 3], y=pose[1, 3], z=pose[2, 3]),
            rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))
    return T["tf2_msgs/msg/TFMessage"](transforms=[tr])


def write_bag(path, frames, version, encoding="16UC1", storage=None, colour=False):
    """A bag of ``frames`` (+ CameraInfo and /tf) with rosbags' writer; returns the images."""
    ros1 = version == 1
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:  # rosbags' Noetic store has no tf2_msgs
        from rosbags.typesys import get_types_from_msg

        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                       "tf2_msgs/msg/TFMessage"))
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    writer = Writer1(path) if ros1 else Writer2(path, version=9, storage_plugin=storage)
    written = []
    with writer:
        conns = {}
        for topic, msgtype in ((TOPIC, "sensor_msgs/msg/Image"),
                               ("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo"),
                               ("/tf", "tf2_msgs/msg/TFMessage"),
                               ("/camera/color/image_raw", "sensor_msgs/msg/Image")):
            conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
        for f in frames:
            t = f.timestamp
            ns = int(round(t * 1e9))
            pixels = f.depth if encoding == "16UC1" else (f.depth / 5000.0).astype(np.float32)
            written.append(pixels)
            for topic, msg in ((TOPIC, image_msg(ts, ros1, t, pixels, encoding)),
                               ("/camera/depth/camera_info", info_msg(ts, ros1, t, *pixels.shape)),
                               ("/tf", tf_msg(ts, ros1, t, f.pose)),
                               ("/camera/color/image_raw",
                                image_msg(ts, ros1, t, np.zeros((4, 6), np.uint8), "rgb8"))):
                writer.write(conns[topic], ns, serialize(msg, conns[topic].msgtype))
    return written


BAGS = [(1, None, "x.bag"), (2, StoragePlugin.SQLITE3, "x_sqlite"),
        (2, StoragePlugin.MCAP, "x_mcap")]


@pytest.mark.parametrize("version, storage, name", BAGS)
@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
def test_frames_read_back_bit_for_bit(tmp_path, frames, version, storage, name, encoding):
    path = tmp_path / name
    written = write_bag(path, frames, version, encoding, storage)
    back = read_rosbag(path, topic=TOPIC)
    assert len(back) == len(frames)
    for f, pixels, b in zip(frames, written, back):
        assert b.depth.dtype == pixels.dtype and b.depth.shape == pixels.shape
        assert b.depth.tobytes() == pixels.tobytes()  # bit for bit
        assert abs(b.timestamp - f.timestamp) < 1e-6
        assert b.camera.fx == TUM["fx"] and b.camera.cy == TUM["cy"]
        assert b.camera.depth_scale == (1000.0 if encoding == "16UC1" else 1.0)
        # the pose from /tf is the written one, up to the float64 quaternion round trip
        np.testing.assert_allclose(b.pose, f.pose, atol=1e-12)
    assert read_rosbag(path, topic=TOPIC, max_frames=2)[-1].depth.tobytes() == written[1].tobytes()
    topics = rosbag_topics(path)
    assert topics[TOPIC] == ("sensor_msgs/msg/Image", len(frames))
    assert topics["/camera/depth/camera_info"][0] == "sensor_msgs/msg/CameraInfo"


def test_bag_errors(tmp_path, frames):
    path = tmp_path / "x.bag"
    write_bag(path, frames[:1], 1)
    with pytest.raises(ValueError, match=r"has no topic '/nope'; its image topics: "
                                         r"/camera/color/image_raw, /camera/depth/image_raw"):
        read_rosbag(path, topic="/nope")
    with pytest.raises(ValueError, match=r"holds 'rgb8' images, not depth: expected 16UC1"):
        read_rosbag(path, topic="/camera/color/image_raw")
    with pytest.raises(ValueError, match=r"has 2 image topics .*pass topic="):
        read_rosbag(path)
    with pytest.raises(ValueError, match=r"holds tf2_msgs/msg/TFMessage messages"):
        read_rosbag(path, topic="/tf")
    truncated = tmp_path / "cut.bag"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError, match=r"cut.bag': cannot read the bag, it is damaged or "
                                         r"truncated"):
        read_rosbag(truncated, topic=TOPIC)
    with pytest.raises(FileNotFoundError, match="No ROS bag at"):
        read_rosbag(tmp_path / "missing.bag")
    png = tmp_path / "x.png"
    png.write_bytes(b"\x89PNG....")
    with pytest.raises(ValueError, match="is not a ROS bag"):
        read_rosbag(png)


def test_missing_rosbags_says_how_to_install(tmp_path, frames, monkeypatch):
    import sys

    path = tmp_path / "x.bag"
    write_bag(path, frames[:1], 1)
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # import fails
    with pytest.raises(ImportError, match=r"pip install 'sklearn-ihgmm\[ros\]'"):
        read_rosbag(path, topic=TOPIC)


def test_cli_takes_bags(tmp_path, frames, capsys):
    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.cli import main
    from sklearn_ihgmm.depth import DepthMapTransformer

    path = tmp_path / "rec_mcap"
    write_bag(path, frames, 2, "16UC1", StoragePlugin.MCAP)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines()]
    assert [TOPIC, "sensor_msgs/msg/Image", str(len(frames)), "messages"] in rows
    assert "/camera/color/image_raw" in out
    out_dir = tmp_path / "models"
    # the camera comes from CameraInfo; the depth scale from the encoding (16UC1: mm)
    assert main(["compress", str(path), "--topic", TOPIC, "-o", str(out_dir)]) == 0
    out = capsys.readouterr().out
    assert f"{len(frames)} frames -> " in out
    blobs = sorted(out_dir.glob("*.ihgm"))
    assert len(blobs) == len(frames)
    t = DepthMapTransformer(**TUM, depth_scale=1000.0)
    expected = IHGaussianMixture().fit(t.fit_transform(frames[0].depth))
    got = IHGaussianMixture.from_bytes(blobs[0].read_bytes())
    assert got.n_components_ == expected.n_components_
    assert main(["fuse", str(path), "--topic", TOPIC, "-o", str(tmp_path / "m.ihgm")]) == 0
    assert f"{len(frames)} frames fused" in capsys.readouterr().out
    assert main(["map", str(path), "--topic", TOPIC, "-o", str(tmp_path / "g.ihgm"),
                 "--no-refit", "--picture", ""]) == 0
    assert f"{len(frames)} frames -> " in capsys.readouterr().out
    assert main(["compress", str(path), "--topic", "/nope", "-o", str(out_dir)]) == 1
    assert "has no topic '/nope'" in capsys.readouterr().err
