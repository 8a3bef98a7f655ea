"""Depth frames from ROS bags (ROS 1 ``.bag`` files, ROS 2 bag folders: sqlite3 or MCAP).

Read with ``rosbags`` (pure Python, the optional extra ``ros``). A depth topic is a
``sensor_msgs/Image`` topic of encoding ``16UC1`` (millimetres, as stored) or
``32FC1`` (metres); its camera comes from the ``sensor_msgs/CameraInfo`` topic
beside it (``.../camera_info``), and each frame's camera-to-world pose from
``/tf`` and ``/tf_static`` when the image's frame is in the transform tree.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ._frames import DepthFrame, _nearest, quaternion_to_matrix

__all__ = ["read_rosbag", "rosbag_topics", "is_rosbag"]

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
#: depth encodings and their stored units per metre
DEPTH_ENCODINGS = {"16UC1": 1000.0, "mono16": 1000.0, "32FC1": 1.0}
_DTYPES = {"16UC1": "u2", "mono16": "u2", "32FC1": "f4"}
_INSTALL = (
    "reading ROS bags needs the rosbags package: pip install 'sklearn-ihgmm[ros]' "
    "(or pip install rosbags)"
)


def is_rosbag(path):
    """Whether ``path`` is a ROS 1 bag file or a ROS 2 bag (folder with metadata.yaml)."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    if path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return True
    try:
        with open(path, "rb") as f:
            return f.read(13) == b"#ROSBAG V2.0\n"
    except OSError:
        return False


def _open(path):
    try:
        from rosbags.highlevel import AnyReader
    except ImportError as exc:
        raise ImportError(_INSTALL) from exc
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"No ROS bag at {str(path)!r}.")
    if path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        path = path.parent  # a ROS 2 bag is its folder
    if not is_rosbag(path):
        raise ValueError(
            f"{str(path)!r} is not a ROS bag: expected a ROS 1 .bag file (starting "
            "'#ROSBAG V2.0') or a ROS 2 bag folder with metadata.yaml."
        )
    from rosbags.typesys import Stores, get_typestore

    reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    try:
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags' errors have no common base
        raise ValueError(
            f"{str(path)!r}: cannot read the bag, it is damaged or truncated "
            f"({type(exc).__name__}: {exc})."
        ) from exc
    return reader


def rosbag_topics(path):
    """The image topics of a ROS bag: ``{topic: (message type, message count)}``.

    Parameters
    ----------
    path : str or path-like
        A ROS 1 ``.bag`` file or a ROS 2 bag folder (sqlite3 or MCAP).

    Returns
    -------
    topics : dict
        Every ``sensor_msgs/Image`` and ``sensor_msgs/CameraInfo`` topic, sorted.
    """
    reader = _open(path)
    try:
        return {
            c.topic: (c.msgtype, c.msgcount)
            for c in sorted(reader.connections, key=lambda c: c.topic)
            if c.msgtype in (IMAGE, CAMERA_INFO)
        }
    finally:
        reader.close()


def _describe(reader):
    images = sorted({c.topic for c in reader.connections if c.msgtype == IMAGE})
    return ", ".join(images) if images else "none"


def _image_array(msg, topic):
    """The pixels of a sensor_msgs/Image as stored: uint16 or float32, (height, width)."""
    encoding = msg.encoding
    if encoding not in _DTYPES:
        raise ValueError(
            f"topic {topic!r} holds {encoding!r} images, not depth: expected 16UC1 "
            "(millimetres) or 32FC1 (metres). Pick the depth topic (often "
            "/camera/depth/image_raw or .../aligned_depth_to_color/image_raw)."
        )
    dtype = np.dtype(_DTYPES[encoding]).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < w * dtype.itemsize or data.size < h * step:
        raise ValueError(
            f"topic {topic!r}: an image of {data.size} bytes is too short for "
            f"{w}x{h} pixels of {encoding} with rows of {step} bytes."
        )
    rows = data[: h * step].reshape(h, step)[:, : w * dtype.itemsize]
    return np.ascontiguousarray(rows).view(dtype).reshape(h, w).astype(dtype.newbyteorder("="))


def _stamp(header):
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def _transform(t):
    tr, q = t.transform.translation, t.transform.rotation
    return quaternion_to_matrix([tr.x, tr.y, tr.z], [q.x, q.y, q.z, q.w])


class _TfTree:
    """Transforms parent -> child over time, from /tf (timed) and /tf_static (always)."""

    def __init__(self):
        self.edges = {}  # child -> (parent, times list, matrices list)

    def add(self, t, static):
        child, parent = t.child_frame_id.lstrip("/"), t.header.frame_id.lstrip("/")
        entry = self.edges.setdefault(child, (parent, [], []))
        if entry[0] != parent:  # a re-parented frame: keep the first tree
            return
        entry[1].append(-np.inf if static else _stamp(t.header))
        entry[2].append(_transform(t))

    def pose(self, frame, time):
        """Pose of ``frame`` in the root of its tree at ``time`` (nearest stamps), or None."""
        frame = frame.lstrip("/")
        if frame not in self.edges:
            return None
        pose = np.eye(4)
        seen = set()
        while frame in self.edges and frame not in seen:
            seen.add(frame)
            parent, times, mats = self.edges[frame]
            if times[0] == -np.inf:
                m = mats[0]
            else:
                order = np.argsort(times, kind="stable")
                m = mats[order[_nearest(np.asarray(times)[order], time)]]
            pose = m @ pose
            frame = parent
        return pose


def read_rosbag(path, topic=None, *, camera_info_topic=None, max_frames=None):
    """Read the depth frames of a ROS bag, with camera and poses when the bag has them.

    Parameters
    ----------
    path : str or path-like
        A ROS 1 ``.bag`` file, or a ROS 2 bag folder (sqlite3 ``.db3`` or MCAP
        storage; the ``.db3``/``.mcap`` file inside it works too).
    topic : str or None, default=None
        The depth image topic (``sensor_msgs/Image``, encoding ``16UC1`` in
        millimetres or ``32FC1`` in metres); None takes the bag's only image topic.
    camera_info_topic : str or None, default=None
        The ``sensor_msgs/CameraInfo`` topic; by default ``camera_info`` beside
        the image topic, else the bag's only CameraInfo topic.
    max_frames : int or None, default=None
        Read only the first ``max_frames`` frames.

    Returns
    -------
    frames : list of DepthFrame
        In recording order. ``timestamp``: the image header's stamp (s);
        ``depth``: the pixels as stored (uint16 millimetres, or float32 metres);
        ``pose``: camera-to-world from ``/tf`` (the image's ``frame_id`` in the
        root frame of its tree, transforms at the nearest stamps) or None;
        ``camera``: an :class:`~sklearn_ihgmm.camera.Intrinsics` from the
        CameraInfo (depth scale 1000 for 16UC1, 1 for 32FC1), or None.

    Raises
    ------
    ImportError
        If ``rosbags`` is not installed (``pip install 'sklearn-ihgmm[ros]'``).
    FileNotFoundError
        If there is nothing at ``path``.
    ValueError
        If the path is not a bag, the bag is damaged or truncated, the topic is
        missing (the message lists the image topics), or it holds colour or
        other non-depth images.
    """
    from .camera import Intrinsics

    if max_frames is not None and (
        isinstance(max_frames, bool)
        or not isinstance(max_frames, (int, np.integer))
        or max_frames < 1
    ):
        raise ValueError(f"max_frames must be a positive integer or None, got {max_frames!r}.")
    reader = _open(path)
    try:
        images = [c for c in reader.connections if c.msgtype == IMAGE]
        if topic is None:
            names = sorted({c.topic for c in images})
            if len(names) != 1:
                raise ValueError(
                    f"{os.fspath(path)!r} has {len(names)} image topics ({_describe(reader)}): "
                    "pass topic= (ihgmm: --topic) to choose the depth one."
                )
            topic = names[0]
        chosen = [c for c in reader.connections if c.topic == topic]
        if not chosen:
            raise ValueError(
                f"{os.fspath(path)!r} has no topic {topic!r}; its image topics: "
                f"{_describe(reader)}."
            )
        if chosen[0].msgtype != IMAGE:
            raise ValueError(
                f"topic {topic!r} holds {chosen[0].msgtype} messages, not "
                f"sensor_msgs/Image; the image topics: {_describe(reader)}."
            )
        infos = [c for c in reader.connections if c.msgtype == CAMERA_INFO]
        if camera_info_topic is None:
            sibling = topic.rsplit("/", 1)[0] + "/camera_info"
            named = [c for c in infos if c.topic == sibling]
            camera_info_topic = (
                sibling if named else infos[0].topic if len({c.topic for c in infos}) == 1 else None
            )
        info_conns = [c for c in infos if c.topic == camera_info_topic]
        tf_conns = [
            c
            for c in reader.connections
            if c.msgtype == TF and c.topic.lstrip("/") in ("tf", "tf_static")
        ]
        tree = _TfTree()
        info = None
        raw = []  # (connection, message) of the images, in order
        try:
            for conn, _, data in reader.messages(connections=chosen + info_conns + tf_conns):
                msg = reader.deserialize(data, conn.msgtype)
                if conn.msgtype == IMAGE:
                    if max_frames is None or len(raw) < max_frames:
                        raw.append(msg)
                elif conn.msgtype == CAMERA_INFO:
                    info = info or msg
                else:
                    for t in msg.transforms:
                        tree.add(t, static=conn.topic.lstrip("/") == "tf_static")
        except ValueError:
            raise
        except Exception as exc:  # noqa: BLE001 - truncated chunks, bad records
            raise ValueError(
                f"{os.fspath(path)!r}: cannot read the bag, it is damaged or "
                f"truncated ({type(exc).__name__}: {exc})."
            ) from exc
    finally:
        reader.close()
    if not raw:
        raise ValueError(f"topic {topic!r} of {os.fspath(path)!r} has no messages.")
    frames = []
    for i, msg in enumerate(raw):
        depth = _image_array(msg, topic)
        camera = None
        if info is not None:
            k = np.asarray(info.k if hasattr(info, "k") else info.K, dtype=np.float64)
            if k.size == 9 and k[0] > 0 and k[4] > 0:
                camera = Intrinsics(k[0], k[4], k[2], k[5], DEPTH_ENCODINGS[msg.encoding])
        stamp = _stamp(msg.header)
        pose = tree.pose(msg.header.frame_id, stamp) if tree.edges else None
        frames.append(DepthFrame(stamp, depth, pose, f"{os.fspath(path)}:{topic}#{i}", camera))
    return frames
