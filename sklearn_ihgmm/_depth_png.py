"""16-bit depth PNGs, read as stored: the one image reader of every folder layout."""

from __future__ import annotations

import os
import struct
import warnings
import zlib
from numbers import Integral

import numpy as np
from PIL import Image, UnidentifiedImageError

__all__ = ["MAX_PIXELS", "read_depth_png"]

#: Largest depth image the readers decode by default (``max_pixels``): 8K, 7680 x 4320,
#: the largest size docs/limits.rst measures (0.13 s, 66 MB as uint16). A bigger
#: header is refused before any pixel is decoded (a small PNG can declare a huge image).
MAX_PIXELS = 7680 * 4320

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
        before decoding); :data:`~sklearn_ihgmm.io.MAX_PIXELS` is 8K (7680 x 4320). None: no limit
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
