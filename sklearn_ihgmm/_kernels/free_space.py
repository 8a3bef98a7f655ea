"""Free space of a depth frame: the kernels of :mod:`sklearn_ihgmm.maps.free_space`.

Pixel ``(u, v)`` sees along ``d = ((u - cx) / fx, (v - cy) / fy, 1)``: the point at
depth ``z`` is ``z d``. The free part of its ray between depths ``z0`` and ``z1`` is
summarised by its raw moments (weight ``W``, first moment ``S``, second moment ``J``)
in closed form, with ``I_m = (z1^(m+1) - z0^(m+1)) / (m + 1)``:

- ``volume`` weighting (the pixel's frustum of side ``s z / fx`` by ``s z / fy``, ``s``
  the pixel stride, uniform in volume): ``c = s^2 / (fx fy)``, ``W = c I_2``,
  ``S = c d I_3``, ``J = c (d d^T I_4 + diag(s^2 / (12 fx^2), s^2 / (12 fy^2), 0) I_4)``
  (the second term is the frustum's spread across the ray);
- ``length`` weighting (GMMap's: uniform points on the ray, weighted by its length):
  ``c = |d|``, ``W = c I_0``, ``S = c d I_1``, ``J = c d d^T I_2``.

:func:`accumulate_free_space` adds every pixel's segments into the cells of an image
tile by depth slab grid; :func:`merge_cells` fuses neighbouring cells greedily while
the merged Gaussian stays as compact as its parts (see its docstring).
"""

import numpy as np

from ._jit import njit


@njit
def accumulate_free_space(
    depth, fx, fy, cx, cy, stride, tile, edges, no_return_depth, margin, volume, W, S, J
):
    """Add the free segments of every ``stride``-th pixel into ``W, S, J`` (zeroed).

    ``depth`` (H, W) in metres: > 0 a return (free up to ``depth - margin``), 0 no
    return (free up to ``no_return_depth`` if that is > 0). ``edges``: the slabs'
    depth bounds, ascending from 0. Cell ``(t, j)``: tile ``t = (v // tile) * n_u +
    u // tile`` and slab ``j``; ``W`` (n_tiles, n_slabs), ``S`` (.., 3), ``J`` (.., 3, 3).
    """
    H, Wd = depth.shape
    n_u = (Wd + tile - 1) // tile
    n_slabs = edges.shape[0] - 1
    spread_x = stride * stride / (12.0 * fx * fx)
    spread_y = stride * stride / (12.0 * fy * fy)
    c_volume = stride * stride / (fx * fy)
    for v in range(0, H, stride):
        dy = (v - cy) / fy
        for u in range(0, Wd, stride):
            z = depth[v, u]
            if z > 0.0:
                end = z - margin
            else:
                end = no_return_depth
            if not end > 0.0:
                continue
            dx = (u - cx) / fx
            if volume:
                c = c_volume
            else:
                c = np.sqrt(dx * dx + dy * dy + 1.0)
            t = (v // tile) * n_u + u // tile
            for j in range(n_slabs):
                z0 = edges[j]
                if z0 >= end:
                    break
                z1 = edges[j + 1]
                if z1 > end:
                    z1 = end
                k = 2 if volume else 0
                i0 = (z1 ** (k + 1) - z0 ** (k + 1)) / (k + 1)
                i1 = (z1 ** (k + 2) - z0 ** (k + 2)) / (k + 2)
                i2 = (z1 ** (k + 3) - z0 ** (k + 3)) / (k + 3)
                sx = spread_x if volume else 0.0
                sy = spread_y if volume else 0.0
                W[t, j] += c * i0
                S[t, j, 0] += c * dx * i1
                S[t, j, 1] += c * dy * i1
                S[t, j, 2] += c * i1
                J[t, j, 0, 0] += c * (dx * dx + sx) * i2
                J[t, j, 1, 1] += c * (dy * dy + sy) * i2
                J[t, j, 2, 2] += c * i2
                J[t, j, 0, 1] += c * dx * dy * i2
                J[t, j, 0, 2] += c * dx * i2
                J[t, j, 1, 2] += c * dy * i2
    for t in range(W.shape[0]):
        for j in range(n_slabs):
            J[t, j, 1, 0] = J[t, j, 0, 1]
            J[t, j, 2, 0] = J[t, j, 0, 2]
            J[t, j, 2, 1] = J[t, j, 1, 2]


@njit
def _spread(w, s, jm, a, b, scratch):
    """sqrt(det) of the covariance of the raw moments ``w, s[a] (+ s[b]), jm[a] (+ jm[b])``."""
    for p in range(3):
        scratch[p] = s[a, p]
        if b >= 0:
            scratch[p] += s[b, p]
    total = w
    cov00 = (jm[a, 0, 0] + (jm[b, 0, 0] if b >= 0 else 0.0)) / total
    cov11 = (jm[a, 1, 1] + (jm[b, 1, 1] if b >= 0 else 0.0)) / total
    cov22 = (jm[a, 2, 2] + (jm[b, 2, 2] if b >= 0 else 0.0)) / total
    cov01 = (jm[a, 0, 1] + (jm[b, 0, 1] if b >= 0 else 0.0)) / total
    cov02 = (jm[a, 0, 2] + (jm[b, 0, 2] if b >= 0 else 0.0)) / total
    cov12 = (jm[a, 1, 2] + (jm[b, 1, 2] if b >= 0 else 0.0)) / total
    m0 = scratch[0] / total
    m1 = scratch[1] / total
    m2 = scratch[2] / total
    cov00 -= m0 * m0
    cov11 -= m1 * m1
    cov22 -= m2 * m2
    cov01 -= m0 * m1
    cov02 -= m0 * m2
    cov12 -= m1 * m2
    det = (
        cov00 * (cov11 * cov22 - cov12 * cov12)
        - cov01 * (cov01 * cov22 - cov12 * cov02)
        + cov02 * (cov01 * cov12 - cov11 * cov02)
    )
    return np.sqrt(det) if det > 0.0 else 0.0


@njit
def merge_cells(w, s, jm, pairs, tolerance, max_extent):
    """Fuse neighbouring cells greedily; returns each cell's root (a root is its own).

    ``w`` (n,), ``s`` (n, 3), ``jm`` (n, 3, 3): raw moments, updated in place at the
    roots. ``pairs`` (p, 2): neighbouring cells. Each step merges the pair of regions
    whose merged Gaussian grows least, ``sqrt(det Sigma_ab) / (sqrt(det Sigma_a) +
    sqrt(det Sigma_b))`` (1 for two halves of a box, more for shapes a Gaussian fits
    badly), while that ratio is at most ``1 + tolerance`` and the merged standard
    deviation along every axis at most ``max_extent``.
    """
    n = w.shape[0]
    root = np.empty(n, dtype=np.int64)
    vol = np.empty(n)
    scratch = np.empty(3)
    for i in range(n):
        root[i] = i
        vol[i] = _spread(w[i], s, jm, i, -1, scratch) if w[i] > 0.0 else 0.0
    limit = 1.0 + tolerance
    max_var = max_extent * max_extent
    while True:
        best = limit
        best_a = -1
        best_b = -1
        for p in range(pairs.shape[0]):
            a = pairs[p, 0]
            while root[a] != a:
                a = root[a]
            b = pairs[p, 1]
            while root[b] != b:
                b = root[b]
            if a == b or w[a] <= 0.0 or w[b] <= 0.0:
                continue
            total = w[a] + w[b]
            ok = True
            for q in range(3):
                mq = (s[a, q] + s[b, q]) / total
                if (jm[a, q, q] + jm[b, q, q]) / total - mq * mq > max_var:
                    ok = False
            if not ok:
                continue
            denominator = vol[a] + vol[b]
            if denominator <= 0.0:
                continue
            ratio = _spread(total, s, jm, a, b, scratch) / denominator
            if ratio <= best:
                best = ratio
                best_a = a
                best_b = b
        if best_a < 0:
            break
        a = best_a
        b = best_b
        w[a] += w[b]
        for q in range(3):
            s[a, q] += s[b, q]
            for r in range(3):
                jm[a, q, r] += jm[b, q, r]
        w[b] = 0.0
        root[b] = a
        vol[a] = _spread(w[a], s, jm, a, -1, scratch)
    for i in range(n):
        r = i
        while root[r] != r:
            r = root[r]
        root[i] = r
    return root
