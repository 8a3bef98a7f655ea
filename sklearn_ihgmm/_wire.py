"""Compact, versioned binary encoding of Gaussian mixtures for thin radio links.

Every version starts with the 4-byte magic ``b"IHGM"`` and a version byte, and
every reader checks the version before anything else: a reader of version 1 that
meets a version-2 blob raises ``ValueError("Unknown GMM blob format version 2;
this reader knows version 1.")``, and this reader says of a version-3 blob that it
is newer and that a newer sklearn-ihgmm reads it.

:func:`to_bytes` writes the **oldest version that holds the record**: version 1
for a float16/float32/float64 mixture without a camera (so every deployed reader
keeps reading it), version 2 for the quantised precision, a camera block, free
space (a map's record) or a record kind other than a mixture. :func:`from_bytes`
reads both.

Layout of version 2 (every field little-endian)
-----------------------------------------------

A 24-byte header, an optional 48-byte camera block, then the body.

======  =====  =====================================================================
offset  type   field
======  =====  =====================================================================
0       4s     magic ``b"IHGM"``
4       u8     format version, ``2``
5       u8     record kind: ``1`` mixture, ``2`` map delta (body defined by
               :meth:`~sklearn_ihgmm.GaussianMixtureMap.delta`)
6       u8     precision code: ``1`` float16, ``2`` float32, ``3`` float64,
               ``4`` quantized (3-D only)
7       u8     dimension ``d``, ``1 <= d <= 255``
8       u8     flags: bit 0 set = a camera block follows the header; bit 7 set =
               the body starts with a free-space block; the other bits
               are ``0`` (a reader refuses a blob with a bit it does not know)
9       3x     reserved, ``0``
12      u32    component count ``K`` (component records in the body)
16      u32    body length in bytes
20      u32    CRC-32 (``zlib.crc32``) of bytes 0-19 followed by every byte
               from offset 24 to the end (camera block and body)
24      ...    camera block (if flag bit 0), then the body
======  =====  =====================================================================

Camera block (48 bytes): the camera the record's frame was taken with, and the
frame its coordinates are in.

======  =====  =====================================================================
offset  type   field
======  =====  =====================================================================
0       5 f64  ``fx``, ``fy``, ``cx``, ``cy`` (pixels), depth scale (stored units
               per metre): an :class:`~sklearn_ihgmm.Intrinsics`
40      u16    image width (pixels, >= 1)
42      u16    image height (pixels, >= 1)
44      u8     pose frame of the coordinates: ``0`` camera (the model renders at
               the identity pose), ``1`` world
45      3x     reserved, ``0``
======  =====  =====================================================================

Free-space block (``ceil(K / 8)`` bytes, the first of the body, counted in its length):
which of the body's ``K`` component records are free space, one bit each, least
significant bit first (``numpy.packbits(..., bitorder="little")``): ``0`` occupied (a
surface), ``1`` free space; the padding bits are ``0``. Without the block every
component is occupied, so records written before it read as they always did, and a
reader that predates it refuses the flag ("unknown header flags") rather than take free
space for surfaces. It is written only when a record is free space, by map deltas and by a
map's mixture record (:meth:`GaussianMixtureMap.to_bytes
<sklearn_ihgmm.maps.GaussianMixtureMap.to_bytes>` of a map with free space). The
records of both hold masses (points each component stands for; free space in the same
units), not shares, because occupancy weighs them against the fixed weight of
"unknown": a receiver restores each component as the sender holds it
(:meth:`GaussianMixtureMap.from_bytes <sklearn_ihgmm.maps.GaussianMixtureMap.from_bytes>`).
:func:`from_bytes` of such a mixture record returns its surfaces, the occupied records,
their masses renormalised into weights, so every mixture reader (render, mesh,
registration) takes a map file with free space for the map of its surfaces.

Body of a mixture (kind 1): the components (:func:`encode_components`).
With a float precision, ``K`` records of ``1 + d + d (d + 1) / 2`` floats
exactly as in version 1 (weight, mean, upper triangle of the covariance's upper
Cholesky factor). With ``quantized``: a 52-byte quantisation block (``lo`` and
``step`` of the mean grid, 3 float32 each; the log-eigenvalue ranges
``log_lo``, ``log_hi``, 3 float32 each, by ascending rank; ``mass_step``, one
float32), then ``K`` records of 16 bytes, a 128-bit little-endian integer whose
bit fields, least significant first, are: mean x, y, z (14 bits each, grid
codes), mass (10), log-eigenvalues by ascending rank (10, 11, 11), index of the
quaternion's largest component (2), the other three quaternion components
(14 each, code 8191 is 0). :mod:`sklearn_ihgmm._quantized` explains the choices; a mixture of
``K`` components takes ``24 + 52 + 16 K`` bytes (``+ 48`` with a camera).

Body of a map delta (kind 2): defined by the map's ``delta`` method; it frames
its body with :func:`pack_record` and reads it back with :func:`unpack_record`,
and encodes its components with :func:`encode_components`.

Layout of version 1 (every field little-endian)
-----------------------------------------------

A 16-byte header followed by ``K`` fixed-size component records.

======  =====  =====================================================================
offset  type   field
======  =====  =====================================================================
0       4s     magic ``b"IHGM"``
4       u8     format version, ``1``
5       u8     precision code: ``1`` float16, ``2`` float32, ``3`` float64
6       u8     dimension ``d`` (3 for point clouds), ``1 <= d <= 255``
7       u8     reserved, ``0``
8       u32    component count ``K >= 1``
12      u32    CRC-32 (``zlib.crc32``) of bytes 0-11 followed by the records
16      ...    ``K`` records of ``1 + d + d (d + 1) / 2`` floats of the precision:
               weight, mean (``d`` values), then the upper triangle, row by row
               (``numpy.triu_indices(d)`` order: ``U00 U01 U02 U11 U12 U22`` in
               3-D), of the upper Cholesky factor ``U`` of the covariance,
               ``Sigma = U^T U`` with a positive diagonal
======  =====  =====================================================================

In 3-D a record is 10 values: 40 bytes in float32, 20 in float16, 80 in
float64, and a mixture of ``K`` components takes ``16 + 40 K`` bytes in
float32 (:func:`nbytes`).

Why the Cholesky factor and not the covariance
    Depth-map components are flat: a wall's covariance has eigenvalues like
    ``(0.3, 0.1, 1e-6)`` m^2. Rounding its *entries* to float32 (relative
    ``6e-8`` of 0.3, i.e. ``2e-8`` m^2) still leaves it positive definite, but
    float16 (relative ``5e-4``: ``1.5e-4`` m^2, a hundred times the smallest
    eigenvalue) turns it indefinite, and a receiver would have to guess a repair.
    Any ``U`` with a positive diagonal gives a positive-definite ``U^T U``, so
    rounding the factor perturbs the Gaussian but can never break it; the
    encoder only floors each diagonal entry at ``1e-7`` times the largest
    entry of its row (and the smallest normal number of the precision), so
    that the decoded covariance also factorises in float64. The record has
    the same ``d (d + 1) / 2`` values as a covariance triangle.

Decoding
    Weights are renormalised to sum to one (float16 rounding moves the sum by
    up to ~1e-3); a positive weight too small for the precision is stored as
    its smallest positive number so that no component is lost. Every
    malformed blob raises a :class:`ValueError` that says what is wrong:
    truncated header, wrong magic, unknown version, unknown precision code,
    a non-zero reserved byte, a zero dimension or count, a length that does
    not match the count, a CRC mismatch (a corrupted byte), non-finite
    values, negative weights or weights summing to zero, and a Cholesky
    diagonal that is not positive or a covariance that does not factorise
    (not positive definite). The CRC catches random corruption that would
    otherwise decode to a silently wrong model.

Effect of the precision (measured)
    Per frame, ``IHGaussianMixture()`` fitted on the 0.1 m voxel-filtered
    camera-frame points, encoded, decoded and rebuilt with
    :func:`~sklearn_ihgmm._mixture.fitted_from_params`; R is
    :func:`~sklearn_ihgmm.metrics.reconstruction_accuracy` and H the mean
    log-likelihood of the frame's points, averaged over the frames (the table
    is in docs/exchange.rst, from ``benchmarks/bench_exchange.py``).

    float32 changes H by at most 3.4e-7 and R not at all on any frame.
    float16 halves the size for a mean loss of 0.001-0.005 nats of H per
    point (at most 0.003 on a TUM frame, 0.010 on a synthetic one) and R
    within +-0.0023 per frame. By contrast, rounding the covariance
    *entries* to float16 makes 3 of the 815 TUM covariances indefinite
    (smallest eigenvalues go down to ``reg_covar = 1e-6``), which is why the
    factor is stored.

Examples
--------
>>> import numpy as np
>>> from sklearn_ihgmm._wire import to_bytes, from_bytes
>>> blob = to_bytes([1.0], [[0.0, 0.0, 2.0]], [np.diag([0.04, 0.01, 1e-6])])
>>> len(blob), blob[:4], blob[4]
(56, b'IHGM', 1)
>>> w, m, c = from_bytes(blob)
>>> w.tolist(), m.tolist()
([1.0], [[0.0, 0.0, 2.0]])
>>> bool(np.allclose(c[0], np.diag([0.04, 0.01, 1e-6]), rtol=1e-6))
True
>>> q = to_bytes([1.0], [[0.0, 0.0, 2.0]], [np.diag([0.04, 0.01, 1e-6])], "quantized")
>>> len(q), q[4]
(92, 2)
"""

import struct
import zlib
from collections import namedtuple

import numpy as np

from . import _quantized
from ._checks import check_mixture
from .camera import CameraInfo, Intrinsics

__all__ = [
    "CAMERA_SIZE",
    "HEADER_SIZE",
    "HEADER_SIZE_V2",
    "KINDS",
    "MAGIC",
    "PRECISIONS",
    "VERSION",
    "BlobHeader",
    "decode_components",
    "encode_components",
    "from_bytes",
    "nbytes",
    "pack_record",
    "read_header",
    "to_bytes",
    "unpack_record",
]

MAGIC = b"IHGM"
#: The newest version this module reads and writes (it also reads version 1).
VERSION = 2
HEADER_SIZE = 16  # version 1
HEADER_SIZE_V2 = 24
CAMERA_SIZE = 48
_HEADER = struct.Struct("<4sBBBBII")  # v1: magic, version, precision, d, reserved, K, crc
_HEADER_V2 = struct.Struct("<4sBBBBB3sIII")  # magic version kind precision d flags - K len crc
_CAMERA = struct.Struct("<5dHHB3s")
#: Precision name -> code in the header (``quantized`` is version 2 and 3-D only).
PRECISIONS = {"float16": 1, "float32": 2, "float64": 3, "quantized": 4}
#: Record kind name -> code in a version-2 header.
KINDS = {"mixture": 1, "delta": 2}
_FRAMES = {"camera": 0, "world": 1}
_DTYPES = {1: np.dtype("<f2"), 2: np.dtype("<f4"), 3: np.dtype("<f8")}
_QUANTIZED = 4
_NAMES = {code: name for name, code in PRECISIONS.items()}
_KIND_NAMES = {code: name for name, code in KINDS.items()}
_FRAME_NAMES = {code: name for name, code in _FRAMES.items()}
_FLAG_CAMERA = 1
_FLAG_FREE = 0x80  # a free-space block: one bit per component, 1 = free space
_DIAG_RTOL = 1e-7  # diagonal floor of U relative to its row, see the module docstring

assert _HEADER.size == HEADER_SIZE and _HEADER_V2.size == HEADER_SIZE_V2
assert _CAMERA.size == CAMERA_SIZE

#: What a blob's header says (:func:`read_header`); ``camera`` is a
#: :class:`~sklearn_ihgmm.camera.CameraInfo` or None, ``nbytes`` the blob's length.
_Header = namedtuple("BlobHeader", "version kind precision n_features n_components camera nbytes")


class BlobHeader(_Header):
    """The header's fields, and ``free``: the free-space block (a bool per component,
    True for free space) or None (every component occupied), an attribute outside the
    tuple so that the tuple stays what it was."""

    def __new__(cls, *fields, free=None):
        header = super().__new__(cls, *fields)
        header.free = free
        return header


def _record_size(d):
    return 1 + d + d * (d + 1) // 2


def _body_size(n_components, n_features, code):
    if code == _QUANTIZED:
        return _quantized.BLOCK_SIZE + n_components * _quantized.RECORD_SIZE
    return n_components * _record_size(n_features) * _DTYPES[code].itemsize


def nbytes(n_components, n_features=3, precision="float32", camera=False, free_space=False):
    """Size in bytes of the encoding of a mixture.

    Parameters
    ----------
    n_components : int
    n_features : int, default=3
    precision : {"float16", "float32", "float64", "quantized"}, default="float32"
    camera : bool, default=False
        Whether the blob carries a camera block.
    free_space : bool, default=False
        Whether some of the ``n_components`` records are free space (a map's record
        with a free-space block of ``ceil(K / 8)`` bytes).

    Returns
    -------
    size : int
        Version 1 (float precision, no camera, no free space): ``16 + K (1 + d + d (d
        + 1) / 2) itemsize``; version 2: ``24`` (``+ 48`` with a camera, ``+ ceil(K /
        8)`` with free space) plus the body, ``52 + 16 K`` when quantized.

    Examples
    --------
    >>> from sklearn_ihgmm._wire import nbytes
    >>> nbytes(50), nbytes(50, precision="float16"), nbytes(50, precision="quantized")
    (2016, 1016, 876)
    """
    code = _precision_code(precision)
    body = _body_size(int(n_components), int(n_features), code)
    if code != _QUANTIZED and not camera and not free_space:
        return HEADER_SIZE + body
    block = (int(n_components) + 7) // 8 if free_space else 0
    return HEADER_SIZE_V2 + (CAMERA_SIZE if camera else 0) + block + body


def _precision_code(precision):
    if not isinstance(precision, str) or precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(PRECISIONS)}; got {precision!r}.")
    return PRECISIONS[precision]


def _crc(head, payload):
    return zlib.crc32(payload, zlib.crc32(head)) & 0xFFFFFFFF


def _upper_factors(covariances):
    """Upper ``U`` with ``C = U^T U``, positive diagonal, for each covariance."""
    L = np.linalg.cholesky(covariances)  # lower, C = L L^T
    return np.swapaxes(L, 1, 2)


def _check_components(masses, means, covariances):
    """(masses, means, covariances) of decoded float64 values, or ValueError."""
    if not (
        np.all(np.isfinite(masses))
        and np.all(np.isfinite(means))
        and np.all(np.isfinite(covariances))
    ):
        raise ValueError("Corrupt GMM blob: it holds non-finite values (NaN or inf).")
    if np.any(masses < 0):
        raise ValueError(
            f"Corrupt GMM blob: negative weight {masses.min()!r} "
            f"(component {int(np.argmin(masses))})."
        )
    total = masses.sum()
    if not total > 0:
        raise ValueError("Corrupt GMM blob: the weights sum to zero.")
    try:
        _, means, covariances = check_mixture(masses / total, means, covariances)
    except ValueError as exc:
        raise ValueError(f"Corrupt GMM blob: {exc}") from None
    return masses.copy(), means, covariances


def _covariances_from_factors(factors):
    diag = np.diagonal(factors, axis1=1, axis2=2)
    if np.any(diag <= 0):
        k = int(np.argwhere(diag <= 0)[0, 0])
        raise ValueError(
            f"Corrupt GMM blob: covariance {k} is not positive definite (its Cholesky "
            "factor has a diagonal entry <= 0)."
        )
    return np.einsum("kji,kjl->kil", factors, factors)  # U^T U


# ------------------------------------------------------------------ components
def encode_components(weights, means, covariances, precision="float32"):
    """The component records of a body (version-1 records or the quantised block).

    Parameters
    ----------
    weights : array-like of shape (n_components,)
        Non-negative masses; any positive scale (a map delta's point counts, a
        mixture's weights). They are stored as given, not renormalised.
    means : array-like of shape (n_components, n_features)
    covariances : array-like of shape (n_components, n_features, n_features)
        Symmetric positive definite.
    precision : {"float32", "float16", "float64", "quantized"}, default="float32"

    Returns
    -------
    body : bytes
        ``K (1 + d + d (d + 1) / 2) itemsize`` bytes, or ``52 + 16 K`` when quantized.

    Raises
    ------
    ValueError
        As :func:`to_bytes`.
    """
    code = _precision_code(precision)
    weights = np.array(weights, dtype=np.float64)  # any scale: check the shares
    if weights.ndim == 1 and weights.size and np.all(np.isfinite(weights)) and weights.sum() > 0:
        shares = weights / weights.sum()
    else:
        shares = weights
    _, means, covariances = check_mixture(shares, means, covariances)
    return _encode_checked(np.asarray(weights, dtype=np.float64), means, covariances, code)


def _encode_checked(weights, means, covariances, code):
    """:func:`encode_components` of parameters already checked."""
    precision = _NAMES[code]
    k, d = means.shape
    if d > 255:
        raise ValueError(f"The wire format holds at most 255 features; got {d}.")
    if k > 0xFFFFFFFF:  # pragma: no cover - would not fit in memory anyway
        raise ValueError(f"Too many components for the wire format: {k}.")
    if code == _QUANTIZED:
        if d != 3:
            raise ValueError(
                f"precision='quantized' holds 3-D mixtures only; got {d}-D (use float32)."
            )
        body = _quantized.encode(weights, means, covariances)
        decode_components(body, k, d, precision)  # the receiver must be able to decode it
        return body
    dtype = _DTYPES[code]
    U = _upper_factors(covariances)
    # floor the diagonal so that the rounded factor stays well conditioned
    info = np.finfo(dtype)
    rows = np.max(np.abs(U), axis=2)
    idx = np.arange(d)
    U[:, idx, idx] = np.maximum(U[:, idx, idx], np.maximum(_DIAG_RTOL * rows, info.tiny))
    iu = np.triu_indices(d)
    records = np.empty((k, _record_size(d)))
    records[:, 0] = weights
    records[:, 1 : 1 + d] = means
    records[:, 1 + d :] = U[:, iu[0], iu[1]]
    limit = float(info.max)
    if np.max(np.abs(records)) > limit:
        raise ValueError(
            f"A value ({np.max(np.abs(records)):.6g}) exceeds the range of {precision} "
            f"(max {limit:.6g}); use precision='float32' or move the model near the origin."
        )
    stored = records.astype(dtype)
    # a positive weight must not round to zero
    smallest = np.array(info.smallest_subnormal, dtype=dtype)
    stored[:, 0] = np.where((records[:, 0] > 0) & (stored[:, 0] == 0), smallest, stored[:, 0])
    body = stored.tobytes()
    try:  # the receiver must be able to decode what we send
        decode_components(body, k, d, precision)
    except ValueError:
        raise ValueError(
            f"A covariance is too ill-conditioned to be encoded in {precision}; "
            "use a higher precision or a larger reg_covar."
        ) from None
    return body


def decode_components(body, n_components, n_features, precision):
    """(masses, means, covariances) of a body written by :func:`encode_components`.

    Parameters
    ----------
    body : bytes
        Exactly the encoded records (the caller has checked its length, e.g. with
        :func:`unpack_record`).
    n_components, n_features : int
    precision : str
        A key of :data:`PRECISIONS`.

    Returns
    -------
    masses : ndarray of shape (n_components,)
        As stored (not renormalised), non-negative, summing to more than 0.
    means : ndarray of shape (n_components, n_features)
    covariances : ndarray of shape (n_components, n_features, n_features)
        Symmetric positive definite; all float64.

    Raises
    ------
    ValueError
        For a body of the wrong length or values that do not make a mixture.
    """
    code = _precision_code(precision)
    k, d = int(n_components), int(n_features)
    expected = _body_size(k, d, code)
    if len(body) != expected:
        raise ValueError(
            f"Corrupt GMM blob: {len(body)} bytes of components, {k} components "
            f"of dimension {d} in {precision} need {expected}."
        )
    with np.errstate(all="ignore"):  # corrupt values are reported, not warned about
        if code == _QUANTIZED:
            if d != 3:
                raise ValueError(
                    f"Corrupt GMM blob: a quantized record of dimension {d} "
                    "(it holds 3-D mixtures only)."
                )
            try:
                masses, means, covariances = _quantized.decode(body, k)
            except ValueError as exc:
                raise ValueError(f"Corrupt GMM blob: {exc}") from None
        else:
            records = np.frombuffer(body, dtype=_DTYPES[code]).reshape(k, _record_size(d))
            records = records.astype(np.float64)
            iu = np.triu_indices(d)
            factors = np.zeros((k, d, d))
            factors[:, iu[0], iu[1]] = records[:, 1 + d :]
            masses, means = records[:, 0], records[:, 1 : 1 + d]
            if not np.all(np.isfinite(records)):
                raise ValueError("Corrupt GMM blob: it holds non-finite values (NaN or inf).")
            covariances = _covariances_from_factors(factors)
        return _check_components(masses, means, covariances)


# ------------------------------------------------------------------ camera block
def _pack_camera(camera):
    if not isinstance(camera, CameraInfo):
        raise TypeError(f"camera must be a CameraInfo or None; got {type(camera).__name__}.")
    c = camera.intrinsics
    return _CAMERA.pack(
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.depth_scale,
        camera.width,
        camera.height,
        _FRAMES[camera.frame],
        b"\0\0\0",
    )


def _unpack_camera(block):
    fx, fy, cx, cy, scale, width, height, frame, reserved = _CAMERA.unpack(block)
    if reserved != b"\0\0\0":
        raise ValueError("Corrupt GMM blob: camera block: reserved bytes are not 0.")
    if frame not in _FRAME_NAMES:
        raise ValueError(
            f"Corrupt GMM blob: camera block: unknown pose frame code {frame} (0 camera, 1 world)."
        )
    try:
        return CameraInfo(Intrinsics(fx, fy, cx, cy, scale), width, height, _FRAME_NAMES[frame])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"Corrupt GMM blob: camera block: {exc}") from None


# ------------------------------------------------------------------ framing
def pack_record(kind, body, *, precision, n_features, n_components, camera=None, free=None):
    """A version-2 blob: header, optional camera block, ``body``, CRC-32 over all.

    This is the framing every version-2 record shares (the mixture of
    :func:`to_bytes`; the map delta of ``GaussianMixtureMap.delta``, whose body
    its own method defines); :func:`unpack_record` checks it and returns the body.

    Parameters
    ----------
    kind : {"mixture", "delta"}
    body : bytes-like
        The record's body, at most ``2**32 - 1`` bytes.
    precision : str
        A key of :data:`PRECISIONS`: how the body's components are stored.
    n_features : int
        Dimension, 1 to 255.
    n_components : int
        Number of component records in the body, 0 to ``2**32 - 1``.
    camera : CameraInfo or None, default=None
    free : array-like of bool, shape (n_components,), or None, default=None
        Which component records are free space: a free-space block is written when
        one of them is, none otherwise (all occupied).

    Returns
    -------
    blob : bytes
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {sorted(KINDS)}; got {kind!r}.")
    code = _precision_code(precision)
    if not 1 <= int(n_features) <= 255:
        raise ValueError(f"n_features must be in [1, 255]; got {n_features}.")
    if not 0 <= int(n_components) <= 0xFFFFFFFF:
        raise ValueError(f"n_components must be in [0, 2**32 - 1]; got {n_components}.")
    body = bytes(body)
    if len(body) > 0xFFFFFFFF:  # pragma: no cover - 4 GB
        raise ValueError(f"The body is too long for the wire format: {len(body)} bytes.")
    extra = b"" if camera is None else _pack_camera(camera)
    flags = _FLAG_CAMERA if camera is not None else 0
    if free is not None:
        free = np.asarray(free).reshape(-1)
        if free.shape[0] != int(n_components) or not np.isin(free, (0, 1)).all():
            raise ValueError(
                f"free must hold a bool for each of the {n_components} components; got "
                f"{free.shape[0]} values."
            )
        if free.any():  # counted in the body's length: older readers then reach the flags
            body = np.packbits(free.astype(bool), bitorder="little").tobytes() + body
            flags |= _FLAG_FREE
    head = _HEADER_V2.pack(
        MAGIC,
        2,
        KINDS[kind],
        code,
        int(n_features),
        flags,
        b"\0\0\0",
        int(n_components),
        len(body),
        0,
    )[:20]
    rest = extra + body
    return head + struct.pack("<I", _crc(head, rest)) + rest


def _as_bytes(data):
    try:
        return bytes(memoryview(data))
    except TypeError:
        raise TypeError(
            f"data must be bytes-like (bytes, bytearray, memoryview); got {type(data).__name__}."
        ) from None


def _check_magic_and_version(data):
    if len(data) < HEADER_SIZE:
        raise ValueError(
            f"Truncated GMM blob: {len(data)} bytes, shorter than the {HEADER_SIZE}-byte header."
        )
    if data[:4] != MAGIC:
        raise ValueError(f"Not a GMM blob: magic {data[:4]!r}, expected {MAGIC!r}.")
    version = data[4]
    if version > VERSION:
        raise ValueError(
            f"GMM blob format version {version} is newer than this reader, which reads "
            f"versions 1 to {VERSION}: upgrade sklearn-ihgmm to read it."
        )
    if version == 0:
        raise ValueError(
            f"Unknown GMM blob format version 0; this reader knows versions 1 to {VERSION}."
        )
    return version


def _unpack_v1(data):
    _, _, code, d, reserved, k, crc = _HEADER.unpack_from(data)
    if code not in _DTYPES:
        raise ValueError(
            f"Unknown precision code {code} in GMM blob; known codes: "
            + ", ".join(f"{c} ({_NAMES[c]})" for c in sorted(_DTYPES))
            + "."
        )
    if reserved != 0:
        raise ValueError(f"Corrupt GMM blob: reserved header byte is {reserved}, expected 0.")
    if d == 0:
        raise ValueError("Corrupt GMM blob: dimension 0.")
    if k == 0:
        raise ValueError("Corrupt GMM blob: component count 0 (a mixture needs one or more).")
    expected = HEADER_SIZE + _body_size(k, d, code)
    if len(data) != expected:
        what = "truncated" if len(data) < expected else "trailing bytes"
        raise ValueError(
            f"GMM blob length {len(data)} does not match its header ({what}): {k} components "
            f"of dimension {d} in {_NAMES[code]} need {expected} bytes."
        )
    payload = data[HEADER_SIZE:]
    if _crc(data[:12], payload) != crc:
        raise ValueError("Corrupt GMM blob: CRC-32 mismatch (a byte was changed in transit).")
    return BlobHeader(1, "mixture", _NAMES[code], d, k, None, len(data)), payload


def _unpack_v2(data):
    if len(data) < HEADER_SIZE_V2:
        raise ValueError(
            f"Truncated GMM blob: {len(data)} bytes, shorter than the "
            f"{HEADER_SIZE_V2}-byte header of version 2."
        )
    _, _, kind, code, d, flags, reserved, k, length, crc = _HEADER_V2.unpack_from(data)
    # lengths and CRC first: a damaged byte is reported as damage, wherever it is
    extra = CAMERA_SIZE if flags & _FLAG_CAMERA else 0
    expected = HEADER_SIZE_V2 + extra + length
    if len(data) != expected:
        what = "truncated" if len(data) < expected else "trailing bytes"
        raise ValueError(
            f"GMM blob length {len(data)} does not match its header ({what}): "
            f"it announces {expected} bytes."
        )
    if _crc(data[:20], data[HEADER_SIZE_V2:]) != crc:
        raise ValueError("Corrupt GMM blob: CRC-32 mismatch (a byte was changed in transit).")
    if kind not in _KIND_NAMES:
        raise ValueError(
            f"Unknown record kind {kind} in GMM blob; known kinds: "
            + ", ".join(f"{c} ({n})" for c, n in sorted(_KIND_NAMES.items()))
            + "."
        )
    if code not in _NAMES:
        raise ValueError(
            f"Unknown precision code {code} in GMM blob; known codes: "
            + ", ".join(f"{c} ({_NAMES[c]})" for c in sorted(_NAMES))
            + "."
        )
    if flags & ~(_FLAG_CAMERA | _FLAG_FREE) or reserved != b"\0\0\0":
        raise ValueError(
            f"Corrupt GMM blob: unknown header flags {flags:#04x} or reserved bytes not 0."
        )
    if d == 0:
        raise ValueError("Corrupt GMM blob: dimension 0.")
    start = HEADER_SIZE_V2 + extra
    camera = _unpack_camera(data[HEADER_SIZE_V2:start]) if extra else None
    free = None
    if flags & _FLAG_FREE:
        n_block = (k + 7) // 8
        if length < n_block:
            raise ValueError(
                f"Corrupt GMM blob: a body of {length} bytes, shorter than the free-space "
                f"block of {k} components ({n_block} bytes)."
            )
        bits = np.unpackbits(np.frombuffer(data, np.uint8, n_block, start), bitorder="little")
        if bits[k:].any():
            raise ValueError("Corrupt GMM blob: padding bits of the free-space block are not 0.")
        free = bits[:k].astype(bool)
        start += n_block
    header = BlobHeader(2, _KIND_NAMES[kind], _NAMES[code], d, k, camera, len(data), free=free)
    return header, data[start:]


def unpack_record(data, kind=None):
    """Check a blob's framing (any version) and return its header and body.

    Parameters
    ----------
    data : bytes-like
    kind : {"mixture", "delta"} or None, default=None
        The kind the caller expects; another kind is refused.

    Returns
    -------
    header : BlobHeader
    body : bytes
        The bytes after the header and camera block (version 1: the records).

    Raises
    ------
    ValueError
        Truncated, wrong magic, newer or unknown version, unknown kind or
        precision, bad flags, a length that does not match the header, a CRC
        mismatch, a bad camera block, or a kind other than ``kind``.
    TypeError
        If ``data`` is not bytes-like.
    """
    data = _as_bytes(data)
    version = _check_magic_and_version(data)
    header, body = _unpack_v1(data) if version == 1 else _unpack_v2(data)
    if kind is not None and header.kind != kind:
        raise ValueError(f"The blob holds a {header.kind} record, not a {kind} record.")
    return header, body


def read_header(data):
    """What a blob holds, without decoding its components.

    Parameters
    ----------
    data : bytes-like
        A blob written by :func:`to_bytes` (or a map delta).

    Returns
    -------
    header : BlobHeader
        ``version``, ``kind`` ("mixture" or "delta"), ``precision``,
        ``n_features``, ``n_components``, ``camera`` (a
        :class:`~sklearn_ihgmm.camera.CameraInfo` or None) and ``nbytes``.

    Raises
    ------
    ValueError
        As :func:`unpack_record` (the CRC is checked).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.camera import CameraInfo
    >>> from sklearn_ihgmm._wire import read_header, to_bytes
    >>> cam = CameraInfo("tum_fr1", 640, 480)
    >>> h = read_header(to_bytes([1.0], [[0, 0, 1.0]], [np.eye(3)], camera=cam))
    >>> h.version, h.precision, h.n_components, h.camera.intrinsics.fx
    (2, 'float32', 1, 517.3)
    """
    return unpack_record(data)[0]


# ------------------------------------------------------------------ mixtures
def to_bytes(weights, means, covariances, precision="float32", camera=None):
    """Encode a Gaussian mixture in the documented little-endian layout.

    Parameters
    ----------
    weights : array-like of shape (n_components,)
        Non-negative, summing to one within 1e-6.
    means : array-like of shape (n_components, n_features)
    covariances : array-like of shape (n_components, n_features, n_features)
        Symmetric positive definite.
    precision : {"float32", "float16", "float64", "quantized"}, default="float32"
        Storage of the values (see the module docstring for its effect on
        accuracy); ``"quantized"``, 16 bytes a component, is 3-D only.
    camera : CameraInfo or None, default=None
        The camera the mixture was made with, stored in a camera block.

    Returns
    -------
    blob : bytes
        Version 1 (float precision, no camera): ``16 + n_components * (1 + d +
        d (d + 1) / 2) * itemsize`` bytes; else version 2 (:func:`nbytes`).

    Raises
    ------
    ValueError
        Invalid parameters (see :func:`~sklearn_ihgmm._checks.check_mixture`),
        an unknown precision, more than 255 features, values that overflow the
        precision (float16 stops at 65504), or a covariance too
        ill-conditioned to survive the rounding.
    TypeError
        If ``camera`` is not a CameraInfo.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm._wire import to_bytes
    >>> len(to_bytes([0.5, 0.5], np.zeros((2, 3)), [np.eye(3)] * 2, precision="float16"))
    56
    """
    code = _precision_code(precision)
    if camera is not None and not isinstance(camera, CameraInfo):
        raise TypeError(f"camera must be a CameraInfo or None; got {type(camera).__name__}.")
    weights, means, covariances = check_mixture(weights, means, covariances)
    body = _encode_checked(weights, means, covariances, code)
    k, d = means.shape
    if code == _QUANTIZED or camera is not None:
        return pack_record(
            "mixture", body, precision=precision, n_features=d, n_components=k, camera=camera
        )
    head12 = _HEADER.pack(MAGIC, 1, code, d, 0, k, 0)[:12]
    return head12 + struct.pack("<I", _crc(head12, body)) + body


def from_bytes(data, return_header=False):
    """Decode a mixture blob written by :func:`to_bytes` (version 1 or 2).

    Parameters
    ----------
    data : bytes-like
        The blob (bytes, bytearray or memoryview).
    return_header : bool, default=False
        Also return the :class:`BlobHeader` (camera, precision, version).

    Returns
    -------
    weights : ndarray of shape (n_components,)
        Renormalised to sum to one.
    means : ndarray of shape (n_components, n_features)
    covariances : ndarray of shape (n_components, n_features, n_features)
        Symmetric positive definite. All float64.
    header : BlobHeader
        Only if ``return_header``.

    With a free-space block (a map's record, :meth:`GaussianMixtureMap.to_bytes
    <sklearn_ihgmm.maps.GaussianMixtureMap.to_bytes>` of a map with free space), the
    mixture is the record's surfaces (its occupied components); ``header.free`` says
    which records were free space.

    Raises
    ------
    ValueError
        For any malformed or corrupted blob, with the reason (see the module
        docstring), for a record that is not a mixture (a map delta) and for one that
        holds free space only; never another exception type for bad bytes.
    TypeError
        If ``data`` is not bytes-like.

    Examples
    --------
    >>> from sklearn_ihgmm._wire import from_bytes
    >>> from_bytes(b"IHGM")
    Traceback (most recent call last):
    ...
    ValueError: Truncated GMM blob: 4 bytes, shorter than the 16-byte header.
    """
    header, body = unpack_record(data)
    if header.kind != "mixture":
        raise ValueError(
            f"The blob holds a {header.kind} record, not a mixture: apply it to "
            "its map with GaussianMixtureMap.apply_delta."
        )
    if header.n_components == 0:
        raise ValueError("Corrupt GMM blob: component count 0 (a mixture needs one or more).")
    masses, means, covariances = decode_components(
        body, header.n_components, header.n_features, header.precision
    )
    if header.free is not None:  # a map's record: its surfaces are the mixture
        if header.free.all():
            raise ValueError(
                "The blob holds free space only (every record is a free-space component): "
                "there is no surface to make a mixture of; read it with "
                "GaussianMixtureMap.from_bytes."
            )
        occupied = ~header.free
        masses, means, covariances = masses[occupied], means[occupied], covariances[occupied]
    weights = masses / masses.sum()
    weights /= weights.sum()
    return (weights, means, covariances, header) if return_header else (weights, means, covariances)
