"""The TUM RGB-D layout: ``depth.txt`` or ``depth/<timestamp>.png``, ``groundtruth.txt``.

TUM's file formats (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats):
depth PNGs of 5000 units per metre, a listing of ``timestamp filename`` lines, and
camera-to-world poses ``timestamp tx ty tz qx qy qz qw``, each frame taking the row
nearest its time stamp.
"""

from __future__ import annotations

import warnings
from numbers import Integral
from pathlib import Path

import numpy as np

from ._depth_png import MAX_PIXELS, read_depth_png
from ._frames import DepthFrame, _nearest, quaternion_to_matrix

__all__ = ["read_tum_folder"]


def _read_listing(listing):
    """(timestamp, relative file) pairs of a TUM ``depth.txt``."""
    entries = []
    try:
        with open(listing, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{listing}: not a UTF-8 text file ({exc}); expected 'timestamp filename' lines."
        ) from None
    for number, line in enumerate(lines, start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split()
        try:
            if len(fields) < 2:
                raise ValueError
            timestamp = float(fields[0])
        except ValueError:
            raise ValueError(
                f"{listing}:{number}: expected 'timestamp filename', got {line!r}."
            ) from None
        if not np.isfinite(timestamp):
            raise ValueError(
                f"{listing}:{number}: the timestamp {fields[0]!r} is not a finite number "
                "of seconds."
            )
        entries.append((timestamp, fields[1]))
    return entries


def _read_png_names(root):
    entries = []
    for png in (root / "depth").glob("*.png"):
        if not png.is_file():  # e.g. a directory named 1.0.png
            continue
        try:
            timestamp = float(png.stem)
            if not np.isfinite(timestamp):  # nan.png, inf.png
                raise ValueError
            entries.append((timestamp, f"depth/{png.name}"))
        except ValueError:
            raise ValueError(
                f"{png}: the file name is not a timestamp; add a depth.txt listing "
                "'timestamp filename' lines."
            ) from None
    return sorted(entries)


def _read_groundtruth(path):
    """(timestamps, 4x4 poses) of a TUM ``groundtruth.txt``, sorted by time."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": below
            rows = np.loadtxt(path, comments="#", ndmin=2, dtype=np.float64)
    except ValueError as exc:
        raise ValueError(
            f"{path}: expected rows 'timestamp tx ty tz qx qy qz qw' ({exc})."
        ) from None
    if rows.shape[0] == 0 or rows.shape[1] != 8:
        raise ValueError(
            f"{path}: expected rows of 8 numbers 'timestamp tx ty tz qx qy qz qw', "
            f"got an array of shape {rows.shape}."
        )
    bad = np.flatnonzero(~np.all(np.isfinite(rows), axis=1))
    if bad.size:
        raise ValueError(
            f"{path}: data row {bad[0] + 1} holds NaN or inf ({rows[bad[0]].tolist()}); "
            "expected finite 'timestamp tx ty tz qx qy qz qw'."
        )
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    try:
        poses = np.stack([quaternion_to_matrix(r[1:4], r[4:8]) for r in rows])
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    return rows[:, 0], poses


def check_max_frames(max_frames):
    """A ValueError unless ``max_frames`` is None or a positive integer (every folder reader's)."""
    if max_frames is not None and (
        isinstance(max_frames, bool) or not isinstance(max_frames, Integral) or max_frames < 1
    ):
        raise ValueError(f"max_frames must be a positive integer or None, got {max_frames!r}.")


def read_tum_folder(path, max_frames=None, *, max_pixels=MAX_PIXELS, on_error=None):
    """Read the depth frames of a TUM RGB-D style folder, with poses if present.

    Frames are those listed in ``depth.txt`` ("timestamp filename" lines,
    ``#`` comments), in file order (listed images that are absent, as in a
    partial copy of a sequence, are skipped with a warning), or else the
    ``depth/*.png`` files whose names are time stamps, in time order. When the folder has a
    ``groundtruth.txt`` (``timestamp tx ty tz qx qy qz qw``, camera-to-world),
    each frame gets the pose with the nearest time stamp. Quaternions are
    normalised as read (:func:`quaternion_to_matrix`), so a pose stored with
    few digits (TUM keeps 4 decimals) still gives a rotation orthonormal to
    rounding, which every pose-taking function uses as is.

    Parameters
    ----------
    path : str or path-like
        The folder.
    max_frames : int or None, default=None
        Read only the first ``max_frames`` frames.
    max_pixels : int or None, default=MAX_PIXELS
        Largest image read, as in :func:`read_depth_png`.
    on_error : callable or None, default=None
        Called as ``on_error(path, exc)`` for an image that cannot be read
        (damaged, not a 16-bit depth image, too large...), which is then
        skipped; None raises the error (strict, the default).

    Returns
    -------
    frames : list of DepthFrame

    Raises
    ------
    FileNotFoundError
        If the folder is missing, has no depth frame at all, or an image
        vanishes between the listing and its reading.
    ValueError
        If a listing or the ground truth is malformed (not UTF-8 text, a
        line that is not 'timestamp filename', a timestamp or pose value that
        is NaN or inf, an all-zero quaternion), a ``depth/*.png`` name is not
        a finite timestamp, or an image is damaged or not a 16-bit depth image.
    OSError
        If a file exists but cannot be read (e.g. no read permission).

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from PIL import Image
    >>> from sklearn_ihgmm.io import read_tum_folder
    >>> root = tempfile.mkdtemp()
    >>> os.mkdir(os.path.join(root, "depth"))
    >>> for t in ("1.0", "2.0"):
    ...     path = os.path.join(root, "depth", t + ".png")
    ...     Image.fromarray(np.ones((2, 3), np.uint16)).save(path)
    >>> frames = read_tum_folder(root)
    >>> [(f.timestamp, f.depth.shape, f.pose) for f in frames]
    [(1.0, (2, 3), None), (2.0, (2, 3), None)]
    """
    root = Path(path)
    if not root.is_dir():
        raise FileNotFoundError(f"No TUM folder at {str(root)!r}.")
    check_max_frames(max_frames)
    listing = root / "depth.txt"
    entries = _read_listing(listing) if listing.is_file() else _read_png_names(root)
    if listing.is_file():
        # a partial copy of a sequence keeps the full listing: skip what is absent
        present = [(t, name) for t, name in entries if (root / name).is_file()]
        if entries and len(present) < len(entries):
            if not present:
                raise FileNotFoundError(
                    f"None of the {len(entries)} images listed in {str(listing)!r} exist "
                    f"(the first is {str(root / entries[0][1])!r})."
                )
            warnings.warn(
                f"{len(entries) - len(present)} of the {len(entries)} images listed in "
                f"{str(listing)!r} are missing; reading the {len(present)} present.",
                UserWarning,
                stacklevel=2,
            )
        entries = present
    if not entries:
        raise FileNotFoundError(
            f"No depth frames in {str(root)!r}: expected a depth.txt listing or depth/*.png files."
        )
    if max_frames is not None:
        entries = entries[:max_frames]
    groundtruth = root / "groundtruth.txt"
    times, poses = _read_groundtruth(groundtruth) if groundtruth.is_file() else (None, None)
    frames = []
    for timestamp, name in entries:
        file = root / name
        pose = None if times is None else poses[_nearest(times, timestamp)].copy()
        try:
            depth = read_depth_png(file, max_pixels=max_pixels)
        except (OSError, ValueError) as exc:
            if on_error is None:
                raise
            on_error(str(file), exc)
            continue
        frames.append(DepthFrame(timestamp, depth, pose, str(file)))
    return frames
