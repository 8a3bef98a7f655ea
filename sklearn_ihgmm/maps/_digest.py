"""The digest of a map's state kept up to date by ``add``, in time that does not grow
with the map.

The digest is ``_delta.state_digest``: the CRC-32 of the counters, then the ids
(uint32), masses, means and covariances (float64), each array whole and in order.
:class:`StateDigest` holds the CRC of each of the four arrays; an ``add`` patches the
rows it changed (from their bytes before and after) and appends the rows it added
(:mod:`sklearn_ihgmm._kernels.crc`), and the digest follows from the four CRCs and
the counters: the same 32 bits as hashing the whole state, so a delta is refused or
accepted exactly as by the full hash.
"""

import struct
import sys
import zlib

import numpy as np

from .._kernels import crc as _crc

_LITTLE = sys.byteorder == "little"  # the arrays' bytes are the digest's ("<f8")


def _bytes(a):
    return np.ascontiguousarray(a).reshape(-1).view(np.uint8)


class StateDigest:
    """CRCs of a map's four arrays (ids, masses, means, covariances) of ``n`` rows."""

    def __init__(self, ids, masses, means, covs):
        self.d = means.shape[1]
        self.n = ids.shape[0]
        self.crcs = [
            zlib.crc32(np.ascontiguousarray(a, dtype=dtype).tobytes())
            for a, dtype in ((ids, "<u4"), (masses, "<f8"), (means, "<f8"), (covs, "<f8"))
        ]

    def _row_bytes(self):
        return (4, 8, 8 * self.d, 8 * self.d * self.d)

    def value(self, n_frames, n_merged, mass_total):
        """The digest of the state with these counters (``_delta.state_digest``)."""
        crc = zlib.crc32(struct.pack("<IId", n_frames, n_merged, mass_total))
        for part, size in zip(self.crcs, self._row_bytes()):
            crc = _crc.combine(crc, part, self.n * size)
        return crc & 0xFFFFFFFF

    def update(self, rows, old, ids, masses, means, covs):
        """After an ``add``: ``rows`` (of the first ``n``) held ``old`` (masses,
        means, covariances) and now hold those of the arrays, whose rows from ``n``
        on are new."""
        if not _LITTLE:  # the byte views are not the digest's bytes: hash everything
            self.__init__(ids, masses, means, covs)
            return
        n = self.n
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        for s, (before, now, size) in enumerate(
            zip(old, (masses, means, covs), self._row_bytes()[1:]), start=1
        ):
            if rows.shape[0]:
                self.crcs[s] = _crc.patch_rows(
                    self.crcs[s], _bytes(before), _bytes(now[:n]), rows, size
                )
        fresh = ids.shape[0] - n
        if fresh:
            for s, (a, dtype) in enumerate(
                ((ids, "<u4"), (masses, "<f8"), (means, "<f8"), (covs, "<f8"))
            ):
                tail = np.ascontiguousarray(a[n:], dtype=dtype)
                self.crcs[s] = _crc.combine(self.crcs[s], zlib.crc32(tail.tobytes()), tail.nbytes)
        self.n = ids.shape[0]
