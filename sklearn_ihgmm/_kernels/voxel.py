"""Back-projection of depth images and voxel-mean filtering (numba kernels).

A point ``p`` lies in the voxel ``floor(p / size)`` (per axis, exactly as
numpy computes it). Voxel means come out sorted by voxel index
lexicographically (x, then y, then z).

The main kernel, ``_run_means``, reads points in order (from an array, or
straight from a depth image, row by row) and keeps a running sum while
consecutive points stay in one voxel, as they mostly do in a depth image; only
when the voxel changes does it touch a hash table of voxels. Both entry points
share the kernel, so the fused depth-image path and the two-step path return
bitwise identical means.

The per-point loops avoid division (slow, and poorly vectorised) wherever
that stays exact. A voxel index ``floor(x / size)`` comes from the correctly
rounded quotient, computed as ``x * (1 / size)`` refined by one fused
multiply-add step (Markstein's theorem), for voxel sizes in [2**-900, 1]; for
other sizes from the multiply alone, with the few points within rounding
distance of a voxel face decided by the division. A uint16 image's
``depth / scale`` takes the same refined multiply once a check over all
65,536 values has shown it exact for that scale (other images divide). Voxel
indices beyond +-2**20 per axis (e.g. 1e6 m at 0.1 m voxels, or tiny sizes)
go to a stable lexicographic sort of the float indices instead,
which cannot overflow. The float indices become integers as the CPU numba
compiles for vectorises it (``_voxel_index``); both ways give the same keys.
"""

import functools

import numpy as np

from ._jit import njit, target_has
from .bits import float_bits
from .fma import fma
from .sort import argsort_stable

INDEX_OFFSET = 1 << 20  # added to voxel indices in (-2**20, 2**20): 21 bits per axis in a key
FACE_MARGIN = 2.0**-25  # voxels; far above the rounding of x * (1 / size)
FIBONACCI_MULTIPLIER = np.uint64(11400714819323198485)  # 2**64 / golden ratio: key hashing
EMPTY = -1
NO_RUN = -3  # no run yet: equals no key (invalid pixels are -1, undecided ones -2)
OK, OUT_OF_RANGE, TABLE_FULL = 0, 1, 2
INITIAL_BITS = 14  # room for 8192 voxels; a 0.1 m TUM frame has about 800
PACKED_INT64_CONVERSION = target_has("avx512dq")  # see _voxel_index
EXACT_INDEX_OFFSET = 2.0**52 + INDEX_OFFSET  # _voxel_index without AVX-512DQ
EXACT_INDEX_BITS = 0x4330000000000000  # the bits of 2.0**52


@njit
def _rays(h, w, fx, fy, cx, cy, pose, stride):
    """Per-column and per-row parts of each pixel's ray ``((u-cx)/fx, (v-cy)/fy, 1)``.

    With a pose, the world ray ``R ray`` is ``col[u] + row[v]``. Pixel
    ``(v, u)`` of an image read with ``stride`` is pixel ``(stride v, stride u)``
    of the full one, and gets that pixel's ray.
    """
    xf = np.empty(w)
    yf = np.empty(h)
    col = np.empty((w, 3))
    row = np.empty((h, 3))
    for u in range(w):
        xf[u] = (u * stride - cx) / fx
        for a in range(3):
            col[u, a] = xf[u] * pose[a, 0]
    for v in range(h):
        yf[v] = (v * stride - cy) / fy
        for a in range(3):
            row[v, a] = yf[v] * pose[a, 1] + pose[a, 2]
    return xf, yf, col, row


@njit(inline="always")
def _valid(d, z, min_depth, max_depth):
    """Whether a pixel of value ``d`` and depth ``z`` is a measurement (branch-free)."""
    return (d > 0.0) & (z > min_depth) & (z <= max_depth) & (z < np.inf)  # False for NaN


@njit(inline="always")
def _z_or_nan(d, z, min_depth, max_depth):
    """``z`` for a valid pixel (:func:`_valid`), else NaN."""
    return z if _valid(d, z, min_depth, max_depth) else np.nan


@njit(inline="always")
def _fma_quotient(d, scale, inv):
    """``d / scale`` refined from ``d * inv``: exact where :func:`uint16_reciprocal` says so."""
    q = d * inv
    return fma(fma(-q, scale, d), inv, q)  # one Newton step on the exact residual


@njit
def _quotients_exact(scale, inv):
    for d in range(65536):
        if _fma_quotient(float(d), scale, inv) != d / scale:
            return False
    return True


@functools.lru_cache(maxsize=64)
def uint16_reciprocal(scale):
    """``1 / scale`` if :func:`_fma_quotient` equals ``d / scale`` for every uint16 ``d``, else 0.

    The kernels then take the quotient of a uint16 image without dividing;
    0 makes them divide. Checked once per scale (about 0.04 ms).
    """
    inv = 1.0 / scale
    return inv if np.isfinite(inv) and inv > 0.0 and _quotients_exact(scale, inv) else 0.0


@njit
def has_valid_pixel(depth, scale, min_depth, max_depth):
    """Whether some pixel is valid (as in :func:`backproject`); stops at the first."""
    h, w = depth.shape
    for v in range(h):
        for u in range(w):
            d = depth[v, u]
            if _valid(d, d / scale, min_depth, max_depth):
                return True
    return False


@njit
def backproject(depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose, use_pose, stride):
    """Valid pixels of ``depth`` (H, W) as points (n, 3), in row-major pixel order.

    ``z = depth / scale``, point ``z ((u - cx) / fx, (v - cy) / fy, 1)``; with
    ``use_pose``, ``z R ray + t`` for the 4x4 camera-to-world ``pose``. A pixel
    is valid when its value is > 0 and ``min_depth < z <= max_depth``, z finite.
    ``depth`` holds every ``stride``-th pixel of every ``stride``-th row of
    the image the camera took (1: all of them; see :func:`_rays`).
    """
    h, w = depth.shape
    xf, yf, col, row = _rays(h, w, fx, fy, cx, cy, pose, stride)
    n = 0
    for v in range(h):
        for u in range(w):
            d = depth[v, u]
            if _valid(d, d / scale, min_depth, max_depth):
                n += 1
    out = np.empty((n, 3))
    k = 0
    for v in range(h):
        for u in range(w):
            d = depth[v, u]
            z = d / scale
            if not _valid(d, z, min_depth, max_depth):  # 0 and NaN: no measurement
                continue
            if use_pose:
                for a in range(3):
                    out[k, a] = z * (col[u, a] + row[v, a]) + pose[a, 3]
            else:
                out[k, 0], out[k, 1], out[k, 2] = xf[u] * z, yf[v] * z, z
            k += 1
    return out


@njit(inline="always")
def _hash(key, bits):
    """Slot of ``key`` in a table of ``2**bits`` slots (Fibonacci hashing)."""
    return np.int64((np.uint64(key) * FIBONACCI_MULTIPLIER) >> np.uint64(64 - bits))


@njit(inline="always")
def _voxel_index(v):
    """The integral float ``v``, |v| < 2**20, as an int64 index from 0 (branch-free).

    With AVX-512DQ one instruction converts four or eight doubles to int64.
    Without it (AVX2: AMD Zen 3, many Intel CPUs) LLVM converts them one at a
    time (0.8 ms of the kernel's 1.8 on a TUM frame on Zen 3); there the
    index is read from the bits of ``v + 2**52 + INDEX_OFFSET`` instead, a
    float in [2**52, 2**53) where floats are the integers: the sum is exact and
    its low bits are ``v + INDEX_OFFSET`` (one vectorised add, no conversion).
    """
    if PACKED_INT64_CONVERSION:  # a compile-time constant for numba
        return np.int64(v) + INDEX_OFFSET
    return float_bits(v + EXACT_INDEX_OFFSET) - EXACT_INDEX_BITS


@njit(inline="always")
def _key(vx, vy, vz, sure, z):
    """The packed key of the voxel with (float, integral) indices ``(vx, vy, vz)`` if
    ``sure``, else -1 for an invalid point (``z`` is NaN) or -2 for one the caller
    decides; branch-free."""
    ix = _voxel_index(vx if sure else 0.0)
    iy = _voxel_index(vy if sure else 0.0)
    iz = _voxel_index(vz if sure else 0.0)
    key = (ix << 42) | (iy << 21) | iz
    return key if sure else (-1 if z != z else -2)


@njit
def _keys(bx, by, bz, n, size, inv, keys):
    """Packed voxel keys of the points (bx, by, bz)[:n]; branch-free, so it vectorises.

    The voxel index is ``floor(x * (1 / size))``: within 2**-30 voxels of
    ``x / size`` while |x / size| < 2**21, so the two floors can differ only
    within FACE_MARGIN of a face. -1 marks an invalid point (NaN, in all three
    coordinates), -2 one whose voxel needs the division (near a face, or
    beyond +-2**20 voxels).
    """
    for u in range(n):
        qx, qy, qz = bx[u] * inv, by[u] * inv, bz[u] * inv
        vx, vy, vz = np.floor(qx), np.floor(qy), np.floor(qz)
        # |fraction - 1/2| > 1/2 - margin: near a face (one test for three axes)
        dev = max(abs(qx - vx - 0.5), abs(qy - vy - 0.5), abs(qz - vz - 0.5))
        sure = (dev <= 0.5 - FACE_MARGIN) & (
            max(abs(vx), abs(vy), abs(vz)) < INDEX_OFFSET
        )  # False for NaN
        keys[u] = _key(vx, vy, vz, sure, bz[u])


@njit
def _keys_by_quotient(bx, by, bz, n, size, inv, keys):
    """:func:`_keys` from the correctly rounded quotients ``x / size``: no face test.

    ``x * inv`` refined by one fused multiply-add step on its exact residual
    is the correctly rounded quotient when ``inv`` is the correctly rounded
    ``1 / size`` and nothing underflows (Markstein's theorem, IBM J. Res.
    Dev. 34, 1990; see Muller et al., Handbook of Floating-Point
    Arithmetic). The caller keeps ``2**-900 <= size <= 1``: then
    |x / size| >= |x| and, below 2**20 voxels, no step underflows or
    overflows. -2 marks a point beyond +-2**20 voxels.
    """
    for u in range(n):
        qx = _fma_quotient(bx[u], size, inv)
        qy = _fma_quotient(by[u], size, inv)
        qz = _fma_quotient(bz[u], size, inv)
        vx, vy, vz = np.floor(qx), np.floor(qy), np.floor(qz)
        sure = max(abs(vx), abs(vy), abs(vz)) < INDEX_OFFSET  # False for NaN
        keys[u] = _key(vx, vy, vz, sure, bz[u])


@njit(inline="always")
def _row_depths(depth, v, scale, inv_scale, min_depth, max_depth, bz):
    """``bz[:W]``: the depths ``z`` of image row ``v``, NaN for an invalid pixel.

    ``inv_scale`` > 0 (from :func:`uint16_reciprocal`) replaces the division by
    ``scale`` with its exact multiply-and-FMA form.
    """
    if inv_scale > 0.0:
        for u in range(depth.shape[1]):
            d = np.float64(depth[v, u])
            bz[u] = _z_or_nan(d, _fma_quotient(d, scale, inv_scale), min_depth, max_depth)
    else:
        for u in range(depth.shape[1]):
            d = depth[v, u]
            bz[u] = _z_or_nan(d, d / scale, min_depth, max_depth)


@njit(inline="always")
def _chunk_points(points, start, n, bx, by, bz):
    """Copy ``points[start:start + n]`` into ``(bx, by, bz)``."""
    for u in range(n):
        i = start + u
        bx[u], by[u], bz[u] = points[i, 0], points[i, 1], points[i, 2]


@njit(inline="always")
def _divided_key(x, y, z, size):
    """The key of point ``(x, y, z)`` from true divisions; -3 (no key) beyond +-2**20 voxels."""
    vx, vy, vz = np.floor(x / size), np.floor(y / size), np.floor(z / size)
    if not (abs(vx) < INDEX_OFFSET and abs(vy) < INDEX_OFFSET and abs(vz) < INDEX_OFFSET):
        return NO_RUN
    return _key(vx, vy, vz, True, 0.0)


@njit(inline="always")
def _means_in_key_order(sums, counts, keys, m):
    """The means of the ``m`` voxels, sorted by key (packed keys sort lexicographically)."""
    order = argsort_stable(keys[:m])
    out = np.empty((m, 3))
    for j in range(m):
        s = order[j]
        for a in range(3):
            out[j, a] = sums[s, a] / counts[s]
    return out


@njit
def _run_means(
    depth,
    points,
    use_image,
    fx,
    fy,
    cx,
    cy,
    scale,
    inv_scale,
    min_depth,
    max_depth,
    pose,
    use_pose,
    size,
    bits,
    stride,
):
    """Voxel means of ``points`` or of ``depth``'s points; returns (means, status).

    Rows (image rows, or chunks of points) are first turned into coordinates
    (:func:`_row_depths` and the back-projection; :func:`_chunk_points`) and voxel
    keys (:func:`_keys_by_quotient` or :func:`_keys`) by branch-free loops; a
    scalar loop then follows runs of equal keys and adds each finished run to
    its voxel in an open-addressing hash table (linear probing): ``table``
    maps a slot to its voxel's key, ``slots`` to the voxel's row of ``sums``,
    ``counts`` and ``keys``. The table has ``2**bits`` slots and holds up to
    half as many voxels: status TABLE_FULL asks for a retry with more bits
    (arrays are never reallocated inside the loop: numba would then refcount
    them per pixel).

    The steps are inlined functions of few arrays: numba still counts
    references to every array argument of an inlined call. Per row that is
    some hundreds of atomic operations a frame, yet the back-projection as a
    step of eight arrays cost 3 % of the kernel (two steps of four, 2 %), so
    it is written out; per run it is thousands, and the hash insertion as an
    inlined step of its five arrays made the kernel 0.4 ms (45 %) slower on a
    TUM frame, so it is written out too.
    """
    chunk = depth.shape[1] if use_image else 4096
    nrows = depth.shape[0] if use_image else (points.shape[0] + chunk - 1) // chunk
    xf, yf, col, row = _rays(depth.shape[0], depth.shape[1], fx, fy, cx, cy, pose, stride)
    t0, t1, t2 = pose[0, 3], pose[1, 3], pose[2, 3]
    inv = 1.0 / size
    by_quotient = 2.0**-900 <= size <= 1.0
    bx, by, bz = np.empty(chunk), np.empty(chunk), np.empty(chunk)
    rkeys = np.empty(chunk, np.int64)
    cap = 1 << bits
    table = np.empty(cap, np.int64)
    table[:] = EMPTY
    slots = np.empty(cap, np.int64)
    sums = np.empty((cap // 2, 3))
    counts = np.empty(cap // 2, np.int64)
    keys = np.empty(cap // 2, np.int64)
    m = 0
    cur = NO_RUN  # key of the current run's voxel
    sx = sy = sz = 0.0
    cnt = 0
    for v in range(nrows + 1):
        final = v == nrows  # one extra step flushes the last run
        n = 1
        if not final and use_image:
            n = depth.shape[1]
            _row_depths(depth, v, scale, inv_scale, min_depth, max_depth, bz)
            if use_pose:  # back-projection (written out: see above)
                r0, r1, r2 = row[v, 0], row[v, 1], row[v, 2]
                for u in range(n):
                    z = bz[u]
                    bx[u] = z * (col[u, 0] + r0) + t0
                    by[u] = z * (col[u, 1] + r1) + t1
                    bz[u] = z * (col[u, 2] + r2) + t2
            else:
                yv = yf[v]
                for u in range(n):
                    bx[u] = xf[u] * bz[u]
                    by[u] = yv * bz[u]
        elif not final:
            n = min(chunk, points.shape[0] - v * chunk)
            _chunk_points(points, v * chunk, n, bx, by, bz)
        if not final and by_quotient:
            _keys_by_quotient(bx, by, bz, n, size, inv, rkeys)
        elif not final:
            _keys(bx, by, bz, n, size, inv, rkeys)
        for u in range(n):
            key = EMPTY
            if not final:
                key = rkeys[u]
                # an invalid pixel continues the current run and adds -0.0, which
                # leaves every sum as it is, to the bit: no branch mispredicted at
                # each edge of a hole in the image (5 % of the kernel on TUM frames)
                valid = key != -1
                key = key if valid else cur
                if key == cur:  # first, as most pixels continue a run
                    sx += bx[u] if valid else -0.0
                    sy += by[u] if valid else -0.0
                    sz += bz[u] if valid else -0.0
                    cnt += 1 if valid else 0
                    continue
                if key == -2:  # rare: decide by the division
                    key = _divided_key(bx[u], by[u], bz[u], size)
                    if key == NO_RUN:
                        return np.empty((0, 3)), OUT_OF_RANGE
                if key == cur:
                    sx += bx[u]
                    sy += by[u]
                    sz += bz[u]
                    cnt += 1
                    continue
            if cnt > 0:  # add the finished run to its voxel (written out: see above)
                g = _hash(cur, bits)
                while table[g] != cur and table[g] != EMPTY:  # linear probing
                    g = (g + 1) & (cap - 1)
                if table[g] == EMPTY:
                    if 2 * (m + 1) > cap:
                        return np.empty((0, 3)), TABLE_FULL
                    table[g] = cur
                    slots[g] = m
                    sums[m, 0] = sums[m, 1] = sums[m, 2] = 0.0
                    counts[m] = 0
                    keys[m] = cur
                    m += 1
                s = slots[g]
                sums[s, 0] += sx
                sums[s, 1] += sy
                sums[s, 2] += sz
                counts[s] += cnt
            if final:
                break
            cur = key
            sx, sy, sz, cnt = bx[u], by[u], bz[u], 1
    return _means_in_key_order(sums, counts, keys, m), OK


@njit
def sorted_voxel_means(points, size):
    """Voxel means by a stable lexicographic sort of float voxel indices (any extent)."""
    n = points.shape[0]
    c = np.floor(points / size)
    order = argsort_stable(c[:, 2].copy())  # three stable sorts: lexicographic order
    order = order[argsort_stable(c[order, 1])]
    order = order[argsort_stable(c[order, 0])]
    out = np.empty((n, 3))
    m = 0
    start = 0
    for t in range(1, n + 1):
        if t < n:
            a, b = order[t], order[start]
            if c[a, 0] == c[b, 0] and c[a, 1] == c[b, 1] and c[a, 2] == c[b, 2]:
                continue
        sx = sy = sz = 0.0
        for q in range(start, t):
            i = order[q]
            sx += points[i, 0]
            sy += points[i, 1]
            sz += points[i, 2]
        cnt = t - start
        out[m, 0], out[m, 1], out[m, 2] = sx / cnt, sy / cnt, sz / cnt
        m += 1
        start = t
    return out[:m].copy()


@njit
def voxel_means(points, size):
    """Mean point of every occupied voxel of ``points`` (n, 3), sorted by voxel index."""
    if points.shape[0] == 0:
        return np.empty((0, 3))
    dummy = np.empty((1, 1))
    dummy[:] = 0.0
    pose = np.eye(4)
    bits = np.int64(INITIAL_BITS)  # not a literal: one compiled variant per path
    while True:
        out, status = _run_means(
            dummy,
            points,
            False,
            1.0,
            1.0,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            np.inf,
            pose,
            False,
            size,
            bits,
            np.int64(1),
        )
        if status == OK:
            return out
        if status == OUT_OF_RANGE:
            return sorted_voxel_means(points, size)
        bits += 3


@njit
def depth_voxel_means(
    depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose, use_pose, size, inv_scale, stride
):
    """``voxel_means(backproject(...), size)`` without the (n, 3) intermediate.

    ``inv_scale``: :func:`uint16_reciprocal` of ``scale`` for a uint16 image
    (faster, same result), else 0; ``stride`` as for :func:`backproject`.
    Returns ``(means, True)``, or ``(empty, False)`` when a voxel index does not
    fit the packed key: the caller then takes :func:`sorted_voxel_means` of the
    back-projected points (a Python-level fallback, so that the first run does
    not compile that rare path).
    """
    bits = np.int64(INITIAL_BITS)  # not a literal: one compiled variant per path
    dummy = np.empty((0, 3))
    dummy[:] = 0.0
    while True:
        out, status = _run_means(
            depth,
            dummy,
            True,
            fx,
            fy,
            cx,
            cy,
            scale,
            inv_scale,
            min_depth,
            max_depth,
            pose,
            use_pose,
            size,
            bits,
            stride,
        )
        if status == OK:
            return out, True
        if status == OUT_OF_RANGE:
            return out, False
        bits += 3
