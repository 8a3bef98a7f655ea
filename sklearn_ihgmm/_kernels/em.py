"""EM for a full-covariance Gaussian mixture, as scikit-learn's GaussianMixture."""

import numpy as np
from numba import njit

from .gaussian import (
    LOG_2PI,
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
def _log_norm_const(w, U):
    """log w + log det U - 1.5 log(2 pi) for one 3-D component."""
    return np.log(w) + np.log(U[0, 0] * U[1, 1] * U[2, 2]) - 1.5 * LOG_2PI


@njit(cache=True)
def iteration_3d_two(X, weights, means, prec, reg_covar):
    """One EM iteration for two 3-D components, in one pass over the points.

    The hot case of the hierarchy, written out in scalars: the E-step's
    responsibilities and the M-step's sufficient statistics come from the same
    pass. Second moments are taken about the current means and shifted to the
    new ones exactly, so the result equals ``e_step`` + ``m_step`` up to
    rounding. Returns ``(mean log-likelihood, weights, means, covs, prec)``.
    """
    n = X.shape[0]
    U0, U1 = prec[0], prec[1]
    c0 = _log_norm_const(weights[0], U0)
    c1 = _log_norm_const(weights[1], U1)
    a0, a1, a2 = means[0, 0], means[0, 1], means[0, 2]
    b0, b1, b2 = means[1, 0], means[1, 1], means[1, 2]
    n0 = n1 = _EPS
    s0 = np.zeros(3)
    s1 = np.zeros(3)
    q0 = np.zeros(6)  # xx, xy, xz, yy, yz, zz about the old mean
    q1 = np.zeros(6)
    total = 0.0
    for i in range(n):
        x, y, z = X[i, 0], X[i, 1], X[i, 2]
        u, v, w = x - a0, y - a1, z - a2
        t0 = u * U0[0, 0]
        t1 = u * U0[0, 1] + v * U0[1, 1]
        t2 = u * U0[0, 2] + v * U0[1, 2] + w * U0[2, 2]
        l0 = c0 - 0.5 * (t0 * t0 + t1 * t1 + t2 * t2)
        p, q, r = x - b0, y - b1, z - b2
        t0 = p * U1[0, 0]
        t1 = p * U1[0, 1] + q * U1[1, 1]
        t2 = p * U1[0, 2] + q * U1[1, 2] + r * U1[2, 2]
        l1 = c1 - 0.5 * (t0 * t0 + t1 * t1 + t2 * t2)
        # two components: one exp and one log1p give both responsibilities
        e = np.exp(-abs(l0 - l1))
        total += max(l0, l1) + np.log1p(e)
        big = 1.0 / (1.0 + e)
        if l0 >= l1:
            r0, r1 = big, e * big
        else:
            r0, r1 = e * big, big
        n0 += r0
        n1 += r1
        s0[0] += r0 * u
        s0[1] += r0 * v
        s0[2] += r0 * w
        s1[0] += r1 * p
        s1[1] += r1 * q
        s1[2] += r1 * r
        q0[0] += r0 * u * u
        q0[1] += r0 * u * v
        q0[2] += r0 * u * w
        q0[3] += r0 * v * v
        q0[4] += r0 * v * w
        q0[5] += r0 * w * w
        q1[0] += r1 * p * p
        q1[1] += r1 * p * q
        q1[2] += r1 * p * r
        q1[3] += r1 * q * q
        q1[4] += r1 * q * r
        q1[5] += r1 * r * r
    new_means = np.empty((2, 3))
    covs = np.empty((2, 3, 3))
    new_prec = np.empty((2, 3, 3))
    for k, nk, sk, qk in ((0, n0, s0, q0), (1, n1, s1, q1)):
        d = sk / nk
        new_means[k] = means[k] + d
        t = 0
        for a in range(3):
            for b in range(a, 3):
                c = qk[t] / nk - d[a] * d[b]
                covs[k, a, b] = c
                covs[k, b, a] = c
                t += 1
            covs[k, a, a] += reg_covar
        new_prec[k] = precision_cholesky(covs[k], reg_covar)
    w = np.empty(2)
    w[0] = n0 / n
    w[1] = n1 / n
    return total / n, w, new_means, covs, new_prec


@njit(cache=True)
def em_from_labels(X, labels, n_components, reg_covar, max_iter, tol):
    """Run EM from a hard partition; return the final hard labels.

    Mirrors ``GaussianMixture.fit_predict``: parameters start from the labelled
    groups, each iteration is an E-step then an M-step, convergence is a change
    of the mean log-likelihood below ``tol``, and a last E-step gives labels
    consistent with the final parameters (largest responsibility). Two
    components in 3-D take the one-pass :func:`iteration_3d_two`.
    Returns ``(labels, n_iter, converged)``.
    """
    n, d = X.shape
    counts, means, covs, prec = labelled_moments(X, labels, n_components, reg_covar)
    weights = counts.astype(np.float64) / n
    for k in range(n_components):
        weights[k] = max(weights[k], _EPS)
    fast = d == 3 and n_components == 2
    log_resp = np.empty((n, n_components))
    lower = -np.inf
    converged = False
    n_iter = 0
    for it in range(max_iter):
        n_iter = it + 1
        prev = lower
        if fast:
            lower, weights, means, covs, prec = iteration_3d_two(X, weights, means, prec,
                                                                 reg_covar)
        else:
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
