"""Gaussian building blocks: Cholesky factors, log-densities, moments.

Conventions follow scikit-learn's ``GaussianMixture(covariance_type="full")``:
``precisions_cholesky[k]`` is the upper-triangular ``U`` with
``inv(covariances[k]) = U @ U.T``, so that ``(x - mu) @ U`` whitens ``x``.
All arrays are float64; ``d`` is general, 3 is the hot case.
"""

import numpy as np

from ._jit import njit

LOG_2PI = np.log(2.0 * np.pi)
# a plain constant (see _jit: np.finfo in a kernel compiles numba helpers)
F64_EPS = float(np.finfo(np.float64).eps)


# exp(-|x|) without a libm call, so that loops over it vectorise: Cody-Waite
# reduction x = k ln2 + r (|r| <= ln2 / 2), a degree-13 Taylor polynomial
# (truncation below 1e-17), and 2**k built from its exponent bits. Only
# contraction is allowed: reassociation would undo the two-part ln2.
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # low bits zero: k * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_EXP_MIN = -708.0  # exp(-708) ~ 3e-308, the smallest normal result


@njit(fastmath={"contract"})
def exp_neg_abs(x, out, bits, scale):
    """``out[i] = exp(-|x[i]|)`` within 1 ulp; ``bits`` is int64 scratch.

    ``scale`` is ``bits.view(np.float64)``, made once by the caller (a view
    taken here costs reference counts per call: see ``_kernels``).
    Values below ``exp(-708)`` come out as ``exp(-708)`` instead of smaller
    or zero (also for ``|x| = inf``): harmless where they are weights added to
    terms of order one. NaN gives NaN. (tests/test_numerics.py: at most 0.88 ulp
    from the exact value over the domain, measured against long-double ``exp``.)
    """
    for i in range(x.shape[0]):
        t = max(-abs(x[i]), _EXP_MIN)
        k = np.floor(t * _LOG2E + 0.5)
        r = (t - k * _LN2_HI) - k * _LN2_LO
        p = 1.0 / 6227020800.0
        p = p * r + 1.0 / 479001600.0
        p = p * r + 1.0 / 39916800.0
        p = p * r + 1.0 / 3628800.0
        p = p * r + 1.0 / 362880.0
        p = p * r + 1.0 / 40320.0
        p = p * r + 1.0 / 5040.0
        p = p * r + 1.0 / 720.0
        p = p * r + 1.0 / 120.0
        p = p * r + 1.0 / 24.0
        p = p * r + 1.0 / 6.0
        p = p * r + 0.5
        p = p * r + 1.0
        p = p * r + 1.0
        out[i] = p
        bits[i] = (np.int64(k) + 1023) << 52
    for i in range(x.shape[0]):
        out[i] *= scale[i]


@njit(fastmath={"reassoc"})
def log1p_sum(e):
    """``sum log(1 + e_i)`` for ``e_i`` in [0, 1]: one ``log`` per 512 terms.

    Each factor ``1 + e_i`` is in [1, 2], so a product of 512 stays below 2**512.
    Error bound, with ``n = len(e)``, ``b = ceil(n / 512)`` blocks and ``eps``
    the float64 epsilon: at most ``n eps + b (ulp(512 ln 2) + eps total)``. The
    ``2n`` roundings of the sums and products are each a relative error of at
    most ``eps / 2`` of a block's product, so an absolute one of its log; each
    block's ``log`` is within an ulp of at most ``512 ln 2``; the block sum is
    reordered. (tests/test_numerics.py checks it against ``np.log1p``.)
    """
    n = e.shape[0]
    total = 0.0
    for lo in range(0, n, 512):
        prod = 1.0
        for i in range(lo, min(lo + 512, n)):
            prod *= 1.0 + e[i]
        total += np.log(prod)
    return total


@njit
def n_parameters(k, d):
    """Free parameters of a full-covariance mixture: weights, means, covariances."""
    return k * d + k * d * (d + 1) // 2 + k - 1


# The factorisations below take the stacked (K, d, d) arrays and an index and
# read or write them element by element, as they run per EM iteration
# (refcounts: see _kernels).


@njit
def _cholesky_lower(covs, k, L):
    """Write the lower Cholesky factor of ``covs[k]`` into ``L``; False if not PD.

    A pivot must exceed rounding of the largest diagonal entry, not just zero:
    at coordinates of 1e6 a covariance of 1e11 plus ``reg_covar`` = 1e-6 is
    singular in floating point although every pivot is positive.
    """
    d = covs.shape[1]
    scale = 0.0
    for j in range(d):
        scale = max(scale, abs(covs[k, j, j]))
    tiny = 64.0 * F64_EPS * scale
    for j in range(d):
        s = covs[k, j, j]
        for m in range(j):
            s -= L[j, m] * L[j, m]
        if not s > tiny:  # also catches NaN
            return False
        ljj = np.sqrt(s)
        L[j, j] = ljj
        for i in range(j + 1, d):
            t = covs[k, i, j]
            for m in range(j):
                t -= L[i, m] * L[j, m]
            L[i, j] = t / ljj
        for i in range(j):
            L[i, j] = 0.0
    return True


# numpy's error model: a zero pivot gives inf, not a raise, as no branch
# precedes the divisions; a kernel with branches out (raises, early returns)
# keeps its arrays' reference counts (refcounts: see _kernels)
@njit(error_model="numpy")
def precision_cholesky_3d(covs, k, precs):
    """:func:`precision_cholesky_at` for 3x3, written out; False if a pivot is too small.

    The same operations in the same order as the general loops, so the same
    bits. On False ``precs[k]`` holds garbage and the caller must fall back
    to the general loops (whose diagonal raises fix the pivots).
    """
    a00, a11, a22 = covs[k, 0, 0], covs[k, 1, 1], covs[k, 2, 2]
    tiny = 64.0 * F64_EPS * max(abs(a00), abs(a11), abs(a22))
    s0 = a00
    l00 = np.sqrt(s0)
    l10 = covs[k, 1, 0] / l00
    l20 = covs[k, 2, 0] / l00
    s1 = a11 - l10 * l10
    l11 = np.sqrt(s1)
    l21 = (covs[k, 2, 1] - l20 * l10) / l11
    s2 = a22 - l20 * l20 - l21 * l21
    l22 = np.sqrt(s2)
    u00 = 1.0 / l00
    u01 = (0.0 - l10 * u00) / l11
    u02 = (0.0 - l20 * u00 - l21 * u01) / l22
    u11 = 1.0 / l11
    u12 = (0.0 - l21 * u11) / l22
    precs[k, 0, 0], precs[k, 0, 1], precs[k, 0, 2] = u00, u01, u02
    precs[k, 1, 0], precs[k, 1, 1], precs[k, 1, 2] = 0.0, u11, u12
    precs[k, 2, 0], precs[k, 2, 1], precs[k, 2, 2] = 0.0, 0.0, 1.0 / l22
    return s0 > tiny and s1 > tiny and s2 > tiny  # also False on NaN


@njit
def precision_cholesky_at(covs, k, reg_covar, L, precs):
    """Write the upper ``U`` with ``inv(covs[k]) = U U^T`` into ``precs[k]`` (``L`` is scratch).

    A covariance that is not positive definite in floating point (rounding on
    a perfectly flat or collinear cluster) gets its diagonal raised by ten
    times ``reg_covar`` at a time until it is; ``covs[k]`` is updated in place
    so that the stored covariance and its precision always agree.
    """
    d = covs.shape[1]
    if d == 3 and precision_cholesky_3d(covs, k, precs):
        return
    bump = max(reg_covar, 1e-12) * 10.0
    scale = 0.0
    for i in range(d):
        scale = max(scale, abs(covs[k, i, i]))
    while not _cholesky_lower(covs, k, L):
        for i in range(d):
            covs[k, i, i] += bump
        bump *= 10.0
        if bump > 1e6 * (scale + 1.0):  # hopeless input (NaN); caller validated
            for i in range(d):
                for j in range(d):
                    covs[k, i, j] = 0.0
                covs[k, i, i] = 1.0
    # invert the lower factor by forward substitution, U = inv(L)^T
    for j in range(d):
        for i in range(j, d):
            s = 1.0 if i == j else 0.0
            for m in range(j, i):
                s -= L[i, m] * precs[k, j, m]
            precs[k, j, i] = s / L[i, i]
    for j in range(d):  # U is upper triangular
        for i in range(j + 1, d):
            precs[k, i, j] = 0.0


@njit
def precision_cholesky(cov, reg_covar):
    """Upper ``U`` with ``inv(cov) = U U^T``; see :func:`precision_cholesky_at`.

    ``cov`` is updated in place as there.
    """
    d = cov.shape[0]
    covs = np.empty((1, d, d))
    for i in range(d):  # a loop, not covs[0] = cov: no shape check to compile
        for j in range(d):
            covs[0, i, j] = cov[i, j]
    L = np.empty((d, d))
    L[:] = 0.0
    precs = np.empty((1, d, d))
    precs[:] = 0.0
    precision_cholesky_at(covs, np.int64(0), reg_covar, L, precs)  # not a literal: no variant
    for i in range(d):
        for j in range(d):
            cov[i, j] = covs[0, i, j]
    return precs[0]


@njit
def precisions_cholesky(covs, reg_covar):
    """:func:`precision_cholesky` of every ``covs[k]`` in one call (the same bits);
    ``covs`` is updated in place as there."""
    k, d = covs.shape[0], covs.shape[1]
    L = np.empty((d, d))
    precs = np.empty((k, d, d))
    precs[:] = 0.0
    for c in range(k):
        L[:] = 0.0
        precision_cholesky_at(covs, c, reg_covar, L, precs)
    return precs


@njit
def precisions_of(prec_chol):
    """The precision matrices ``U U^T`` of the factors ``U`` (each entry summed over
    the shared index in order, from 0)."""
    k, d = prec_chol.shape[0], prec_chol.shape[1]
    precs = np.empty((k, d, d))
    for c in range(k):
        for i in range(d):
            for m in range(d):
                s = 0.0
                for j in range(d):
                    s += prec_chol[c, i, j] * prec_chol[c, m, j]
                precs[c, i, m] = s
    return precs


@njit
def gather_mixture(rows, masses, means, covs, reg_covar):
    """The mixture of the rows ``rows`` (at least one) of a map's arrays, in new
    contiguous arrays: ``(masses, weights, means, covs, precisions_cholesky,
    precisions)``.

    ``weights`` are the masses over their total (summed in order, from 0); the
    factors are :func:`precisions_cholesky`'s of the gathered covariances (the same
    bits; those, never the given ones, are updated as there) and the precisions
    :func:`precisions_of` them: one call for a region's whole mixture.
    """
    k, d = rows.shape[0], means.shape[1]
    m = np.empty(k)
    mu = np.empty((k, d))
    cov = np.empty((k, d, d))
    total = 0.0
    for c in range(k):
        r = rows[c]
        m[c] = masses[r]
        total += m[c]
        for i in range(d):
            mu[c, i] = means[r, i]
            for j in range(d):
                cov[c, i, j] = covs[r, i, j]
    w = np.empty(k)
    for c in range(k):
        w[c] = m[c] / total
    prec_chol = precisions_cholesky(cov, reg_covar)
    return m, w, mu, cov, prec_chol, precisions_of(prec_chol)


@njit
def mean_and_covariance(X, reg_covar):
    """Maximum-likelihood mean and covariance (+ ``reg_covar`` I) of all rows."""
    n, d = X.shape
    mean = np.empty(d)
    mean[:] = 0.0
    for i in range(n):
        for j in range(d):
            mean[j] += X[i, j]
    for j in range(d):
        mean[j] /= n
    cov = np.empty((d, d))
    cov[:] = 0.0
    diff = np.empty(d)
    for i in range(n):
        for j in range(d):
            diff[j] = X[i, j] - mean[j]
        for a in range(d):
            for b in range(a + 1):
                cov[a, b] += diff[a] * diff[b]
    for a in range(d):
        for b in range(a + 1):
            cov[a, b] /= n
            cov[b, a] = cov[a, b]
        cov[a, a] += reg_covar
    return mean, cov


@njit
def _labelled_moments_3d(X, labels, n_labels, reg_covar):
    """:func:`labelled_moments` for one or two groups in 3-D, with sums in registers.

    The same additions in the same order as the general loops, so the same bits.
    """
    n = X.shape[0]
    counts = np.empty(n_labels, dtype=np.int64)
    counts[:] = 0
    means = np.empty((n_labels, 3))
    means[:] = 0.0
    covs = np.empty((n_labels, 3, 3))
    covs[:] = 0.0
    prec = np.empty((n_labels, 3, 3))
    prec[:] = 0.0
    L = np.empty((3, 3))
    for k in range(n_labels):
        c = 0
        s0 = s1 = s2 = 0.0
        for i in range(n):
            if labels[i] == k:
                c += 1
                s0 += X[i, 0]
                s1 += X[i, 1]
                s2 += X[i, 2]
        if c > 0:
            s0 /= c
            s1 /= c
            s2 /= c
        counts[k] = c
        means[k, 0], means[k, 1], means[k, 2] = s0, s1, s2
        q00 = q10 = q11 = q20 = q21 = q22 = 0.0
        for i in range(n):
            if labels[i] == k:
                u, v, w = X[i, 0] - s0, X[i, 1] - s1, X[i, 2] - s2
                q00 += u * u
                q10 += v * u
                q11 += v * v
                q20 += w * u
                q21 += w * v
                q22 += w * w
        c = max(c, 1)
        covs[k, 0, 0] = q00 / c + reg_covar
        covs[k, 1, 0] = covs[k, 0, 1] = q10 / c
        covs[k, 1, 1] = q11 / c + reg_covar
        covs[k, 2, 0] = covs[k, 0, 2] = q20 / c
        covs[k, 2, 1] = covs[k, 1, 2] = q21 / c
        covs[k, 2, 2] = q22 / c + reg_covar
        if not precision_cholesky_3d(covs, k, prec):  # no call mostly (refcounts: see _kernels)
            precision_cholesky_at(covs, k, reg_covar, L, prec)
    return counts, means, covs, prec


# inlined into its callers (once per node): with ``general`` None it is then a direct
# call of the 3-D kernel, a kernel level less to compile (see _kernels)
@njit(inline="always")
def labelled_moments(X, labels, n_labels, reg_covar, general=None):
    """Counts, means, covariances and precision factors of each labelled group.

    Groups with no point get a zero mean and ``reg_covar`` I; callers reject
    such splits before using them. ``general`` is None for 3-D points in at most
    two groups (only the 3-D code is then compiled), True for any input.
    """
    n, d = X.shape
    if general is None and (d != 3 or n_labels > 2):
        raise ValueError("labelled_moments: general=None needs 3-D points, <= 2 groups")
    if general is None or (d == 3 and n_labels <= 2):
        return _labelled_moments_3d(X, labels, n_labels, reg_covar)
    counts = np.empty(n_labels, dtype=np.int64)
    counts[:] = 0
    means = np.empty((n_labels, d))
    means[:] = 0.0
    for i in range(n):
        k = labels[i]
        counts[k] += 1
        for j in range(d):
            means[k, j] += X[i, j]
    for k in range(n_labels):
        if counts[k] > 0:
            for j in range(d):
                means[k, j] /= counts[k]
    covs = np.empty((n_labels, d, d))
    covs[:] = 0.0
    diff = np.empty(d)
    for i in range(n):
        k = labels[i]
        for j in range(d):
            diff[j] = X[i, j] - means[k, j]
        for a in range(d):
            for b in range(a + 1):
                covs[k, a, b] += diff[a] * diff[b]
    prec = np.empty((n_labels, d, d))
    prec[:] = 0.0
    L = np.empty((d, d))
    L[:] = 0.0
    for k in range(n_labels):
        c = max(counts[k], 1)
        for a in range(d):
            for b in range(a + 1):
                covs[k, a, b] /= c
                covs[k, b, a] = covs[k, a, b]
            covs[k, a, a] += reg_covar
        precision_cholesky_at(covs, k, reg_covar, L, prec)
    return counts, means, covs, prec


@njit(inline="always")
def mahalanobis_sq(x, mean, U):
    """Squared Mahalanobis distance of one point, ``||(x - mean) U||^2``."""
    d = x.shape[0]
    q = 0.0
    for j in range(d):
        y = 0.0
        for a in range(j + 1):  # U is upper triangular: column j uses rows <= j
            y += (x[a] - mean[a]) * U[a, j]
        q += y * y
    return q


@njit
def log_gaussian_and_mahalanobis(X, means, prec_chol):
    """Per-sample, per-component log N(x | mu_k, Sigma_k) and squared Mahalanobis."""
    n, d = X.shape
    K = means.shape[0]
    log_prob = np.empty((n, K))
    maha = np.empty((n, K))
    for k in range(K):
        log_det = 0.0
        for j in range(d):
            log_det += np.log(prec_chol[k, j, j])
        const = -0.5 * d * LOG_2PI + log_det
        if d == 3:  # the hot case, written out so the compiler keeps it in registers
            U = prec_chol[k]
            m0, m1, m2 = means[k, 0], means[k, 1], means[k, 2]
            for i in range(n):
                u, v, w = X[i, 0] - m0, X[i, 1] - m1, X[i, 2] - m2
                t0 = u * U[0, 0]
                t1 = u * U[0, 1] + v * U[1, 1]
                t2 = u * U[0, 2] + v * U[1, 2] + w * U[2, 2]
                q = t0 * t0 + t1 * t1 + t2 * t2
                maha[i, k] = q
                log_prob[i, k] = const - 0.5 * q
            continue
        for i in range(n):
            q = mahalanobis_sq(X[i], means[k], prec_chol[k])
            maha[i, k] = q
            log_prob[i, k] = const - 0.5 * q
    return log_prob, maha


@njit
def weighted_log_prob_norm(log_prob, weights, log_resp):
    """Fill ``log_resp`` with log responsibilities; return per-sample log p(x)."""
    n, K = log_prob.shape
    out = np.empty(n)
    log_w = np.log(weights)
    for i in range(n):
        m = -np.inf
        for k in range(K):
            v = log_prob[i, k] + log_w[k]
            log_resp[i, k] = v
            if v > m:
                m = v
        if m == -np.inf:
            out[i] = -np.inf
            for k in range(K):
                log_resp[i, k] = -np.log(K)
            continue
        s = 0.0
        for k in range(K):
            s += np.exp(log_resp[i, k] - m)
        lse = m + np.log(s)
        out[i] = lse
        for k in range(K):
            log_resp[i, k] -= lse
    return out


@njit
def mixture_log_prob(X, weights, means, prec_chol):
    """log p(x) of a mixture and the log responsibilities, for every row."""
    log_prob, _ = log_gaussian_and_mahalanobis(X, means, prec_chol)
    log_resp = np.empty_like(log_prob)
    return weighted_log_prob_norm(log_prob, weights, log_resp), log_resp
