"""The spatial index of a map's components: a hash grid at a few cell sizes.

:class:`SpatialIndex` holds the plain arrays of the grid (layout in
:mod:`sklearn_ihgmm._kernels.spatial`) and grows them by doubling; the map passes its
own arrays (``means``, ``covs``, the first ``n`` rows filled) to every call. It
changes what a map operation costs, never its result: every query tests each
component it visits with the expression of the brute force it replaces.
"""

import numpy as np

from .._kernels import spatial as _k


class SpatialIndex:
    """The grid of the first ``n`` components of a map's 3-D arrays."""

    def __init__(self, capacity=16):
        self.keys = np.empty(capacity, dtype=np.int64)
        self.nxt = np.empty(capacity, dtype=np.int64)
        self.table = np.full(16, -1, dtype=np.int64)
        self.level_scale = np.zeros(_k.N_LEVELS)
        self.level_count = np.zeros(_k.N_LEVELS, dtype=np.int64)
        self.stats = np.zeros(1, dtype=np.int64)  # cells in use
        self.n = 0

    @classmethod
    def build(cls, means, covs, n, capacity=None):
        """The index of the first ``n`` components, with room for ``capacity``
        (the map's, so that both double together)."""
        index = cls(max(16, n, capacity or 0))
        index.extend(means, covs, n)
        return index

    @property
    def nbytes(self):
        return sum(
            a.nbytes
            for a in (
                self.keys,
                self.nxt,
                self.table,
                self.level_scale,
                self.level_count,
                self.stats,
            )
        )

    def trimmed(self):
        """A copy whose per-component arrays hold ``n`` rows, no room (a pickle's)."""
        copy = SpatialIndex.__new__(SpatialIndex)
        copy.__dict__.update(self.__dict__)
        copy.keys, copy.nxt = self.keys[: self.n].copy(), self.nxt[: self.n].copy()
        return copy

    def _room(self, rows, cells):
        """Capacity for ``rows`` components and ``cells`` more cells."""
        if rows > self.keys.shape[0]:
            size = max(16, self.keys.shape[0])
            while size < rows:
                size *= 2
            for name in ("keys", "nxt"):
                old = getattr(self, name)
                new = np.empty(size, dtype=np.int64)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        need = 2 * (int(self.stats[0]) + cells)
        if need > self.table.shape[0]:
            size = self.table.shape[0]
            while size < need:
                size *= 2
            table = np.full(size, -1, dtype=np.int64)
            _k.reinsert_heads(self.keys, self.table, table)
            self.table = table

    def _args(self):
        return self.keys, self.nxt, self.table, self.level_scale, self.level_count

    def extend(self, means, covs, stop):
        """Index the components ``n..stop-1``."""
        self._room(stop, stop - self.n)
        _k.insert(*self._args(), self.stats, means, covs, self.n, stop)
        self.n = stop

    def move(self, means, covs, rows):
        """Re-file the indexed components ``rows`` after their means or covariances
        changed."""
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        if rows.shape[0]:
            self._room(self.n, rows.shape[0])
            _k.move(*self._args(), self.stats, means, covs, rows)

    def box(self, means, covs, lower, upper):
        """Sorted indices of the components whose 3-sigma box meets [lower, upper]."""
        return _k.box_rows(*self._args(), means, covs, self.n, lower, upper)

    def mixture(self, masses, means, covs, kinds, kind, lower, upper, reg_covar):
        """The mixture of :meth:`box`'s components of kind ``kind``: ``(masses,
        weights, means, covs, precisions_cholesky, precisions)``, new arrays (see
        :func:`~sklearn_ihgmm._kernels.gaussian.gather_mixture`)."""
        return _k.box_mixture(
            *self._args(), masses, means, covs, kinds, kind, self.n, lower, upper, reg_covar
        )

    def near(self, means, covs, points, radius):
        """CSR (indptr, indices): the components within ``radius`` of each point."""
        return _k.near_rows(*self._args(), means, covs, self.n, points, float(radius))

    def pairs(self, means, covs, new_means, new_covs, threshold):
        """CSR (indptr, indices): for each new component, the map components within
        the bound of ``candidate_pairs``, ascending."""
        return _k.pair_rows(
            *self._args(), means, covs, self.n, new_means, new_covs, float(threshold)
        )
