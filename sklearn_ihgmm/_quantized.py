"""The 16-byte quantised component record of wire format version 2.

A 3-D Gaussian has 10 degrees of freedom; this record spends 128 bits on them
(the byte layout is in :mod:`sklearn_ihgmm._wire`), with the ranges they are
relative to stored once per model in a 52-byte quantisation block:

- **mean**, 3 x 14 bits: a point of a grid over the bounding box of the means,
  ``mean = lo + code * step`` per axis (``lo``, ``step`` in the block);
- **mass**, 10 bits: ``weight = code * mass_step`` (zero stays zero; a positive
  weight gets at least code 1, so no component is lost);
- **shape**, 10 + 11 + 11 bits: the logarithms of the covariance's eigenvalues
  in ascending order (thin axis, middle, long axis), each rank on a grid over the
  model's own range for that rank (``log_lo[r]``, ``log_hi[r]`` in the block);
- **orientation**, 2 + 3 x 14 bits: the rotation whose columns are the
  eigenvectors, as a unit quaternion in "smallest three" form: the index of its
  largest component (made positive) and the other three, in ``[-1/sqrt 2, 1/sqrt 2]``.

Why eigenvalues and a rotation
    Every bit pattern decodes to a valid Gaussian with a condition number the
    block bounds: the covariance is ``V diag(lambda) V^T`` with ``V`` a rotation
    (the quaternion is renormalised, so any three values make one) and every
    ``lambda`` in ``[exp(min log_lo), exp(max log_hi)]``, a range the decoder
    refuses when wider than ``1e12``. So whatever the record bits, the covariance
    is positive definite with a condition number of at most ``1e12``, far from
    float64's limit (~1e15): no hostile record that passes the CRC can make a
    non-positive-definite covariance or a NaN. A Cholesky factor quantised entry
    by entry cannot promise a condition number, and a flat component's thin axis
    depends on tiny differences between its entries.

Where the bits go (measured, see ``docs/bytes.rst``)
    R (:func:`~sklearn_ihgmm.metrics.reconstruction_accuracy`) counts 0.1 m cells
    inside 3-sigma ellipsoids, so a cell whose centre lies on an ellipsoid's
    surface flips for the smallest change of that ellipsoid's reach: 1e-4 m of
    mean, 1e-4 rad of orientation or 0.3 % of a long-axis variance each flip
    cells on some TUM frames (one cell is 0.002 of R on a 250-point frame). So the
    shape and orientation get the bits: 11 for each long-axis log-variance
    (+-0.1 % of variance on a TUM frame's range), 10 for the thin axis, 14 for each
    quaternion value (about 1e-4 rad); the mean needs fewer (14 bits: +-0.15 mm
    over a 5 m frame), the mass 10.

Encoder choices
    A model whose eigenvalues span more than ``1e12`` has its smallest ones raised
    to ``1e-12`` times its largest (``reg_covar`` keeps fitted models far inside).
    Means spanning ``E`` metres along an axis get a grid step of ``E / 16383``:
    0.3 mm for a 5 m frame, 6 mm for a 100 m map, which is where the record stops
    being fit for large maps (use float32 there).
"""

import numpy as np

__all__ = ["BLOCK_SIZE", "RECORD_SIZE", "decode", "encode"]

RECORD_SIZE = 16
#: The quantisation block: lo (3 float32), step (3 float32), log_lo, log_hi,
#: mass_step (float32 each).
BLOCK_SIZE = 52
_BLOCK_DTYPE = np.dtype("<f4")
#: Largest ratio of eigenvalues in one model (log of it), see the module docstring.
MAX_LOG_RATIO = float(np.log(1e12))
#: Bound on |log eigenvalue| and on |lo| + 65535 step: keeps every decoded value finite.
_MAX_LOG = 600.0
_MAX_COORD = 1e30

# (name, bits), least significant bit first in the 128-bit little-endian record
_FIELDS = (
    ("mx", 14),
    ("my", 14),
    ("mz", 14),
    ("mass", 10),
    ("l0", 10),
    ("l1", 11),
    ("l2", 11),
    ("qi", 2),
    ("q0", 14),
    ("q1", 14),
    ("q2", 14),
)
_BITS = dict(_FIELDS)
_OFFSETS = dict(zip([n for n, _ in _FIELDS], np.cumsum([0] + [b for _, b in _FIELDS])[:-1]))
assert sum(_BITS.values()) == 8 * RECORD_SIZE

_MEAN_MAX = (1 << _BITS["mx"]) - 1
_MASS_MAX = (1 << _BITS["mass"]) - 1
_LOG_MAX = np.array([(1 << _BITS[f"l{r}"]) - 1 for r in range(3)])
_QUAT_HALF = (1 << (_BITS["q0"] - 1)) - 1  # code of 0: the grid holds 0 exactly
_HALF_SQRT2 = np.sqrt(0.5)


def _pack(fields):
    """(K, 16) uint8 records from a dict of integer arrays, per the bit layout."""
    k = len(next(iter(fields.values())))
    bits = np.zeros((k, 8 * RECORD_SIZE), dtype=np.uint8)
    for name, n in _FIELDS:
        off = _OFFSETS[name]
        values = fields[name].astype(np.uint64)
        bits[:, off : off + n] = (values[:, None] >> np.arange(n, dtype=np.uint64)) & 1
    return np.packbits(bits, axis=1, bitorder="little")


def _unpack(records):
    """Dict of int64 arrays from (K, 16) uint8 records."""
    bits = np.unpackbits(records, axis=1, bitorder="little").astype(np.int64)
    out = {}
    for name, n in _FIELDS:
        off = _OFFSETS[name]
        out[name] = bits[:, off : off + n] @ (np.int64(1) << np.arange(n, dtype=np.int64))
    return out


def _f32_up(x):
    """The smallest float32 >= x, as float64 (the block stores float32)."""
    y = np.float32(x)
    if float(y) < x:
        y = np.nextafter(y, np.float32(np.inf))
    return float(y)


def _f32_down(x):
    """The largest float32 <= x, as float64."""
    y = np.float32(x)
    if float(y) > x:
        y = np.nextafter(y, np.float32(-np.inf))
    return float(y)


def _rotation_to_quaternion(V):
    """Unit quaternions (x, y, z, w) of rotation matrices (K, 3, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(V).as_quat()


def _quaternion_to_rotation(q):
    """Rotation matrices of quaternions (x, y, z, w) of norm > 0, normalised here."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def encode(weights, means, covariances):
    """The quantisation block and records of a 3-D mixture (validated float64 input).

    ``weights`` may be any non-negative masses (they are not renormalised).
    Returns ``bytes`` of ``BLOCK_SIZE + 16 K``.
    """
    weights = np.asarray(weights, dtype=np.float64)
    means = np.asarray(means, dtype=np.float64)
    k = means.shape[0]
    # means on a grid over their bounding box
    lo = np.array([_f32_down(v) for v in means.min(axis=0)])
    span = means.max(axis=0) - lo
    step = np.array([_f32_up(s / _MEAN_MAX) if s > 0 else 0.0 for s in span])
    if np.max(np.abs(lo) + _MEAN_MAX * step) > _MAX_COORD:
        raise ValueError(f"A mean exceeds the quantised record's range ({_MAX_COORD:g}).")
    with np.errstate(invalid="ignore", divide="ignore"):
        mcode = np.where(step > 0, np.rint((means - lo) / np.where(step > 0, step, 1.0)), 0)
    mcode = np.clip(mcode, 0, _MEAN_MAX).astype(np.int64)
    # eigen-decomposition C = V diag(lam) V^T, lam ascending, V a rotation; each rank of
    # eigenvalue (thin axis, middle, long axis) gets its own log-range
    lam, V = np.linalg.eigh(covariances)
    V[np.linalg.det(V) < 0, :, 0] *= -1
    loglam = np.log(np.maximum(lam, np.finfo(float).tiny))
    top = _f32_up(loglam.max())
    floor = top - MAX_LOG_RATIO + 1e-3  # see "Encoder choices" above
    loglam = np.maximum(loglam, floor)
    log_lo = np.array([_f32_down(max(v, floor)) for v in loglam.min(axis=0)])
    log_hi = np.array([_f32_up(v) for v in loglam.max(axis=0)])
    if np.max(np.abs(np.r_[log_lo, log_hi])) > _MAX_LOG:
        raise ValueError("A covariance eigenvalue is beyond the quantised record's range.")
    width = log_hi - log_lo
    with np.errstate(invalid="ignore", divide="ignore"):
        lcode = np.where(
            width > 0, np.rint((loglam - log_lo) / np.where(width > 0, width, 1) * _LOG_MAX), 0
        )
    lcode = np.clip(lcode, 0, _LOG_MAX).astype(np.int64)
    # orientation: smallest three of the quaternion, largest made positive
    q = _rotation_to_quaternion(V)
    qi = np.argmax(np.abs(q), axis=1)
    q *= np.sign(q[np.arange(k), qi])[:, None]
    rest = q[np.arange(4) != qi[:, None]].reshape(k, 3)  # the three others, in order
    qcode = np.clip(np.rint(rest / _HALF_SQRT2 * _QUAT_HALF) + _QUAT_HALF, 0, 2 * _QUAT_HALF)
    qcode = qcode.astype(np.int64)
    # masses
    wmax = float(weights.max())
    mass_step = _f32_up(wmax / _MASS_MAX) if wmax > 0 else 1.0
    wcode = np.clip(np.rint(weights / mass_step), 0, _MASS_MAX).astype(np.int64)
    wcode[(weights > 0) & (wcode == 0)] = 1
    block = np.concatenate([lo, step, log_lo, log_hi, [mass_step]]).astype(_BLOCK_DTYPE)
    fields = {
        "mx": mcode[:, 0],
        "my": mcode[:, 1],
        "mz": mcode[:, 2],
        "mass": wcode,
        "l0": lcode[:, 0],
        "l1": lcode[:, 1],
        "l2": lcode[:, 2],
        "qi": qi,
        "q0": qcode[:, 0],
        "q1": qcode[:, 1],
        "q2": qcode[:, 2],
    }
    return block.tobytes() + _pack(fields).tobytes()


def check_block(block):
    """(lo, step, log_lo, log_hi, mass_step) of a quantisation block, or ValueError."""
    values = np.frombuffer(block, dtype=_BLOCK_DTYPE).astype(np.float64)
    if not np.all(np.isfinite(values)):
        raise ValueError("quantisation block holds non-finite values (NaN or inf).")
    lo, step, log_lo, log_hi, mass_step = (
        values[:3],
        values[3:6],
        values[6:9],
        values[9:12],
        values[12],
    )
    if np.any(step < 0) or np.max(np.abs(lo) + _MEAN_MAX * step) > _MAX_COORD:
        raise ValueError(
            "quantisation block: the mean grid has a negative step or reaches beyond "
            f"{_MAX_COORD:g}."
        )
    if (
        np.any(log_lo > log_hi)
        or np.max(np.abs(np.r_[log_lo, log_hi])) > _MAX_LOG
        or log_hi.max() - log_lo.min() > MAX_LOG_RATIO
    ):
        raise ValueError(
            f"quantisation block: eigenvalue log-ranges {log_lo.tolist()} to "
            f"{log_hi.tolist()} are not ordered, beyond +-{_MAX_LOG:g}, or wider than "
            "log(1e12) together."
        )
    if not 0 < mass_step <= 1e30:
        raise ValueError(f"quantisation block: mass step {mass_step:g} is not in (0, 1e30].")
    return lo, step, log_lo, log_hi, mass_step


def decode(data, n_components):
    """(masses, means, covariances) from a block and ``n_components`` records.

    ``data`` must be exactly ``BLOCK_SIZE + 16 n_components`` bytes (the caller
    checks lengths). Raises ValueError for an invalid block; any record bits
    decode to finite masses and means and positive-definite covariances.
    """
    lo, step, log_lo, log_hi, mass_step = check_block(data[:BLOCK_SIZE])
    records = np.frombuffer(data, dtype=np.uint8, offset=BLOCK_SIZE)
    f = _unpack(records.reshape(n_components, RECORD_SIZE))
    means = lo + np.stack([f["mx"], f["my"], f["mz"]], axis=1) * step
    masses = f["mass"] * mass_step
    lam = np.exp(
        log_lo + np.stack([f["l0"], f["l1"], f["l2"]], axis=1) * ((log_hi - log_lo) / _LOG_MAX)
    )
    rest = (np.stack([f["q0"], f["q1"], f["q2"]], axis=1) - _QUAT_HALF) / _QUAT_HALF * _HALF_SQRT2
    largest = np.sqrt(np.maximum(0.0, 1.0 - np.sum(rest * rest, axis=1)))
    q = np.empty((n_components, 4))
    for i in range(4):  # put the largest component back at its index
        at = f["qi"] == i
        cols = [c for c in range(4) if c != i]
        q[np.ix_(at, cols)] = rest[at]
        q[at, i] = largest[at]
    V = _quaternion_to_rotation(q)
    covariances = np.einsum("kij,kj,klj->kil", V, lam, V)
    covariances = 0.5 * (covariances + np.swapaxes(covariances, 1, 2))
    return masses, means, covariances
