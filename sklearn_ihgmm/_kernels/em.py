"""EM for a full-covariance Gaussian mixture, as scikit-learn's GaussianMixture."""

import numpy as np
from numba import njit

from .gaussian import (
    labelled_moments,
    log_gaussian_and_mahalanobis,
    precision_cholesky,
    weighted_log_prob_norm,
)

_EPS = 10.0 * np.finfo(np.float64).eps


@njit(cache=True)
def e_step(X, weights, means, prec_chol, log_resp):
    """Fill ``log_resp``; return the mean log-likelihood (the lower bound)."""
    log_prob, _ = log_gaussian_and_mahalanobis(X, means, prec_chol)
    per_sample = weighted_log_prob_norm(log_prob, weights, log_resp)
    return per_sample.mean()


@njit(cache=True)
def m_step(X, log_resp, reg_covar):
    """Weights, means, covariances and precision factors from responsibilities.

    ``nk`` gets ``10 eps`` added, as in scikit-learn, so that a component that
    lost all its points keeps finite parameters.
    """
    n, d = X.shape
    K = log_resp.shape[1]
    resp = np.exp(log_resp)
    nk = np.full(K, _EPS)
    means = np.zeros((K, d))
    for i in range(n):
        for k in range(K):
            r = resp[i, k]
            nk[k] += r
            for j in range(d):
                means[k, j] += r * X[i, j]
    for k in range(K):
        for j in range(d):
            means[k, j] /= nk[k]
    covs = np.zeros((K, d, d))
    diff = np.empty(d)
    for k in range(K):
        for i in range(n):
            r = resp[i, k]
            for j in range(d):
                diff[j] = X[i, j] - means[k, j]
            for a in range(d):
                for b in range(a + 1):
                    covs[k, a, b] += r * diff[a] * diff[b]
    prec = np.zeros((K, d, d))
    for k in range(K):
        for a in range(d):
            for b in range(a + 1):
                covs[k, a, b] /= nk[k]
                covs[k, b, a] = covs[k, a, b]
            covs[k, a, a] += reg_covar
        prec[k] = precision_cholesky(covs[k], reg_covar)
    weights = nk / n
    return weights, means, covs, prec


@njit(cache=True)
def em_from_labels(X, labels, n_components, reg_covar, max_iter, tol):
    """Run EM from a hard partition; return the final hard labels.

    Mirrors ``GaussianMixture.fit_predict``: parameters start from the labelled
    groups, each iteration is an E-step then an M-step, convergence is a change
    of the mean log-likelihood below ``tol``, and a last E-step gives labels
    consistent with the final parameters (largest responsibility).
    Returns ``(labels, n_iter, converged)``.
    """
    n = X.shape[0]
    counts, means, covs, prec = labelled_moments(X, labels, n_components, reg_covar)
    weights = counts.astype(np.float64) / n
    for k in range(n_components):
        weights[k] = max(weights[k], _EPS)
    log_resp = np.empty((n, n_components))
    lower = -np.inf
    converged = False
    n_iter = 0
    for it in range(max_iter):
        n_iter = it + 1
        prev = lower
        lower = e_step(X, weights, means, prec, log_resp)
        weights, means, covs, prec = m_step(X, log_resp, reg_covar)
        if abs(lower - prev) < tol:
            converged = True
            break
    e_step(X, weights, means, prec, log_resp)
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        best = 0
        for k in range(1, n_components):
            if log_resp[i, k] > log_resp[i, best]:
                best = k
        out[i] = best
    return out, n_iter, converged
