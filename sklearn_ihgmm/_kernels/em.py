"""EM for a full-covariance Gaussian mixture, as scikit-learn's GaussianMixture."""

import numpy as np

from ._jit import njit
from .gaussian import (
    F64_EPS,
    LOG_2PI,
    _labelled_moments_3d,
    exp_neg_abs,
    labelled_moments,
    log1p_sum,
    log_gaussian_and_mahalanobis,
    precision_cholesky_3d,
    precision_cholesky_at,
    weighted_log_prob_norm,
)

_EPS = 10.0 * F64_EPS


@njit
def e_step(X, weights, means, prec_chol, log_resp):
    """Fill ``log_resp``; return the mean log-likelihood (the lower bound)."""
    log_prob, _ = log_gaussian_and_mahalanobis(X, means, prec_chol)
    per_sample = weighted_log_prob_norm(log_prob, weights, log_resp)
    return per_sample.mean()


@njit
def m_step(X, log_resp, reg_covar):
    """Weights, means, covariances and precision factors from responsibilities.

    ``nk`` gets ``10 eps`` added, as in scikit-learn, so that a component that
    lost all its points keeps finite parameters.
    """
    n, d = X.shape
    K = log_resp.shape[1]
    resp = np.exp(log_resp)
    nk = np.empty(K)
    nk[:] = _EPS
    means = np.empty((K, d))
    means[:] = 0.0
    for i in range(n):
        for k in range(K):
            r = resp[i, k]
            nk[k] += r
            for j in range(d):
                means[k, j] += r * X[i, j]
    for k in range(K):
        for j in range(d):
            means[k, j] /= nk[k]
    covs = np.empty((K, d, d))
    covs[:] = 0.0
    diff = np.empty(d)
    for k in range(K):
        for i in range(n):
            r = resp[i, k]
            for j in range(d):
                diff[j] = X[i, j] - means[k, j]
            for a in range(d):
                for b in range(a + 1):
                    covs[k, a, b] += r * diff[a] * diff[b]
    prec = np.empty((K, d, d))
    prec[:] = 0.0
    L = np.empty((d, d))
    L[:] = 0.0
    for k in range(K):
        for a in range(d):
            for b in range(a + 1):
                covs[k, a, b] /= nk[k]
                covs[k, b, a] = covs[k, a, b]
            covs[k, a, a] += reg_covar
        precision_cholesky_at(covs, k, reg_covar, L, prec)
    weights = nk / n
    return weights, means, covs, prec


@njit
def _run_ends(lower, prev, back2, back3, back4, tol):
    """``(stop, converged)`` after an iteration whose E-step bound is ``lower``.

    ``prev``, ``back2``, ``back3`` and ``back4`` are the bounds of the four
    iterations before (NaN for none). Converged when the bound moved less than
    ``tol``, or not at all (a fixed point, also for ``tol=0``). A bound that is
    not finite (overflow: a collapsed component) ends the run unconverged, and
    so does one equal to a bound two to four iterations back: the run is in a
    cycle and would repeat it up to ``max_iter`` (seen: two bounds alternating
    0.9 apart, from the diagonal raise of degenerate covariances, on 24 nearly
    equal 5-D points with ``reg_covar=1e-300``). Runs that merely fall and
    rise again, as EM with ``reg_covar`` can, go on as in scikit-learn.
    """
    if not np.isfinite(lower):
        return True, False
    if abs(lower - prev) < tol or lower == prev:
        return True, True
    return lower == back2 or lower == back3 or lower == back4, False


# The 3-D two-component kernels may reorder sums (so that they vectorise) and
# fuse multiply-adds; they assume nothing about NaN or inf.
_FASTMATH = {"reassoc", "contract", "nsz"}


@njit(fastmath=_FASTMATH)
def _log_density_gap(x, y, z, weights, means, prec, gap):
    """``gap[i] = l0 - l1`` for ``lk = log(w_k N(x_i | k))``; returns ``sum max(l0, l1)``."""
    U, V = prec[0], prec[1]
    c0 = np.log(weights[0]) + np.log(U[0, 0] * U[1, 1] * U[2, 2]) - 1.5 * LOG_2PI
    c1 = np.log(weights[1]) + np.log(V[0, 0] * V[1, 1] * V[2, 2]) - 1.5 * LOG_2PI
    a0, a1, a2 = means[0, 0], means[0, 1], means[0, 2]
    b0, b1, b2 = means[1, 0], means[1, 1], means[1, 2]
    u00, u01, u02, u11, u12, u22 = U[0, 0], U[0, 1], U[0, 2], U[1, 1], U[1, 2], U[2, 2]
    v00, v01, v02, v11, v12, v22 = V[0, 0], V[0, 1], V[0, 2], V[1, 1], V[1, 2], V[2, 2]
    total = 0.0
    for i in range(x.shape[0]):
        p, q, r = x[i] - a0, y[i] - a1, z[i] - a2
        t0, t1, t2 = p * u00, p * u01 + q * u11, p * u02 + q * u12 + r * u22
        l0 = c0 - 0.5 * (t0 * t0 + t1 * t1 + t2 * t2)
        p, q, r = x[i] - b0, y[i] - b1, z[i] - b2
        t0, t1, t2 = p * v00, p * v01 + q * v11, p * v02 + q * v12 + r * v22
        l1 = c1 - 0.5 * (t0 * t0 + t1 * t1 + t2 * t2)
        gap[i] = l0 - l1
        total += max(l0, l1)
    return total


@njit(fastmath=_FASTMATH)
def _responsibilities(gap, resp0, resp1):
    """Both responsibilities from the gap, with ``resp1`` holding ``exp(-|gap|)`` on entry.

    Two components need one ``exp`` a point (:func:`exp_neg_abs`).
    """
    for i in range(gap.shape[0]):
        e = resp1[i]
        big = 1.0 / (1.0 + e)
        small = e * big
        resp0[i] = big if gap[i] >= 0.0 else small
        resp1[i] = small if gap[i] >= 0.0 else big


@njit(fastmath=_FASTMATH)
def _weighted_moments(x, y, z, resp, means, k, acc):
    """``acc = [sum r, sum r d (3), sum r d d^T (xx xy xz yy yz zz)]``, ``d = x - means[k]``."""
    m0, m1, m2 = means[k, 0], means[k, 1], means[k, 2]
    n = s0 = s1 = s2 = 0.0
    q00 = q01 = q02 = q11 = q12 = q22 = 0.0
    for i in range(x.shape[0]):
        r = resp[i]
        p, q, t = x[i] - m0, y[i] - m1, z[i] - m2
        rp, rq, rt = r * p, r * q, r * t
        n += r
        s0 += rp
        s1 += rq
        s2 += rt
        q00 += rp * p
        q01 += rp * q
        q02 += rp * t
        q11 += rq * q
        q12 += rq * t
        q22 += rt * t
    acc[0], acc[1], acc[2], acc[3] = n, s0, s1, s2
    acc[4], acc[5], acc[6], acc[7], acc[8], acc[9] = q00, q01, q02, q11, q12, q22


@njit(error_model="numpy")  # see precision_cholesky_3d; nk > 0, n > 0
def _update_component(acc, k, n, weights, means, covs, prec, reg_covar):
    """M-step of component ``k`` from its moments about its old mean, in place.

    ``nk`` gets ``10 eps`` added as in :func:`m_step`; the second moments are
    shifted to the new mean exactly (``E[d d^T] - E[d] E[d]^T``). Returns
    False when the written-out 3x3 precision factor fails, and the caller
    must then call :func:`precision_cholesky_at` (kept out of here so that
    this kernel calls nothing; refcounts: see ``_kernels``).
    """
    nk = acc[0] + _EPS
    d0, d1, d2 = acc[1] / nk, acc[2] / nk, acc[3] / nk
    means[k, 0] += d0
    means[k, 1] += d1
    means[k, 2] += d2
    covs[k, 0, 0] = acc[4] / nk - d0 * d0 + reg_covar
    covs[k, 0, 1] = covs[k, 1, 0] = acc[5] / nk - d0 * d1
    covs[k, 0, 2] = covs[k, 2, 0] = acc[6] / nk - d0 * d2
    covs[k, 1, 1] = acc[7] / nk - d1 * d1 + reg_covar
    covs[k, 1, 2] = covs[k, 2, 1] = acc[8] / nk - d1 * d2
    covs[k, 2, 2] = acc[9] / nk - d2 * d2 + reg_covar
    weights[k] = nk / n
    return precision_cholesky_3d(covs, k, prec)


@njit
def _em_3d_two(x, y, z, weights, means, covs, prec, reg_covar, work, bits, acc, L, max_iter, tol):
    """EM iterations for two 3-D components, updating the parameters in place.

    The hot case of the hierarchy: points as columns ``x, y, z`` so that every
    pass vectorises, and no allocation: ``work`` (3, n), ``bits`` (n,) int64,
    ``acc`` (10,) and ``L`` (3, 3) are scratch. The loop calls only kernels
    that call nothing themselves, and takes no view, as it runs some 500 times
    per frame (refcounts: see ``_kernels``).
    Second moments are taken about the current means and shifted to the new
    ones exactly, so each iteration equals ``e_step`` + ``m_step`` up to
    rounding. Stops as :func:`_run_ends` says, after the update of the
    iteration whose bound ends the run; returns ``(lower, n_iter, converged)``
    with ``lower`` the last E-step's mean log-likelihood.
    """
    n = x.shape[0]
    gap, resp0, resp1 = work[0], work[1], work[2]
    k0, k1 = np.int64(0), np.int64(1)
    scale = bits.view(np.float64)
    lower = -np.inf
    prev = back2 = back3 = np.nan
    converged = False
    n_iter = 0
    for it in range(max_iter):
        n_iter = it + 1
        back4, back3, back2, prev = back3, back2, prev, lower
        total = _log_density_gap(x, y, z, weights, means, prec, gap)
        # the log1p terms of log(w0 N0 + w1 N1) = max + log(1 + exp(-|gap|))
        exp_neg_abs(gap, resp1, bits, scale)  # resp1 holds exp(-|gap|) until overwritten
        total += log1p_sum(resp1)
        lower = total / n
        _responsibilities(gap, resp0, resp1)
        # components as np.int64, not literals: numba compiles a kernel once per literal
        _weighted_moments(x, y, z, resp0, means, k0, acc)
        if not _update_component(acc, k0, n, weights, means, covs, prec, reg_covar):
            precision_cholesky_at(covs, k0, reg_covar, L, prec)
        _weighted_moments(x, y, z, resp1, means, k1, acc)
        if not _update_component(acc, k1, n, weights, means, covs, prec, reg_covar):
            precision_cholesky_at(covs, k1, reg_covar, L, prec)
        stop, converged = _run_ends(lower, prev, back2, back3, back4, tol)
        if stop:
            break
    return lower, n_iter, converged


@njit
def em_3d_from_labels(X, labels, reg_covar, max_iter, tol):
    """:func:`em_from_labels` for 3-D points in two groups, by :func:`_em_3d_two`.

    The hierarchy calls it directly for depth maps: one kernel level less to
    compile than through :func:`em_from_labels`, whose 3-D case it is.
    """
    n = X.shape[0]
    counts, means, covs, prec = _labelled_moments_3d(X, labels, np.int64(2), reg_covar)
    weights = counts.astype(np.float64) / n
    for k in range(2):
        weights[k] = max(weights[k], _EPS)
    out = np.empty(n, dtype=np.int64)
    # the columns and scratch in one block (few allocations per node)
    block = np.empty((6, n))
    for i in range(n):
        block[0, i], block[1, i], block[2, i] = X[i, 0], X[i, 1], X[i, 2]
    x, y, z, work = block[0], block[1], block[2], block[3:]
    bits = np.empty(n, dtype=np.int64)
    small = np.empty(19)
    acc, L = small[:10], small[10:].reshape(3, 3)
    _, n_iter, converged = _em_3d_two(
        x, y, z, weights, means, covs, prec, reg_covar, work, bits, acc, L, max_iter, tol
    )
    gap = work[0]
    _log_density_gap(x, y, z, weights, means, prec, gap)
    for i in range(n):
        out[i] = 0 if gap[i] >= 0.0 else 1  # ties to the first, as argmax
    return out, n_iter, converged


@njit
def em_from_labels(X, labels, n_components, reg_covar, max_iter, tol, general=None):
    """Run EM from a hard partition; return the final hard labels.

    Mirrors ``GaussianMixture.fit_predict``: parameters start from the labelled
    groups, each iteration is an E-step then an M-step, convergence is a change
    of the mean log-likelihood below ``tol``, and a last E-step gives labels
    consistent with the final parameters (largest responsibility). A bound that
    is no longer finite, or that repeats a cycle, ends the run unconverged
    (:func:`_run_ends`).
    Two components in 3-D take :func:`em_3d_from_labels`; with ``general``
    None (3-D points, two components) only that path is compiled, with True any.
    Returns ``(labels, n_iter, converged)``.
    """
    n, d = X.shape
    if general is None and (d != 3 or n_components != 2):
        raise ValueError("em_from_labels: general=None needs 3-D points, two components")
    if general is None or (d == 3 and n_components == 2):
        return em_3d_from_labels(X, labels, reg_covar, max_iter, tol)
    counts, means, covs, prec = labelled_moments(X, labels, n_components, reg_covar, general)
    weights = counts.astype(np.float64) / n
    for k in range(n_components):
        weights[k] = max(weights[k], _EPS)
    out = np.empty(n, dtype=np.int64)
    log_resp = np.empty((n, n_components))
    lower = -np.inf
    prev = back2 = back3 = np.nan
    converged = False
    n_iter = 0
    for it in range(max_iter):
        n_iter = it + 1
        back4, back3, back2, prev = back3, back2, prev, lower
        lower = e_step(X, weights, means, prec, log_resp)
        if not np.isfinite(lower):  # keep the last finite parameters
            break
        weights, means, covs, prec = m_step(X, log_resp, reg_covar)
        stop, converged = _run_ends(lower, prev, back2, back3, back4, tol)
        if stop:
            break
    e_step(X, weights, means, prec, log_resp)
    for i in range(n):
        best = 0
        for k in range(1, n_components):
            if log_resp[i, k] > log_resp[i, best]:
                best = k
        out[i] = best
    return out, n_iter, converged
