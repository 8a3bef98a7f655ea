"""Binary encoding of a map delta: what changed in a GaussianMixtureMap since a version.

A robot sends the components that an ``add`` created or changed (and the ids of any it
removed) instead of the whole map; the receiver applies them to its copy of the older
map and holds exactly the sender's map (:meth:`GaussianMixtureMap.delta
<sklearn_ihgmm.fusion.GaussianMixtureMap.delta>` and ``apply_delta``).

Layout (delta format version 1, every field little-endian)
----------------------------------------------------------

======  =====  =====================================================================
offset  type   field
======  =====  =====================================================================
0       4s     magic ``b"IHGD"`` (the wire format family's ``b"IHGM"`` is a model)
4       u8     delta format version, ``1``
5       u8     precision code ``3`` (float64; see below)
6       u8     dimension ``d``, ``1 <= d <= 255``
7       u8     reserved, ``0``
8       u32    base version (the map version the delta applies to)
12      u32    new version (the map version after it)
16      u32    base digest (CRC-32 of the base map's state, :func:`state_digest`)
20      u32    new digest (CRC-32 of the new map's state)
24      u32    frames added to the map in total (after the delta)
28      u32    components merged in total (after the delta)
32      f64    total mass of the frames added (after the delta)
40      u32    ``U``, records that follow (components added or changed)
44      u32    ``D``, ids removed
48      u32    CRC-32 (``zlib.crc32``) of bytes 0-47 followed by the payload
52      ...    ``U`` records: id (u32), then ``1 + d + d (d + 1) / 2`` float64: mass,
               mean, the covariance's upper triangle row by row
               (``numpy.triu_indices(d)`` order)
...     ...    ``D`` ids (u32)
======  =====  =====================================================================

A 3-D record is 84 bytes. The values are float64 and the covariance itself (not the
Cholesky factor of the model blobs of :mod:`sklearn_ihgmm._wire`) because the receiver
must hold the sender's map bit for bit: the digests check it, and the next delta builds
on it. (Helper 15's wire format version 2 is meant to give deltas a record kind in the
common container; until then this module is its own small format with its own magic,
version byte and CRC-32.)

Every malformed blob raises a ValueError saying what is wrong (truncated, wrong magic,
unknown version or precision, reserved byte, length, CRC mismatch, non-finite or
non-positive values, a covariance that is not positive definite, duplicate ids).
"""

import struct
import zlib

import numpy as np

__all__ = ["MAGIC", "VERSION", "encode", "decode", "state_digest", "RECORD_BYTES"]

MAGIC = b"IHGD"
VERSION = 1
_FLOAT64 = 3
_HEADER = struct.Struct("<4sBBBBIIIIIIdII")  # up to the CRC
_CRC = struct.Struct("<I")
HEADER_SIZE = _HEADER.size + _CRC.size
assert HEADER_SIZE == 52


def _n_values(d):
    return 1 + d + d * (d + 1) // 2


def RECORD_BYTES(d=3):
    """Bytes of one component record in a delta of dimension ``d`` (84 in 3-D)."""
    return 4 + 8 * _n_values(d)


def state_digest(ids, masses, means, covariances, n_frames, n_merged, mass_total):
    """CRC-32 of a map's state: ids, float64 parameters and counters, in order."""
    crc = zlib.crc32(struct.pack("<IId", n_frames, n_merged, mass_total))
    for a, dtype in ((ids, "<u4"), (masses, "<f8"), (means, "<f8"), (covariances, "<f8")):
        crc = zlib.crc32(np.ascontiguousarray(a, dtype=dtype).tobytes(), crc)
    return crc & 0xFFFFFFFF


def encode(*, base_version, new_version, base_digest, new_digest, n_frames, n_merged,
           mass_total, ids, masses, means, covariances, removed):
    """The delta blob of the given upserts (ids, masses, means, covariances) and removals."""
    ids = np.asarray(ids, dtype="<u4")
    k = ids.shape[0]
    d = np.shape(means)[1] if k else 3
    iu = np.triu_indices(d)
    records = np.empty((k, _n_values(d)), dtype="<f8")
    if k:
        records[:, 0] = masses
        records[:, 1:1 + d] = means
        records[:, 1 + d:] = np.asarray(covariances)[:, iu[0], iu[1]]
    rec = np.empty(k, dtype=[("id", "<u4"), ("v", "<f8", (_n_values(d),))])
    rec["id"], rec["v"] = ids, records
    payload = rec.tobytes() + np.asarray(removed, dtype="<u4").tobytes()
    head = _HEADER.pack(MAGIC, VERSION, _FLOAT64, d, 0, base_version, new_version,
                        base_digest, new_digest, n_frames, n_merged, float(mass_total),
                        k, len(removed))
    return head + _CRC.pack(zlib.crc32(payload, zlib.crc32(head)) & 0xFFFFFFFF) + payload


def decode(blob):
    """The fields of a delta blob as a dict, or a ValueError saying what is wrong."""
    try:
        data = bytes(memoryview(blob))
    except TypeError:
        raise TypeError(f"a delta must be bytes-like; got {type(blob).__name__}.") from None
    if len(data) < HEADER_SIZE:
        raise ValueError(f"Truncated map delta: {len(data)} bytes, shorter than the "
                         f"{HEADER_SIZE}-byte header.")
    (magic, version, code, d, reserved, base_version, new_version, base_digest, new_digest,
     n_frames, n_merged, mass_total, k, n_removed) = _HEADER.unpack_from(data)
    if magic != MAGIC:
        what = " (that is a model blob, not a delta)" if magic == b"IHGM" else ""
        raise ValueError(f"Not a map delta: magic {magic!r}, expected {MAGIC!r}{what}.")
    if version != VERSION:
        raise ValueError(f"Unknown map delta format version {version}; this reader knows "
                         f"version {VERSION}.")
    if code != _FLOAT64:
        raise ValueError(f"Unknown precision code {code} in map delta; known: 3 (float64).")
    if reserved != 0 or d == 0:
        raise ValueError(f"Corrupt map delta: reserved byte {reserved}, dimension {d}.")
    expected = HEADER_SIZE + k * RECORD_BYTES(d) + 4 * n_removed
    if len(data) != expected:
        what = "truncated" if len(data) < expected else "trailing bytes"
        raise ValueError(f"Map delta length {len(data)} does not match its header ({what}): "
                         f"{k} records and {n_removed} removals need {expected} bytes.")
    (crc,) = _CRC.unpack_from(data, _HEADER.size)
    payload = data[HEADER_SIZE:]
    if zlib.crc32(payload, zlib.crc32(data[:_HEADER.size])) & 0xFFFFFFFF != crc:
        raise ValueError("Corrupt map delta: CRC-32 mismatch (a byte was changed in transit).")
    if new_version <= base_version:
        raise ValueError(f"Corrupt map delta: new version {new_version} is not after its "
                         f"base version {base_version}.")
    nv = _n_values(d)
    rec = np.frombuffer(payload, dtype=[("id", "<u4"), ("v", "<f8", (nv,))], count=k)
    ids = rec["id"].astype(np.int64)
    values = rec["v"].astype(np.float64)
    removed = np.frombuffer(payload, dtype="<u4", offset=k * RECORD_BYTES(d)).astype(np.int64)
    if np.unique(np.r_[ids, removed]).shape[0] != k + n_removed:
        raise ValueError("Corrupt map delta: a component id appears twice.")
    if not (np.all(np.isfinite(values)) and np.isfinite(mass_total)):
        raise ValueError("Corrupt map delta: it holds non-finite values (NaN or inf).")
    if k and np.any(values[:, 0] <= 0):
        raise ValueError("Corrupt map delta: a component mass is not positive.")
    iu = np.triu_indices(d)
    covs = np.zeros((k, d, d))
    covs[:, iu[0], iu[1]] = values[:, 1 + d:]
    covs[:, iu[1], iu[0]] = values[:, 1 + d:]
    if k and np.any(np.linalg.eigvalsh(covs)[:, 0] <= 0):
        raise ValueError("Corrupt map delta: a covariance is not positive definite.")
    return dict(base_version=base_version, new_version=new_version, base_digest=base_digest,
                new_digest=new_digest, n_frames=n_frames, n_merged=n_merged,
                mass_total=mass_total, d=d, ids=ids, masses=values[:, 0].copy(),
                means=values[:, 1:1 + d].copy(), covariances=covs, removed=removed)
