"""Occupancy of a Gaussian map at points and along rays: the kernels of
:mod:`sklearn_ihgmm.maps.occupancy`.

Component ``k`` reaches the points within ``reach`` of its mean in Mahalanobis
distance; its axis-aligned bounding box (``mean +- reach sqrt(diag Sigma)``) is listed
in every cell of a uniform grid it overlaps (:func:`grid_items`, compressed rows: cell
``c`` lists ``items[starts[c]:starts[c + 1]]``), unless its ellipsoid cannot reach the
cell. At a point ``x``,

    p(x) = (prior / 2 + sum_k c_k e_k(x) o_k) / (prior + sum_k c_k e_k(x)),

``c_k = mass_k / ((2 pi)^(3/2) sqrt(det Sigma_k))``, ``e_k = exp(-m_k / 2)`` with
``m_k = |A_k (x - mean_k)|^2`` (``A_k`` the inverse of the Cholesky factor of
``Sigma_k``, lower triangle stored row by row) if ``m_k <= reach^2``, else 0, and
``o_k`` 1 for occupied, 0 for free components: exactly 0.5 where nothing reaches.
A component's parameters are one row of ``params``: mean (3), ``A_k`` (6), ``c_k``,
``o_k``, all computed once per map.

What a point costs is memory more than arithmetic: its cell's candidates are a few
dozen rows scattered over megabytes. So :func:`occupancy` visits scattered points
cell by cell (a radix sort of their cells: the points of a cell share its rows in
cache and the cells come in memory order; the points are gathered in that order
before the sums, since a loop of loads alone keeps many cache misses in flight).
Points that already come in runs of a cell (samples along rays) are taken in their
order. :func:`march` copies, for each cell a ray enters, the rows of the components
whose ellipsoid the ray's line meets in that cell, with the range of ``t`` where it
does (widened far past rounding), into one contiguous block that the ray's samples
in the cell read, each skipping the rows whose range it is not in. Every sample
still tests each component it may reach with the same expression as a point query,
so a ray's samples are the occupancy of the points ``origin + t direction``, bit for
bit.

:func:`march` evaluates ``p`` along segments ``origin + t direction``, ``t`` in
``[0, length]`` every ``step`` (and at ``length``): the first ``t`` where
``p > above``, refined by bisection to ``step / 1024`` (mode 1, raycast; ``inf`` if
none), or whether every sample is free, ``p < below`` (mode 2), or not occupied,
``p <= above`` (mode 3).
"""

import numpy as np

from ._jit import njit

_DIGIT = 11  # bits per pass of the points' radix sort (two passes: 2^22 cells)
_SORT_MIN = 256  # fewer points are evaluated in their own order
_RUN = 4  # nor are points that come in runs of this many in a cell (along rays)
_ROW = 16  # a ray candidate's row: params (11), its t range (2), padding to 128 bytes
_T_LO = 11
_T_HI = 12
_PAD = 1e-9  # relative widening of a ray candidate's t range: rounding


@njit
def _reaches_cell(params, k, origin, cell, i, j, m, limit2):
    """Whether component ``k`` can reach cell ``(i, j, m)``: the Mahalanobis distance of
    the cell's centre at most ``limit`` (its reach plus the cell's half-diagonal in its
    shortest standard deviations)."""
    e0 = origin[0] + (i + 0.5) * cell - params[k, 0]
    e1 = origin[1] + (j + 0.5) * cell - params[k, 1]
    e2 = origin[2] + (m + 0.5) * cell - params[k, 2]
    y0 = params[k, 3] * e0
    y1 = params[k, 4] * e0 + params[k, 5] * e1
    y2 = params[k, 6] * e0 + params[k, 7] * e1 + params[k, 8] * e2
    return y0 * y0 + y1 * y1 + y2 * y2 <= limit2


@njit
def grid_items(lower, upper, params, limits, origin, cell, dims):
    """(starts, items): the components in each cell of the grid that their box overlaps
    and their ellipsoid can reach (``limits``: Mahalanobis radius per component)."""
    K = lower.shape[0]
    n_cells = dims[0] * dims[1] * dims[2]
    lo = np.empty((K, 3), dtype=np.int64)
    hi = np.empty((K, 3), dtype=np.int64)
    counts = np.empty(n_cells + 1, dtype=np.int64)
    counts[:] = 0
    for k in range(K):
        for a in range(3):
            i0 = int(np.floor((lower[k, a] - origin[a]) / cell))
            i1 = int(np.floor((upper[k, a] - origin[a]) / cell))
            lo[k, a] = min(max(i0, 0), dims[a] - 1)
            hi[k, a] = min(max(i1, 0), dims[a] - 1)
        limit2 = limits[k] * limits[k]
        for i in range(lo[k, 0], hi[k, 0] + 1):
            for j in range(lo[k, 1], hi[k, 1] + 1):
                for m in range(lo[k, 2], hi[k, 2] + 1):
                    if _reaches_cell(params, k, origin, cell, i, j, m, limit2):
                        counts[(i * dims[1] + j) * dims[2] + m + 1] += 1
    for c in range(n_cells):
        counts[c + 1] += counts[c]
    items = np.empty(counts[n_cells], dtype=np.int32)  # half the bytes of int64
    fill = counts[:n_cells].copy()
    for k in range(K):
        limit2 = limits[k] * limits[k]
        for i in range(lo[k, 0], hi[k, 0] + 1):
            for j in range(lo[k, 1], hi[k, 1] + 1):
                for m in range(lo[k, 2], hi[k, 2] + 1):
                    if _reaches_cell(params, k, origin, cell, i, j, m, limit2):
                        c = (i * dims[1] + j) * dims[2] + m
                        items[fill[c]] = k
                        fill[c] += 1
    return counts, items


@njit
def _cell_of(x0, x1, x2, origin, cell, dims):
    """The grid cell of point ``x`` (row-major index), -1 outside the grid."""
    g0 = int(np.floor((x0 - origin[0]) / cell))
    g1 = int(np.floor((x1 - origin[1]) / cell))
    g2 = int(np.floor((x2 - origin[2]) / cell))
    if 0 <= g0 < dims[0] and 0 <= g1 < dims[1] and 0 <= g2 < dims[2]:
        return (g0 * dims[1] + g1) * dims[2] + g2
    return -1


@njit(fastmath=False)
def _mahalanobis2(x0, x1, x2, rows, k):
    """``m_k(x)``, the parameters of ``k`` in row ``k`` of ``rows``."""
    e0 = x0 - rows[k, 0]
    e1 = x1 - rows[k, 1]
    e2 = x2 - rows[k, 2]
    y0 = rows[k, 3] * e0
    y1 = rows[k, 4] * e0 + rows[k, 5] * e1
    y2 = rows[k, 6] * e0 + rows[k, 7] * e1 + rows[k, 8] * e2
    return y0 * y0 + y1 * y1 + y2 * y2


@njit(fastmath=False)
def _p_cell(X, r, c, starts, items, params, reach2, prior):
    """p at ``X[r]``, in cell ``c`` (-1: outside the grid, 0.5)."""
    if c < 0:
        return 0.5
    num = 0.5 * prior
    den = prior
    for q in range(starts[c], starts[c + 1]):
        k = items[q]
        m = _mahalanobis2(X[r, 0], X[r, 1], X[r, 2], params, k)
        if m <= reach2:
            w = params[k, 9] * np.exp(-0.5 * m)
            den += w
            num += w * params[k, 10]
    return num / den


@njit
def _cell_order(cells, n_cells):
    """The indices of ``cells`` with a cell (>= 0), sorted by cell (LSD radix sort)."""
    n = cells.shape[0]
    order = np.empty(n, dtype=np.int64)
    m = 0
    for r in range(n):
        if cells[r] >= 0:
            order[m] = r
            m += 1
    order = order[:m]
    other = np.empty(m, dtype=np.int64)
    size = 1 << _DIGIT
    counts = np.empty(size + 1, dtype=np.int64)
    shift = 0
    while (n_cells - 1) >> shift > 0:
        counts[:] = 0
        for i in range(m):
            counts[((cells[order[i]] >> shift) & (size - 1)) + 1] += 1
        for d in range(size):
            counts[d + 1] += counts[d]
        for i in range(m):
            d = (cells[order[i]] >> shift) & (size - 1)
            other[counts[d]] = order[i]
            counts[d] += 1
        order, other = other, order
        shift += _DIGIT
    return order


@njit(fastmath=False)
def occupancy(X, origin, cell, dims, starts, items, params, reach2, prior, out):
    """``out[r] = p(X[r])``, the points visited cell by cell (unless they come so)."""
    n = X.shape[0]
    cells = np.empty(n, dtype=np.int64)
    changes = 0
    for r in range(n):
        cells[r] = _cell_of(X[r, 0], X[r, 1], X[r, 2], origin, cell, dims)
        if r > 0 and cells[r] != cells[r - 1]:
            changes += 1
    if n < _SORT_MIN or changes * _RUN < n:  # few, or in runs of a cell (along rays)
        for r in range(n):
            out[r] = _p_cell(X, r, cells[r], starts, items, params, reach2, prior)
        return
    for r in range(n):
        out[r] = 0.5  # outside the grid; the others cell by cell
    order = _cell_order(cells, dims[0] * dims[1] * dims[2])
    m = order.shape[0]
    X_sorted = np.empty((m, 3))
    cells_sorted = np.empty(m, dtype=np.int64)
    for i in range(m):  # gathered apart from the sums: many cache misses in flight at once
        r = order[i]
        X_sorted[i, 0] = X[r, 0]
        X_sorted[i, 1] = X[r, 1]
        X_sorted[i, 2] = X[r, 2]
        cells_sorted[i] = cells[r]
    p = np.empty(m)
    for i in range(m):
        p[i] = _p_cell(X_sorted, i, cells_sorted[i], starts, items, params, reach2, prior)
    for i in range(m):
        out[order[i]] = p[i]


@njit(fastmath=False)
def _ray_rows(o, d, c, origin, cell, dims, starts, items, params, reach2, rows):
    """The rows of the components of cell ``c`` whose ellipsoid the line ``o + t d``
    meets, with the t range where it does (widened by rounding), into ``rows``;
    returns how many."""
    g = (c // (dims[1] * dims[2]), (c // dims[2]) % dims[1], c % dims[2])
    # the line's t range in the cell (slab test; a wide open range on a flat axis)
    t_in = -np.inf
    t_out = np.inf
    for a in range(3):
        lo = origin[a] + g[a] * cell - o[a]
        hi = lo + cell
        if d[a] != 0.0:
            u = lo / d[a]
            v = hi / d[a]
            t_in = max(t_in, min(u, v))
            t_out = min(t_out, max(u, v))
    slack = _PAD * (abs(t_in) + abs(t_out) + cell)
    t_in -= slack
    t_out += slack
    n = 0
    for q in range(starts[c], starts[c + 1]):
        k = items[q]
        # y(t) = A (o + t d - mean) = y_o + t y_d; closest approach at t* = -y_o.y_d / |y_d|^2
        e0 = o[0] - params[k, 0]
        e1 = o[1] - params[k, 1]
        e2 = o[2] - params[k, 2]
        p0 = params[k, 3] * e0
        p1 = params[k, 4] * e0 + params[k, 5] * e1
        p2 = params[k, 6] * e0 + params[k, 7] * e1 + params[k, 8] * e2
        q0 = params[k, 3] * d[0]
        q1 = params[k, 4] * d[0] + params[k, 5] * d[1]
        q2 = params[k, 6] * d[0] + params[k, 7] * d[1] + params[k, 8] * d[2]
        a2 = q0 * q0 + q1 * q1 + q2 * q2
        lo = -np.inf
        hi = np.inf
        if a2 > 0.0:  # else (underflow) every t; NaN from overflow also keeps k
            t_mid = -(p0 * q0 + p1 * q1 + p2 * q2) / a2
            z0 = p0 + t_mid * q0
            z1 = p1 + t_mid * q1
            z2 = p2 + t_mid * q2
            # m at a sample is off the line's by rounding: ulps of |y_o|^2, |t y_d|^2
            # and (|A| |x|)^2 (x - mean in absolute coordinates); widened far past it
            a_abs = 0.0
            for col in range(3, 9):
                a_abs += abs(params[k, col])
            x_abs = max(abs(o[0]), abs(o[1]), abs(o[2])) + max(abs(t_in), abs(t_out))
            x_abs += max(abs(params[k, 0]), abs(params[k, 1]), abs(params[k, 2]))
            scale = p0 * p0 + p1 * p1 + p2 * p2 + a2 * max(t_in * t_in, t_out * t_out)
            scale += (a_abs * x_abs) ** 2
            room = reach2 * (1.0 + _PAD) + _PAD * scale - (z0 * z0 + z1 * z1 + z2 * z2)
            if room < 0.0:
                continue
            half = np.sqrt(room / a2)
            lo = t_mid - half
            hi = t_mid + half
            if hi < t_in or lo > t_out:
                continue
        for col in range(11):
            rows[n, col] = params[k, col]
        rows[n, _T_LO] = lo - _PAD * (abs(lo) + cell)
        rows[n, _T_HI] = hi + _PAD * (abs(hi) + cell)
        n += 1
    return n


@njit(fastmath=False)
def _p_rows(x0, x1, x2, t, rows, n, reach2, prior):
    """p at ``x = o + t d`` from a ray's candidate rows."""
    num = 0.5 * prior
    den = prior
    for k in range(n):
        if t < rows[k, _T_LO] or t > rows[k, _T_HI]:
            continue
        m = _mahalanobis2(x0, x1, x2, rows, k)
        if m <= reach2:
            w = rows[k, 9] * np.exp(-0.5 * m)
            den += w
            num += w * rows[k, 10]
    return num / den


@njit(fastmath=False)
def march(
    origins, directions, lengths, step, mode, below, above,
    origin, cell, dims, starts, items, params, widest, reach2, prior, out,
):  # fmt: skip
    """See the module docstring (``widest``: the most components of a cell); ``out``
    (n,): the distance, or 1.0 / 0.0 (free or not)."""
    n = origins.shape[0]
    rows = np.empty((widest, _ROW))
    for r in range(n):
        o = origins[r]
        d = directions[r]
        length = lengths[r]
        n_steps = int(np.ceil(length / step)) if step > 0.0 and length > 0.0 else 0
        k_step = 0  # sample index while marching
        lo_t = 0.0
        hi_t = 0.0
        bisecting = False
        n_bisect = 0
        result = np.inf if mode == 1 else 1.0
        here = -1  # the cell whose candidates are in rows
        n_rows = 0
        t = 0.0
        while True:
            x0 = o[0] + t * d[0]
            x1 = o[1] + t * d[1]
            x2 = o[2] + t * d[2]
            c = _cell_of(x0, x1, x2, origin, cell, dims)
            if c < 0:
                p = 0.5
            else:
                if c != here:
                    n_rows = _ray_rows(
                        o, d, c, origin, cell, dims, starts, items, params, reach2, rows
                    )
                    here = c
                p = _p_rows(x0, x1, x2, t, rows, n_rows, reach2, prior)
            if mode == 1:
                if bisecting:
                    if p > above:
                        hi_t = t
                    else:
                        lo_t = t
                    n_bisect += 1
                    if n_bisect >= 10:
                        result = hi_t
                        break
                    t = 0.5 * (lo_t + hi_t)
                elif p > above:
                    if k_step == 0:
                        result = 0.0
                        break
                    bisecting = True
                    hi_t = t
                    lo_t = (k_step - 1) * step
                    t = 0.5 * (lo_t + hi_t)
                else:
                    if k_step >= n_steps:
                        break
                    k_step += 1
                    t = min(k_step * step, length)
            else:
                if (mode == 2 and not p < below) or (mode == 3 and p > above):
                    result = 0.0
                    break
                if k_step >= n_steps:
                    break
                k_step += 1
                t = min(k_step * step, length)
        out[r] = result
