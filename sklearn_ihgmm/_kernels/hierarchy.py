"""The whole split loop in one kernel, for the built-in criteria (E, AIC, BIC).

It makes exactly the decisions of the Python loop in ``_hierarchy.py`` (same
node order, same arithmetic), without a Python call per node. Points are kept
in a permutation array: a node is a contiguous range of it, and a kept split
partitions its range stably, child 0 first.
"""

import numpy as np
from numba import njit

from .gaussian import n_parameters
from .grid import SIGMA2, ellipsoid_cell_count, pair_intersection_count, point_cell_counts
from .kmeans import init_kmeanspp, init_pca
from .node import candidate_statistics, split_labels

CRIT_E, CRIT_AIC, CRIT_BIC = 0, 1, 2


@njit(cache=True)
def sequential_sum(a):
    """Plain left-to-right sum: both loops use it, so totals agree to the bit."""
    s = 0.0
    for v in a:
        s += v
    return s


@njit(cache=True)
def reconstruction_from_counts(n_cells, n_overlap, n_centre_in, union):
    a = float(n_overlap)
    a_point = float(n_cells - n_overlap)
    a_model = max(union - n_centre_in, 0.0)
    return 2.0 * a / (2.0 * a + a_model + a_point)


@njit(cache=True)
def _uses_voxels(code, d, lambdas):
    return code == CRIT_E and d == 3 and lambdas[2] != 0.0


@njit(cache=True)
def _score(code, lambdas, n, d, k, log_lik, maha, means, prec, union, cell_ids, centres,
           scratch, stamp):
    """The criterion of one candidate; ``union`` is its cell count (E in 3-D only)."""
    if code == CRIT_AIC:
        return 2.0 * log_lik - 2.0 * n_parameters(k, d)
    if code == CRIT_BIC:
        return 2.0 * log_lik - n_parameters(k, d) * np.log(n)
    e = lambdas[0] * (log_lik / n) - lambdas[1] * k / n
    if _uses_voxels(code, d, lambdas):
        covered = np.empty(n, dtype=np.bool_)
        for i in range(n):
            m = maha[i, 0]
            for j in range(1, k):
                m = min(m, maha[i, j])
            covered[i] = m <= SIGMA2
        n_cells, n_overlap, n_centre_in = point_cell_counts(cell_ids, covered, centres,
                                                            means, prec, scratch, stamp)
        e += lambdas[2] * reconstruction_from_counts(n_cells, n_overlap, n_centre_in, union)
    return e


@njit(cache=True)
def _put_gaussian(means, covs, precs, i, src_means, src_covs, src_precs, j):
    """Copy Gaussian ``j`` of the source arrays to slot ``i``, element by element."""
    d = means.shape[1]
    for a in range(d):
        means[i, a] = src_means[j, a]
        for b in range(d):
            covs[i, a, b] = src_covs[j, a, b]
            precs[i, a, b] = src_precs[j, a, b]


@njit(cache=True, nogil=True)  # threads can run frames side by side
def fit_hierarchy(X, segment_labels, n_segments, code, lambdas, split_threshold,
                  min_samples_leaf, reg_covar, max_iter, tol, use_pca, uniforms,
                  cell_ids, centres, grid_size):
    """Leaves of the hierarchy over every segment.

    Returns ``(perm, leaf_start, leaf_stop, leaf_depth, leaf_segment, means,
    covs, prec, counters)`` with leaf ``i`` holding ``perm[start:stop]`` and
    ``counters = [n_iter, n_tried, n_kept, n_em_runs, n_unconverged]``.
    """
    n, d = X.shape
    # roots: a stable counting sort of the points by segment
    seg_count = np.zeros(n_segments + 1, dtype=np.int64)
    for i in range(n):
        seg_count[segment_labels[i] + 1] += 1
    for s in range(n_segments):
        seg_count[s + 1] += seg_count[s]
    perm = np.empty(n, dtype=np.int64)
    fill = seg_count[:-1].copy()
    for i in range(n):
        s = segment_labels[i]
        perm[fill[s]] = i
        fill[s] += 1

    cap = n + n_segments + 1
    st_start = np.empty(cap, dtype=np.int64)
    st_stop = np.empty(cap, dtype=np.int64)
    st_depth = np.empty(cap, dtype=np.int64)
    st_seg = np.empty(cap, dtype=np.int64)
    st_has = np.zeros(cap, dtype=np.bool_)
    st_mean = np.empty((cap, d))
    st_cov = np.empty((cap, d, d))
    st_prec = np.empty((cap, d, d))
    st_cells = np.empty(cap)  # cells in the node's own ellipsoid (E in 3-D), or -1
    # one-Gaussian fit of each point's current node, by position in perm
    pos_logp = np.empty(n)
    pos_maha = np.empty(n)

    sp = 0
    for s in range(n_segments - 1, -1, -1):
        st_start[sp] = seg_count[s]
        st_stop[sp] = seg_count[s + 1]
        st_depth[sp] = 0
        st_seg[sp] = s
        st_has[sp] = False
        sp += 1

    leaf_start = np.empty(n, dtype=np.int64)
    leaf_stop = np.empty(n, dtype=np.int64)
    leaf_depth = np.empty(n, dtype=np.int64)
    leaf_seg = np.empty(n, dtype=np.int64)
    leaf_mean = np.empty((n, d))
    leaf_cov = np.empty((n, d, d))
    leaf_prec = np.empty((n, d, d))
    n_leaves = 0
    counters = np.zeros(5, dtype=np.int64)
    n_uniform = 0
    tmp = np.empty(n, dtype=np.int64)
    scratch = np.full((2, centres.shape[0]), -1, dtype=np.int64)  # cell marks, by stamp
    # counts as np.int64, not literals: numba compiles a callee once per literal argument
    zero, one, two = np.int64(0), np.int64(1), np.int64(2)

    while sp > 0:
        sp -= 1
        start, stop, depth, seg = st_start[sp], st_stop[sp], st_depth[sp], st_seg[sp]
        m = stop - start
        Xn = np.empty((m, d))
        for t in range(m):
            i = perm[start + t]
            for j in range(d):  # element by element: a row view per point costs more
                Xn[t, j] = X[i, j]
        if not st_has[sp]:
            zeros = np.zeros(m, dtype=np.int64)
            _, mu1, cov1, prec1, lg1, mh1, _ = candidate_statistics(Xn, zeros, one, reg_covar)
            _put_gaussian(st_mean, st_cov, st_prec, sp, mu1, cov1, prec1, zero)
            st_cells[sp] = -1.0
            for t in range(m):  # loops, not slice assignments: numba compiles a shape
                pos_logp[start + t] = lg1[t, 0]  # check (and its string formatting) for those
                pos_maha[start + t] = mh1[t, 0]
        split = False
        if m >= 2 * min_samples_leaf:
            if use_pca:
                init = init_pca(Xn)
            else:
                init = init_kmeanspp(Xn, uniforms[n_uniform], uniforms[n_uniform + 1])
                n_uniform += 2
            labels, km_iter, km_conv, em_iter, em_conv = split_labels(
                Xn, init, m <= split_threshold, reg_covar, max_iter, tol)
            counters[0] += km_iter + em_iter
            counters[3] += em_iter > 0
            counters[4] += (not km_conv) + (not em_conv)
            counts, means, covs, prec, log_gauss, maha, log_lik = candidate_statistics(
                Xn, labels, two, reg_covar)
            if min(counts[0], counts[1]) >= min_samples_leaf:
                counters[1] += 1
                node_cells = cell_ids[perm[start:stop]]
                union_whole = union_both = 0.0
                child_cells = (-1.0, -1.0)
                if _uses_voxels(code, d, lambdas):
                    if st_cells[sp] < 0.0:
                        st_cells[sp] = ellipsoid_cell_count(st_mean[sp], st_cov[sp],
                                                            grid_size)[0]
                    union_whole = st_cells[sp]
                    cells0, ok0 = ellipsoid_cell_count(means[0], covs[0], grid_size)
                    cells1, ok1 = ellipsoid_cell_count(means[1], covs[1], grid_size)
                    child_cells = (cells0, cells1)
                    union_both = cells0 + cells1
                    if ok0 and ok1:
                        union_both -= pair_intersection_count(means, covs, grid_size)
                whole = _score(code, lambdas, m, d, one,
                               sequential_sum(pos_logp[start:stop]),
                               pos_maha[start:stop].reshape(m, 1),
                               st_mean[sp:sp + 1], st_prec[sp:sp + 1], union_whole,
                               node_cells, centres, scratch, 2 * counters[1])
                both = _score(code, lambdas, m, d, two, log_lik, maha, means, prec, union_both,
                              node_cells, centres, scratch, 2 * counters[1] + 1)
                split = both > whole
        if not split:
            leaf_start[n_leaves] = start
            leaf_stop[n_leaves] = stop
            leaf_depth[n_leaves] = depth
            leaf_seg[n_leaves] = seg
            _put_gaussian(leaf_mean, leaf_cov, leaf_prec, n_leaves, st_mean, st_cov, st_prec, sp)
            n_leaves += 1
            continue
        counters[2] += 1
        # stable partition of the node's range: child 0 first, then child 1
        mid = start + counts[0]
        a, b = start, mid
        for t in range(m):
            if labels[t] == 0:
                tmp[a] = perm[start + t]
                pos_logp[a], pos_maha[a] = log_gauss[t, 0], maha[t, 0]
                a += 1
            else:
                tmp[b] = perm[start + t]
                pos_logp[b], pos_maha[b] = log_gauss[t, 1], maha[t, 1]
                b += 1
        for t in range(start, stop):
            perm[t] = tmp[t]
        # push child 1 below child 0, so child 0 is processed first
        for k, lo, hi in ((1, mid, stop), (0, start, mid)):
            st_start[sp] = lo
            st_stop[sp] = hi
            st_depth[sp] = depth + 1
            st_seg[sp] = seg
            st_has[sp] = True
            _put_gaussian(st_mean, st_cov, st_prec, sp, means, covs, prec, k)
            st_cells[sp] = child_cells[k] if _uses_voxels(code, d, lambdas) else -1.0
            sp += 1
    return (perm, leaf_start[:n_leaves], leaf_stop[:n_leaves], leaf_depth[:n_leaves],
            leaf_seg[:n_leaves], leaf_mean[:n_leaves], leaf_cov[:n_leaves],
            leaf_prec[:n_leaves], counters)
