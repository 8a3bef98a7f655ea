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

from ._jit import njit
from .sort import argsort_stable, int_range

SIGMA2 = 9.0  # squared 3-sigma bound
# plain constants (see _jit: np.iinfo in a kernel compiles numba helpers)
INT64_MAX = int(np.iinfo(np.int64).max)
INT64_MIN = int(np.iinfo(np.int64).min)
MAX_COLUMNS = 4_000_000  # beyond this the count is estimated from volumes


@njit
def _inv_sym2(a, b, c):
    """Inverse of [[a, b], [b, c]] as (ia, ib, ic)."""
    det = a * c - b * b
    return c / det, -b / det, a / det


@njit
def _det3(S):
    """Determinant of a symmetric 3x3 matrix, by the cofactors :func:`_inv3` uses."""
    a, b, c = S[0, 0], S[0, 1], S[0, 2]
    d, e, f = S[1, 1], S[1, 2], S[2, 2]
    return a * (d * f - e * e) + b * (c * e - b * f) + c * (b * e - c * d)


@njit
def _inv3(S):
    """Inverse of a symmetric 3x3 matrix by cofactors (no LAPACK call per node)."""
    a, b, c = S[0, 0], S[0, 1], S[0, 2]
    d, e, f = S[1, 1], S[1, 2], S[2, 2]
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    det = a * A + b * B + c * C
    P = np.empty((3, 3))
    P[0, 0] = A / det
    P[0, 1] = P[1, 0] = B / det
    P[0, 2] = P[2, 0] = C / det
    P[1, 1] = (a * f - c * c) / det
    P[1, 2] = P[2, 1] = (b * c - a * e) / det
    P[2, 2] = (a * d - b * b) / det
    return P


@njit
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


@njit
def _estimated_columns(covs, g, a):
    p = (a + 1) % 3
    q = (a + 2) % 3
    total = 0.0
    for k in range(covs.shape[0]):
        total += (6.0 * np.sqrt(covs[k, p, p]) / g + 1.0) * (6.0 * np.sqrt(covs[k, q, q]) / g + 1.0)
    return total


@njit
def _volume_estimate(covs, g):
    total = 0.0
    for k in range(covs.shape[0]):
        det = _det3(covs[k])  # not np.linalg.det: LAPACK's compiles for a second
        # (det^(1/6) / g)^3 rather than sqrt(det) / g^3: g^3 underflows for tiny g
        total += 4.0 / 3.0 * np.pi * SIGMA2**1.5 * (np.cbrt(np.sqrt(max(det, 0.0))) / g) ** 3
    return total


@njit
def _axes(a):
    return (a + 1) % 3, (a + 2) % 3


@njit
def _p_range(mean, cov, g, p):
    """Cell indices along ``p`` whose centres the ellipsoid's shadow can reach."""
    r = 3.0 * np.sqrt(cov[p, p])
    return int(np.ceil((mean[p] - r) / g - 0.5)), int(np.floor((mean[p] + r) / g - 0.5))


@njit
def _q_range(mp, mq, cpp, cpq, cqq, g, ip):
    """Cell indices along ``q`` inside the ellipsoid's shadow at column row ``ip``.

    ``mp, mq`` and ``cpp, cpq, cqq`` are the mean and covariance entries on the
    axes ``p, q``: scalars, as it runs once per row of columns (refcounts: see
    ``_kernels``).
    """
    if not cpp * cqq - cpq**2 > 0.0:  # flat to rounding: no centre
        return 0, -1
    ipp, ipq, iqq = _inv_sym2(cpp, cpq, cqq)
    dp = (ip + 0.5) * g - mp
    disc = (ipq * dp) ** 2 - iqq * (ipp * dp * dp - SIGMA2)
    if disc < 0.0:
        return 0, -1
    root = np.sqrt(disc)
    q_lo = (-ipq * dp - root) / iqq + mq
    q_hi = (-ipq * dp + root) / iqq + mq
    return int(np.ceil(q_lo / g - 0.5)), int(np.floor(q_hi / g - 0.5))


@njit
def _a_range(mean, P, g, a, p, q, ip, iq):
    """Cell indices along ``a`` whose centres lie in the ellipsoid, in column (ip, iq)."""
    dp = (ip + 0.5) * g - mean[p]
    dq = (iq + 0.5) * g - mean[q]
    b = P[a, p] * dp + P[a, q] * dq
    c = P[p, p] * dp * dp + 2.0 * P[p, q] * dp * dq + P[q, q] * dq * dq
    disc = b * b - P[a, a] * (c - SIGMA2)
    if disc < 0.0:
        return 0, -1
    r = np.sqrt(disc)
    a_lo = (-b - r) / P[a, a] + mean[a]
    a_hi = (-b + r) / P[a, a] + mean[a]
    return int(np.ceil(a_lo / g - 0.5)), int(np.floor(a_hi / g - 0.5))


@njit
def _ellipsoid_count(mean, cov, P, g, a):
    """Cells whose centre lies in one ellipsoid, counted column by column."""
    p, q = _axes(a)
    total = 0
    i0, i1 = _p_range(mean, cov, g, p)
    for ip in range(i0, i1 + 1):
        j0, j1 = _q_range(mean[p], mean[q], cov[p, p], cov[p, q], cov[q, q], g, ip)
        for iq in range(j0, j1 + 1):
            l0, l1 = _a_range(mean, P, g, a, p, q, ip, iq)
            if l1 >= l0:
                total += l1 - l0 + 1
    return total


@njit
def _intersection_count(m0, c0, P0, m1, P1, g, a):
    """Cells whose centre lies in both ellipsoids: ellipsoid 0's columns, clipped by 1."""
    p, q = _axes(a)
    total = 0
    i0, i1 = _p_range(m0, c0, g, p)
    for ip in range(i0, i1 + 1):
        j0, j1 = _q_range(m0[p], m0[q], c0[p, p], c0[p, q], c0[q, q], g, ip)
        for iq in range(j0, j1 + 1):
            l0, l1 = _a_range(m0, P0, g, a, p, q, ip, iq)
            if l1 < l0:
                continue
            k0, k1 = _a_range(m1, P1, g, a, p, q, ip, iq)
            lo, hi = max(l0, k0), min(l1, k1)
            if hi >= lo:
                total += hi - lo + 1
    return total


@njit
def ellipsoid_cell_count(mean, cov, g):
    """``(count, exact)``: cells whose centre lies in one 3-sigma ellipsoid.

    A pure function of the one Gaussian (its own column axis), so that a
    node's count computed inside its parent's split equals the one computed
    for the node itself, and the hierarchy can reuse it.
    """
    covs = cov.reshape(1, 3, 3)
    a = _column_axis(covs)
    if _estimated_columns(covs, g, a) > MAX_COLUMNS:
        return _volume_estimate(covs, g), False
    if not _det3(cov) > 0.0:  # singular to rounding (e.g. reg_covar 1e-300): no volume
        return 0.0, True
    return float(_ellipsoid_count(mean, cov, _inv3(cov), g, a)), True


@njit
def pair_intersection_count(means, covs, g):
    """Cells whose centre lies in both of two 3-sigma ellipsoids (exact)."""
    a = _column_axis(covs)
    # sweep the columns of the ellipsoid with the smaller shadow, clip by the other
    p, q = _axes(a)
    area0 = covs[0, p, p] * covs[0, q, q] - covs[0, p, q] ** 2
    area1 = covs[1, p, p] * covs[1, q, q] - covs[1, p, q] ** 2
    i, j = (0, 1) if area0 <= area1 else (1, 0)
    if not (_det3(covs[0]) > 0.0 and _det3(covs[1]) > 0.0):
        return 0.0
    return float(
        _intersection_count(means[i], covs[i], _inv3(covs[i]), means[j], _inv3(covs[j]), g, a)
    )


@njit
def union_cell_count(means, covs, g):
    """Number of cells whose centre lies in the union of the 3-sigma ellipsoids.

    Returns ``(count, exact)``. One or two ellipsoids (every node of the
    hierarchy) are counted without storing anything, as
    ``|E0| + |E1| - |E0 and E1|``; more are merged column by column. When an
    ellipsoid spans more than ``MAX_COLUMNS`` columns of cells (a grid far
    finer than the data), its count is estimated as its volume over the cell
    volume (overlaps then ignored), and ``exact`` is False.
    """
    K = means.shape[0]
    if K <= 2:
        total = 0.0
        exact = True
        for k in range(K):
            count, ok = ellipsoid_cell_count(means[k], covs[k], g)
            total += count
            exact = exact and ok
        if K == 2 and exact:
            total -= pair_intersection_count(means, covs, g)
        return total, exact
    a = _column_axis(covs)
    if _estimated_columns(covs, g, a) > MAX_COLUMNS:
        return _volume_estimate(covs, g), False
    p, q = _axes(a)
    cap = int(_estimated_columns(covs, g, a)) + 8 * K
    col_p = np.empty(cap, dtype=np.int64)
    col_q = np.empty(cap, dtype=np.int64)
    lo = np.empty(cap, dtype=np.int64)
    hi = np.empty(cap, dtype=np.int64)
    m = 0
    for k in range(K):
        if not _det3(covs[k]) > 0.0:
            continue
        P = _inv3(covs[k])
        i0, i1 = _p_range(means[k], covs[k], g, p)
        for ip in range(i0, i1 + 1):
            j0, j1 = _q_range(
                means[k, p], means[k, q], covs[k, p, p], covs[k, p, q], covs[k, q, q], g, ip
            )
            for iq in range(j0, j1 + 1):
                l0, l1 = _a_range(means[k], P, g, a, p, q, ip, iq)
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
    return float(_merged_interval_count(col_p[:m], col_q[:m], lo[:m], hi[:m])), True


@njit
def _grow(arr, cap):
    out = np.empty(cap, dtype=arr.dtype)
    for i in range(arr.shape[0]):  # a slice assignment would compile numba's shape-error
        out[i] = arr[i]  # formatting: 38 more kernels, a tenth of the metrics' compile time
    return out


@njit
def _merged_interval_count(col_p, col_q, lo, hi):
    """Integer points covered by the union of intervals, column by column."""
    m = col_p.shape[0]
    if m == 0:
        return 0
    pmin = int_range(col_p)[0]
    qmin, qmax = int_range(col_q)
    span_q = qmax - qmin + 1
    lmin = int_range(lo)[0]
    span_l = int_range(hi)[1] - lmin + 1
    key = (col_p - pmin) * span_q + (col_q - qmin)
    # one sort by (column, start) when the packed key fits, else two passes
    if (int_range(key)[1] + 1) < (2**62) // span_l:
        order = argsort_stable(key * span_l + (lo - lmin))
    else:
        order = argsort_stable(lo)
        order = order[argsort_stable(key[order])]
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


@njit
def point_cell_counts(cell_ids, covered, centres, means, prec_chol, scratch, stamp):
    """Counts over the distinct cells holding the given points, in O(n).

    ``cell_ids`` (n,) index rows of ``centres`` (the cells' centre points);
    ``covered`` (n,) tells whether each point lies in some ellipsoid.
    ``scratch`` (2, n_cells) int64 persists between calls so that nothing
    of size n_cells is cleared per call: row 0 marks the cells seen, row 1
    the cells with a covered point, each with ``stamp``, which must differ
    from every earlier call's and from the initial fill (e.g. -1).
    Returns ``(n_cells, n_overlap, n_cells_with_centre_in_union)``.
    """
    n = cell_ids.shape[0]
    K = means.shape[0]
    distinct = np.empty(n, dtype=np.int64)
    n_cells = 0
    for i in range(n):
        c = cell_ids[i]
        if scratch[0, c] != stamp:
            scratch[0, c] = stamp
            distinct[n_cells] = c
            n_cells += 1
        if covered[i]:
            scratch[1, c] = stamp
    n_overlap = 0
    n_centre_in = 0
    for t in range(n_cells):
        cid = distinct[t]
        if scratch[1, cid] == stamp:
            n_overlap += 1
        x, y, z = centres[cid, 0], centres[cid, 1], centres[cid, 2]
        for k in range(K):
            # written out, no row views: per cell and component (refcounts: see _kernels)
            u, v, w = x - means[k, 0], y - means[k, 1], z - means[k, 2]
            U = prec_chol
            t0 = u * U[k, 0, 0]
            t1 = u * U[k, 0, 1] + v * U[k, 1, 1]
            t2 = u * U[k, 0, 2] + v * U[k, 1, 2] + w * U[k, 2, 2]
            if t0 * t0 + t1 * t1 + t2 * t2 <= SIGMA2:
                n_centre_in += 1
                break
    return n_cells, n_overlap, n_centre_in


@njit
def cell_ids_packed(X, g):
    """Cell index of each point among the distinct cells, and the cells' centres.

    Returns ``(ids, centres, ok)``; ``ok`` is False when the cells span more
    than 2**21 per axis and cannot be packed into one 64-bit key (the caller
    then falls back to a lexicographic unique).
    """
    n = X.shape[0]
    keys = np.empty((n, 3), dtype=np.int64)
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    lo[:] = INT64_MAX
    hi[:] = INT64_MIN
    for i in range(n):
        for j in range(3):
            q = np.floor(X[i, j] / g)
            if not abs(q) < 2.0**62:  # beyond int64: the caller's float fallback
                return np.empty(0, dtype=np.int64), np.empty((0, 3)), False
            k = int(q)
            keys[i, j] = k
            lo[j] = min(lo[j], k)
            hi[j] = max(hi[j], k)
    for j in range(3):
        if hi[j] - lo[j] >= 1 << 21:
            return np.empty(0, dtype=np.int64), np.empty((0, 3)), False
    packed = np.empty(n, dtype=np.int64)
    for i in range(n):
        packed[i] = (
            ((keys[i, 0] - lo[0]) << 42) | ((keys[i, 1] - lo[1]) << 21) | (keys[i, 2] - lo[2])
        )
    order = argsort_stable(packed)
    ids = np.empty(n, dtype=np.int64)
    centres = np.empty((n, 3))
    m = -1
    prev = -1
    for t in range(n):
        i = order[t]
        if packed[i] != prev:
            m += 1
            prev = packed[i]
            for j in range(3):
                centres[m, j] = (keys[i, j] + 0.5) * g
        ids[i] = m
    return ids, centres[: m + 1], True


@njit
def _inside(P, i, means, prec_chol, k):
    """Whether point ``i`` of ``P`` lies in component ``k``'s 3-sigma ellipsoid: the
    expression of ``log_gaussian_and_mahalanobis`` and :func:`point_cell_counts`."""
    u, v, w = P[i, 0] - means[k, 0], P[i, 1] - means[k, 1], P[i, 2] - means[k, 2]
    U = prec_chol
    t0 = u * U[k, 0, 0]
    t1 = u * U[k, 0, 1] + v * U[k, 1, 1]
    t2 = u * U[k, 0, 2] + v * U[k, 1, 2] + w * U[k, 2, 2]
    return t0 * t0 + t1 * t1 + t2 * t2 <= SIGMA2


@njit
def in_union(P, means, prec_chol):
    """Whether each point of ``P`` (n, 3) lies in some 3-sigma ellipsoid, testing
    every component until one holds it (memory: the answer)."""
    n = P.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = False
        for k in range(means.shape[0]):
            if _inside(P, i, means, prec_chol, k):
                out[i] = True
                break
    return out


@njit
def in_union_of(P, indptr, rows, means, prec_chol):
    """:func:`in_union`, testing for point ``i`` only the components
    ``rows[indptr[i]:indptr[i + 1]]`` (CSR)."""
    n = P.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = False
        for q in range(indptr[i], indptr[i + 1]):
            if _inside(P, i, means, prec_chol, rows[q]):
                out[i] = True
                break
    return out


_BOX_SLACK = 1e-6  # relative widening of an ellipsoid's box: far above its rounding


@njit
def ellipsoid_box_covariances(means, prec_chol):
    """Diagonal covariances whose 3-sigma boxes hold the 3-sigma ellipsoids of the
    factors ``U`` (precision ``U U^T``), each widened by ``_BOX_SLACK``.

    The ellipsoid ``||U^T (x - mu)||^2 <= 9`` reaches ``3 sqrt(C_aa)`` along axis
    ``a``, ``C = (U U^T)^-1 = U^-T U^-1``: ``C_aa`` is the squared norm of column
    ``a`` of ``U^-1``, found from ``U`` itself (not from the covariance it was
    factored from), by back substitution. Its relative error is about the
    condition number of ``U`` times the rounding unit, below ``1e-8`` for any
    factor ``precision_cholesky`` accepts (its pivot floor bounds the condition of
    the covariance near ``1e14``), and a point the Mahalanobis expression puts
    inside lies within ``1e-10`` of the exact ellipsoid: the widened box holds
    every point that :func:`_inside` accepts.
    """
    K = means.shape[0]
    out = np.empty((K, 3, 3))
    inv = np.empty((3, 3))
    for k in range(K):
        U = prec_chol[k]
        for j in range(3):  # inv = U^-1, upper triangular, column by column
            for i in range(3):
                inv[i, j] = 0.0
            inv[j, j] = 1.0 / U[j, j]
            for i in range(j - 1, -1, -1):
                s = 0.0
                for m in range(i + 1, j + 1):
                    s += U[i, m] * inv[m, j]
                inv[i, j] = -s / U[i, i]
        for a in range(3):
            c = 0.0
            for j in range(3):
                c += inv[j, a] * inv[j, a]
            ext = 3.0 * np.sqrt(c) * (1.0 + _BOX_SLACK) + 1e-12 * abs(means[k, a])
            for b in range(3):
                out[k, a, b] = 0.0
            out[k, a, a] = (ext / 3.0) ** 2
    return out
