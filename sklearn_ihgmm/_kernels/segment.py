"""Euclidean segmentation of 3-D points (numba kernel).

Two points are linked when their distance is strictly below ``distance``; the
segments are the connected components. Points are binned into cubic cells of
side a little under ``distance / sqrt(3)``: the diagonal of such a cell is
shorter than ``distance``, so a cell's points are all linked to its first
point (checked, not assumed) and each cell joins in one union-find step. Two
points closer than ``distance`` lie at most 2 cells apart on every axis, so
each cell is compared with the 62 cells after it in the 5x5x5 block around
it (found in a dense grid of cell numbers when the cloud is compact, as a
depth frame is, else by merging sorted cell lists), and a pair of cells is
skipped as soon as their points share a segment: the work stays near linear
even for dense raw clouds.
"""

import numpy as np

from ._jit import njit
from .sort import argsort_stable, column_range

SHRINK = 1.0 - 1e-9  # keeps the cell diagonal safely below the distance


@njit(inline="always")
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@njit(inline="always")
def _union(parent, a, b):
    ra = _find(parent, a)
    rb = _find(parent, b)
    if ra < rb:
        parent[rb] = ra
    elif rb < ra:
        parent[ra] = rb


@njit(inline="always")
def _close(X, i, j, d2):
    dx = X[i, 0] - X[j, 0]
    dy = X[i, 1] - X[j, 1]
    dz = X[i, 2] - X[j, 2]
    return dx * dx + dy * dy + dz * dz < d2


@njit
def _lex_less(cells, k, a, b, c):
    """Whether cell k sorts before (a, b, c)."""
    if cells[k, 0] != a:
        return cells[k, 0] < a
    if cells[k, 1] != b:
        return cells[k, 1] < b
    return cells[k, 2] < c


@njit
def _lex_order(c):
    """Order of the rows of the int64 cells c (n, 3), lexicographically."""
    lo = np.empty(3, np.int64)
    span = np.empty(3, np.int64)
    for a in range(3):
        lo[a], top = column_range(c, a)
        span[a] = top - lo[a] + 1
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0**62:
        key = ((c[:, 0] - lo[0]) * span[1] + (c[:, 1] - lo[1])) * span[2] + (c[:, 2] - lo[2])
        return argsort_stable(key)
    # too wide to pack: three stable sorts
    order = argsort_stable(c[:, 2].copy())
    order = order[argsort_stable(c[order, 1])]
    return order[argsort_stable(c[order, 0])]


@njit
def _near(X, order, s, e, cell, side, d2, out):
    """Points of order[s:e] closer than the distance to the box of ``cell``; returns the count.

    The box is grown by a relative 1e-7 so that rounding in the binning never
    drops a point (the caller keeps |X| / side below 1e8).
    """
    pad = side * 1e-7
    k = 0
    for t in range(s, e):
        i = order[t]
        g = 0.0
        for a in range(3):
            lo = cell[a] * side - pad
            hi = (cell[a] + 1) * side + pad
            if X[i, a] < lo:
                g += (lo - X[i, a]) ** 2
            elif X[i, a] > hi:
                g += (X[i, a] - hi) ** 2
        if g < d2:
            out[k] = i
            k += 1
    return k


@njit
def _link_cells(X, order, starts, cells, k, j, side, parent, d2, first_only, buf0, buf1):
    """Link the points of cells k and j; with ``first_only`` stop at the first link."""
    n0 = _near(X, order, starts[k], starts[k + 1], cells[j], side, d2, buf0)
    n1 = _near(X, order, starts[j], starts[j + 1], cells[k], side, d2, buf1)
    for p in range(n0):
        for q in range(n1):
            if _close(X, buf0[p], buf1[q], d2):
                _union(parent, buf0[p], buf1[q])
                if first_only:
                    return


@njit
def _sorted_cells(X, side):
    """(order, starts, cells): the points sorted by cell, cell ``k`` (its integer index in
    ``cells[k]``) holding ``order[starts[k]:starts[k + 1]]``."""
    n = X.shape[0]
    c = np.floor(X / side).astype(np.int64)
    order = _lex_order(c)
    starts = np.empty(n + 1, np.int64)
    cells = np.empty((n, 3), np.int64)
    m = 0
    for t in range(n):
        i = order[t]
        if m == 0 or (
            c[i, 0] != cells[m - 1, 0] or c[i, 1] != cells[m - 1, 1] or c[i, 2] != cells[m - 1, 2]
        ):
            cells[m, 0], cells[m, 1], cells[m, 2] = c[i, 0], c[i, 1], c[i, 2]
            starts[m] = t
            m += 1
    starts[m] = n
    return order, starts, cells[:m]


@njit
def _link_within_cells(X, order, starts, m, parent, d2):
    """Link the points of each cell; ``whole[k]``: every point of cell k is linked to its first."""
    whole = np.empty(m, np.bool_)
    whole[:] = True
    for k in range(m):
        first = order[starts[k]]
        for t in range(starts[k] + 1, starts[k + 1]):
            if _close(X, first, order[t], d2):
                _union(parent, first, order[t])
            else:
                whole[k] = False  # only by rounding at the faces: link pairwise
        if not whole[k]:
            for p in range(starts[k], starts[k + 1]):
                for q in range(p + 1, starts[k + 1]):
                    if _close(X, order[p], order[q], d2):
                        _union(parent, order[p], order[q])
    return whole


@njit
def _neighbour_offsets(side, d2):
    """The later cells of the 5x5x5 block that can hold a close point, nearest first.

    Of the 62 cells after the centre one, those whose gap to it is below the distance;
    adjacent cells come first (they usually link the rest already).
    """
    offsets = np.empty((62, 3), np.int64)
    gaps = np.empty(62)
    no = 0
    for dx in range(0, 3):
        for dy in range(-2, 3):
            for dz in range(-2, 3):
                if dx == 0 and (dy < 0 or (dy == 0 and dz <= 0)):
                    continue
                g = max(dx - 1, 0) ** 2 + max(abs(dy) - 1, 0) ** 2 + max(abs(dz) - 1, 0) ** 2
                g *= side**2
                if g < d2:
                    offsets[no, 0], offsets[no, 1], offsets[no, 2] = dx, dy, dz
                    gaps[no] = max(abs(dx), abs(dy), abs(dz)) + g
                    no += 1
    # nearest first by a stable insertion sort of these few rows: argsort_stable would
    # be compiled for float keys for this alone (half a second of the first run)
    for i in range(1, no):
        gap, a0, a1, a2 = gaps[i], offsets[i, 0], offsets[i, 1], offsets[i, 2]
        j = i - 1
        while j >= 0 and gaps[j] > gap:
            gaps[j + 1] = gaps[j]
            offsets[j + 1, 0], offsets[j + 1, 1], offsets[j + 1, 2] = (
                offsets[j, 0],
                offsets[j, 1],
                offsets[j, 2],
            )
            j -= 1
        gaps[j + 1] = gap
        offsets[j + 1, 0], offsets[j + 1, 1], offsets[j + 1, 2] = a0, a1, a2
    return offsets[:no].copy()


@njit
def _link_neighbours(X, order, starts, cells, whole, offsets, side, parent, d2):
    """Link every cell with its neighbours at ``offsets``: through a dense grid of cell
    numbers when the cloud is compact (a depth frame), else by merging sorted cell lists."""
    n, m, no = X.shape[0], cells.shape[0], offsets.shape[0]
    buf0 = np.empty(n, np.int64)
    buf1 = np.empty(n, np.int64)
    dims = np.empty(3, np.int64)
    lo = np.empty(3, np.int64)
    for a in range(3):
        low, top = column_range(cells, a)
        lo[a] = low - 2  # two cells of margin: offsets never leave the grid
        dims[a] = top - lo[a] + 3
    if float(dims[0]) * float(dims[1]) * float(dims[2]) <= 64.0 * m + 4096.0:
        grid = np.empty(dims[0] * dims[1] * dims[2], np.int64)
        grid[:] = -1
        base = np.empty(m, np.int64)
        for k in range(m):
            base[k] = (
                ((cells[k, 0] - lo[0]) * dims[1] + cells[k, 1] - lo[1]) * dims[2]
                + cells[k, 2]
                - lo[2]
            )
            grid[base[k]] = k
        for o in range(no):  # nearest offsets first: they link most cells already
            step = (offsets[o, 0] * dims[1] + offsets[o, 1]) * dims[2] + offsets[o, 2]
            for k in range(m):
                j = grid[base[k] + step]
                if j < 0:
                    continue
                both = whole[k] and whole[j]
                if both and _find(parent, order[starts[k]]) == _find(parent, order[starts[j]]):
                    continue
                _link_cells(X, order, starts, cells, k, j, side, parent, d2, both, buf0, buf1)
        return
    for o in range(no):
        # cells + offset stay in lexicographic order, so one merge pass finds them all
        j = np.int64(0)  # not a literal 0: numba would compile _lex_less for it too
        for k in range(m):
            a = cells[k, 0] + offsets[o, 0]
            b = cells[k, 1] + offsets[o, 1]
            cz = cells[k, 2] + offsets[o, 2]
            while j < m and _lex_less(cells, j, a, b, cz):
                j += 1
            if j == m:
                break
            if cells[j, 0] != a or cells[j, 1] != b or cells[j, 2] != cz:
                continue
            both = whole[k] and whole[j]
            if both and _find(parent, order[starts[k]]) == _find(parent, order[starts[j]]):
                continue
            _link_cells(X, order, starts, cells, k, j, side, parent, d2, both, buf0, buf1)


@njit
def _labels_by_first_point(parent):
    """Segment of each point, numbered in order of each segment's lowest point index."""
    n = parent.shape[0]
    labels = np.empty(n, np.int64)
    root_label = np.empty(n, np.int64)
    root_label[:] = -1
    s = 0
    for i in range(n):
        r = _find(parent, i)
        if root_label[r] < 0:
            root_label[r] = s
            s += 1
        labels[i] = root_label[r]
    return labels


@njit
def euclidean_labels(X, distance):
    """Segment labels of the points X (n, 3), numbered by their lowest point index.

    The caller guarantees finite X and |X| / distance far below 2**52. The steps:
    bin the points into cells whose diagonal is below the distance, link each cell's
    points, link the points of neighbouring cells, then number the segments.
    """
    n = X.shape[0]
    if n == 0:
        return np.empty(n, np.int64)
    side = distance / np.sqrt(3.0) * SHRINK
    d2 = distance * distance
    order, starts, cells = _sorted_cells(X, side)
    parent = np.arange(n)
    whole = _link_within_cells(X, order, starts, cells.shape[0], parent, d2)
    offsets = _neighbour_offsets(side, d2)
    _link_neighbours(X, order, starts, cells, whole, offsets, side, parent, d2)
    return _labels_by_first_point(parent)
