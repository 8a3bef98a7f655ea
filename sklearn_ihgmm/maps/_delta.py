"""Binary encoding of a map delta: what changed in a GaussianMixtureMap since a version.

A robot sends the components that an ``add`` created or changed (and the ids of any it
removed) instead of the whole map; the receiver applies them to its copy of the older
map and holds exactly the sender's map (:meth:`GaussianMixtureMap.delta
<sklearn_ihgmm.GaussianMixtureMap.delta>` and ``apply_delta``).

Layout
------

A delta is a record of kind ``2`` ("delta") in version 2 of the wire format
(``sklearn_ihgmm._wire.pack_record``: magic ``b"IHGM"``, version, kind, precision
``float64``, dimension ``d``, the number ``U`` of component records, the body length and
a CRC-32 over everything). Its body, every field little-endian:

======  =====  =====================================================================
offset  type   field
======  =====  =====================================================================
0       u32    base version (the map version the delta applies to)
4       u32    new version (the map version after it)
8       u32    base digest (CRC-32 of the base map's state, :func:`state_digest`)
12      u32    new digest (CRC-32 of the new map's state)
16      u32    frames added to the map in total (after the delta)
20      u32    components merged in total (after the delta)
24      f64    total mass of the frames added (after the delta)
32      u32    ``U``, records that follow (components added or changed)
36      u32    ``D``, ids removed
40      ...    ``U`` records: id (u32), then ``1 + d + d (d + 1) / 2`` float64: mass,
               mean, the covariance's upper triangle row by row
               (``numpy.triu_indices(d)`` order)
...     ...    ``D`` ids (u32)
======  =====  =====================================================================

A delta takes ``64 + 84 U + 4 D`` bytes in 3-D (24 of the wire header, 40 of the body's
header). The records hold the covariance itself in float64, not the Cholesky factor of
``sklearn_ihgmm._wire.encode_components``, because the receiver must hold the
sender's map bit for bit (``U^T U`` of a factor does not give back the covariance's
bits): the digests check it, and the next delta builds on it.

Every malformed blob raises a ValueError saying what is wrong: the wire format's checks
(truncated, wrong magic, version, kind, length, CRC mismatch), then a precision other
than float64, a body whose length does not match its counts, a new version not after
the base, non-finite or non-positive values, a covariance that is not positive
definite, an id that appears twice.
"""

import struct
import zlib

import numpy as np

from .. import _wire

__all__ = ["encode", "decode", "apply", "state_digest", "RECORD_BYTES", "HEADER_SIZE"]

_BODY_HEADER = struct.Struct("<IIIIIIdII")
#: Bytes of a delta before its records: the wire header and the body's header.
HEADER_SIZE = _wire.HEADER_SIZE_V2 + _BODY_HEADER.size
assert HEADER_SIZE == 64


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


def encode(
    *,
    base_version,
    new_version,
    base_digest,
    new_digest,
    n_frames,
    n_merged,
    mass_total,
    ids,
    masses,
    means,
    covariances,
    removed,
):
    """The delta blob of the given upserts (ids, masses, means, covariances) and removals."""
    ids = np.asarray(ids, dtype="<u4")
    k = ids.shape[0]
    d = np.shape(means)[1] if k else 3
    nv = _n_values(d)
    iu = np.triu_indices(d)
    rec = np.empty(k, dtype=[("id", "<u4"), ("v", "<f8", (nv,))])
    rec["id"] = ids
    if k:
        rec["v"][:, 0] = masses
        rec["v"][:, 1 : 1 + d] = means
        rec["v"][:, 1 + d :] = np.asarray(covariances)[:, iu[0], iu[1]]
    body = (
        _BODY_HEADER.pack(
            base_version,
            new_version,
            base_digest,
            new_digest,
            n_frames,
            n_merged,
            float(mass_total),
            k,
            len(removed),
        )
        + rec.tobytes()
        + np.asarray(removed, dtype="<u4").tobytes()
    )
    return _wire.pack_record("delta", body, precision="float64", n_features=d, n_components=k)


def decode(blob):
    """The fields of a delta blob as a dict, or a ValueError saying what is wrong."""
    try:
        header, body = _wire.unpack_record(blob, kind="delta")
    except ValueError as exc:
        raise ValueError(f"Not a valid map delta: {exc}") from None
    if header.precision != "float64":
        raise ValueError(f"Corrupt map delta: precision {header.precision}, expected float64.")
    d = header.n_features
    if len(body) < _BODY_HEADER.size:
        raise ValueError(
            f"Corrupt map delta: a body of {len(body)} bytes, shorter than its "
            f"{_BODY_HEADER.size}-byte header."
        )
    (
        base_version,
        new_version,
        base_digest,
        new_digest,
        n_frames,
        n_merged,
        mass_total,
        k,
        n_removed,
    ) = _BODY_HEADER.unpack_from(body)
    expected = _BODY_HEADER.size + k * RECORD_BYTES(d) + 4 * n_removed
    if len(body) != expected or k != header.n_components:
        raise ValueError(
            f"Corrupt map delta: a body of {len(body)} bytes for {k} records and "
            f"{n_removed} removals (expected {expected} bytes, "
            f"{header.n_components} records)."
        )
    if new_version <= base_version:
        raise ValueError(
            f"Corrupt map delta: new version {new_version} is not after its "
            f"base version {base_version}."
        )
    nv = _n_values(d)
    payload = body[_BODY_HEADER.size :]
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
    covs[:, iu[0], iu[1]] = values[:, 1 + d :]
    covs[:, iu[1], iu[0]] = values[:, 1 + d :]
    if k and np.any(np.linalg.eigvalsh(covs)[:, 0] <= 0):
        raise ValueError("Corrupt map delta: a covariance is not positive definite.")
    return dict(
        base_version=base_version,
        new_version=new_version,
        base_digest=base_digest,
        new_digest=new_digest,
        n_frames=n_frames,
        n_merged=n_merged,
        mass_total=mass_total,
        d=d,
        ids=ids,
        masses=values[:, 0].copy(),
        means=values[:, 1 : 1 + d].copy(),
        covariances=covs,
        removed=removed,
    )


def apply(fields, ids, masses, means, covariances, changed):
    """A map's state after a decoded delta, or a ValueError (the arguments untouched).

    ``fields`` is what :func:`decode` returned; the other arguments are the map's
    ids (ascending), masses, means, covariances and the version that last wrote each
    component. Returns new ``(ids, masses, means, covariances, changed, digest)``
    arrays, ``digest`` being :func:`state_digest` of the new state, which must be the
    sender's.
    """
    f = fields
    ids, masses, means, covs = (a.copy() for a in (ids, masses, means, covariances))
    changed = changed.copy()
    if f["removed"].shape[0]:
        gone = np.isin(ids, f["removed"])
        if gone.sum() != f["removed"].shape[0]:
            raise ValueError("Map delta removes a component this map does not hold.")
        ids, masses, means, covs, changed = (a[~gone] for a in (ids, masses, means, covs, changed))
    pos = np.searchsorted(ids, f["ids"])
    known = (
        (pos < ids.shape[0]) & (ids[np.minimum(pos, max(ids.shape[0] - 1, 0))] == f["ids"])
        if ids.shape[0]
        else np.zeros(0, bool)
    )
    known = known if ids.shape[0] else np.zeros(f["ids"].shape[0], dtype=bool)
    masses[pos[known]] = f["masses"][known]
    means[pos[known]] = f["means"][known]
    covs[pos[known]] = f["covariances"][known]
    changed[pos[known]] = f["new_version"]
    fresh = ~known
    if fresh.any() and ids.shape[0] and f["ids"][fresh].min() <= ids.max():
        raise ValueError("Map delta adds a component id that this map already used.")
    ids = np.r_[ids, f["ids"][fresh]]
    order = np.argsort(ids, kind="stable")
    ids = ids[order]
    masses = np.r_[masses, f["masses"][fresh]][order]
    means = np.concatenate([means, f["means"][fresh]])[order]
    covs = np.concatenate([covs, f["covariances"][fresh]])[order]
    changed = np.r_[changed, np.full(int(fresh.sum()), f["new_version"])][order]
    if ids.shape[0] == 0:
        raise ValueError("Map delta would leave the map without components.")
    digest = state_digest(ids, masses, means, covs, f["n_frames"], f["n_merged"], f["mass_total"])
    if digest != f["new_digest"]:
        raise ValueError(
            "Map delta does not reproduce the sender's map (digest "
            f"{digest:#010x}, expected {f['new_digest']:#010x})."
        )
    return ids, masses, means, covs, changed, digest
