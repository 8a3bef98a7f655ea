"""The whole split loop in one kernel, for the built-in criteria (E, AIC, BIC).

It makes exactly the decisions of the Python loop in ``_hierarchy.py`` (same
node order, same arithmetic), without a Python call per node. Points are kept
in a permutation array: a node is a contiguous range of it, and a kept split
partitions its range stably, child 0 first.
"""

import numpy as np

from ._jit import njit
from .gaussian import n_parameters
from .grid import SIGMA2, ellipsoid_cell_count, pair_intersection_count, point_cell_counts
from .kmeans import init_kmeanspp, init_pca
from .node import candidate_statistics, split_labels

CRIT_E, CRIT_AIC, CRIT_BIC = 0, 1, 2


@njit
def sequential_sum(a):
    """Plain left-to-right sum: both loops use it, so totals agree to the bit."""
    s = 0.0
    for v in a:
        s += v
    return s


@njit
def reconstruction_from_counts(n_cells, n_overlap, n_centre_in, union):
    a = float(n_overlap)
    a_point = float(n_cells - n_overlap)
    a_model = max(union - n_centre_in, 0.0)
    return 2.0 * a / (2.0 * a + a_model + a_point)


@njit
def _uses_voxels(code, d, lambdas):
    return code == CRIT_E and d == 3 and lambdas[2] != 0.0


@njit
def _score(
    code, lambdas, n, d, k, log_lik, maha, means, prec, union, cell_ids, centres, scratch, stamp
):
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
        n_cells, n_overlap, n_centre_in = point_cell_counts(
            cell_ids, covered, centres, means, prec, scratch, stamp
        )
        e += lambdas[2] * reconstruction_from_counts(n_cells, n_overlap, n_centre_in, union)
    return e


@njit
def _put_gaussian(means, covs, precs, i, src_means, src_covs, src_precs, j):
    """Copy Gaussian ``j`` of the source arrays to slot ``i``, element by element."""
    d = means.shape[1]
    for a in range(d):
        means[i, a] = src_means[j, a]
        for b in range(d):
            covs[i, a, b] = src_covs[j, a, b]
            precs[i, a, b] = src_precs[j, a, b]


@njit(inline="always")
def _roots_by_segment(segment_labels, n_segments):
    """(perm, first): a stable counting sort of the points by segment; segment ``s``
    holds ``perm[first[s]:first[s + 1]]``."""
    n = segment_labels.shape[0]
    first = np.empty(n_segments + 1, dtype=np.int64)
    first[:] = 0
    for i in range(n):
        first[segment_labels[i] + 1] += 1
    for s in range(n_segments):
        first[s + 1] += first[s]
    perm = np.empty(n, dtype=np.int64)
    fill = first[:-1].copy()
    for i in range(n):
        s = segment_labels[i]
        perm[fill[s]] = i
        fill[s] += 1
    return perm, first


@njit(inline="always")
def _gather(X, perm, start, stop):
    """The points ``X[perm[start:stop]]`` of a node, as a new array."""
    m, d = stop - start, X.shape[1]
    Xn = np.empty((m, d))
    for t in range(m):
        i = perm[start + t]
        for j in range(d):  # element by element, no row views (refcounts: see _kernels)
            Xn[t, j] = X[i, j]
    return Xn


@njit(inline="always")
def _partition(perm, start, labels, log_gauss, maha, n_first, tmp, node_logp, node_maha):
    """Reorder ``perm[start:start + m]`` stably, child 0 first, with the points' one-Gaussian
    terms of their new node."""
    m = labels.shape[0]
    a, b = start, start + n_first
    for t in range(m):
        if labels[t] == 0:
            tmp[a] = perm[start + t]
            node_logp[a], node_maha[a] = log_gauss[t, 0], maha[t, 0]
            a += 1
        else:
            tmp[b] = perm[start + t]
            node_logp[b], node_maha[b] = log_gauss[t, 1], maha[t, 1]
            b += 1
    for t in range(start, start + m):  # a loop, not a slice assignment: no shape check
        perm[t] = tmp[t]


@njit(inline="always")
def _cells_of_children(means, covs, grid_size):
    """(cells in the union of the two children's ellipsoids, (cells of each)) for R."""
    cells0, ok0 = ellipsoid_cell_count(means[0], covs[0], grid_size)
    cells1, ok1 = ellipsoid_cell_count(means[1], covs[1], grid_size)
    union = cells0 + cells1
    if ok0 and ok1:
        union -= pair_intersection_count(means, covs, grid_size)
    return union, (cells0, cells1)


# the counters fit_hierarchy returns, by position
N_ITER, N_SPLITS_TRIED, N_SPLITS_KEPT, N_EM_RUNS, N_UNCONVERGED = 0, 1, 2, 3, 4
COUNTER_NAMES = ("n_iter", "n_splits_tried", "n_splits_kept", "n_em_runs", "n_unconverged")


@njit
def fit_hierarchy(
    X,
    segment_labels,
    n_segments,
    code,
    lambdas,
    split_threshold,
    min_samples_leaf,
    reg_covar,
    max_iter,
    tol,
    use_pca,
    uniforms,
    cell_ids,
    centres,
    grid_size,
    general,
):
    """Leaves of the hierarchy over every segment.

    ``general`` is None for 3-D points, so that only the 3-D code of the splits
    and moments is compiled for depth maps, and True for any other dimension.

    Returns ``(perm, leaf_start, leaf_stop, leaf_depth, leaf_segment, means,
    covs, prec, counters)`` with leaf ``i`` holding ``perm[start:stop]`` and
    ``counters`` indexed by ``N_ITER``, ``N_SPLITS_TRIED``, ``N_SPLITS_KEPT``,
    ``N_EM_RUNS``, ``N_UNCONVERGED`` (names in ``COUNTER_NAMES``).

    Nodes wait on a stack of parallel arrays ``stack_*`` (``n_stacked`` of them);
    a node that comes from a split carries its one-Gaussian fit from the
    parent's candidate (``stack_has_fit``), a root gets it computed.
    """
    n, d = X.shape
    perm, segment_first = _roots_by_segment(segment_labels, n_segments)

    cap = n + n_segments + 1
    stack_start = np.empty(cap, dtype=np.int64)
    stack_stop = np.empty(cap, dtype=np.int64)
    stack_depth = np.empty(cap, dtype=np.int64)
    stack_segment = np.empty(cap, dtype=np.int64)
    stack_has_fit = np.empty(cap, dtype=np.bool_)
    stack_has_fit[:] = False
    stack_mean = np.empty((cap, d))
    stack_cov = np.empty((cap, d, d))
    stack_prec = np.empty((cap, d, d))
    stack_cells = np.empty(cap)  # cells in the node's own ellipsoid (E in 3-D), or -1
    # one-Gaussian fit of each point's current node, by position in perm
    node_logp = np.empty(n)
    node_maha = np.empty(n)

    n_stacked = np.int64(0)  # not literal 0s: numba would compile _put_gaussian for them
    for s in range(n_segments - 1, -1, -1):
        stack_start[n_stacked] = segment_first[s]
        stack_stop[n_stacked] = segment_first[s + 1]
        stack_depth[n_stacked] = 0
        stack_segment[n_stacked] = s
        stack_has_fit[n_stacked] = False
        n_stacked += 1

    leaf_start = np.empty(n, dtype=np.int64)
    leaf_stop = np.empty(n, dtype=np.int64)
    leaf_depth = np.empty(n, dtype=np.int64)
    leaf_seg = np.empty(n, dtype=np.int64)
    leaf_mean = np.empty((n, d))
    leaf_cov = np.empty((n, d, d))
    leaf_prec = np.empty((n, d, d))
    n_leaves = np.int64(0)
    counters = np.empty(5, dtype=np.int64)
    counters[:] = 0
    n_uniform = 0
    tmp = np.empty(n, dtype=np.int64)
    scratch = np.empty((2, centres.shape[0]), dtype=np.int64)  # cell marks, by stamp
    scratch[:] = -1
    # counts as np.int64, not literals: numba compiles a callee once per literal argument
    zero, one, two = np.int64(0), np.int64(1), np.int64(2)

    while n_stacked > 0:
        n_stacked -= 1
        top = n_stacked
        start, stop = stack_start[top], stack_stop[top]
        depth, seg = stack_depth[top], stack_segment[top]
        m = stop - start
        Xn = _gather(X, perm, start, stop)
        if not stack_has_fit[top]:
            zeros = np.empty(m, dtype=np.int64)
            zeros[:] = 0
            _, mean_whole, cov_whole, prec_whole, log_gauss_whole, maha_whole, _ = (
                candidate_statistics(Xn, zeros, one, reg_covar, general)
            )
            _put_gaussian(
                stack_mean, stack_cov, stack_prec, top, mean_whole, cov_whole, prec_whole, zero
            )
            stack_cells[top] = -1.0
            for t in range(m):  # loops, not slice assignments: numba compiles a shape
                node_logp[start + t] = log_gauss_whole[t, 0]  # check (and its string
                node_maha[start + t] = maha_whole[t, 0]  # formatting) for those
        split = False
        if m >= 2 * min_samples_leaf:
            if use_pca:
                init = init_pca(Xn)
            else:
                init = init_kmeanspp(Xn, uniforms[n_uniform], uniforms[n_uniform + 1])
                n_uniform += 2
            labels, km_iter, km_conv, em_iter, em_conv = split_labels(
                Xn, init, m <= split_threshold, reg_covar, max_iter, tol, general
            )
            counters[N_ITER] += km_iter + em_iter
            counters[N_EM_RUNS] += em_iter > 0
            counters[N_UNCONVERGED] += (not km_conv) + (not em_conv)
            counts, means, covs, prec, log_gauss, maha, log_lik = candidate_statistics(
                Xn, labels, two, reg_covar, general
            )
            if min(counts[0], counts[1]) >= min_samples_leaf:
                counters[N_SPLITS_TRIED] += 1
                node_cells = cell_ids[perm[start:stop]]
                cells_whole = cells_both = 0.0
                child_cells = (-1.0, -1.0)
                if _uses_voxels(code, d, lambdas):
                    if stack_cells[top] < 0.0:
                        stack_cells[top] = ellipsoid_cell_count(
                            stack_mean[top], stack_cov[top], grid_size
                        )[0]
                    cells_whole = stack_cells[top]
                    cells_both, child_cells = _cells_of_children(means, covs, grid_size)
                stamp = 2 * counters[N_SPLITS_TRIED]  # fresh cell marks for each score
                whole = _score(
                    code,
                    lambdas,
                    m,
                    d,
                    one,
                    sequential_sum(node_logp[start:stop]),
                    node_maha[start:stop].reshape(m, 1),
                    stack_mean[top : top + 1],
                    stack_prec[top : top + 1],
                    cells_whole,
                    node_cells,
                    centres,
                    scratch,
                    stamp,
                )
                both = _score(
                    code,
                    lambdas,
                    m,
                    d,
                    two,
                    log_lik,
                    maha,
                    means,
                    prec,
                    cells_both,
                    node_cells,
                    centres,
                    scratch,
                    stamp + 1,
                )
                split = both > whole
        if not split:
            leaf_start[n_leaves] = start
            leaf_stop[n_leaves] = stop
            leaf_depth[n_leaves] = depth
            leaf_seg[n_leaves] = seg
            _put_gaussian(
                leaf_mean, leaf_cov, leaf_prec, n_leaves, stack_mean, stack_cov, stack_prec, top
            )
            n_leaves += 1
            continue
        counters[N_SPLITS_KEPT] += 1
        _partition(perm, start, labels, log_gauss, maha, counts[0], tmp, node_logp, node_maha)
        mid = start + counts[0]
        # push child 1 below child 0, so child 0 is processed first
        for k, lo, hi in ((1, mid, stop), (0, start, mid)):
            stack_start[n_stacked] = lo
            stack_stop[n_stacked] = hi
            stack_depth[n_stacked] = depth + 1
            stack_segment[n_stacked] = seg
            stack_has_fit[n_stacked] = True
            _put_gaussian(stack_mean, stack_cov, stack_prec, n_stacked, means, covs, prec, k)
            stack_cells[n_stacked] = child_cells[k] if _uses_voxels(code, d, lambdas) else -1.0
            n_stacked += 1
    return (
        perm,
        leaf_start[:n_leaves],
        leaf_stop[:n_leaves],
        leaf_depth[:n_leaves],
        leaf_seg[:n_leaves],
        leaf_mean[:n_leaves],
        leaf_cov[:n_leaves],
        leaf_prec[:n_leaves],
        counters,
    )
