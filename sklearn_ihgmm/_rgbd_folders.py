"""RGB-D data sets read in the folder layouts they are distributed in.

:func:`read_rgbd_folder` recognises a folder's layout by the files it holds and reads
its depth frames, camera-to-world poses and camera; :data:`LAYOUTS` holds each layout's
depth scale, "no return" value, depth camera and the source of these conventions
(docs/datasets.rst tabulates them).

Every pose is camera-to-world, the camera looking along +z with x right and y down
(OpenCV's convention), as :class:`~sklearn_ihgmm.depth.DepthMapTransformer` uses it.
ICL-NUIM publishes ``fy = -480``; the package takes ``fy = +480``, which mirrors each
frame's points in y, so its poses ``T`` are read as ``M T M`` with
``M = diag(1, -1, 1, 1)``: the map is ICL-NUIM's world mirrored in y, and the frames
agree with each other exactly as with ``fy = -480``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._checks import check_rigid_pose
from ._depth_png import MAX_PIXELS, read_depth_png
from ._frames import DepthFrame, _nearest, quaternion_to_matrix
from ._tum import _read_groundtruth, check_max_frames, read_tum_folder
from .camera import Intrinsics

__all__ = ["LAYOUTS", "RGBDFolder", "read_rgbd_folder"]


@dataclass(frozen=True)
class Layout:
    """One folder layout: its name, what a folder must hold, and its conventions."""

    name: str
    needs: str
    depth_scale: float
    sensor: str | None  # a key of _plausible.SENSORS: a camera with a known depth range
    source: str  # where the conventions are documented
    invalid: int | None = None  # a stored value meaning "no return", besides 0


LAYOUTS = {
    "tum": Layout(
        "TUM RGB-D",
        "depth.txt or depth/<timestamp>.png, optional groundtruth.txt",
        5000.0,
        "kinect_v1",
        "TUM RGB-D file formats, https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats",
    ),
    "7scenes": Layout(
        "7-Scenes",
        "frame-<N>.depth.png with frame-<N>.pose.txt, optional camera-intrinsics.txt",
        1000.0,
        "kinect_v1",
        "Microsoft RGB-D Dataset 7-Scenes page (also 3DMatch and tsdf-fusion's data)",
        invalid=65535,
    ),
    "open3d": Layout(
        "Open3D / Redwood",
        "depth/*.png or rgbd.match, with trajectory.log and/or camera_*.json",
        1000.0,
        None,
        "Open3D's PinholeCameraIntrinsic JSON and Redwood's .log trajectory format, "
        "http://redwood-data.org/indoor/fileformat.html",
    ),
    "icl_nuim": Layout(
        "ICL-NUIM",
        "depth/<N>.png with pose.txt, or associations.txt with a *.gt.freiburg trajectory",
        5000.0,
        None,
        "ICL-NUIM page, https://www.doc.ic.ac.uk/~ahanda/VaFRIC/iclnuim.html",
    ),
    "scannet": Layout(
        "ScanNet",
        "depth/<N>.png with pose/<N>.txt, optional intrinsic/intrinsic_depth.txt",
        1000.0,
        "structure",
        "ScanNet's SensReader exporter, https://github.com/ScanNet/ScanNet/tree/master/SensReader",
    ),
    "replica": Layout(
        "Replica",
        "results/depth<N>.png with traj.txt, optional cam_params.json",
        6553.5,
        None,
        "NICE-SLAM's Replica release (configs/Replica/replica.yaml), "
        "https://github.com/cvg/nice-slam",
    ),
}

#: The cameras the data sets publish, used when a folder has no camera file of its own.
PUBLISHED_CAMERAS = {
    "7scenes": (585.0, 585.0, 320.0, 240.0),
    "icl_nuim": (481.2, 480.0, 319.5, 239.5),
    "replica": (600.0, 600.0, 599.5, 339.5),
}

_MIRROR_Y = np.diag([1.0, -1.0, 1.0, 1.0])


@dataclass(frozen=True, eq=False)
class RGBDFolder:
    """The frames of an RGB-D folder, with what its files say about them.

    Attributes
    ----------
    layout : str
        The layout recognised, e.g. ``"7-Scenes"`` (see :data:`~sklearn_ihgmm.io.LAYOUTS`).
    frames : list of DepthFrame
        In sequence order. Stored depth values, except that a layout's own
        "no return" value (7-Scenes' 65535) is set to 0, the package's one.
        Each frame's ``camera`` is this one.
    camera : Intrinsics or None
        The camera from the folder's own file, or the one the data set publishes,
        with the layout's depth scale; None when neither says (give the camera then).
    depth_scale : float
        The layout's stored depth units per metre (also when ``camera`` is None).
    sensor : str or None
        The kind of depth camera that took the frames, when the layout or its camera
        file says (a key of the range table the plausibility checks use).
    read : tuple of str
        What was read, e.g. ``("poses from trajectory.log", "camera from
        camera_primesense.json")``.
    """

    layout: str
    frames: list
    camera: Intrinsics | None
    depth_scale: float
    sensor: str | None
    read: tuple

    @property
    def summary(self):
        """One line: the layout, the number of frames, and what was read."""
        n = len(self.frames)
        return f"{self.layout} folder, {n} frame{'s' * (n != 1)}; " + ", ".join(self.read)


# ------------------------------------------------------------------ text files
def _text_lines(path):
    """(line number, stripped line) of a UTF-8 text file, blank and ``#`` lines left out."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a UTF-8 text file ({exc}).") from None
    return [
        (n, line.strip())
        for n, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]


def _numbers(path, n, line, text, what):
    """The ``n`` numbers of one line, or a ValueError naming the file and line."""
    fields = text.replace(",", " ").split()
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise ValueError(f"{path}:{line}: expected {what}, got {text!r:.80}.") from None
    if len(values) != n:
        raise ValueError(
            f"{path}:{line}: expected {what} ({n} numbers), got {len(values)}: {text!r:.80}."
        )
    return values


def _matrix(path, size, what):
    """A ``size`` x ``size`` matrix written one row a line; errors name the file and line."""
    lines = _text_lines(path)
    if len(lines) < size:
        where = f"{path}:{lines[-1][0]}" if lines else str(path)
        raise ValueError(
            f"{where}: expected {what}, {size} rows of {size} numbers; the file ends after "
            f"{len(lines)} row(s)."
        )
    rows = [_numbers(path, size, n, t, f"a row of {what}") for n, t in lines[:size]]
    if len(lines) > size:
        n, t = lines[size]
        raise ValueError(f"{path}:{n}: expected {what} of {size} rows; more follows: {t!r:.60}.")
    return np.array(rows), lines[0][0]


def _pose(matrix, where):
    """A camera-to-world 4x4 as read, once checked rigid; else the error, to raise or skip."""
    if not np.all(np.isfinite(matrix)):
        return ValueError(
            f"{where}: the pose holds NaN or inf (ScanNet writes -inf for frames its "
            "tracking lost); the frame has no usable pose."
        )
    try:
        check_rigid_pose(matrix)
    except ValueError as exc:
        return ValueError(f"{where}: not a rigid camera-to-world pose: {exc}")
    return matrix


def _pose_file(path, missing):
    """The pose of a one-matrix file (7-Scenes, ScanNet), or the error to raise or skip."""
    if not path.is_file():
        return ValueError(missing)
    try:
        matrix, line = _matrix(path, 4, "a 4x4 camera-to-world pose")
    except ValueError as exc:
        return exc
    return _pose(matrix, f"{path}:{line}")


def _intrinsics_3x3(k, path):
    """(fx, fy, cx, cy) of a pinhole matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
    if not (k[0, 0] > 0 and k[1, 1] > 0 and np.allclose(k[2], [0, 0, 1])):
        raise ValueError(
            f"{path}: not a pinhole camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with "
            f"positive focal lengths: {k.tolist()}."
        )
    return float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])


def _number_in_name(path, prefix=""):
    """The integer of a name such as ``frame-000012.depth.png`` or ``depth000012.png``."""
    match = re.fullmatch(re.escape(prefix) + r"(\d+)(?:\.depth)?\.png", path.name)
    return int(match.group(1)) if match else None


def _numbered(paths, prefix=""):
    """``(number, path)`` of the files named ``<prefix><number>...png``, in number order."""
    found = [(_number_in_name(p, prefix), p) for p in paths if p.is_file()]
    return sorted((n, p) for n, p in found if n is not None)


# ------------------------------------------------------------------- layouts
# Each reader returns (entries, read, camera, sensor): entries are (timestamp, depth file,
# pose) with the pose a 4x4, None (no pose) or a ValueError (a broken pose: raised, or
# the frame skipped by on_error); camera is (fx, fy, cx, cy, depth_scale, where) or None.


def _tum_read_and_camera(root):
    """What a TUM folder's reading says, and the camera its name gives (or None)."""
    read = [
        "frames from depth.txt" if (root / "depth.txt").is_file() else "frames from depth/*.png"
    ]
    if (root / "groundtruth.txt").is_file():
        read.append("poses from groundtruth.txt (nearest time stamp)")
    fr = re.search(r"(?<![a-z])(?:freiburg|fr)([123])(?![0-9])", root.resolve().name.lower())
    if not fr:
        return read, None
    # TUM names its sequences rgbd_dataset_freiburg<N>_<name>: the preset of that camera
    preset = Intrinsics.preset(f"tum_fr{fr.group(1)}")
    read.append(f"camera: the tum_fr{fr.group(1)} preset (freiburg{fr.group(1)} in the name)")
    return read, (preset.fx, preset.fy, preset.cx, preset.cy, preset.depth_scale, None)


def _read_seven_scenes(root):
    frames = _numbered(root.glob("frame-*.depth.png"), "frame-")
    entries = []
    for number, depth in frames:
        pose_file = depth.with_name(depth.name.replace(".depth.png", ".pose.txt"))
        missing = (
            f"{depth}: no {pose_file.name} beside it (every frame of a 7-Scenes folder has "
            "its camera-to-world pose in frame-<N>.pose.txt)."
        )
        entries.append((float(number), depth, _pose_file(pose_file, missing)))
    read = ["poses from frame-*.pose.txt"]
    camera = _camera_file_3x3(root / "camera-intrinsics.txt", 3, read, 1000.0)
    return entries, read, camera or _published("7scenes", read), "kinect_v1"


def _camera_file_3x3(path, size, read, depth_scale):
    if not path.is_file():
        return None
    k, _ = _matrix(path, size, f"a {size}x{size} camera matrix")
    fx, fy, cx, cy = _intrinsics_3x3(k[:3, :3], path)
    read.append(f"camera from {path.relative_to(path.parents[1]) if size == 4 else path.name}")
    return fx, fy, cx, cy, depth_scale, path


def _published(key, read):
    fx, fy, cx, cy = PUBLISHED_CAMERAS[key]
    read.append(f"camera: the published {LAYOUTS[key].name} one ({fx:g}, {fy:g}, {cx:g}, {cy:g})")
    return fx, fy, cx, cy, LAYOUTS[key].depth_scale, None


def _read_scannet(root):
    entries = []
    for number, depth in _numbered((root / "depth").glob("*.png")):
        missing = f"{depth}: no pose/{number}.txt (ScanNet's exporter writes one a frame)."
        entries.append((float(number), depth, _pose_file(root / "pose" / f"{number}.txt", missing)))
    read = ["poses from pose/*.txt"]
    camera = _camera_file_3x3(root / "intrinsic" / "intrinsic_depth.txt", 4, read, 1000.0)
    return entries, read, camera, "structure"


def _read_replica(root):
    frames = _numbered((root / "results").glob("depth*.png"), "depth")
    traj = root / "traj.txt"
    rows = _trajectory_rows(traj) if traj.is_file() else []
    entries = []
    for k, (number, depth) in enumerate(frames):
        if k < len(rows):
            pose = rows[k]
        else:
            pose = ValueError(
                f"{depth}: {traj.name} has {len(rows)} poses, none for frame {k} (one line of "
                "16 numbers, a row-major camera-to-world 4x4, per frame)."
            )
        entries.append((float(number), depth, pose))
    read = ["poses from traj.txt"]
    camera = None
    for path in (root / "cam_params.json", root.parent / "cam_params.json"):
        if path.is_file():
            camera = _replica_camera(path)
            read.append(f"camera from {'' if path.parent == root else '../'}cam_params.json")
            break
    return entries, read, camera or _published("replica", read), None


def _trajectory_rows(path):
    """Poses of a file of 16 numbers a line (row-major 4x4), each or its error."""
    rows = []
    for n, text in _text_lines(path):
        try:
            values = _numbers(path, 16, n, text, "a row-major 4x4 camera-to-world pose")
            rows.append(_pose(np.reshape(values, (4, 4)), f"{path}:{n}"))
        except ValueError as exc:
            rows.append(exc)
    return rows


def _read_json(path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg}).") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a UTF-8 text file ({exc}).") from None


def _replica_camera(path):
    """NICE-SLAM's ``cam_params.json``: ``{"camera": {"fx": .., "fy": .., "cx": .., "cy": ..,
    "scale": ..}}``."""
    spec = _read_json(path)
    cam = spec.get("camera") if isinstance(spec, dict) else None
    try:
        values = [float(cam[k]) for k in ("fx", "fy", "cx", "cy", "scale")]
    except (TypeError, KeyError, ValueError):
        raise ValueError(
            f'{path}: expected {{"camera": {{"fx", "fy", "cx", "cy", "scale"}}}} '
            "(NICE-SLAM's cam_params.json)."
        ) from None
    return (*values, path)


def _read_open3d(root):
    match = root / "rgbd.match"
    if match.is_file():  # "depth/00000.png color/00000.jpg" a line: the frames, in order
        depths = [root / text.split()[0] for _, text in _text_lines(match)]
        read = ["frames from rgbd.match"]
    else:
        depths = sorted(p for p in (root / "depth").glob("*.png") if p.is_file())
        read = ["frames from depth/*.png"]
    log = _trajectory_log_file(root)
    poses = [None] * len(depths)
    if log is not None:
        poses = _read_log(log, len(depths))
        read.append(f"poses from {log.name}")
    entries = []
    for k, (depth, pose) in enumerate(zip(depths, poses)):
        if not depth.is_file():
            pose = FileNotFoundError(f"{depth}: listed in rgbd.match but absent.")
        entries.append((float(k), depth, pose))
    camera, sensor = None, None
    jsons = sorted(root.glob("camera*.json")) + sorted(root.glob("intrinsic*.json"))
    if len(jsons) > 1:
        raise ValueError(
            f"{root}: several camera files ({', '.join(p.name for p in jsons)}); keep the one "
            "of these frames, or pass the camera on the command line."
        )
    if jsons:
        camera = _open3d_camera(jsons[0])
        read.append(f"camera from {jsons[0].name}")
        name = jsons[0].name.lower()
        sensor = (
            "primesense" if "primesense" in name else ("kinect_v1" if "kinect" in name else None)
        )
    return entries, read, camera, sensor


def _trajectory_log_file(root):
    if (root / "trajectory.log").is_file():
        return root / "trajectory.log"
    logs = [p for p in root.glob("*.log") if p.name != "odometry.log" and p.is_file()]
    return logs[0] if len(logs) == 1 else None  # odometry.log holds pairwise motions


def _read_log(path, n_frames):
    """Poses of an Open3D / Redwood ``.log``: per frame a line ``i j k`` then 4 rows.

    The entries are taken in file order, as Open3D reads them; a missing or broken
    entry is that frame's error.
    """
    lines = _text_lines(path)
    poses = []
    for start in range(0, len(lines), 5):
        first = lines[start][0]
        block = lines[start + 1 : start + 5]
        frame = len(poses)
        try:
            if len(lines[start][1].split()) != 3:
                raise ValueError(
                    f"{path}:{first}: expected the entry's line of three frame numbers "
                    f"('{frame} {frame} {frame + 1}'), got {lines[start][1]!r:.60}."
                )
            if len(block) < 4:
                raise ValueError(
                    f"{path}:{first}: the matrix of entry {frame} is truncated: {len(block)} of "
                    "its 4 rows are in the file."
                )
            rows = [_numbers(path, 4, n, t, "a row of a 4x4 pose") for n, t in block]
            poses.append(_pose(np.array(rows), f"{path}:{block[0][0]}"))
        except ValueError as exc:
            poses.append(exc)
    for frame in range(len(poses), n_frames):
        poses.append(
            ValueError(f"{path}: {len(poses)} entries, none for frame {frame} of {n_frames}.")
        )
    return poses[:n_frames]


def _open3d_camera(path):
    """Open3D's ``PinholeCameraIntrinsic`` JSON: width, height and the 3x3 matrix,
    column-major (``[fx, 0, 0, 0, fy, 0, cx, cy, 1]``)."""
    spec = _read_json(path)
    try:
        k = np.array([float(v) for v in spec["intrinsic_matrix"]]).reshape(3, 3).T
        size = (int(spec["width"]), int(spec["height"]))
    except (TypeError, KeyError, ValueError):
        raise ValueError(
            f'{path}: expected Open3D\'s PinholeCameraIntrinsic JSON: "width", "height" and '
            '"intrinsic_matrix" (9 numbers, column-major).'
        ) from None
    return (*_intrinsics_3x3(k, path), 1000.0, path, size)


def _read_icl_nuim(root):
    pose_txt = root / "pose.txt"
    read = []
    if pose_txt.is_file():  # tx ty tz qx qy qz qw a line, for depth/1.png, 2.png, ... in order
        frames = _numbered((root / "depth").glob("*.png"))
        rows = []
        for n, text in _text_lines(pose_txt):
            try:
                v = _numbers(pose_txt, 7, n, text, "'tx ty tz qx qy qz qw'")
                rows.append(_mirrored(v[:3], v[3:], f"{pose_txt}:{n}"))
            except ValueError as exc:
                rows.append(exc)
        entries = [
            (float(number), depth, rows[k] if k < len(rows) else _no_row(pose_txt, depth, rows))
            for k, (number, depth) in enumerate(frames)
        ]
        read.append("poses from pose.txt (mirrored in y for fy = +480)")
    else:  # the TUM-format release: associations.txt and <scene>.gt.freiburg
        stamps = []
        for n, text in _text_lines(root / "associations.txt"):
            fields = text.split()
            names = [i for i, f in enumerate(fields) if f.startswith("depth/")]
            try:
                stamps.append((float(fields[names[0] - 1]), root / fields[names[0]]))
            except (IndexError, ValueError):
                raise ValueError(
                    f"{root / 'associations.txt'}:{n}: expected 'timestamp depth/<N>.png "
                    f"timestamp rgb/<N>.png', got {text!r:.60}."
                ) from None
        trajectories = sorted(root.glob("*.gt.freiburg"))
        entries = [(t, depth, None) for t, depth in stamps]
        if trajectories:
            times, matrices = _read_groundtruth(trajectories[0])
            entries = [
                (t, depth, _MIRROR_Y @ matrices[_nearest(times, t)] @ _MIRROR_Y)
                for t, depth in stamps
            ]
            read.append(f"poses from {trajectories[0].name} (mirrored in y for fy = +480)")
    return entries, read, _published("icl_nuim", read), None


def _mirrored(t, q, where):
    try:
        return _MIRROR_Y @ quaternion_to_matrix(t, q) @ _MIRROR_Y
    except ValueError as exc:
        return ValueError(f"{where}: {exc}")


def _no_row(path, depth, rows):
    return ValueError(f"{depth}: {path.name} has {len(rows)} poses, none for this frame.")


# ----------------------------------------------------------------- recognition
def _layout_of(root):
    """The key of the layout ``root`` is in, or None."""
    if any(root.glob("frame-*.depth.png")):
        return "7scenes"
    if (root / "results").is_dir() and any((root / "results").glob("depth*.png")):
        return "replica"
    has_depth = (root / "depth").is_dir() and any((root / "depth").glob("*.png"))
    if has_depth and (root / "pose").is_dir():
        return "scannet"
    if (root / "rgbd.match").is_file() or (
        has_depth and (_trajectory_log_file(root) is not None or any(root.glob("camera*.json")))
    ):
        return "open3d"
    if has_depth and (root / "pose.txt").is_file():
        return "icl_nuim"
    if (root / "associations.txt").is_file() and any(root.glob("*.gt.freiburg")):
        return "icl_nuim"
    if (root / "depth.txt").is_file() or has_depth:
        return "tum"
    return None


def _no_layout_message(root):
    lines = "; ".join(f"{layout.name}: {layout.needs}" for layout in LAYOUTS.values())
    hint = ""
    seqs = sorted(p.name for p in root.glob("seq-*") if p.is_dir())
    if seqs:
        hint = f" It holds {', '.join(seqs[:3])}...: pass one of these 7-Scenes sequences."
    return (
        f"No depth frames in {str(root)!r}: no known layout matches.{hint} Known layouts: {lines}."
    )


def read_rgbd_folder(path, max_frames=None, *, layout=None, max_pixels=None, on_error=None):
    """Read an RGB-D data set's folder as it is distributed: depth frames, poses, camera.

    The layout is recognised from the folder's files: TUM RGB-D, 7-Scenes (and
    3DMatch), Open3D / Redwood, ICL-NUIM, ScanNet (as its exporter writes it) and
    Replica (as NICE-SLAM distributes it). See :doc:`/datasets` for each layout's
    files, units and pose convention, with their sources.

    Parameters
    ----------
    path : str or path-like
        The folder.
    max_frames : int or None, default=None
        Read only the first ``max_frames`` frames.
    layout : str or None, default=None
        A key of :data:`~sklearn_ihgmm.io.LAYOUTS` (``"tum"``, ``"7scenes"``, ``"open3d"``,
        ``"icl_nuim"``, ``"scannet"``, ``"replica"``) to skip the recognition.
    max_pixels : int or None, default=None
        Largest image read, as in :func:`~sklearn_ihgmm.io.read_depth_png`; None:
        :data:`~sklearn_ihgmm.io.MAX_PIXELS`.
    on_error : callable or None, default=None
        Called as ``on_error(path, exc)`` for a frame that cannot be used (an image
        that cannot be read, a pose file missing or broken for that frame), which
        is then skipped; None raises the error (strict, the default). A broken file
        that concerns every frame (a camera file) is always an error.

    Returns
    -------
    folder : RGBDFolder
        Frames, camera, depth scale, sensor and what was read (``folder.summary``).

    Raises
    ------
    FileNotFoundError
        If the folder is missing, or matches no layout (the message lists the
        layouts and what each needs).
    ValueError
        If a file is malformed; the message names the file and line.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from PIL import Image
    >>> from sklearn_ihgmm.io import read_rgbd_folder
    >>> root = tempfile.mkdtemp()
    >>> Image.fromarray(np.full((4, 6), 65535, np.uint16)).save(
    ...     os.path.join(root, "frame-000000.depth.png"))
    >>> with open(os.path.join(root, "frame-000000.pose.txt"), "w") as f:
    ...     _ = f.write("1 0 0 0\\n0 1 0 0\\n0 0 1 2\\n0 0 0 1\\n")
    >>> folder = read_rgbd_folder(root)
    >>> folder.layout, len(folder.frames)
    ('7-Scenes', 1)
    >>> for line in folder.read:
    ...     print(line)
    poses from frame-*.pose.txt
    camera: the published 7-Scenes one (585, 585, 320, 240)
    >>> int(folder.frames[0].depth.max()), float(folder.frames[0].pose[2, 3])  # 65535: none
    (0, 2.0)
    """
    root = Path(path)
    if not root.is_dir():
        raise FileNotFoundError(f"No folder at {str(root)!r}.")
    check_max_frames(max_frames)
    key = _layout_of(root) if layout is None else layout
    if key not in LAYOUTS:
        if layout is not None:
            raise ValueError(f"layout must be one of {', '.join(LAYOUTS)} or None, got {layout!r}.")
        raise FileNotFoundError(_no_layout_message(root))
    spec = LAYOUTS[key]
    max_pixels = MAX_PIXELS if max_pixels is None else max_pixels
    if key == "tum":  # the TUM reader of sklearn_ihgmm.io, as it was
        read, camera_spec = _tum_read_and_camera(root)
        camera = None if camera_spec is None else Intrinsics(*camera_spec[:5])
        frames = [
            DepthFrame(f.timestamp, f.depth, f.pose, f.path, camera)
            for f in read_tum_folder(root, max_frames, max_pixels=max_pixels, on_error=on_error)
        ]
        return RGBDFolder(spec.name, frames, camera, spec.depth_scale, spec.sensor, tuple(read))
    entries, read, camera_spec, sensor = _READERS[key](root)
    if not entries:
        raise FileNotFoundError(f"No depth frames in {str(root)!r} ({spec.name}: {spec.needs}).")
    camera = None if camera_spec is None else Intrinsics(*camera_spec[:5])
    frames = []
    for timestamp, file, pose in entries[:max_frames]:
        try:
            if isinstance(pose, Exception):
                raise pose
            depth = read_depth_png(file, max_pixels=max_pixels)
        except (OSError, ValueError) as exc:
            if on_error is None:
                raise
            on_error(str(file), exc)
            continue
        _check_size(camera_spec, depth, file)  # a camera file for other images: every frame
        if spec.invalid is not None:
            depth[depth == spec.invalid] = 0
        frames.append(DepthFrame(timestamp, depth, pose, str(file), camera))
    return RGBDFolder(spec.name, frames, camera, spec.depth_scale, sensor, tuple(read))


_READERS = {
    "7scenes": _read_seven_scenes,
    "open3d": _read_open3d,
    "icl_nuim": _read_icl_nuim,
    "scannet": _read_scannet,
    "replica": _read_replica,
}


def _check_size(camera_spec, depth, file):
    """A camera file that states its image size (Open3D's JSON) must fit the images."""
    if camera_spec is None or len(camera_spec) < 7:
        return
    width, height = camera_spec[6]
    if depth.shape != (height, width):
        raise ValueError(
            f"{camera_spec[5]} is for {width}x{height} images, {file} is "
            f"{depth.shape[1]}x{depth.shape[0]}: the camera file is not these frames'."
        )
