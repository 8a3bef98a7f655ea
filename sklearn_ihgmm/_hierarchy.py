"""The split loop of the paper's Algorithm 1, over numba kernels.

Every segment is a root node. A node is split in two (K-means, then EM when
it has at most ``split_threshold`` points); the split is kept when the
criterion scores the two-Gaussian candidate strictly higher than the node as
one Gaussian, and neither child has fewer than ``min_samples_leaf`` points.
Otherwise the node is a leaf: one component of the final mixture.
"""

from dataclasses import dataclass, field

import numpy as np

from ._kernels.kmeans import init_kmeanspp, init_pca
from ._kernels.node import candidate_statistics, split_labels
from .criteria import CandidateModel
from .metrics import point_cells


@dataclass
class Leaf:
    indices: np.ndarray
    depth: int
    segment: int
    mean: np.ndarray
    covariance: np.ndarray
    precision_cholesky: np.ndarray


@dataclass
class HierarchyResult:
    leaves: list = field(default_factory=list)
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


def build_hierarchy(X, segment_labels, criterion, *, split_threshold, min_samples_leaf,
                    reg_covar, max_iter, tol, init, grid_size, rng):
    """Run the hierarchy on every segment of ``X``; return a HierarchyResult."""
    result = HierarchyResult()
    cells = None
    if X.shape[1] == 3 and getattr(criterion, "needs_voxels", True):
        cells = point_cells(X, grid_size)
    order = np.argsort(segment_labels, kind="stable")
    bounds = np.flatnonzero(np.diff(segment_labels[order])) + 1
    stack = [
        _Node(idx, 0, int(segment_labels[idx[0]]))
        for idx in reversed(np.split(order, bounds))
    ]
    while stack:
        node = stack.pop()
        children = _try_split(X, node, criterion, cells, result, split_threshold,
                              min_samples_leaf, reg_covar, max_iter, tol, init, grid_size, rng)
        if children is None:
            mean, cov, prec = _node_gaussian(X, node, reg_covar)
            result.leaves.append(Leaf(node.indices, node.depth, node.segment, mean, cov, prec))
        else:
            stack.extend(reversed(children))
    return result


def _node_gaussian(X, node, reg_covar):
    if node.stats is None:
        Xn = np.ascontiguousarray(X[node.indices])
        labels = np.zeros(Xn.shape[0], dtype=np.int64)
        _, means, covs, prec, log_gauss, maha, _ = candidate_statistics(Xn, labels, 1, reg_covar)
        node.stats = (means[0], covs[0], prec[0], log_gauss[:, 0], maha[:, 0])
    return node.stats[:3]


def _candidate(Xn, labels, counts, means, covs, prec, log_lik, maha, grid_size, cells):
    weights = counts / counts.sum()
    return CandidateModel(Xn, labels, weights, means, covs, prec, log_lik, maha,
                          grid_size, cells)


def _try_split(X, node, criterion, cells, result, split_threshold, min_samples_leaf,
               reg_covar, max_iter, tol, init, grid_size, rng):
    """The two children of ``node`` when the split is kept, else None."""
    n = node.indices.shape[0]
    if n < 2 * min_samples_leaf:
        return None
    Xn = np.ascontiguousarray(X[node.indices])
    if init == "pca":
        centres = init_pca(Xn)
    else:
        u0, u1 = rng.random(2)
        centres = init_kmeanspp(Xn, u0, u1)
    use_em = n <= split_threshold
    labels, km_iter, km_conv, em_iter, em_conv = split_labels(
        Xn, centres, use_em, reg_covar, max_iter, tol
    )
    result.n_iter += km_iter + em_iter
    result.n_em_runs += em_iter > 0
    result.n_unconverged += (not km_conv) + (not em_conv)
    counts, means, covs, prec, log_gauss, maha, log_lik = candidate_statistics(
        Xn, labels, 2, reg_covar
    )
    if counts.min() < min_samples_leaf:
        return None
    result.n_splits_tried += 1
    node_cells = None if cells is None else (cells[0][node.indices], cells[1])

    mean, cov, prec1 = _node_gaussian(X, node, reg_covar)
    whole = _candidate(
        Xn, np.zeros(n, dtype=np.int64), np.array([n], dtype=np.int64), mean[None],
        cov[None], prec1[None], node.stats[3].sum(), node.stats[4][:, None],
        grid_size, node_cells,
    )
    split = _candidate(Xn, labels, counts, means, covs, prec, log_lik, maha,
                       grid_size, node_cells)
    if not criterion.score(split) > criterion.score(whole):
        return None
    result.n_splits_kept += 1
    children = []
    for k in (0, 1):
        mask = labels == k
        stats = (means[k], covs[k], prec[k], log_gauss[mask, k], maha[mask, k])
        children.append(_Node(node.indices[mask], node.depth + 1, node.segment, stats))
    return children
