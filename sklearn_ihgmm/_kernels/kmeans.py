"""Two-centre K-means (Lloyd) with deterministic initialisations."""

import numpy as np
from numba import njit


@njit(cache=True)
def init_pca(X):
    """Centres at the mean +- one standard deviation along the principal axis.

    The principal-direction split is the relaxed solution of 2-means
    (Ding & He, 2004), so Lloyd's iterations start close to their optimum and
    the result needs no random numbers.
    """
    n, d = X.shape
    mean = np.zeros(d)
    for i in range(n):
        for j in range(d):
            mean[j] += X[i, j]
    mean /= n
    cov = np.zeros((d, d))
    for i in range(n):
        for a in range(d):
            da = X[i, a] - mean[a]
            for b in range(d):
                cov[a, b] += da * (X[i, b] - mean[b])
    cov /= n
    vals, vecs = np.linalg.eigh(cov)
    step = np.sqrt(max(vals[d - 1], 0.0))
    centres = np.empty((2, d))
    for j in range(d):
        centres[0, j] = mean[j] - step * vecs[j, d - 1]
        centres[1, j] = mean[j] + step * vecs[j, d - 1]
    return centres


@njit(cache=True)
def init_kmeanspp(X, u0, u1):
    """k-means++ for two centres, driven by two uniform numbers in [0, 1)."""
    n, d = X.shape
    first = min(int(u0 * n), n - 1)
    d2 = np.empty(n)
    total = 0.0
    for i in range(n):
        s = 0.0
        for j in range(d):
            t = X[i, j] - X[first, j]
            s += t * t
        d2[i] = s
        total += s
    second = first
    if total > 0.0:
        target = u1 * total
        acc = 0.0
        for i in range(n):
            acc += d2[i]
            if acc > target and d2[i] > 0.0:
                second = i
                break
        if second == first:  # rounding at the end of the cumulative sum
            for i in range(n - 1, -1, -1):
                if d2[i] > 0.0:
                    second = i
                    break
    centres = np.empty((2, d))
    for j in range(d):
        centres[0, j] = X[first, j]
        centres[1, j] = X[second, j]
    return centres


@njit(cache=True)
def two_means(X, centres, max_iter, tol):
    """Lloyd's algorithm for k = 2 from the given centres.

    Stops when the labels no longer change or the squared centre shift falls
    below ``tol`` times the mean per-feature variance (scikit-learn's rule).
    Returns ``(labels, centres, n_iter, converged)``; a cluster that empties
    ends the run with ``converged`` True and one label present, which the
    caller treats as "no split".
    """
    n, d = X.shape
    labels = np.zeros(n, dtype=np.int64)
    centres = centres.copy()
    # tolerance relative to the data's spread, as sklearn.cluster.KMeans
    var = 0.0
    for j in range(d):
        m = 0.0
        for i in range(n):
            m += X[i, j]
        m /= n
        s = 0.0
        for i in range(n):
            s += (X[i, j] - m) ** 2
        var += s / n
    abs_tol = tol * var / d
    sums = np.zeros((2, d))
    converged = False
    n_iter = 0
    for it in range(max_iter):
        n_iter = it + 1
        changed = 0
        sums[:] = 0.0
        c0 = 0
        for i in range(n):
            d0 = 0.0
            d1 = 0.0
            for j in range(d):
                t0 = X[i, j] - centres[0, j]
                t1 = X[i, j] - centres[1, j]
                d0 += t0 * t0
                d1 += t1 * t1
            lab = 1 if d1 < d0 else 0
            if lab != labels[i] or it == 0:
                changed += 1
            labels[i] = lab
            if lab == 0:
                c0 += 1
            for j in range(d):
                sums[lab, j] += X[i, j]
        if c0 == 0 or c0 == n:
            converged = True
            break
        shift = 0.0
        for j in range(d):
            new0 = sums[0, j] / c0
            new1 = sums[1, j] / (n - c0)
            shift += (new0 - centres[0, j]) ** 2 + (new1 - centres[1, j]) ** 2
            centres[0, j] = new0
            centres[1, j] = new1
        if changed == 0 or shift <= abs_tol:
            converged = True
            break
    if not converged:
        # labels must match the final centres
        for i in range(n):
            d0 = 0.0
            d1 = 0.0
            for j in range(d):
                d0 += (X[i, j] - centres[0, j]) ** 2
                d1 += (X[i, j] - centres[1, j]) ** 2
            labels[i] = 1 if d1 < d0 else 0
    return labels, centres, n_iter, converged
