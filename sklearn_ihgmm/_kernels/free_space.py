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
tile by depth slab grid (and the last part of each, if asked, into a near-surface layer
of coarser tiles); :func:`merge_cells` fuses neighbouring cells greedily while
the merged Gaussian stays as compact as its parts (see its docstring).
"""

import numpy as np

from ._jit import njit


@njit
def _integrals(z0, z1, volume):
    """``I_m = (z1^(m+1) - z0^(m+1)) / (m + 1)`` for ``m = k, k + 1, k + 2``, ``k`` 2
    (volume) or 0 (length)."""
    a2, b2 = z0 * z0, z1 * z1
    a3, b3 = a2 * z0, b2 * z1
    if volume:
        return (b3 - a3) / 3.0, (b3 * z1 - a3 * z0) / 4.0, (b3 * b2 - a3 * a2) / 5.0
    return z1 - z0, (b2 - a2) / 2.0, (b3 - a3) / 3.0


@njit
def accumulate_free_space(
    depth, fx, fy, cx, cy, stride, offset_v, offset_u, tile, n_u, edges, no_return_depth,
    margin, volume, W, S, J, near_surface, near_tile, near_n_u, near_offset,
):  # fmt: skip
    """Add the free segments of every pixel of ``depth`` into the cells ``W, S, J`` (zeroed).

    ``depth`` (h, w) in metres, the middle pixel of every ``stride`` by ``stride`` block
    of the image (pixel ``(r, c)`` is ``(v, u) = (offset_v + stride r, offset_u + stride
    c)``, standing for its block): > 0 a return (free up to ``depth - margin``), 0 no
    return (free up to ``no_return_depth`` if that is > 0). ``edges``: the slabs' depth
    bounds, ascending from 0. Cell ``t n_slabs + j``: tile ``t = (v // tile) n_u + u //
    tile`` of the image (``n_u`` tiles a row) and slab ``j``. ``W`` (n_cells,), ``S``
    (.., 3), ``J`` (.., 3, 3).

    If ``near_surface > 0``, the last ``near_surface`` metres of each return's free
    segment go to the near-surface layer instead: cell ``near_offset + t``, tiles of
    side ``near_tile`` (``near_n_u`` a row).

    The helpers take and return scalars (refcounts: see _kernels).
    """
    h, w = depth.shape
    n_slabs = edges.shape[0] - 1
    spread_x = stride * stride / (12.0 * fx * fx) if volume else 0.0
    spread_y = stride * stride / (12.0 * fy * fy) if volume else 0.0
    c_volume = stride * stride / (fx * fy)
    # A slab a ray crosses whole adds moments that depend on the ray only through
    # c (1, dx, dy, dx dx, dy dy, dx dy): summed per tile and by the number k of whole
    # slabs, they are added to the cells once per tile; per ray, only its near-surface
    # segment and its last, partial slab.
    n_tiles = near_offset // n_slabs
    rays = np.empty((n_tiles, n_slabs + 1, 6))
    rays[:] = 0.0
    # divisions are slow: each column's tiles and ray x, once
    tile_u = np.empty(w, dtype=np.int64)
    near_u = np.empty(w, dtype=np.int64)
    dx_u = np.empty(w)
    for col in range(w):
        tile_u[col] = (offset_u + col * stride) // tile
        near_u[col] = (offset_u + col * stride) // near_tile
        dx_u[col] = (offset_u + col * stride - cx) / fx
    for r in range(h):
        v = offset_v + r * stride
        dy = (v - cy) / fy
        tile_v = (v // tile) * n_u
        near_v = near_offset + (v // near_tile) * near_n_u
        for col in range(w):
            z = depth[r, col]
            end = z - margin if z > 0.0 else no_return_depth
            if not end > 0.0:
                continue
            dx = dx_u[col]
            c = c_volume if volume else np.sqrt(dx * dx + dy * dy + 1.0)
            t = tile_v + tile_u[col]
            for part in range(2):  # the near-surface segment, then the partial slab
                if part == 0:
                    if not (z > 0.0 and near_surface > 0.0):
                        continue
                    z0, z1 = max(end - near_surface, 0.0), end
                    cell = near_v + near_u[col]
                    end = z0
                else:
                    k = 0  # whole slabs: edges[k] <= end
                    while k < n_slabs and edges[k + 1] <= end:
                        k += 1
                    rays[t, k, 0] += c
                    rays[t, k, 1] += c * dx
                    rays[t, k, 2] += c * dy
                    rays[t, k, 3] += c * dx * dx
                    rays[t, k, 4] += c * dy * dy
                    rays[t, k, 5] += c * dx * dy
                    if not (k < n_slabs and edges[k] < end):
                        continue
                    z0, z1 = edges[k], end
                    cell = t * n_slabs + k
                i0, i1, i2 = _integrals(z0, z1, volume)
                W[cell] += c * i0
                S[cell, 0] += c * dx * i1
                S[cell, 1] += c * dy * i1
                S[cell, 2] += c * i1
                J[cell, 0, 0] += c * (dx * dx + spread_x) * i2
                J[cell, 1, 1] += c * (dy * dy + spread_y) * i2
                J[cell, 2, 2] += c * i2
                J[cell, 0, 1] += c * dx * dy * i2
                J[cell, 0, 2] += c * dx * i2
                J[cell, 1, 2] += c * dy * i2
    for t in range(n_tiles):
        s0 = s1 = s2 = s3 = s4 = s5 = 0.0
        for j in range(n_slabs - 1, -1, -1):  # slab j is whole for the rays of k > j
            s0 += rays[t, j + 1, 0]
            s1 += rays[t, j + 1, 1]
            s2 += rays[t, j + 1, 2]
            s3 += rays[t, j + 1, 3]
            s4 += rays[t, j + 1, 4]
            s5 += rays[t, j + 1, 5]
            if not s0 > 0.0:
                continue
            i0, i1, i2 = _integrals(edges[j], edges[j + 1], volume)
            cell = t * n_slabs + j
            W[cell] += s0 * i0
            S[cell, 0] += s1 * i1
            S[cell, 1] += s2 * i1
            S[cell, 2] += s0 * i1
            J[cell, 0, 0] += (s3 + spread_x * s0) * i2
            J[cell, 1, 1] += (s4 + spread_y * s0) * i2
            J[cell, 2, 2] += s0 * i2
            J[cell, 0, 1] += s5 * i2
            J[cell, 0, 2] += s1 * i2
            J[cell, 1, 2] += s2 * i2
    for i in range(J.shape[0]):  # the lower triangle
        J[i, 1, 0] = J[i, 0, 1]
        J[i, 2, 0] = J[i, 0, 2]
        J[i, 2, 1] = J[i, 1, 2]


@njit
def sample_depth(depth, depth_scale, stride, offset_v, offset_u, min_depth, max_depth):
    """Metres at pixels ``(offset_v + stride r, offset_u + stride c)`` of the stored
    ``depth`` (uint16 or float64), 0 where not a return (not finite, at most
    ``min_depth`` or beyond ``max_depth``); and the deepest return (0 if none)."""
    h = (depth.shape[0] - offset_v + stride - 1) // stride
    w = (depth.shape[1] - offset_u + stride - 1) // stride
    z = np.empty((h, w))
    deepest = 0.0
    for r in range(h):
        for col in range(w):
            d = depth[offset_v + r * stride, offset_u + col * stride] / depth_scale
            if not (d > min_depth and d <= max_depth and d < np.inf):  # NaN fails all
                d = 0.0
            z[r, col] = d
            deepest = max(deepest, d)
    return z, deepest


@njit
def cell_gaussians(W, S, J, mass_scale, min_variance):
    """Masses (``W`` times ``mass_scale``), means and covariances of the cells of ``W > 0``
    (raw moments ``W`` (n,), ``S`` (n, 3), ``J`` (n, 3, 3), ``J`` symmetric); and whether
    a covariance has an eigenvalue at or below ``min_variance`` (``C - min_variance I``
    not positive definite)."""
    n = 0
    for i in range(W.shape[0]):
        if W[i] > 0.0:
            n += 1
    masses = np.empty(n)
    means = np.empty((n, 3))
    covs = np.empty((n, 3, 3))
    thin = False
    k = 0
    for i in range(W.shape[0]):
        if not W[i] > 0.0:
            continue
        masses[k] = W[i] * mass_scale
        for p in range(3):
            means[k, p] = S[i, p] / W[i]
        for p in range(3):
            for q in range(3):
                covs[k, p, q] = J[i, p, q] / W[i] - means[k, p] * means[k, q]
        a00 = covs[k, 0, 0] - min_variance
        a11 = covs[k, 1, 1] - min_variance
        a22 = covs[k, 2, 2] - min_variance
        a01, a02, a12 = covs[k, 0, 1], covs[k, 0, 2], covs[k, 1, 2]
        minor2 = a00 * a11 - a01 * a01
        det = (
            a00 * (a11 * a22 - a12 * a12)
            - a01 * (a01 * a22 - a12 * a02)
            + a02 * (a01 * a12 - a11 * a02)
        )
        if not (a00 > 0.0 and minor2 > 0.0 and det > 0.0):
            thin = True
        k += 1
    return masses, means, covs, thin


@njit
def _sqrt_det(w, s0, s1, s2, j00, j11, j22, j01, j02, j12):
    """sqrt(det) of the covariance of the raw moments ``w``, ``s``, ``j`` (upper triangle)."""
    cov00 = j00 / w
    cov11 = j11 / w
    cov22 = j22 / w
    cov01 = j01 / w
    cov02 = j02 / w
    cov12 = j12 / w
    m0 = s0 / w
    m1 = s1 / w
    m2 = s2 / w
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
    """Fuse neighbouring cells greedily; returns each cell's region (a cell index).

    ``w`` (n,), ``s`` (n, 3), ``jm`` (n, 3, 3): raw moments, summed in place into each
    region's first cell. ``pairs`` (p, 2): neighbouring cells. Each step merges the
    pair of regions whose merged Gaussian grows least, ``sqrt(det Sigma_ab) /
    (sqrt(det Sigma_a) + sqrt(det Sigma_b))`` (1 for two halves of a box, more for
    shapes a Gaussian fits badly), while that ratio is at most ``1 + tolerance`` and the
    merged standard deviation along every axis at most ``max_extent``; of equal ratios,
    the last pair's. The ratios are kept per pair and recomputed only for the pairs of
    the region that grew (once per neighbouring region). The helper takes scalars
    (refcounts: see _kernels).
    """
    n = w.shape[0]
    root = np.empty(n, dtype=np.int64)
    nxt = np.empty(n, dtype=np.int64)  # each region's cells, a linked list from its root
    last = np.empty(n, dtype=np.int64)
    vol = np.empty(n)
    grown = np.empty(n)  # the grown region's ratio with each neighbour, of merge seen[.]
    seen = np.empty(n, dtype=np.int64)
    for i in range(n):
        root[i] = i
        nxt[i] = -1
        last[i] = i
        seen[i] = -1
        vol[i] = 0.0
        if w[i] > 0.0:
            vol[i] = _sqrt_det(
                w[i], s[i, 0], s[i, 1], s[i, 2], jm[i, 0, 0], jm[i, 1, 1], jm[i, 2, 2],
                jm[i, 0, 1], jm[i, 0, 2], jm[i, 1, 2],
            )  # fmt: skip
    max_var = max_extent * max_extent
    limit = 1.0 + tolerance
    # the live pairs, in their order: an empty cell never merges, so its pairs are dropped
    live = np.empty((pairs.shape[0], 2), dtype=np.int64)
    ratio = np.empty(pairs.shape[0])
    n_live = 0
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        if a != b and w[a] > 0.0 and w[b] > 0.0:
            live[n_live, 0], live[n_live, 1] = a, b
            n_live += 1
    a = -1  # the region that grew; -1: none yet, every pair's ratio to compute
    n_merges = 0
    while True:
        # one pass: drop the pairs now inside a region, recompute the grown region's,
        # find the next merge (the last pair of the lowest ratio, if at most the limit)
        best, lowest = -1, limit
        kept = 0
        for p in range(n_live):
            ra = root[live[p, 0]]
            rb = root[live[p, 1]]
            if ra == rb:
                continue
            live[kept, 0], live[kept, 1] = live[p, 0], live[p, 1]
            ratio[kept] = ratio[p]
            if a < 0 or ra == a or rb == a:
                other = rb if ra == a else ra
                if a >= 0 and seen[other] == n_merges:
                    ratio[kept] = grown[other]  # the ratio is symmetric
                else:
                    value = np.inf
                    total = w[ra] + w[rb]
                    fits = w[ra] > 0.0 and w[rb] > 0.0 and vol[ra] + vol[rb] > 0.0
                    for q in range(3 if fits else 0):
                        mq = (s[ra, q] + s[rb, q]) / total
                        if (jm[ra, q, q] + jm[rb, q, q]) / total - mq * mq > max_var:
                            fits = False
                    if fits:
                        value = _sqrt_det(
                            total, s[ra, 0] + s[rb, 0], s[ra, 1] + s[rb, 1],
                            s[ra, 2] + s[rb, 2], jm[ra, 0, 0] + jm[rb, 0, 0],
                            jm[ra, 1, 1] + jm[rb, 1, 1], jm[ra, 2, 2] + jm[rb, 2, 2],
                            jm[ra, 0, 1] + jm[rb, 0, 1], jm[ra, 0, 2] + jm[rb, 0, 2],
                            jm[ra, 1, 2] + jm[rb, 1, 2],
                        ) / (vol[ra] + vol[rb])  # fmt: skip
                    ratio[kept] = value
                    grown[other] = value
                    seen[other] = n_merges
            if ratio[kept] <= lowest:
                best, lowest = kept, ratio[kept]
            kept += 1
        n_live = kept
        if best < 0:
            return root
        a = root[live[best, 0]]
        b = root[live[best, 1]]
        w[a] += w[b]
        for q in range(3):
            s[a, q] += s[b, q]
            for r in range(3):
                jm[a, q, r] += jm[b, q, r]
        w[b] = 0.0
        i = b
        while i >= 0:
            root[i] = a
            i = nxt[i]
        nxt[last[a]] = b
        last[a] = last[b]
        vol[a] = _sqrt_det(
            w[a], s[a, 0], s[a, 1], s[a, 2], jm[a, 0, 0], jm[a, 1, 1], jm[a, 2, 2],
            jm[a, 0, 1], jm[a, 0, 2], jm[a, 1, 2],
        )  # fmt: skip
        n_merges += 1
