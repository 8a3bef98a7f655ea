"""A hash grid of a map's 3-D components at a few cell sizes (the map's spatial index).

Level ``L`` has cubic cells of side ``CELL * 2**L``. A component lives in the cell of
its mean at the lowest level whose side is at least ``4 s``, ``s = sqrt(trace Sigma)``
its scale (every smaller one at level 0): the components of a cell are about the size
of the cell or smaller, so a query visits few cells and few components per level.

State, plain arrays (``GaussianMixtureMap`` holds them, grows them by doubling):

- ``keys[i]``: the key of component ``i``'s cell: level and cell coordinates (each
  wrapped to 19 bits) packed in an int64. Two cells ``2**19`` cells apart share a key;
  a query spanning fewer cells than that per axis visits each key once and tests every
  component it finds, so sharing costs time, never a wrong or repeated answer.
- ``nxt[i]``: the next component in the same cell, -1 after the last.
- ``table``: open addressing (linear probing, a power-of-two size, at most half full)
  from a cell to its first component; a slot holds only that component's index (its
  key is ``keys[table[h]]``), -1 when empty.
- ``level_scale[L]``: the largest scale ever put at level ``L`` (an upper bound of
  the scales there: a query widens its box by that reach), ``level_count[L]`` the
  components there, ``stats[0]`` the cells in use.

Every query tests each component it visits exactly (the same floating-point
expression as the brute force it replaces) and falls back to a scan of all
components when its box spans more cells than there are components.
"""

import numpy as np

from ._jit import njit
from .gaussian import gather_mixture
from .sort import argsort_stable

CELL = 0.5  # side of a level-0 cell (metres)
N_LEVELS = 64
_AXIS_BITS = 19
_AXIS_MASK = (1 << _AXIS_BITS) - 1
_COORD_LIMIT = 2.0**60  # cell coordinates clamped here (a monotone map: no cell missed)
_SPAN_LIMIT = float(1 << _AXIS_BITS)  # cells per axis a query may span before it scans
_MARGIN = 1e-9  # relative widening of every query box: floating-point rounding
_PROBE = 4.0  # pair tests that cost as much as the probe of a cell
_HASH = -7046029254386353131  # 0x9E3779B97F4A7C15 as an int64 (Fibonacci hashing)


@njit
def _hash(key, mask):
    h = key * _HASH
    return (h ^ (h >> 29)) & mask


@njit
def _coord(x, side):
    q = np.floor(x / side)
    q = min(max(q, -_COORD_LIMIT), _COORD_LIMIT)
    return int(q)


@njit
def _pack(level, cx, cy, cz):
    return (
        (level << (3 * _AXIS_BITS))
        | ((cx & _AXIS_MASK) << (2 * _AXIS_BITS))
        | ((cy & _AXIS_MASK) << _AXIS_BITS)
        | (cz & _AXIS_MASK)
    )


@njit
def _slot(table, keys, key):
    """The slot of ``key``'s cell, or the empty slot where it would go."""
    mask = table.shape[0] - 1
    h = _hash(key, mask)
    while table[h] >= 0 and keys[table[h]] != key:
        h = (h + 1) & mask
    return h


@njit
def _scale(covs, i):
    return np.sqrt(covs[i, 0, 0] + covs[i, 1, 1] + covs[i, 2, 2])


@njit
def _put(keys, nxt, table, level_scale, level_count, stats, means, covs, i):
    s = _scale(covs, i)
    level = 0
    side = CELL
    while s > 0.25 * side and level < N_LEVELS - 1:
        level += 1
        side *= 2.0
    key = _pack(
        level,
        _coord(means[i, 0], side),
        _coord(means[i, 1], side),
        _coord(means[i, 2], side),
    )
    keys[i] = key
    h = _slot(table, keys, key)
    if table[h] < 0:
        nxt[i] = -1
        stats[0] += 1
    else:
        nxt[i] = table[h]
    table[h] = i
    level_scale[level] = max(level_scale[level], s)
    level_count[level] += 1


@njit
def _delete_slot(table, keys, h):
    """Empty slot ``h``, shifting back the entries after it (linear probing)."""
    mask = table.shape[0] - 1
    j = h
    while True:
        j = (j + 1) & mask
        if table[j] < 0:
            break
        home = _hash(keys[table[j]], mask)
        if (h <= j and h < home <= j) or (h > j and (home > h or home <= j)):
            continue  # its home lies between: it stays
        table[h] = table[j]
        h = j
    table[h] = -1


@njit
def _take(keys, nxt, table, level_count, stats, i):
    """Remove component ``i`` from its cell (the cell of ``keys[i]``)."""
    h = _slot(table, keys, keys[i])
    head = table[h]
    if head == i:
        if nxt[i] >= 0:
            table[h] = nxt[i]
        else:
            _delete_slot(table, keys, h)
            stats[0] -= 1
    else:
        p = head
        while nxt[p] != i:
            p = nxt[p]
        nxt[p] = nxt[i]
    level_count[keys[i] >> (3 * _AXIS_BITS)] -= 1


@njit
def insert(keys, nxt, table, level_scale, level_count, stats, means, covs, start, stop):
    """Put components ``start..stop-1`` into the grid. The table must have room for
    ``stop - start`` more cells (``stats[0] + stop - start <= table.size / 2``)."""
    for i in range(start, stop):
        _put(keys, nxt, table, level_scale, level_count, stats, means, covs, i)


@njit
def move(keys, nxt, table, level_scale, level_count, stats, means, covs, rows):
    """Re-file components ``rows`` whose means or covariances changed (each in the
    grid, under its old key). Room as for :func:`insert`."""
    for r in range(rows.shape[0]):
        i = rows[r]
        _take(keys, nxt, table, level_count, stats, i)
        _put(keys, nxt, table, level_scale, level_count, stats, means, covs, i)


@njit
def reinsert_heads(keys, old, table):
    """Move the cells of ``old`` (heads) into the empty, larger ``table``."""
    for h in range(old.shape[0]):
        head = old[h]
        if head >= 0:
            table[_slot(table, keys, keys[head])] = head


@njit
def _cell_range(lo, hi, side):
    """First and last cell coordinate of [lo, hi] at ``side``, and how many."""
    a = _coord(lo, side)
    b = _coord(hi, side)
    return a, b, float(b - a + 1)


@njit
def _span(lo, hi, reach, side, c):
    """(first, last, count) of the cells a box [lo, hi] widened by ``reach`` spans on
    axis ``c``."""
    w = reach + _MARGIN * (abs(lo[c]) + abs(hi[c]) + reach)
    return _cell_range(lo[c] - w, hi[c] + w, side)


@njit
def _grow(out, count):
    if count == out.shape[0]:
        bigger = np.empty(2 * out.shape[0], dtype=np.int64)
        bigger[:count] = out
        return bigger
    return out


@njit
def _sorted(out, count):
    order = argsort_stable(out[:count])
    result = np.empty(count, dtype=np.int64)
    for q in range(count):
        result[q] = out[order[q]]
    return result


@njit
def _box_meets(means, covs, i, lo, hi):
    """Whether component ``i``'s 3-sigma box (mean +- 3 sqrt(diag)) meets [lo, hi]."""
    for a in range(3):
        ext = 3.0 * np.sqrt(covs[i, a, a])
        if means[i, a] - ext > hi[a] or means[i, a] + ext < lo[a]:
            return False
    return True


@njit
def _box_distance2(means, covs, i, p, P):
    """Squared distance from point ``P`` of ``p`` to component ``i``'s 3-sigma box."""
    d2 = 0.0
    for a in range(3):
        ext = 3.0 * np.sqrt(covs[i, a, a])
        g = max(means[i, a] - ext - p[P, a], 0.0, p[P, a] - means[i, a] - ext)
        d2 += g * g
    return d2


@njit
def _visit_cost(level_scale, level_count, lo, hi, factor, extra):
    """Cells a box query visits over all levels (as a float), each level's box
    widened by ``factor * level_scale[L] + extra``."""
    total = 0.0
    side = CELL
    for level in range(N_LEVELS):
        if level_count[level] > 0:
            reach = factor * level_scale[level] + extra
            n_cells = 1.0
            for c in range(3):
                _, _, k = _span(lo, hi, reach, side, c)
                n_cells *= k
                if k > _SPAN_LIMIT:
                    n_cells = np.inf
            total += n_cells
        side *= 2.0
    return total


@njit
def box_rows(keys, nxt, table, level_scale, level_count, means, covs, n, lo, hi):
    """Sorted indices of the components whose 3-sigma box meets the closed box
    [lo, hi] (``means[:n]``, ``covs[:n]``)."""
    out = np.empty(16, dtype=np.int64)
    count = 0
    if _visit_cost(level_scale, level_count, lo, hi, 3.0, 0.0) > n:
        for i in range(n):
            if _box_meets(means, covs, i, lo, hi):
                out = _grow(out, count)
                out[count] = i
                count += 1
        return out[:count].copy()
    side = CELL
    for level in range(N_LEVELS):
        if level_count[level] > 0:
            reach = 3.0 * level_scale[level]
            x0, x1, _ = _span(lo, hi, reach, side, 0)
            y0, y1, _ = _span(lo, hi, reach, side, 1)
            z0, z1, _ = _span(lo, hi, reach, side, 2)
            for cx in range(x0, x1 + 1):
                for cy in range(y0, y1 + 1):
                    for cz in range(z0, z1 + 1):
                        i = table[_slot(table, keys, _pack(level, cx, cy, cz))]
                        while i >= 0:
                            if _box_meets(means, covs, i, lo, hi):
                                out = _grow(out, count)
                                out[count] = i
                                count += 1
                            i = nxt[i]
        side *= 2.0
    return _sorted(out, count)


@njit
def box_mixture(
    keys, nxt, table, level_scale, level_count, masses, means, covs, kinds, kind, n, lo, hi, reg
):
    """The components of :func:`box_rows` whose ``kinds`` is ``kind``, gathered by
    :func:`~sklearn_ihgmm._kernels.gaussian.gather_mixture` (with their precisions'
    factors for ``reg_covar = reg``): one call for a region's mixture."""
    rows = box_rows(keys, nxt, table, level_scale, level_count, means, covs, n, lo, hi)
    count = 0
    for q in range(rows.shape[0]):
        if kinds[rows[q]] == kind:
            rows[count] = rows[q]
            count += 1
    return gather_mixture(rows[:count], masses, means, covs, reg)


@njit
def near_rows(keys, nxt, table, level_scale, level_count, means, covs, n, points, radius):
    """For each point, the sorted indices of the components whose 3-sigma box lies
    within ``radius`` of it (squared distance to the box at most ``radius**2``), as
    CSR: (indptr, indices)."""
    m = points.shape[0]
    indptr = np.empty(m + 1, dtype=np.int64)
    indptr[0] = 0
    out = np.empty(16, dtype=np.int64)
    count = 0
    lo = np.empty(3)
    hi = np.empty(3)
    r2 = radius * radius
    for P in range(m):
        first = count
        for c in range(3):
            lo[c] = points[P, c] - radius
            hi[c] = points[P, c] + radius
        if _visit_cost(level_scale, level_count, lo, hi, 3.0, 0.0) > n:
            for i in range(n):
                if _box_distance2(means, covs, i, points, P) <= r2:
                    out = _grow(out, count)
                    out[count] = i
                    count += 1
        else:
            side = CELL
            for level in range(N_LEVELS):
                if level_count[level] > 0:
                    reach = 3.0 * level_scale[level]
                    x0, x1, _ = _span(lo, hi, reach, side, 0)
                    y0, y1, _ = _span(lo, hi, reach, side, 1)
                    z0, z1, _ = _span(lo, hi, reach, side, 2)
                    for cx in range(x0, x1 + 1):
                        for cy in range(y0, y1 + 1):
                            for cz in range(z0, z1 + 1):
                                i = table[_slot(table, keys, _pack(level, cx, cy, cz))]
                                while i >= 0:
                                    if _box_distance2(means, covs, i, points, P) <= r2:
                                        out = _grow(out, count)
                                        out[count] = i
                                        count += 1
                                    i = nxt[i]
                side *= 2.0
            if count - first > 1:
                order = argsort_stable(out[first:count])
                part = out[first:count].copy()
                for q in range(count - first):
                    out[first + q] = part[order[q]]
        indptr[P + 1] = count
    return indptr, out[:count].copy()


@njit
def _gather(keys, nxt, table, level_scale, level_count, lo, hi, factor, n):
    """Sorted indices of the components in the cells of the box [lo, hi] widened at
    each level ``L`` by ``factor * level_scale[L]`` (each cell, so each component,
    once)."""
    out = np.empty(64, dtype=np.int64)
    count = 0
    side = CELL
    for level in range(N_LEVELS):
        if level_count[level] > 0:
            reach = factor * level_scale[level]
            x0, x1, _ = _span(lo, hi, reach, side, 0)
            y0, y1, _ = _span(lo, hi, reach, side, 1)
            z0, z1, _ = _span(lo, hi, reach, side, 2)
            for cx in range(x0, x1 + 1):
                for cy in range(y0, y1 + 1):
                    for cz in range(z0, z1 + 1):
                        i = table[_slot(table, keys, _pack(level, cx, cy, cz))]
                        while i >= 0:
                            out = _grow(out, count)
                            out[count] = i
                            count += 1
                            i = nxt[i]
        side *= 2.0
    return _sorted(out, count)


@njit
def pair_rows(keys, nxt, table, level_scale, level_count, map_means, map_covs, n, means, covs, t):
    """For each new component ``j``, the sorted map indices ``i`` of the pairs within
    ``candidate_pairs``' bound ``|delta|^2 <= 4 t (tr Sigma_j + tr Sigma_i) (1 + 1e-9)``
    (the same expression), as CSR: (indptr, indices).

    The bound implies ``|delta| <= f (sqrt(tr_j) + sqrt(tr_i))``,
    ``f = sqrt(4 t (1 + 1e-9))``, and every scale at level ``L`` is at most
    ``level_scale[L]``: the cells within that reach of the new components hold every
    such pair. They are gathered once for the whole frame (the box of all its
    components' reaches) or, when that box spans more cells than the components' own
    boxes together, component by component; every map component when either would
    visit more cells than a quarter of the pairs (a cell's probe costs about four
    pair tests).
    """
    k = means.shape[0]
    f = np.sqrt(4.0 * t * (1 + 1e-9)) * (1 + _MARGIN)
    tr_new = np.empty(k)
    lo = np.empty(3)
    lo_all = np.empty(3)
    hi_all = np.empty(3)
    for c in range(3):
        lo_all[c], hi_all[c] = np.inf, -np.inf
    each = 0.0
    for j in range(k):
        tr_new[j] = covs[j, 0, 0] + covs[j, 1, 1] + covs[j, 2, 2]
        e = f * np.sqrt(tr_new[j])
        for c in range(3):
            lo[c] = means[j, c]
            lo_all[c] = min(lo_all[c], means[j, c] - e)
            hi_all[c] = max(hi_all[c], means[j, c] + e)
        each += _visit_cost(level_scale, level_count, lo, lo, f, e)
    whole = _visit_cost(level_scale, level_count, lo_all, hi_all, f, 0.0)
    scan = min(whole, each) > n * k / _PROBE
    if scan:
        rows = np.arange(n)
    elif whole <= each:
        rows = _gather(keys, nxt, table, level_scale, level_count, lo_all, hi_all, f, n)
    else:
        rows = np.empty(0, dtype=np.int64)
    indptr = np.empty(k + 1, dtype=np.int64)
    indptr[0] = 0
    out = np.empty(64, dtype=np.int64)
    count = 0
    for j in range(k):
        first = count
        mx, my, mz = means[j, 0], means[j, 1], means[j, 2]
        tj = tr_new[j]
        if scan or whole <= each:  # the gathered rows, ascending
            for q in range(rows.shape[0]):
                i = rows[q]
                dx = map_means[i, 0] - mx
                dy = map_means[i, 1] - my
                dz = map_means[i, 2] - mz
                d2 = dx * dx + dy * dy + dz * dz
                tr = map_covs[i, 0, 0] + map_covs[i, 1, 1] + map_covs[i, 2, 2]
                if not d2 > 4.0 * t * (tj + tr) * (1 + 1e-9):
                    out = _grow(out, count)
                    out[count] = i
                    count += 1
            indptr[j + 1] = count
            continue
        for c in range(3):
            lo[c] = means[j, c]
        extra = f * np.sqrt(tj)
        side = CELL
        for level in range(N_LEVELS):
            if level_count[level] > 0:
                reach = f * level_scale[level] + extra
                x0, x1, _ = _span(lo, lo, reach, side, 0)
                y0, y1, _ = _span(lo, lo, reach, side, 1)
                z0, z1, _ = _span(lo, lo, reach, side, 2)
                for cx in range(x0, x1 + 1):
                    for cy in range(y0, y1 + 1):
                        for cz in range(z0, z1 + 1):
                            i = table[_slot(table, keys, _pack(level, cx, cy, cz))]
                            while i >= 0:
                                dx = map_means[i, 0] - mx
                                dy = map_means[i, 1] - my
                                dz = map_means[i, 2] - mz
                                d2 = dx * dx + dy * dy + dz * dz
                                tr = map_covs[i, 0, 0] + map_covs[i, 1, 1] + map_covs[i, 2, 2]
                                if not d2 > 4.0 * t * (tj + tr) * (1 + 1e-9):
                                    out = _grow(out, count)
                                    out[count] = i
                                    count += 1
                                i = nxt[i]
            side *= 2.0
        if count - first > 1:
            order = argsort_stable(out[first:count])
            part = out[first:count].copy()
            for q in range(count - first):
                out[first + q] = part[order[q]]
        indptr[j + 1] = count
    return indptr, out[:count].copy()
