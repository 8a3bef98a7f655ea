"""The split loop of the paper's Algorithm 1, over numba kernels.

Every segment is a root node. A node is split in two (K-means, then EM when
it has at most ``split_threshold`` points); the split is kept when the
criterion scores the two-Gaussian candidate strictly higher than the node as
one Gaussian, and neither child has fewer than ``min_samples_leaf`` points.
Otherwise the node is a leaf: one component of the final mixture.
"""

from dataclasses import dataclass

import numpy as np

from ._kernels.hierarchy import COUNTER_NAMES, CRIT_E, fit_hierarchy, sequential_sum
from ._kernels.kmeans import init_kmeanspp, init_pca
from ._kernels.node import candidate_statistics, split_labels
from .criteria import CandidateModel, kernel_code
from .metrics import point_cells


@dataclass
class HierarchyResult:
    """The leaves (one per component) and what it took to find them."""

    leaf_sizes: np.ndarray
    leaf_depths: np.ndarray
    leaf_segments: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    precisions_cholesky: np.ndarray
    n_iter: int = 0  # K-means and EM iterations, all nodes together
    n_splits_tried: int = 0
    n_splits_kept: int = 0
    n_em_runs: int = 0
    n_unconverged: int = 0  # K-means or EM runs that hit max_iter


@dataclass
class _Node:
    indices: np.ndarray
    depth: int
    segment: int
    # the node as one Gaussian, inherited from the parent's split candidate
    stats: tuple = None  # (mean, cov, prec_chol, log_gauss (n,), maha (n,))


def build_hierarchy(
    X,
    segment_labels,
    criterion,
    *,
    split_threshold,
    min_samples_leaf,
    reg_covar,
    max_iter,
    tol,
    init,
    grid_size,
    rng,
):
    """Run the hierarchy on every segment of ``X``; return a HierarchyResult.

    The built-in criteria run entirely in one numba kernel; any other
    criterion is called from a Python loop over the nodes. Both make the same
    decisions for the same criterion.
    """
    n, d = X.shape
    # k-means++ draws two numbers a node; there are fewer than n nodes
    uniforms = rng.random(2 * n + 2) if init == "k-means++" else np.zeros(0)
    code = kernel_code(criterion)
    voxels = d == 3 and (
        code == CRIT_E or (code is None and getattr(criterion, "needs_voxels", True))
    )
    cells = point_cells(X, grid_size) if voxels else None
    options = dict(
        split_threshold=split_threshold,
        min_samples_leaf=min_samples_leaf,
        reg_covar=reg_covar,
        max_iter=max_iter,
        tol=tol,
        init=init,
        grid_size=grid_size,
        uniforms=uniforms,
    )
    if code is None:
        return _python_hierarchy(X, segment_labels, criterion, cells, **options)
    return _jitted_hierarchy(X, segment_labels, code, criterion, cells, **options)


def _jitted_hierarchy(
    X,
    segment_labels,
    code,
    criterion,
    cells,
    *,
    split_threshold,
    min_samples_leaf,
    reg_covar,
    max_iter,
    tol,
    init,
    grid_size,
    uniforms,
):
    n = X.shape[0]
    lambdas = np.zeros(3)
    if code == CRIT_E:
        lambdas[:] = criterion.lambda_h, criterion.lambda_c, criterion.lambda_r
    if cells is None:  # unused by the kernel, but it indexes them: keep them valid
        cells = (np.zeros(n, dtype=np.int64), np.zeros((1, X.shape[1])))
    (_, start, stop, depth, segment, means, covs, prec, counters) = fit_hierarchy(
        X,
        segment_labels,
        int(segment_labels.max()) + 1,
        code,
        lambdas,
        split_threshold,
        min_samples_leaf,
        float(reg_covar),
        max_iter,
        float(tol),
        init == "pca",
        uniforms,
        cells[0],
        cells[1],
        float(grid_size),
        _general(X),
    )
    return HierarchyResult(
        stop - start,
        depth,
        segment,
        means,
        covs,
        prec,
        **{name: int(c) for name, c in zip(COUNTER_NAMES, counters)},
    )


class _Uniforms:
    """Hands out the pre-drawn k-means++ numbers in the kernel's order."""

    def __init__(self, values):
        self.values, self.used = values, 0

    def pair(self):
        self.used += 2
        return self.values[self.used - 2], self.values[self.used - 1]


def _python_hierarchy(
    X,
    segment_labels,
    criterion,
    cells,
    *,
    split_threshold,
    min_samples_leaf,
    reg_covar,
    max_iter,
    tol,
    init,
    grid_size,
    uniforms,
):
    counters = dict.fromkeys(COUNTER_NAMES, 0)
    draws = _Uniforms(uniforms)
    order = np.argsort(segment_labels, kind="stable")
    bounds = np.flatnonzero(np.diff(segment_labels[order])) + 1
    stack = [
        _Node(idx, 0, int(segment_labels[idx[0]])) for idx in reversed(np.split(order, bounds))
    ]
    leaves = []
    while stack:
        node = stack.pop()
        Xn = np.ascontiguousarray(X[node.indices])
        _node_gaussian(Xn, node, reg_covar)
        children = _try_split(
            Xn,
            node,
            criterion,
            cells,
            counters,
            split_threshold,
            min_samples_leaf,
            reg_covar,
            max_iter,
            tol,
            init,
            grid_size,
            draws,
        )
        if children is None:
            leaves.append(node)
        else:
            stack.extend(reversed(children))
    return HierarchyResult(
        np.array([leaf.indices.shape[0] for leaf in leaves], dtype=np.int64),
        np.array([leaf.depth for leaf in leaves], dtype=np.int64),
        np.array([leaf.segment for leaf in leaves], dtype=np.int64),
        np.array([leaf.stats[0] for leaf in leaves]),
        np.array([leaf.stats[1] for leaf in leaves]),
        np.array([leaf.stats[2] for leaf in leaves]),
        **counters,
    )


def _general(X):
    """The kernels' ``general`` argument: None for 3-D points, so that a depth map's
    first fit compiles only the 3-D code of the splits and moments."""
    return None if X.shape[1] == 3 else True


def _node_gaussian(Xn, node, reg_covar):
    if node.stats is None:
        labels = np.zeros(Xn.shape[0], dtype=np.int64)
        _, means, covs, prec, log_gauss, maha, _ = candidate_statistics(
            Xn, labels, 1, reg_covar, _general(Xn)
        )
        node.stats = (means[0], covs[0], prec[0], log_gauss[:, 0], maha[:, 0])


def _candidate(Xn, labels, counts, means, covs, prec, log_lik, maha, grid_size, cells):
    weights = counts / counts.sum()
    return CandidateModel(Xn, labels, weights, means, covs, prec, log_lik, maha, grid_size, cells)


def _try_split(
    Xn,
    node,
    criterion,
    cells,
    counters,
    split_threshold,
    min_samples_leaf,
    reg_covar,
    max_iter,
    tol,
    init,
    grid_size,
    draws,
):
    """The two children of ``node`` when the split is kept, else None."""
    n = node.indices.shape[0]
    if n < 2 * min_samples_leaf:
        return None
    centres = init_pca(Xn) if init == "pca" else init_kmeanspp(Xn, *draws.pair())
    labels, km_iter, km_conv, em_iter, em_conv = split_labels(
        Xn, centres, n <= split_threshold, reg_covar, max_iter, tol, _general(Xn)
    )
    counters["n_iter"] += km_iter + em_iter
    counters["n_em_runs"] += em_iter > 0
    counters["n_unconverged"] += (not km_conv) + (not em_conv)
    counts, means, covs, prec, log_gauss, maha, log_lik = candidate_statistics(
        Xn, labels, 2, reg_covar, _general(Xn)
    )
    if counts.min() < min_samples_leaf:
        return None
    counters["n_splits_tried"] += 1
    node_cells = None if cells is None else (cells[0][node.indices], cells[1])
    mean, cov, prec1, log_gauss1, maha1 = node.stats
    whole = _candidate(
        Xn,
        np.zeros(n, dtype=np.int64),
        np.array([n], dtype=np.int64),
        mean[None],
        cov[None],
        prec1[None],
        sequential_sum(log_gauss1),
        maha1[:, None],
        grid_size,
        node_cells,
    )
    split = _candidate(Xn, labels, counts, means, covs, prec, log_lik, maha, grid_size, node_cells)
    if not criterion.score(split) > criterion.score(whole):
        return None
    counters["n_splits_kept"] += 1
    children = []
    for k in (0, 1):
        mask = labels == k
        stats = (means[k], covs[k], prec[k], log_gauss[mask, k], maha[mask, k])
        children.append(_Node(node.indices[mask], node.depth + 1, node.segment, stats))
    return children
