"""Kernels of mixture-to-mixture registration: the L2 cross term and its derivatives.

For a source mixture ``sum_i w_i N(mu_i, S_i)`` moved by ``x -> R x + t`` and a
target ``sum_j v_j N(nu_j, T_j)``, the cross term of their L2 distance is

    f = sum_ij w_i v_j N(r_ij; 0, C_ij),  r_ij = R mu_i + t - nu_j,
                                          C_ij = R S_i R^T + T_j + s2 I

(``s2`` widens every pair for the coarse stages). Derivatives are taken with
respect to a left perturbation ``exp(xi) [R | t]`` with ``xi = (omega, v)``:
``p = R mu + t`` moves by ``omega x p + v`` and ``R S R^T`` by
``[omega]x R S R^T - R S R^T [omega]x``. With ``P = C^-1``, ``u = P r`` and
``M = (R S R^T) P`` one term's log has the exact gradient

    d/d omega = -(p x u) + (R S R^T u) x u - (M23 - M32, M31 - M13, M12 - M21)
    d/d v     = -u

and the ascent step uses the Gauss-Newton curvature ``sum f_ij J^T P J``
(``J = [-[p]x, I]``), which is positive semi-definite. Pairs are given as index
arrays (the candidates of a k-d tree); everything is float64.
"""

import numpy as np

from ._jit import njit

LOG_2PI = np.log(2.0 * np.pi)
_NORM = np.exp(-1.5 * LOG_2PI)
#: The step is rescaled to the maximum of the parabola through f(0), f'(0), f(1) when
#: that lies beyond this many steps (Gauss-Newton's curvature too high) ...
_LONGER = 1.5
#: ... or short of this fraction of the step (curvature too low: on the TUM pairs the
#: exact curvature is up to 2x Gauss-Newton's in one direction, whose steps then
#: overshoot and oscillate; shortening halved the iterations, 26 to 14 median).
_SHORTER = 0.7
#: When a step is more than this fraction of the one before (slow, linear convergence:
#: Gauss-Newton's curvature is up to 20x too low in a direction on some TUM pairs), the
#: missing curvature is measured once, by finite differences of the gradient ...
_SLOW = 0.3
#: ... with steps of this size (radians, metres).
_FD_STEP = 1e-6


@njit
def move_mixture(R, t, means, covs, out_means, out_covs):
    """``out_means = means R^T + t`` and ``out_covs = R covs R^T`` (symmetric exactly)."""
    n = means.shape[0]
    tmp = np.empty((3, 3))
    for k in range(n):
        for a in range(3):
            s = t[a]
            for b in range(3):
                s += R[a, b] * means[k, b]
            out_means[k, a] = s
        for a in range(3):
            for b in range(3):
                s = 0.0
                for c in range(3):
                    s += R[a, c] * covs[k, c, b]
                tmp[a, b] = s
        for a in range(3):
            for b in range(a, 3):
                s = 0.0
                for c in range(3):
                    s += tmp[a, c] * R[b, c]
                out_covs[k, a, b] = s
                out_covs[k, b, a] = s


@njit(error_model="numpy")
def _pair_terms(i, lo, hi, indices, src_m, src_c, tgt_w, tgt_m, tgt_c, s2, want, g, h):
    """``l_i = sum_j v_j N(r_ij; 0, C_ij)`` over the pairs ``lo:hi`` of source ``i``;
    adds its gradient to ``g`` and its Gauss-Newton curvature to ``h`` (upper
    triangle) when ``want``.

    Scalars only inside the loop (a 3x3 scratch array would be a memory round trip
    per entry). Returns -1.0 if some ``C_ij`` is not positive definite.
    """
    li = 0.0
    p0 = src_m[i, 0]
    p1 = src_m[i, 1]
    p2 = src_m[i, 2]
    s00 = src_c[i, 0, 0]
    s01 = src_c[i, 0, 1]
    s02 = src_c[i, 0, 2]
    s11 = src_c[i, 1, 1]
    s12 = src_c[i, 1, 2]
    s22 = src_c[i, 2, 2]
    for k in range(lo, hi):
        j = indices[k]
        r0 = p0 - tgt_m[j, 0]
        r1 = p1 - tgt_m[j, 1]
        r2 = p2 - tgt_m[j, 2]
        a00 = s00 + tgt_c[j, 0, 0] + s2
        a01 = s01 + tgt_c[j, 0, 1]
        a02 = s02 + tgt_c[j, 0, 2]
        a11 = s11 + tgt_c[j, 1, 1] + s2
        a12 = s12 + tgt_c[j, 1, 2]
        a22 = s22 + tgt_c[j, 2, 2] + s2
        c00 = a11 * a22 - a12 * a12
        c01 = a02 * a12 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        det = a00 * c00 + a01 * c01 + a02 * c02
        if not det > 0.0:
            return -1.0
        inv = 1.0 / det
        P00 = c00 * inv
        P01 = c01 * inv
        P02 = c02 * inv
        P11 = (a00 * a22 - a02 * a02) * inv
        P12 = (a01 * a02 - a00 * a12) * inv
        P22 = (a00 * a11 - a01 * a01) * inv
        u0 = P00 * r0 + P01 * r1 + P02 * r2
        u1 = P01 * r0 + P11 * r1 + P12 * r2
        u2 = P02 * r0 + P12 * r1 + P22 * r2
        maha = r0 * u0 + r1 * u1 + r2 * u2
        fk = tgt_w[j] * _NORM * np.exp(-0.5 * maha) * np.sqrt(inv)
        li += fk
        if not want or fk == 0.0:
            continue
        q0 = s00 * u0 + s01 * u1 + s02 * u2  # S u, S the moved source covariance
        q1 = s01 * u0 + s11 * u1 + s12 * u2
        q2 = s02 * u0 + s12 * u1 + s22 * u2
        m01 = s00 * P01 + s01 * P11 + s02 * P12  # M = S P, antisymmetric part
        m10 = s01 * P00 + s11 * P01 + s12 * P02
        m02 = s00 * P02 + s01 * P12 + s02 * P22
        m20 = s02 * P00 + s12 * P01 + s22 * P02
        m12 = s01 * P02 + s11 * P12 + s12 * P22
        m21 = s02 * P01 + s12 * P11 + s22 * P12
        gl0 = -(p1 * u2 - p2 * u1) + (q1 * u2 - q2 * u1) - (m12 - m21)
        gl1 = -(p2 * u0 - p0 * u2) + (q2 * u0 - q0 * u2) - (m20 - m02)
        gl2 = -(p0 * u1 - p1 * u0) + (q0 * u1 - q1 * u0) - (m01 - m10)
        g[0] += fk * gl0
        g[1] += fk * gl1
        g[2] += fk * gl2
        g[3] -= fk * u0
        g[4] -= fk * u1
        g[5] -= fk * u2
        if want == 2:
            continue
        # J = [-[p]x, I]: J^T P J = [[-A [p]x, A], [A^T, P]] with A = [p]x P
        A00 = p1 * P02 - p2 * P01
        A01 = p1 * P12 - p2 * P11
        A02 = p1 * P22 - p2 * P12
        A10 = p2 * P00 - p0 * P02
        A11 = p2 * P01 - p0 * P12
        A12 = p2 * P02 - p0 * P22
        A20 = p0 * P01 - p1 * P00
        A21 = p0 * P11 - p1 * P01
        A22 = p0 * P12 - p1 * P02
        h[0, 0] += fk * (A02 * p1 - A01 * p2)
        h[0, 1] += fk * (A00 * p2 - A02 * p0)
        h[0, 2] += fk * (A01 * p0 - A00 * p1)
        h[1, 1] += fk * (A10 * p2 - A12 * p0)
        h[1, 2] += fk * (A11 * p0 - A10 * p1)
        h[2, 2] += fk * (A21 * p0 - A20 * p1)
        h[0, 3] += fk * A00
        h[0, 4] += fk * A01
        h[0, 5] += fk * A02
        h[1, 3] += fk * A10
        h[1, 4] += fk * A11
        h[1, 5] += fk * A12
        h[2, 3] += fk * A20
        h[2, 4] += fk * A21
        h[2, 5] += fk * A22
        h[3, 3] += fk * P00
        h[3, 4] += fk * P01
        h[3, 5] += fk * P02
        h[4, 4] += fk * P11
        h[4, 5] += fk * P12
        h[5, 5] += fk * P22
    return li


@njit
def cross_term(
    src_w, src_m, src_c, tgt_w, tgt_m, tgt_c, indptr, indices, s2, outlier, want, grad, hess
):
    """The objective over candidate pairs in CSR form, for *moved* source components.

    Source component ``i`` pairs with targets ``indices[indptr[i]:indptr[i + 1]]``;
    ``src_m``, ``src_c`` are already moved by the current pose
    (:func:`move_mixture`). With ``l_i = sum_j v_j N(r_ij; 0, C_ij)`` the
    objective is ``sum_i w_i l_i`` (the L2 cross term) when ``outlier < 0``,
    else ``sum_i w_i log(l_i + outlier)`` (the expected log-likelihood of the
    source under the target plus a uniform outlier density). With ``want``,
    ``grad`` (6,) receives its exact gradient and ``hess`` (6, 6) the
    Gauss-Newton curvature (positive semi-definite; both overwritten). A
    Newton step with the outer products of the per-pair gradients subtracted
    was tried: it diverges, as the neglected second derivatives of the rotated
    covariances matter. Returns the objective, or NaN
    when a pair's covariance is not positive definite.
    """
    return _objective(
        src_w,
        src_m,
        src_c,
        tgt_w,
        tgt_m,
        tgt_c,
        indptr,
        indices,
        s2,
        outlier,
        1 if want else 0,
        grad,
        hess,
    )


@njit
def _objective(
    src_w, src_m, src_c, tgt_w, tgt_m, tgt_c, indptr, indices, s2, outlier, want, grad, hess
):
    """:func:`cross_term` with ``want`` 0 (the value), 1 (and the derivatives) or 2
    (and only the gradient: ``hess`` is left as zeros)."""
    g = np.zeros(6)
    h = np.zeros((6, 6))
    if want:
        for a in range(6):
            grad[a] = 0.0
            for b in range(6):
                hess[a, b] = 0.0
    total = 0.0
    for i in range(indptr.shape[0] - 1):
        if want:
            for a in range(6):
                g[a] = 0.0
                for b in range(a, 6):
                    h[a, b] = 0.0
        li = _pair_terms(
            i, indptr[i], indptr[i + 1], indices, src_m, src_c, tgt_w, tgt_m, tgt_c, s2, want, g, h
        )
        if li < 0.0:
            return np.nan
        if outlier < 0.0:
            total += src_w[i] * li
            scale = src_w[i]
        else:
            total += src_w[i] * np.log(li + outlier)
            scale = src_w[i] / (li + outlier)
        if want:
            for a in range(6):
                grad[a] += scale * g[a]
                for b in range(a, 6):
                    hess[a, b] += scale * h[a, b]
    if want:  # the upper triangles were accumulated
        for a in range(6):
            for b in range(a):
                hess[a, b] = hess[b, a]
    return total


@njit
def solve_spd6(A, b, x):
    """``x = A^-1 b`` for a symmetric positive definite 6x6 ``A`` (Cholesky); False
    (``x`` undefined) when ``A`` is not positive definite."""
    L = np.empty((6, 6))
    for i in range(6):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    y = np.empty(6)
    for i in range(6):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(5, -1, -1):
        s = y[i]
        for k in range(i + 1, 6):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return True


@njit
def so3_exp(w0, w1, w2, out):
    """Rotation matrix ``exp([w]x)`` (Rodrigues) into ``out``."""
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    if th2 < 1e-16:  # second-order series, exact to rounding at this size
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        th = np.sqrt(th2)
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / th2
    out[0, 0] = 1.0 - b * (w1 * w1 + w2 * w2)
    out[1, 1] = 1.0 - b * (w0 * w0 + w2 * w2)
    out[2, 2] = 1.0 - b * (w0 * w0 + w1 * w1)
    out[0, 1] = b * w0 * w1 - a * w2
    out[1, 0] = b * w0 * w1 + a * w2
    out[0, 2] = b * w0 * w2 + a * w1
    out[2, 0] = b * w0 * w2 - a * w1
    out[1, 2] = b * w1 * w2 - a * w0
    out[2, 1] = b * w1 * w2 + a * w0


@njit
def _left_update(R, t, xi, R_out, t_out):
    """``[R_out | t_out] = exp(xi) [R | t]`` with ``exp`` applied to rotation and translation."""
    E = np.empty((3, 3))
    so3_exp(xi[0], xi[1], xi[2], E)
    for a in range(3):
        s = xi[3 + a]
        for b in range(3):
            s += E[a, b] * t[b]
            acc = 0.0
            for c in range(3):
                acc += E[a, c] * R[c, b]
            R_out[a, b] = acc
        t_out[a] = s


@njit
def _copy_state(R, t, g, h, R_out, t_out, g_out, h_out):
    """Copy a pose and its derivatives element by element: slice assignments would
    compile numba's shape-error formatting (60 kernels, a third of the compile time
    of registration)."""
    for a in range(3):
        t_out[a] = t[a]
        for b in range(3):
            R_out[a, b] = R[a, b]
    for a in range(6):
        g_out[a] = g[a]
        for b in range(6):
            h_out[a, b] = h[a, b]


@njit
def optimise(
    R,
    t,
    src_w,
    src_m,
    src_c,
    tgt_w,
    tgt_m,
    tgt_c,
    indptr,
    indices,
    s2,
    outlier,
    max_iter,
    tol,
    ref,
    max_move,
    work_m,
    work_c,
    grad,
    hess,
):
    """Levenberg-Marquardt ascent of :func:`cross_term` from ``[R | t]`` (updated in place).

    The curvature is Gauss-Newton's; once the steps shrink slowly (by less than
    ``1 / _SLOW``), the difference between the exact curvature (finite differences of
    the gradient) and Gauss-Newton's there is measured and added from then on (a
    fixed correction, dropped in a step where the sum is not positive definite).
    Stops when a step is below ``tol`` (radians and metres), after ``max_iter``
    accepted steps, when no damping gives an increase, or when the source's
    reference point has moved more than ``max_move`` since the start (the
    caller then refreshes the candidate pairs); the reference point ``ref`` is
    the source centroid. ``grad`` and ``hess`` hold
    the derivatives at the returned pose. Returns ``(f, n_iter, status)``
    with status 0 converged, 1 out of iterations, 2 moved too far, 3 no
    ascent possible, -1 a non-PD pair covariance.
    """
    R_new = np.empty((3, 3))
    t_new = np.empty(3)
    g_new = np.empty(6)
    h_new = np.empty((6, 6))
    R_try = np.empty((3, 3))
    t_try = np.empty(3)
    g_try = np.empty(6)
    h_try = np.empty((6, 6))
    A = np.empty((6, 6))
    correction = np.zeros((6, 6))
    corrected = False
    last_step = np.inf
    prev_step = np.inf
    e = np.zeros(6)
    xi = np.empty(6)
    start = np.empty(3)
    for a in range(3):
        start[a] = t[a] + R[a, 0] * ref[0] + R[a, 1] * ref[1] + R[a, 2] * ref[2]
    move_mixture(R, t, src_m, src_c, work_m, work_c)
    f = cross_term(
        src_w, work_m, work_c, tgt_w, tgt_m, tgt_c, indptr, indices, s2, outlier, True, grad, hess
    )
    if np.isnan(f):
        return f, 0, -1
    lam = 1e-4
    n_iter = 0
    while n_iter < max_iter:
        if grad[0] == 0.0 and grad[3] == 0.0 and grad[4] == 0.0 and grad[5] == 0.0:
            return f, n_iter, 3  # no pair overlaps at all
        scale = 0.0
        for a in range(6):
            scale = max(scale, hess[a, a])
        improved = False
        if (
            not corrected
            and n_iter >= 2
            and last_step > 10.0 * tol
            and last_step > _SLOW * prev_step
        ):
            # slow so far: the exact curvature from finite differences of the gradient
            for b in range(6):
                e[:] = 0.0
                e[b] = _FD_STEP
                _left_update(R, t, e, R_try, t_try)
                move_mixture(R_try, t_try, src_m, src_c, work_m, work_c)
                _objective(
                    src_w,
                    work_m,
                    work_c,
                    tgt_w,
                    tgt_m,
                    tgt_c,
                    indptr,
                    indices,
                    s2,
                    outlier,
                    2,
                    g_try,
                    h_try,
                )
                for a in range(6):
                    correction[a, b] = -(g_try[a] - grad[a]) / _FD_STEP
            for a in range(6):
                for b in range(a + 1):
                    v = 0.5 * (correction[a, b] + correction[b, a])
                    correction[a, b] = v - hess[a, b]
                    correction[b, a] = v - hess[b, a]
            corrected = True
        for _ in range(30):
            for a in range(6):
                for b in range(6):
                    A[a, b] = hess[a, b] + correction[a, b]
                A[a, a] += lam * hess[a, a] + 1e-12 * scale
            if not solve_spd6(A, grad, xi):  # the corrected curvature is not definite
                for a in range(6):
                    for b in range(6):
                        A[a, b] = hess[a, b]
                    A[a, a] += lam * hess[a, a] + 1e-12 * scale
                solved = np.linalg.solve(A, grad)
                for a in range(6):
                    xi[a] = solved[a]
            _left_update(R, t, xi, R_new, t_new)
            move_mixture(R_new, t_new, src_m, src_c, work_m, work_c)
            f_new = cross_term(
                src_w,
                work_m,
                work_c,
                tgt_w,
                tgt_m,
                tgt_c,
                indptr,
                indices,
                s2,
                outlier,
                True,
                g_new,
                h_new,
            )
            if np.isnan(f_new):
                return f_new, n_iter, -1
            step = 0.0
            for a in range(6):
                step = max(step, abs(xi[a]))
            if f_new >= f:
                improved = True
                break
            if step < tol:  # a step this small that does not help: at the optimum
                return f, n_iter, 0
            lam *= 4.0
        if not improved:
            return f, n_iter, 3
        # Gauss-Newton misstates the curvature where pairs overlap only partly, so its
        # steps fall short or overshoot: try the maximum of the parabola through
        # f(0), f'(0), f(1)
        slope = 0.0
        for a in range(6):
            slope += grad[a] * xi[a]
        curv = f_new - f - slope
        if curv < 0.0:
            alpha = min(-slope / (2.0 * curv), 8.0)
            if alpha > _LONGER or alpha < _SHORTER:
                for a in range(6):
                    xi[a] *= alpha
                _left_update(R, t, xi, R_try, t_try)
                move_mixture(R_try, t_try, src_m, src_c, work_m, work_c)
                f_try = cross_term(
                    src_w,
                    work_m,
                    work_c,
                    tgt_w,
                    tgt_m,
                    tgt_c,
                    indptr,
                    indices,
                    s2,
                    outlier,
                    True,
                    g_try,
                    h_try,
                )
                if f_try > f_new:
                    _copy_state(R_try, t_try, g_try, h_try, R_new, t_new, g_new, h_new)
                    f_new = f_try
                    step *= alpha
        _copy_state(R_new, t_new, g_new, h_new, R, t, grad, hess)
        f = f_new
        n_iter += 1
        prev_step = last_step
        last_step = step
        lam = max(lam / 3.0, 1e-7)
        if step < tol:
            return f, n_iter, 0
        moved = 0.0
        for a in range(3):
            moved += (t[a] + R[a, 0] * ref[0] + R[a, 1] * ref[1] + R[a, 2] * ref[2] - start[a]) ** 2
        if np.sqrt(moved) > max_move:
            return f, n_iter, 2
    return f, n_iter, 1


@njit
def prune_pairs(src_m, src_l, tgt_m, tgt_l, indptr, indices, s2, n_sigma, margin):
    """Keep candidate pairs with ``|r_ij| <= n_sigma sqrt(l_i + l_j + s2) + margin``.

    ``src_m`` are the moved source means, ``src_l`` / ``tgt_l`` the largest
    covariance eigenvalues; pairs beyond this distance contribute less than
    ``exp(-n_sigma^2 / 2)`` of their peak even after the source moves by
    ``margin``. Returns a new CSR ``(indptr, indices)``.
    """
    n = indptr.shape[0] - 1
    out_ptr = np.zeros(n + 1, dtype=np.int64)
    out_idx = np.empty(indices.shape[0], dtype=np.int64)
    m = 0
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            d2 = 0.0
            for a in range(3):
                d2 += (src_m[i, a] - tgt_m[j, a]) ** 2
            lim = n_sigma * np.sqrt(src_l[i] + tgt_l[j] + s2) + margin
            if d2 <= lim * lim:
                out_idx[m] = j
                m += 1
        out_ptr[i + 1] = m
    return out_ptr, out_idx[:m]


@njit
def all_pairs(src_m, src_l, tgt_m, tgt_l, s2, n_sigma, margin):
    """:func:`prune_pairs` over every pair (small mixtures: faster than a k-d tree)."""
    n = src_m.shape[0]
    m = tgt_m.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int64)
    indices = np.empty(n * m, dtype=np.int64)
    k = 0
    for i in range(n):
        for j in range(m):
            d2 = 0.0
            for a in range(3):
                d2 += (src_m[i, a] - tgt_m[j, a]) ** 2
            lim = n_sigma * np.sqrt(src_l[i] + tgt_l[j] + s2) + margin
            if d2 <= lim * lim:
                indices[k] = j
                k += 1
        indptr[i + 1] = k
    return indptr, indices[:k]


@njit
def all_pairs_moved(R, t, src_m, src_l, tgt_m, tgt_l, s2, n_sigma, margin):
    """:func:`all_pairs` of the source means moved by ``x -> R x + t``."""
    moved = np.empty_like(src_m)
    for k in range(src_m.shape[0]):
        for a in range(3):
            moved[k, a] = (
                t[a] + R[a, 0] * src_m[k, 0] + R[a, 1] * src_m[k, 1] + R[a, 2] * src_m[k, 2]
            )
    return all_pairs(moved, src_l, tgt_m, tgt_l, s2, n_sigma, margin)


@njit
def check_parameters(w, m, c):
    """``(status, sum of w)``: status 1 if anything is NaN or inf, 2 if a weight is
    negative or their sum is not positive, else 0."""
    for x in (m.ravel(), c.ravel(), w):
        for v in x:
            if not np.isfinite(v):
                return 1, 0.0
    total = 0.0
    for v in w:
        if v < 0.0:
            return 2, 0.0
        total += v
    if not total > 0.0:
        return 2, total
    return 0, total


@njit
def eigvalsh3(a00, a01, a02, a11, a12, a22):
    """Eigenvalues of a symmetric 3x3, ascending (trigonometric closed form)."""
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1
    if p2 <= 1e-300:
        return q, q, q
    p = np.sqrt(p2 / 6.0)
    b00, b11, b22 = (a00 - q) / p, (a11 - q) / p, (a22 - q) / p
    b01, b02, b12 = a01 / p, a02 / p, a12 / p
    r = 0.5 * (
        b00 * (b11 * b22 - b12 * b12)
        - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02)
    )
    r = min(max(r, -1.0), 1.0)
    phi = np.arccos(r) / 3.0
    hi = q + 2.0 * p * np.cos(phi)
    lo = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    return lo, 3.0 * q - hi - lo, hi


@njit
def summarise(w, m, c, lmax, centroid):
    """Fill the largest eigenvalue of every covariance and the weighted centroid;
    return ``(all_pd, flatness, extent)`` with ``flatness`` the smallest over the
    largest standard deviation of the whole mixture (0 for a plane) and ``extent``
    its RMS distance from the centroid."""
    n = w.shape[0]
    all_pd = True
    for a in range(3):
        centroid[a] = 0.0
    for k in range(n):
        lo, _, hi = eigvalsh3(
            c[k, 0, 0], c[k, 0, 1], c[k, 0, 2], c[k, 1, 1], c[k, 1, 2], c[k, 2, 2]
        )
        lmax[k] = hi
        if not lo > 0.0:
            all_pd = False
        for a in range(3):
            centroid[a] += w[k] * m[k, a]
    tot = np.zeros((3, 3))
    for k in range(n):
        for a in range(3):
            for b in range(3):
                tot[a, b] += w[k] * (c[k, a, b] + (m[k, a] - centroid[a]) * (m[k, b] - centroid[b]))
    lo, _, hi = eigvalsh3(tot[0, 0], tot[0, 1], tot[0, 2], tot[1, 1], tot[1, 2], tot[2, 2])
    flat = np.sqrt(max(lo, 0.0) / hi) if hi > 0.0 else 0.0
    return all_pd, flat, np.sqrt(max(tot[0, 0] + tot[1, 1] + tot[2, 2], 0.0))


@njit
def weakest_curvature(info, extent):
    """Smallest eigenvalue of the 6x6 ``info`` with its rotation block scaled by
    ``extent^2`` and its cross block by ``extent`` (all in 1 / m^2), times
    ``extent^2``: the weakest direction's curvature per extent^2, and the largest."""
    A = np.empty((6, 6))
    for a in range(6):
        for b in range(6):
            A[a, b] = info[a, b] * (extent if a < 3 else 1.0) * (extent if b < 3 else 1.0)
    lam = np.linalg.eigvalsh(A)
    return lam[0] * extent * extent, lam[5]


@njit
def self_overlap(w, m, c, lmax, n_sigma):
    """``<p, p> = sum_ij w_i w_j N(m_i - m_j; 0, c_i + c_j)`` over pairs within
    ``n_sigma sqrt(l_i + l_j)`` (the pairs of :func:`prune_pairs` with no margin)."""
    indptr, indices = all_pairs(m, lmax, m, lmax, 0.0, n_sigma, 0.0)
    g = np.empty(6)
    h = np.empty((6, 6))
    return cross_term(w, m, c, w, m, c, indptr, indices, 0.0, -1.0, False, g, h)


@njit
def orthonormalise(R):
    """The rows of ``R`` made orthonormal (Gram-Schmidt, third row their cross product)."""
    out = np.empty((3, 3))
    n0 = np.sqrt(R[0, 0] ** 2 + R[0, 1] ** 2 + R[0, 2] ** 2)
    for a in range(3):
        out[0, a] = R[0, a] / n0
    d = R[1, 0] * out[0, 0] + R[1, 1] * out[0, 1] + R[1, 2] * out[0, 2]
    for a in range(3):
        out[1, a] = R[1, a] - d * out[0, a]
    n1 = np.sqrt(out[1, 0] ** 2 + out[1, 1] ** 2 + out[1, 2] ** 2)
    for a in range(3):
        out[1, a] /= n1
    out[2, 0] = out[0, 1] * out[1, 2] - out[0, 2] * out[1, 1]
    out[2, 1] = out[0, 2] * out[1, 0] - out[0, 0] * out[1, 2]
    out[2, 2] = out[0, 0] * out[1, 1] - out[0, 1] * out[1, 0]
    return out


@njit
def robust_weights(src_w, src_m, src_c, tgt_w, tgt_m, tgt_c, indptr, indices, c2, out_src, out_tgt):
    """Geman-McClure weights ``w / (1 + d / c2)^2`` of both sides, ``d`` each
    component's smallest Mahalanobis distance ``r_ij^T C_ij^-1 r_ij`` over its
    candidate pairs (``C_ij = S_i + T_j``, moved source); a component without a
    pair gets weight 0. Symmetric: swapping the two sides swaps the outputs."""
    n = src_w.shape[0]
    m = tgt_w.shape[0]
    d_src = np.full(n, np.inf)
    d_tgt = np.full(m, np.inf)
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            r0 = src_m[i, 0] - tgt_m[j, 0]
            r1 = src_m[i, 1] - tgt_m[j, 1]
            r2 = src_m[i, 2] - tgt_m[j, 2]
            a00 = src_c[i, 0, 0] + tgt_c[j, 0, 0]
            a01 = src_c[i, 0, 1] + tgt_c[j, 0, 1]
            a02 = src_c[i, 0, 2] + tgt_c[j, 0, 2]
            a11 = src_c[i, 1, 1] + tgt_c[j, 1, 1]
            a12 = src_c[i, 1, 2] + tgt_c[j, 1, 2]
            a22 = src_c[i, 2, 2] + tgt_c[j, 2, 2]
            c00 = a11 * a22 - a12 * a12
            c01 = a02 * a12 - a01 * a22
            c02 = a01 * a12 - a02 * a11
            det = a00 * c00 + a01 * c01 + a02 * c02
            if not det > 0.0:
                continue
            c11 = a00 * a22 - a02 * a02
            c12 = a01 * a02 - a00 * a12
            c22 = a00 * a11 - a01 * a01
            d = (
                r0 * (c00 * r0 + c01 * r1 + c02 * r2)
                + r1 * (c01 * r0 + c11 * r1 + c12 * r2)
                + r2 * (c02 * r0 + c12 * r1 + c22 * r2)
            ) / det
            if d < d_src[i]:
                d_src[i] = d
            if d < d_tgt[j]:
                d_tgt[j] = d
    for i in range(n):
        out_src[i] = src_w[i] / (1.0 + d_src[i] / c2) ** 2
    for j in range(m):
        out_tgt[j] = tgt_w[j] / (1.0 + d_tgt[j] / c2) ** 2
    return d_src, d_tgt
