"""Voxel-grid counts behind the reconstruction accuracy R (3-D only).

Cells are aligned at integer multiples of the grid size ``g``: a point ``p``
lies in cell ``floor(p / g)``, whose centre is ``(index + 0.5) g``. A
component's region is its 3-sigma ellipsoid, ``(x - mu)^T Sigma^-1 (x - mu) <= 9``.

The number of cells whose centre lies in the union of the ellipsoids is found
column by column: for each column of cells along one axis, each ellipsoid
meets the column in one interval (a quadratic in that coordinate), and the
intervals of all components are merged. The work is proportional to the
ellipsoids' projected area in cells, not to their volume, and no set of cells
is ever materialised.
"""

import numpy as np
from numba import njit

SIGMA2 = 9.0  # squared 3-sigma bound
MAX_COLUMNS = 4_000_000  # beyond this the count is estimated from volumes


@njit(cache=True)
def _inv_sym2(a, b, c):
    """Inverse of [[a, b], [b, c]] as (ia, ib, ic)."""
    det = a * c - b * b
    return c / det, -b / det, a / det


@njit(cache=True)
def _column_axis(covs):
    """Axis whose columns are fewest: the smallest summed projected area."""
    best = 0
    best_area = np.inf
    for a in range(3):
        p = (a + 1) % 3
        q = (a + 2) % 3
        area = 0.0
        for k in range(covs.shape[0]):
            det = covs[k, p, p] * covs[k, q, q] - covs[k, p, q] ** 2
            area += np.sqrt(max(det, 0.0))
        if area < best_area:
            best_area = area
            best = a
    return best


@njit(cache=True)
def _estimated_columns(covs, g, a):
    p = (a + 1) % 3
    q = (a + 2) % 3
    total = 0.0
    for k in range(covs.shape[0]):
        total += (6.0 * np.sqrt(covs[k, p, p]) / g + 1.0) * (
            6.0 * np.sqrt(covs[k, q, q]) / g + 1.0
        )
    return total


@njit(cache=True)
def _volume_estimate(covs, g):
    total = 0.0
    for k in range(covs.shape[0]):
        det = np.linalg.det(covs[k])
        total += 4.0 / 3.0 * np.pi * SIGMA2**1.5 * np.sqrt(max(det, 0.0)) / g**3
    return total


@njit(cache=True)
def union_cell_count(means, covs, g):
    """Number of cells whose centre lies in the union of the 3-sigma ellipsoids.

    Returns ``(count, exact)``. When the ellipsoids span more than
    ``MAX_COLUMNS`` columns of cells (a grid far finer than the data), the
    count is estimated as the summed ellipsoid volumes over the cell volume,
    and ``exact`` is False.
    """
    K = means.shape[0]
    a = _column_axis(covs)
    if _estimated_columns(covs, g, a) > MAX_COLUMNS:
        return _volume_estimate(covs, g), False
    p = (a + 1) % 3
    q = (a + 2) % 3
    cap = int(_estimated_columns(covs, g, a)) + 8 * K
    col_p = np.empty(cap, dtype=np.int64)
    col_q = np.empty(cap, dtype=np.int64)
    lo = np.empty(cap, dtype=np.int64)
    hi = np.empty(cap, dtype=np.int64)
    m = 0
    for k in range(K):
        S = covs[k]
        P = np.linalg.inv(S)
        # projection on (p, q): an ellipse with the marginal covariance
        ipp, ipq, iqq = _inv_sym2(S[p, p], S[p, q], S[q, q])
        rp = 3.0 * np.sqrt(S[p, p])
        mp, mq, ma = means[k, p], means[k, q], means[k, a]
        i0 = int(np.ceil((mp - rp) / g - 0.5))
        i1 = int(np.floor((mp + rp) / g - 0.5))
        for ip in range(i0, i1 + 1):
            dp = (ip + 0.5) * g - mp
            # q-range of the ellipse at this p: iqq dq^2 + 2 ipq dp dq + ipp dp^2 <= 9
            disc = (ipq * dp) ** 2 - iqq * (ipp * dp * dp - SIGMA2)
            if disc < 0.0:
                continue
            root = np.sqrt(disc)
            q_lo = (-ipq * dp - root) / iqq + mq
            q_hi = (-ipq * dp + root) / iqq + mq
            j0 = int(np.ceil(q_lo / g - 0.5))
            j1 = int(np.floor(q_hi / g - 0.5))
            for iq in range(j0, j1 + 1):
                dq = (iq + 0.5) * g - mq
                # a-interval: P_aa da^2 + 2 da (P_ap dp + P_aq dq) + rest <= 9
                b = P[a, p] * dp + P[a, q] * dq
                c = P[p, p] * dp * dp + 2.0 * P[p, q] * dp * dq + P[q, q] * dq * dq
                disc3 = b * b - P[a, a] * (c - SIGMA2)
                if disc3 < 0.0:
                    continue
                r3 = np.sqrt(disc3)
                a_lo = (-b - r3) / P[a, a] + ma
                a_hi = (-b + r3) / P[a, a] + ma
                l0 = int(np.ceil(a_lo / g - 0.5))
                l1 = int(np.floor(a_hi / g - 0.5))
                if l1 < l0:
                    continue
                if m == cap:  # grow (rare: the estimate is a bound up to rounding)
                    cap *= 2
                    col_p = _grow(col_p, cap)
                    col_q = _grow(col_q, cap)
                    lo = _grow(lo, cap)
                    hi = _grow(hi, cap)
                col_p[m] = ip
                col_q[m] = iq
                lo[m] = l0
                hi[m] = l1
                m += 1
    if K == 1:
        total = 0
        for i in range(m):
            total += hi[i] - lo[i] + 1
        return float(total), True
    return float(_merged_interval_count(col_p[:m], col_q[:m], lo[:m], hi[:m])), True


@njit(cache=True)
def _grow(arr, cap):
    out = np.empty(cap, dtype=arr.dtype)
    out[: arr.shape[0]] = arr
    return out


@njit(cache=True)
def _merged_interval_count(col_p, col_q, lo, hi):
    """Integer points covered by the union of intervals, column by column."""
    m = col_p.shape[0]
    if m == 0:
        return 0
    pmin = col_p.min()
    qmin = col_q.min()
    span_q = col_q.max() - qmin + 1
    lmin = lo.min()
    span_l = hi.max() - lmin + 1
    key = (col_p - pmin) * span_q + (col_q - qmin)
    # one sort by (column, start) when the packed key fits, else two passes
    if (key.max() + 1) < (2**62) // span_l:
        order = np.argsort(key * span_l + (lo - lmin))
    else:
        order = np.argsort(lo, kind="mergesort")
        order = order[np.argsort(key[order], kind="mergesort")]
    total = 0
    cur_key = -1
    cur_hi = 0
    for t in range(m):
        i = order[t]
        if key[i] != cur_key:
            cur_key = key[i]
            total += hi[i] - lo[i] + 1
            cur_hi = hi[i]
        elif lo[i] > cur_hi:
            total += hi[i] - lo[i] + 1
            cur_hi = hi[i]
        elif hi[i] > cur_hi:
            total += hi[i] - cur_hi
            cur_hi = hi[i]
    return total


@njit(cache=True)
def point_cell_counts(cell_ids, covered, centres, means, prec_chol):
    """Counts over the distinct cells holding the given points.

    ``cell_ids`` (n,) index rows of ``centres`` (the cells' centre points);
    ``covered`` (n,) tells whether each point lies in some ellipsoid.
    Returns ``(n_cells, n_overlap, n_cells_with_centre_in_union)``.
    """
    n = cell_ids.shape[0]
    order = np.argsort(cell_ids)
    K, d = means.shape
    n_cells = 0
    n_overlap = 0
    n_centre_in = 0
    diff = np.empty(d)
    t = 0
    while t < n:
        cid = cell_ids[order[t]]
        any_cov = False
        while t < n and cell_ids[order[t]] == cid:
            any_cov = any_cov or covered[order[t]]
            t += 1
        n_cells += 1
        if any_cov:
            n_overlap += 1
        for k in range(K):
            for j in range(d):
                diff[j] = centres[cid, j] - means[k, j]
            q = 0.0
            for j in range(d):
                y = 0.0
                for a in range(j + 1):
                    y += diff[a] * prec_chol[k, a, j]
                q += y * y
            if q <= SIGMA2:
                n_centre_in += 1
                break
    return n_cells, n_overlap, n_centre_in
