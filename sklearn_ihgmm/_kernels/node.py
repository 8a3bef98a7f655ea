"""One node of the hierarchy: the two-way split and the candidates' statistics."""

import numpy as np

from ._jit import njit
from .em import em_3d_from_labels, em_from_labels
from .gaussian import exp_neg_abs, labelled_moments, log1p_sum, log_gaussian_and_mahalanobis
from .kmeans import two_means

KMEANS_TOL = 1e-4  # scikit-learn's KMeans default


# inlined into its caller: a kernel level less to compile, and with it a second
# compile of everything below (numba links and optimises a callee's code anew in
# every caller's library)
@njit(inline="always")
def split_labels(X, centres, use_em, reg_covar, max_iter, tol, general=None):
    """K-means from ``centres``, then (``use_em``) two-component EM from its labels.

    Returns ``(labels, kmeans_iter, kmeans_converged, em_iter, em_converged)``;
    ``em_iter`` is 0 when EM did not run (large node, or K-means found one
    cluster only). ``general``: None for 3-D points, True for any (see
    :func:`~sklearn_ihgmm._kernels.em.em_from_labels`).
    """
    labels, _, km_iter, km_conv = two_means(X, centres, max_iter, KMEANS_TOL, general)
    n1 = 0  # points in cluster 1, by a loop (see _jit: the sum method compiles helpers)
    for i in range(labels.shape[0]):
        n1 += labels[i]
    em_iter = 0
    em_conv = True
    if use_em and 0 < n1 < X.shape[0]:
        if general is None:  # 3-D points (two_means refused any other)
            labels, em_iter, em_conv = em_3d_from_labels(X, labels, reg_covar, max_iter, tol)
        else:
            labels, em_iter, em_conv = em_from_labels(
                X, labels, np.int64(2), reg_covar, max_iter, tol, general
            )
    return labels, km_iter, km_conv, em_iter, em_conv


@njit
def candidate_statistics(X, labels, n_labels, reg_covar, general=None):
    """Hard-assignment mixture of labelled groups and its fit to ``X``.

    Weights are the groups' shares, each Gaussian is the maximum-likelihood fit
    to its group (the paper's "parameters estimated in each cluster").
    Returns ``(counts, means, covs, prec_chol, log_gauss, maha, log_likelihood)``
    with ``log_gauss`` and ``maha`` of shape (n, n_labels), unweighted.
    ``general``: None for 3-D points and at most two groups, True for any.
    """
    n = X.shape[0]
    counts, means, covs, prec = labelled_moments(X, labels, n_labels, reg_covar, general)
    log_gauss, maha = log_gaussian_and_mahalanobis(X, means, prec)
    log_w = np.empty(n_labels)
    for k in range(n_labels):
        log_w[k] = np.log(counts[k] / n) if counts[k] > 0 else -np.inf
    if n_labels == 2 and counts[0] > 0 and counts[1] > 0:
        return counts, means, covs, prec, log_gauss, maha, _two_log_likelihood(log_gauss, log_w)
    total = 0.0
    for i in range(n):
        m = -np.inf
        for k in range(n_labels):
            m = max(m, log_gauss[i, k] + log_w[k])
        s = 0.0
        for k in range(n_labels):
            if counts[k] > 0:
                s += np.exp(log_gauss[i, k] + log_w[k] - m)
        total += m + np.log(s)
    return counts, means, covs, prec, log_gauss, maha, total


@njit
def _two_log_likelihood(log_gauss, log_w):
    """``sum_i log(w0 N0 + w1 N1)`` as ``max + log(1 + exp(-|gap|))``: one exp a point."""
    n = log_gauss.shape[0]
    block = np.empty((2, n))
    gap, e = block[0], block[1]
    total = 0.0
    for i in range(n):
        a = log_gauss[i, 0] + log_w[0]
        b = log_gauss[i, 1] + log_w[1]
        gap[i] = a - b
        total += max(a, b)
    bits = np.empty(n, dtype=np.int64)
    exp_neg_abs(gap, e, bits, bits.view(np.float64))
    return total + log1p_sum(e)
