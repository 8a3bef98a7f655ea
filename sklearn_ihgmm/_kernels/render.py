"""Depth images of a 3-D Gaussian mixture: the kernels of :mod:`sklearn_ihgmm.render`.

Pixel ``(u, v)`` has the ray ``t ((u - cx) / fx, (v - cy) / fy, 1)``; component ``k``
meets it where its squared Mahalanobis distance ``a t^2 - 2 b t + c`` is at most
``n_sigma^2``. :func:`ellipsoid_boxes` bounds the pixels each ellipsoid can reach,
:func:`render_components` walks them; :func:`meets_frustum` picks the components
whose ellipsoid can reach the view at all.
"""

import numpy as np

from ._jit import njit


@njit
def ellipsoid_boxes(means, covs, n_sigma, fx, fy, cx, cy, width, height, near):
    """Pixel bounding box (u0, u1, v0, v1), inclusive, of each ellipsoid; u0 > u1 if none."""
    K = means.shape[0]
    out = np.empty((K, 4), dtype=np.int64)
    r2 = n_sigma * n_sigma
    for k in range(K):
        mz = means[k, 2]
        sz = n_sigma * np.sqrt(covs[k, 2, 2])
        out[k, 0] = 0
        out[k, 1] = width - 1
        out[k, 2] = 0
        out[k, 3] = height - 1
        if mz + sz <= near:  # entirely behind the camera
            out[k, 0] = 1
            out[k, 1] = 0
            continue
        A = mz * mz - r2 * covs[k, 2, 2]
        if mz - sz <= near or A <= 0.0:
            continue  # straddles the camera plane: every pixel may see it
        for axis in range(2):
            m = means[k, axis]
            B = m * mz - r2 * covs[k, axis, 2]
            C = m * m - r2 * covs[k, axis, axis]
            disc = B * B - A * C
            if disc < 0.0:
                disc = 0.0
            root = np.sqrt(disc)
            s0 = (B - root) / A
            s1 = (B + root) / A
            if axis == 0:
                lo = np.floor(cx + fx * s0)
                hi = np.ceil(cx + fx * s1)
                limit = width - 1
            else:
                lo = np.floor(cy + fy * s0)
                hi = np.ceil(cy + fy * s1)
                limit = height - 1
            lo = max(lo, 0.0)
            hi = min(hi, float(limit))
            if lo > hi:
                out[k, 0] = 1
                out[k, 1] = 0
                break
            out[k, 2 * axis] = int(lo)
            out[k, 2 * axis + 1] = int(hi)
    return out


@njit
def render_components(
    means, precs, scores, boxes, n_sigma, fx, fy, cx, cy, width, height, near, far, method
):
    """Depth image (0 = empty) of the components; ``method`` 0 first, 1 entry, 2 mode.

    Depths at or below ``near`` and above ``far`` are not drawn. See
    :mod:`sklearn_ihgmm.render` for the three methods and the ray model.
    """
    K = means.shape[0]
    depth = np.zeros((height, width))
    key = np.full((height, width), np.inf)
    r2 = n_sigma * n_sigma
    Pm = np.empty(3)
    for k in range(K):
        u0, u1, v0, v1 = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3]
        if u0 > u1 or v0 > v1:
            continue
        P = precs[k]
        for i in range(3):
            Pm[i] = P[i, 0] * means[k, 0] + P[i, 1] * means[k, 1] + P[i, 2] * means[k, 2]
        c = means[k, 0] * Pm[0] + means[k, 1] * Pm[1] + means[k, 2] * Pm[2]
        if c <= r2:
            continue  # the camera is inside this ellipsoid
        for v in range(v0, v1 + 1):
            dy = (v - cy) / fy
            # a(dx) = P00 dx^2 + 2 (P01 dy + P02) dx + (P11 dy^2 + 2 P12 dy + P22)
            a1 = 2.0 * (P[0, 1] * dy + P[0, 2])
            a0 = P[1, 1] * dy * dy + 2.0 * P[1, 2] * dy + P[2, 2]
            b0 = Pm[1] * dy + Pm[2]
            for u in range(u0, u1 + 1):
                dx = (u - cx) / fx
                a = (P[0, 0] * dx + a1) * dx + a0
                b = Pm[0] * dx + b0
                qmin = c - b * b / a
                if qmin > r2:
                    continue
                t_mode = b / a
                half = np.sqrt((r2 - qmin) / a)
                t_in = t_mode - half
                if method == 0:
                    if t_mode <= near or t_in <= near or t_mode > far:
                        continue
                    if t_in < key[v, u]:
                        key[v, u] = t_in
                        depth[v, u] = t_mode
                elif method == 1:
                    if t_in <= near or t_in > far:
                        continue
                    if t_in < key[v, u]:
                        key[v, u] = t_in
                        depth[v, u] = t_in
                else:
                    if t_mode <= near or t_mode > far:
                        continue
                    s = -(scores[k] - 0.5 * qmin)  # lower key is better
                    if s < key[v, u]:
                        key[v, u] = s
                        depth[v, u] = t_mode
    return depth


@njit
def meets_frustum(means, covs, normals, offsets, n_sigma, slack):
    """The rows (ascending, int64) of the components whose ``n_sigma`` ellipsoid may
    meet the convex region ``normals @ x >= offsets`` (one row per plane).

    An ellipsoid misses a half-space ``n . x >= d`` when even its furthest point,
    ``n . mu + n_sigma sqrt(n^T Sigma n)``, falls short of ``d``. It is left out only if
    it misses one plane by more than ``slack`` (metres, times ``1 + |d|``), so rounding
    never drops a component that a pixel's ray can reach.
    """
    K = means.shape[0]
    keep = np.empty(K, dtype=np.int64)
    n_kept = 0
    for k in range(K):
        inside = True
        for p in range(normals.shape[0]):
            n0, n1, n2 = normals[p, 0], normals[p, 1], normals[p, 2]
            reach = n0 * means[k, 0] + n1 * means[k, 1] + n2 * means[k, 2]
            C = covs[k]
            var = (
                n0 * (C[0, 0] * n0 + C[0, 1] * n1 + C[0, 2] * n2)
                + n1 * (C[1, 0] * n0 + C[1, 1] * n1 + C[1, 2] * n2)
                + n2 * (C[2, 0] * n0 + C[2, 1] * n1 + C[2, 2] * n2)
            )
            if var > 0.0:
                reach += n_sigma * np.sqrt(var)
            if reach < offsets[p] - slack * (1.0 + abs(offsets[p])):
                inside = False
                break
        if inside:
            keep[n_kept] = k
            n_kept += 1
    return keep[:n_kept]
