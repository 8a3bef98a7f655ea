"""Two-centre K-means (Lloyd) with deterministic initialisations."""

import numpy as np

from ._jit import njit


@njit
def principal_axis_3d(c):
    """Unit eigenvector of the largest eigenvalue of a symmetric 3x3 ``c``, and that value.

    Closed form (Smith, 1961): the eigenvalue from the trigonometric solution
    of the characteristic cubic, the vector as the longest cross product of
    two rows of ``c - lambda I``. Returns a zero vector when that is not well
    conditioned (top eigenvalue nearly repeated); the caller then asks LAPACK.
    """
    a00, a11, a22 = c[0, 0], c[1, 1], c[2, 2]
    a01, a02, a12 = c[0, 1], c[0, 2], c[1, 2]
    axis = np.empty(3)
    axis[:] = 0.0
    q = (a00 + a11 + a22) / 3.0
    off = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
    if not p > 0.0:
        return axis, q
    # det((c - q I) / p) / 2, scaled first: p**3 itself underflows for spreads ~1e-54
    s00, s11, s22, s01, s02, s12 = b00 / p, b11 / p, b22 / p, a01 / p, a02 / p, a12 / p
    det = (
        s00 * (s11 * s22 - s12 * s12)
        - s01 * (s01 * s22 - s12 * s02)
        + s02 * (s01 * s12 - s11 * s02)
    )
    r = min(max(det / 2.0, -1.0), 1.0)
    lam = q + 2.0 * p * np.cos(np.arccos(r) / 3.0)
    r0 = (a00 - lam, a01, a02)
    r1 = (a01, a11 - lam, a12)
    r2 = (a02, a12, a22 - lam)
    best = 0.0
    for u, v in ((r0, r1), (r0, r2), (r1, r2)):
        w0 = u[1] * v[2] - u[2] * v[1]
        w1 = u[2] * v[0] - u[0] * v[2]
        w2 = u[0] * v[1] - u[1] * v[0]
        norm2 = w0 * w0 + w1 * w1 + w2 * w2
        if norm2 > best:
            best = norm2
            axis[0], axis[1], axis[2] = w0, w1, w2
    # |cross| ~ (gap to the 2nd eigenvalue) x (spread): demand a clear gap
    if not best > 1e-8 * (2.0 * p) ** 4:
        axis[:] = 0.0
        return axis, lam
    axis /= np.sqrt(best)
    return axis, lam


@njit
def init_pca(X):
    """Centres at the mean +- one standard deviation along the principal axis.

    The principal-direction split is the relaxed solution of 2-means
    (Ding & He, 2004), so Lloyd's iterations start close to their optimum and
    the result needs no random numbers.
    """
    n, d = X.shape
    mean = np.empty(d)
    mean[:] = 0.0
    for i in range(n):
        for j in range(d):
            mean[j] += X[i, j]
    mean /= n
    cov = np.empty((d, d))
    cov[:] = 0.0
    for i in range(n):
        for a in range(d):
            da = X[i, a] - mean[a]
            for b in range(d):
                cov[a, b] += da * (X[i, b] - mean[b])
    cov /= n
    axis = np.empty(d)
    axis[:] = 0.0
    top = 0.0
    if d == 3:
        axis, top = principal_axis_3d(cov)
    found = False
    for j in range(d):  # a loop, not np.any(axis != 0.0): that compiles two more kernels
        found = found or axis[j] != 0.0
    if not found:
        vals, vecs = np.linalg.eigh(cov)
        axis, top = vecs[:, d - 1].copy(), vals[d - 1]
    # a sign fixed by the data, not by the eigensolver: largest entry positive
    big = 0
    for j in range(1, d):
        if abs(axis[j]) > abs(axis[big]):
            big = j
    if axis[big] < 0.0:
        axis = -axis
    step = np.sqrt(max(top, 0.0))
    centres = np.empty((2, d))
    for j in range(d):
        centres[0, j] = mean[j] - step * axis[j]
        centres[1, j] = mean[j] + step * axis[j]
    return centres


@njit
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


@njit
def _assign(X, centres, labels, sums, first):
    """One Lloyd assignment: labels, per-cluster sums; returns (changed, count of 0)."""
    n, d = X.shape
    sums[:] = 0.0
    changed = 0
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
        if lab != labels[i] or first:
            changed += 1
        labels[i] = lab
        if lab == 0:
            c0 += 1
        for j in range(d):
            sums[lab, j] += X[i, j]
    return changed, c0


@njit
def _assign_3d(X, centres, labels, sums, first):
    """:func:`_assign` in 3-D with the sums in registers (same additions, same bits)."""
    n = X.shape[0]
    a0, a1, a2 = centres[0, 0], centres[0, 1], centres[0, 2]
    b0, b1, b2 = centres[1, 0], centres[1, 1], centres[1, 2]
    p0 = p1 = p2 = q0 = q1 = q2 = 0.0
    changed = 0
    c0 = 0
    for i in range(n):
        x, y, z = X[i, 0], X[i, 1], X[i, 2]
        u, v, w = x - a0, y - a1, z - a2
        d0 = u * u + v * v + w * w
        u, v, w = x - b0, y - b1, z - b2
        d1 = u * u + v * v + w * w
        lab = 1 if d1 < d0 else 0
        if lab != labels[i] or first:
            changed += 1
        labels[i] = lab
        if lab == 0:
            c0 += 1
            p0 += x
            p1 += y
            p2 += z
        else:
            q0 += x
            q1 += y
            q2 += z
    sums[0, 0], sums[0, 1], sums[0, 2] = p0, p1, p2
    sums[1, 0], sums[1, 1], sums[1, 2] = q0, q1, q2
    return changed, c0


@njit
def two_means(X, centres, max_iter, tol, general=None):
    """Lloyd's algorithm for k = 2 from the given centres.

    Stops when the labels no longer change or the squared centre shift falls
    below ``tol`` times the mean per-feature variance (scikit-learn's rule).
    Returns ``(labels, centres, n_iter, converged)``; a cluster that empties
    ends the run with ``converged`` True and one label present, which the
    caller treats as "no split". ``general`` is None for 3-D points (only the 3-D
    assignment is then compiled), True for any.
    """
    n, d = X.shape
    if general is None and d != 3:
        raise ValueError("two_means: general=None needs 3-D points")
    labels = np.empty(n, dtype=np.int64)
    labels[:] = 0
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
    sums = np.empty((2, d))
    sums[:] = 0.0
    converged = False
    n_iter = 0
    for it in range(max_iter):
        n_iter = it + 1
        if general is None or d == 3:
            changed, c0 = _assign_3d(X, centres, labels, sums, it == 0)
        else:
            changed, c0 = _assign(X, centres, labels, sums, it == 0)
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
