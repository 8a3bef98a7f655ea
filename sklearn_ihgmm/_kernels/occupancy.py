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
A component's parameters are one row of ``params`` (one or two cache lines): mean
(3), ``A_k`` (6), ``c_k``, ``o_k``.

:func:`march` evaluates it along segments ``origin + t direction``, ``t`` in
``[0, length]`` every ``step`` (and at ``length``): at points (mode 0, lengths 0), the
first ``t`` where ``p > above``, refined by bisection to ``step / 1024`` (mode 1,
raycast; ``inf`` if none), or whether every sample is free, ``p < below`` (mode 2), or
not occupied, ``p <= above`` (mode 3).
"""

import numpy as np

from ._jit import njit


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


@njit(fastmath=False)
def march(
    origins, directions, lengths, step, mode, below, above,
    origin, cell, dims, starts, items, params, reach2, prior, out,
):  # fmt: skip
    """See the module docstring; ``out`` (n,): p, the distance, or 1.0 / 0.0 (free or not)."""
    n = origins.shape[0]
    for r in range(n):
        length = lengths[r]
        n_steps = int(np.ceil(length / step)) if step > 0.0 and length > 0.0 else 0
        k_step = 0  # sample index while marching
        lo_t = 0.0
        hi_t = 0.0
        bisecting = False
        n_bisect = 0
        result = np.inf if mode == 1 else 1.0
        t = 0.0
        while True:
            x0 = origins[r, 0] + t * directions[r, 0]
            x1 = origins[r, 1] + t * directions[r, 1]
            x2 = origins[r, 2] + t * directions[r, 2]
            num = 0.5 * prior
            den = prior
            g0 = int(np.floor((x0 - origin[0]) / cell))
            g1 = int(np.floor((x1 - origin[1]) / cell))
            g2 = int(np.floor((x2 - origin[2]) / cell))
            if 0 <= g0 < dims[0] and 0 <= g1 < dims[1] and 0 <= g2 < dims[2]:
                c = (g0 * dims[1] + g1) * dims[2] + g2
                for q in range(starts[c], starts[c + 1]):
                    k = items[q]
                    e0 = x0 - params[k, 0]
                    e1 = x1 - params[k, 1]
                    e2 = x2 - params[k, 2]
                    y0 = params[k, 3] * e0
                    y1 = params[k, 4] * e0 + params[k, 5] * e1
                    y2 = params[k, 6] * e0 + params[k, 7] * e1 + params[k, 8] * e2
                    m = y0 * y0 + y1 * y1 + y2 * y2
                    if m <= reach2:
                        w = params[k, 9] * np.exp(-0.5 * m)
                        den += w
                        num += w * params[k, 10]
            p = num / den if den > 0.0 else 0.5
            if mode == 0:
                result = p
                break
            elif mode == 1:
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
