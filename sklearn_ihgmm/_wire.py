"""Compact, versioned binary encoding of a Gaussian mixture for thin radio links.

Layout (version 1, every field little-endian)
---------------------------------------------

The blob is a 16-byte header followed by ``K`` fixed-size component records.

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
>>> len(blob), blob[:4]
(56, b'IHGM')
>>> w, m, c = from_bytes(blob)
>>> w.tolist(), m.tolist()
([1.0], [[0.0, 0.0, 2.0]])
>>> bool(np.allclose(c[0], np.diag([0.04, 0.01, 1e-6]), rtol=1e-6))
True
"""

import struct
import zlib

import numpy as np

from ._checks import check_mixture

__all__ = ["to_bytes", "from_bytes", "nbytes", "MAGIC", "VERSION", "PRECISIONS", "HEADER_SIZE"]

MAGIC = b"IHGM"
VERSION = 1
HEADER_SIZE = 16
_HEADER = struct.Struct("<4sBBBBII")  # magic, version, precision, d, reserved, K, crc
#: Precision name -> code in the header.
PRECISIONS = {"float16": 1, "float32": 2, "float64": 3}
_DTYPES = {1: np.dtype("<f2"), 2: np.dtype("<f4"), 3: np.dtype("<f8")}
_NAMES = {code: name for name, code in PRECISIONS.items()}
_DIAG_RTOL = 1e-7  # diagonal floor of U relative to its row, see the module docstring

assert _HEADER.size == HEADER_SIZE


def _record_size(d):
    return 1 + d + d * (d + 1) // 2


def nbytes(n_components, n_features=3, precision="float32"):
    """Size in bytes of the encoding of a mixture.

    Parameters
    ----------
    n_components : int
    n_features : int, default=3
    precision : {"float16", "float32", "float64"}, default="float32"

    Returns
    -------
    size : int
        ``16 + n_components (1 + d + d (d + 1) / 2) itemsize``.

    Examples
    --------
    >>> from sklearn_ihgmm._wire import nbytes
    >>> nbytes(50), nbytes(50, precision="float16")
    (2016, 1016)
    """
    code = _precision_code(precision)
    return HEADER_SIZE + int(n_components) * _record_size(int(n_features)) * _DTYPES[code].itemsize


def _precision_code(precision):
    if not isinstance(precision, str) or precision not in PRECISIONS:
        raise ValueError(
            f"precision must be one of {sorted(PRECISIONS)}; got {precision!r}."
        )
    return PRECISIONS[precision]


def _crc(head12, payload):
    return zlib.crc32(payload, zlib.crc32(head12)) & 0xFFFFFFFF


def _upper_factors(covariances):
    """Upper ``U`` with ``C = U^T U``, positive diagonal, for each covariance."""
    L = np.linalg.cholesky(covariances)  # lower, C = L L^T
    return np.swapaxes(L, 1, 2)


def _check_decoded(weights, means, factors):
    """(weights renormalised, means, covariances) of decoded float64 values, or ValueError."""
    if not (np.all(np.isfinite(weights)) and np.all(np.isfinite(means))
            and np.all(np.isfinite(factors))):
        raise ValueError("Corrupt GMM blob: it holds non-finite values (NaN or inf).")
    if np.any(weights < 0):
        raise ValueError(
            f"Corrupt GMM blob: negative weight {weights.min()!r} "
            f"(component {int(np.argmin(weights))})."
        )
    total = weights.sum()
    if not total > 0:
        raise ValueError("Corrupt GMM blob: the weights sum to zero.")
    diag = np.diagonal(factors, axis1=1, axis2=2)
    if np.any(diag <= 0):
        k = int(np.argwhere(diag <= 0)[0, 0])
        raise ValueError(
            f"Corrupt GMM blob: covariance {k} is not positive definite (its Cholesky "
            "factor has a diagonal entry <= 0)."
        )
    covariances = np.einsum("kji,kjl->kil", factors, factors)  # U^T U
    try:
        return check_mixture(weights / total, means, covariances)
    except ValueError as exc:
        raise ValueError(f"Corrupt GMM blob: {exc}") from None


def to_bytes(weights, means, covariances, precision="float32"):
    """Encode a Gaussian mixture in the documented little-endian layout.

    Parameters
    ----------
    weights : array-like of shape (n_components,)
        Non-negative, summing to one within 1e-6.
    means : array-like of shape (n_components, n_features)
    covariances : array-like of shape (n_components, n_features, n_features)
        Symmetric positive definite.
    precision : {"float32", "float16", "float64"}, default="float32"
        Floating-point type of the stored values (see the module docstring
        for its effect on accuracy).

    Returns
    -------
    blob : bytes
        ``16 + n_components * (1 + d + d (d + 1) / 2) * itemsize`` bytes.

    Raises
    ------
    ValueError
        Invalid parameters (see :func:`~sklearn_ihgmm._checks.check_mixture`),
        an unknown precision, more than 255 features, values that overflow the
        precision (float16 stops at 65504), or a covariance too
        ill-conditioned to survive the rounding.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm._wire import to_bytes
    >>> len(to_bytes([0.5, 0.5], np.zeros((2, 3)), [np.eye(3)] * 2, precision="float16"))
    56
    """
    code = _precision_code(precision)
    dtype = _DTYPES[code]
    weights, means, covariances = check_mixture(weights, means, covariances)
    k, d = means.shape
    if d > 255:
        raise ValueError(f"The wire format holds at most 255 features; got {d}.")
    if k > 0xFFFFFFFF:  # pragma: no cover - would not fit in memory anyway
        raise ValueError(f"Too many components for the wire format: {k}.")
    U = _upper_factors(covariances)
    # floor the diagonal so that the rounded factor stays well conditioned
    info = np.finfo(dtype)
    rows = np.max(np.abs(U), axis=2)
    idx = np.arange(d)
    U[:, idx, idx] = np.maximum(U[:, idx, idx], np.maximum(_DIAG_RTOL * rows, info.tiny))
    iu = np.triu_indices(d)
    records = np.empty((k, _record_size(d)))
    records[:, 0] = weights
    records[:, 1:1 + d] = means
    records[:, 1 + d:] = U[:, iu[0], iu[1]]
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
    # the receiver must be able to decode what we send
    decoded = stored.astype(np.float64)
    factors = np.zeros((k, d, d))
    factors[:, iu[0], iu[1]] = decoded[:, 1 + d:]
    try:
        _check_decoded(decoded[:, 0], decoded[:, 1:1 + d], factors)
    except ValueError:
        raise ValueError(
            f"A covariance is too ill-conditioned to be encoded in {precision}; "
            "use a higher precision or a larger reg_covar."
        ) from None
    payload = stored.tobytes()
    head12 = _HEADER.pack(MAGIC, VERSION, code, d, 0, k, 0)[:12]
    return head12 + struct.pack("<I", _crc(head12, payload)) + payload


def from_bytes(data):
    """Decode a blob written by :func:`to_bytes`.

    Parameters
    ----------
    data : bytes-like
        The blob (bytes, bytearray or memoryview).

    Returns
    -------
    weights : ndarray of shape (n_components,)
        Renormalised to sum to one.
    means : ndarray of shape (n_components, n_features)
    covariances : ndarray of shape (n_components, n_features, n_features)
        ``U^T U`` of the stored factors: symmetric positive definite.
        All float64.

    Raises
    ------
    ValueError
        For any malformed or corrupted blob, with the reason (see the module
        docstring); never another exception type for bad bytes.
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
    try:
        data = bytes(memoryview(data))
    except TypeError:
        raise TypeError(
            f"data must be bytes-like (bytes, bytearray, memoryview); got {type(data).__name__}."
        ) from None
    if len(data) < HEADER_SIZE:
        raise ValueError(
            f"Truncated GMM blob: {len(data)} bytes, shorter than the {HEADER_SIZE}-byte header."
        )
    magic, version, code, d, reserved, k, crc = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ValueError(f"Not a GMM blob: magic {magic!r}, expected {MAGIC!r}.")
    if version != VERSION:
        raise ValueError(
            f"Unknown GMM blob format version {version}; this reader knows version {VERSION}."
        )
    if code not in _DTYPES:
        raise ValueError(
            f"Unknown precision code {code} in GMM blob; known codes: "
            + ", ".join(f"{c} ({_NAMES[c]})" for c in sorted(_DTYPES)) + "."
        )
    if reserved != 0:
        raise ValueError(f"Corrupt GMM blob: reserved header byte is {reserved}, expected 0.")
    if d == 0:
        raise ValueError("Corrupt GMM blob: dimension 0.")
    if k == 0:
        raise ValueError("Corrupt GMM blob: component count 0 (a mixture needs one or more).")
    dtype = _DTYPES[code]
    expected = HEADER_SIZE + k * _record_size(d) * dtype.itemsize
    if len(data) != expected:
        what = "truncated" if len(data) < expected else "trailing bytes"
        raise ValueError(
            f"GMM blob length {len(data)} does not match its header ({what}): {k} components "
            f"of dimension {d} in {_NAMES[code]} need {expected} bytes."
        )
    payload = data[HEADER_SIZE:]
    if _crc(data[:12], payload) != crc:
        raise ValueError("Corrupt GMM blob: CRC-32 mismatch (a byte was changed in transit).")
    iu = np.triu_indices(d)
    factors = np.zeros((k, d, d))
    with np.errstate(all="ignore"):  # corrupt values are reported, not warned about
        records = np.frombuffer(payload, dtype=dtype).reshape(k, _record_size(d))
        records = records.astype(np.float64)
        factors[:, iu[0], iu[1]] = records[:, 1 + d:]
        return _check_decoded(records[:, 0], records[:, 1:1 + d], factors)
