"""The least work of each stage: plain numba kernels the product is measured against.

Nothing here is exact in the product's sense, or used by the package; each kernel
does a stage's essential work once, written the obvious way, so that a
benchmark run on any CPU can say how far the product is from what that CPU can
do (run in the same process, as ratios):

- :func:`plain_voxel_means`: read each pixel, back-project it (rays per
  column and row, ``depth * (1 / scale)``), key it by ``floor(p * (1 / size))``,
  add it to its voxel's sums in an open-addressing hash table, write the means
  (sorted by voxel, as the product's). No runs of equal voxels, no correctly
  rounded quotients (a multiply by the reciprocal can put a point within
  rounding distance of a face into the next voxel), no range checks. Written
  with divisions instead, it takes twice as long on an Intel Xeon;
- :func:`em_sweep`: one E-step and one M-step of a two-component
  full-covariance mixture over all of a frame's filtered points;
- :func:`two_means_sweep`: one assignment and centroid update of 2-means
  over all of them.

The fit runs many such sweeps over ever smaller nodes, so ``fit / em_sweep``
reads as "the fit costs this many EM sweeps over the whole frame".
"""

import numpy as np
from numba import njit

_MULT = np.uint64(11400714819323198485)  # Fibonacci hashing
_OFFSET = 1 << 20  # voxel index offset, 21 bits per axis


@njit(cache=True)
def plain_voxel_means(depth, fx, fy, cx, cy, scale, size):
    """Voxel means of a depth image's points, the plain way (sorted by voxel index)."""
    bits = 14  # as the product's first table: room for 8192 voxels
    while True:
        out = _plain_voxel_means(depth, fx, fy, cx, cy, scale, size, bits)
        if out.shape[0] > 0 or not np.any(depth):
            return out
        bits += 3


@njit(cache=True)
def _plain_voxel_means(depth, fx, fy, cx, cy, scale, size, bits):
    """:func:`plain_voxel_means` with a ``2**bits`` table; (0, 3) when it fills up."""
    h, w = depth.shape
    cap = 1 << bits
    table = np.full(cap, -1, np.int64)
    sums = np.zeros((cap, 3))
    counts = np.zeros(cap, np.int64)
    xf = (np.arange(w) - cx) / fx  # the rays' x and y per column and row
    yf = (np.arange(h) - cy) / fy
    inv_scale, inv_size = 1.0 / scale, 1.0 / size  # multiplies, not divisions
    m = 0
    for v in range(h):
        for u in range(w):
            d = depth[v, u]
            if d == 0:
                continue
            z = d * inv_scale
            x = xf[u] * z
            y = yf[v] * z
            ix = np.int64(np.floor(x * inv_size)) + _OFFSET
            iy = np.int64(np.floor(y * inv_size)) + _OFFSET
            iz = np.int64(np.floor(z * inv_size)) + _OFFSET
            key = (ix << 42) | (iy << 21) | iz
            g = np.int64((np.uint64(key) * _MULT) >> np.uint64(64 - bits))
            while table[g] != key and table[g] != -1:
                g = (g + 1) & (cap - 1)
            if table[g] == -1:
                if 2 * (m + 1) > cap:
                    return np.empty((0, 3))
                table[g] = key
                m += 1
            sums[g, 0] += x
            sums[g, 1] += y
            sums[g, 2] += z
            counts[g] += 1
    slots = np.flatnonzero(table != -1)
    slots = slots[np.argsort(table[slots])]
    out = np.empty((m, 3))
    for j in range(m):
        g = slots[j]
        for a in range(3):
            out[j, a] = sums[g, a] / counts[g]
    return out


@njit(cache=True)
def em_sweep(X, weights, means, precisions, log_det):
    """One E-step and M-step of a 2-component full-covariance mixture over ``X`` (n, 3).

    ``precisions`` (2, 3, 3) and ``log_det`` (2,) describe the components;
    returns the new (weights, means, covariances) and the mean log-likelihood.
    """
    n = X.shape[0]
    resp = np.empty((n, 2))
    total = 0.0
    for i in range(n):
        lp = np.empty(2)
        for k in range(2):
            q = 0.0
            for a in range(3):
                da = X[i, a] - means[k, a]
                for b in range(3):
                    q += da * precisions[k, a, b] * (X[i, b] - means[k, b])
            lp[k] = np.log(weights[k]) + 0.5 * log_det[k] - 0.5 * q - 2.756815599614018
        top = max(lp[0], lp[1])
        s = np.exp(lp[0] - top) + np.exp(lp[1] - top)
        norm = top + np.log(s)
        total += norm
        for k in range(2):
            resp[i, k] = np.exp(lp[k] - norm)
    nk = np.full(2, 1e-15)
    new_means = np.zeros((2, 3))
    for i in range(n):
        for k in range(2):
            nk[k] += resp[i, k]
            for a in range(3):
                new_means[k, a] += resp[i, k] * X[i, a]
    for k in range(2):
        new_means[k] /= nk[k]
    covs = np.zeros((2, 3, 3))
    for i in range(n):
        for k in range(2):
            for a in range(3):
                da = X[i, a] - new_means[k, a]
                for b in range(a + 1):
                    covs[k, a, b] += resp[i, k] * da * (X[i, b] - new_means[k, b])
    for k in range(2):
        for a in range(3):
            for b in range(a + 1):
                covs[k, a, b] /= nk[k]
                covs[k, b, a] = covs[k, a, b]
    return nk / n, new_means, covs, total / n


@njit(cache=True)
def two_means_sweep(X, centres):
    """One assignment and centroid update of 2-means over ``X`` (n, 3); the new centres."""
    n = X.shape[0]
    sums = np.zeros((2, 3))
    counts = np.zeros(2)
    for i in range(n):
        d0 = d1 = 0.0
        for a in range(3):
            d0 += (X[i, a] - centres[0, a]) ** 2
            d1 += (X[i, a] - centres[1, a]) ** 2
        k = 0 if d0 <= d1 else 1
        counts[k] += 1.0
        for a in range(3):
            sums[k, a] += X[i, a]
    out = np.empty((2, 3))
    for k in range(2):
        for a in range(3):
            out[k, a] = sums[k, a] / max(counts[k], 1.0)
    return out


def sweep_inputs(X):
    """A reasonable two-component start for the sweeps: halves of ``X`` along its x axis."""
    order = np.argsort(X[:, 0], kind="stable")
    halves = (X[order[: len(X) // 2]], X[order[len(X) // 2 :]])
    means = np.array([h.mean(axis=0) for h in halves])
    precisions = np.array([np.linalg.inv(np.cov(h.T) + 1e-6 * np.eye(3)) for h in halves])
    log_det = np.array([np.linalg.slogdet(p)[1] for p in precisions])
    return np.full(2, 0.5), means, precisions, log_det
