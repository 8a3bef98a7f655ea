"""Reading 16-bit depth PNGs, TUM RGB-D style folders and ROS bags."""

from __future__ import annotations

import os
import struct
import warnings
import zlib
from numbers import Integral
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from ._frames import DepthFrame, _nearest, quaternion_to_matrix
from ._rosbag import read_rosbag, rosbag_topics

#: Largest depth image the readers decode by default (``max_pixels``): 8K, 7680 x 4320,
#: the largest size docs/limits.rst measures (0.13 s, 66 MB as uint16). A bigger
#: header is refused before any pixel is decoded (a small PNG can declare a huge image).
MAX_PIXELS = 7680 * 4320

__all__ = [
    "DepthFrame",
    "MAX_PIXELS",
    "read_depth_png",
    "read_tum_folder",
    "read_rosbag",
    "rosbag_topics",
    "quaternion_to_matrix",
]

_MODES = {
    "1": "1-bit black and white",
    "L": "8-bit greyscale",
    "LA": "8-bit greyscale with alpha",
    "P": "8-bit palette colour",
    "RGB": "8-bit RGB colour",
    "RGBA": "8-bit RGBA colour",
    "I": "32-bit integer",
    "F": "32-bit float",
}


def read_depth_png(path, *, max_pixels=MAX_PIXELS):
    """Read a 16-bit single-channel depth image, values unaltered.

    Parameters
    ----------
    path : str or path-like
        A 16-bit greyscale PNG (e.g. TUM RGB-D, ICL-NUIM, Redwood depth).
    max_pixels : int or None, default=MAX_PIXELS
        Refuse images with more pixels (width x height from the file's header,
        before decoding); :data:`MAX_PIXELS` is 8K (7680 x 4320). None: no limit
        of this package (Pillow's own, ``PIL.Image.MAX_IMAGE_PIXELS``, still applies).

    Returns
    -------
    depth : ndarray of shape (H, W), dtype uint16
        The stored values; divide by the data set's depth scale for metres.

    Raises
    ------
    FileNotFoundError
        If there is no file at ``path`` (also if it is a directory, or
        vanishes while being opened).
    ValueError
        If the file is not an image, is a damaged or truncated one, is not
        a 16-bit single-channel one, or has more than ``max_pixels`` pixels.
    OSError
        If the file exists but cannot be read (e.g. no read permission).

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from PIL import Image
    >>> from sklearn_ihgmm.io import read_depth_png
    >>> path = os.path.join(tempfile.mkdtemp(), "d.png")
    >>> Image.fromarray(np.array([[0, 5000], [65535, 1]], dtype=np.uint16)).save(path)
    >>> read_depth_png(path)
    array([[    0,  5000],
           [65535,     1]], dtype=uint16)
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        what = " (it is a directory)" if os.path.isdir(path) else ""
        raise FileNotFoundError(f"No depth image at {path!r}{what}.")
    max_pixels = _check_max_pixels(max_pixels)
    _check_png_size(path, max_pixels)
    try:
        with warnings.catch_warnings():  # the size is checked here, not by Pillow's warning
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img = Image.open(path)
    except Image.DecompressionBombError as exc:
        raise ValueError(
            f"{path!r}: {exc} Pillow refuses it before this package's limit; raise "
            "PIL.Image.MAX_IMAGE_PIXELS as well if the image is genuine."
        ) from None
    except FileNotFoundError:  # removed since the check above
        raise FileNotFoundError(f"No depth image at {path!r} (the file vanished).") from None
    except UnidentifiedImageError as exc:
        raise ValueError(
            f"{path!r} is not an image file Pillow can read; expected a 16-bit "
            "single-channel depth PNG."
        ) from exc
    except _DAMAGED as exc:
        _raise_damaged(path, exc)
    with img:
        _check_size(path, img.size, max_pixels)  # formats other than PNG: from Pillow's header
        mode = img.mode
        if mode.startswith("I;16") or (mode == "I" and _stored_16bit(img)):
            try:
                img.load()
                # I;16B is big-endian; astype gives native uint16, same values
                return np.asarray(img).astype(np.uint16)
            except _DAMAGED as exc:
                _raise_damaged(path, exc)
        kind = _MODES.get(mode, "an image")
        raise ValueError(
            f"{path!r} is not a 16-bit single-channel depth image: Pillow reads it as "
            f"{kind} (mode {mode!r}, {len(img.getbands())} channel(s), format {img.format}). "
            "Expected mode 'I;16', e.g. depth/*.png of TUM RGB-D rather than rgb/*.png."
        )


# what Pillow raises for a damaged file: OSError ("image file is truncated", "broken
# data stream"), SyntaxError ("broken PNG file"), zlib and struct errors, ...
_DAMAGED = (
    OSError,
    SyntaxError,
    ValueError,
    EOFError,
    struct.error,
    zlib.error,
    Image.DecompressionBombError,
)


def _check_max_pixels(max_pixels):
    if max_pixels is None:
        return None
    if isinstance(max_pixels, bool) or not isinstance(max_pixels, Integral) or max_pixels < 1:
        raise ValueError(f"max_pixels must be a positive integer or None, got {max_pixels!r}.")
    return int(max_pixels)


def _check_size(path, size, max_pixels):
    w, h = size
    if max_pixels is not None and w * h > max_pixels:
        raise ValueError(
            f"{path!r} is a {w}x{h} image ({w * h:,} pixels), above the limit of "
            f"{max_pixels:,} pixels (8K = 7680x4320 by default, see docs/limits.rst); "
            "pass max_pixels= (ihgmm: --max-pixels N) to read larger images."
        )


def _check_png_size(path, max_pixels):
    """Refuse a PNG whose header declares more than ``max_pixels``, before decoding."""
    if max_pixels is None:
        return
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError:
        return  # Pillow's open reports it
    if len(head) == 24 and head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        w, h = struct.unpack(">II", head[16:24])
        _check_size(path, (w, h), max_pixels)


def _raise_damaged(path, exc):
    """A ValueError for a damaged image; system errors (permissions, ...) as they are."""
    if isinstance(exc, OSError) and exc.errno is not None:
        raise exc  # a real I/O error: PermissionError, EIO, ...
    raise ValueError(
        f"{path!r} is a damaged or truncated image file ({type(exc).__name__}: {exc}); "
        "re-copy or re-export it as a 16-bit single-channel PNG."
    ) from exc


def _stored_16bit(img):
    """Whether an 'I' image comes from 16-bit samples (older Pillow opened 16-bit PNGs so)."""
    try:
        args = img.tile[0][3]
    except (IndexError, TypeError):
        return False
    rawmode = args[0] if isinstance(args, tuple) else args
    return isinstance(rawmode, str) and rawmode.startswith("I;16")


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
    if max_frames is not None and (
        isinstance(max_frames, bool) or not isinstance(max_frames, Integral) or max_frames < 1
    ):
        raise ValueError(f"max_frames must be a positive integer or None, got {max_frames!r}.")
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
