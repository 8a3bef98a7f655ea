"""One stable argsort for every kernel, and integer ranges (numba kernels).

numba's ``np.argsort`` compiles its generic quicksort or mergesort (and the
string handling of ``kind=``) again for every key type and memory layout it
meets: a quarter of a minute of the first run's compile time for the package's
sorts. Every sort here is stable, so where a kernel used quicksort the ties it
may reorder are ones whose order the kernel's result does not depend on (unique
keys, or counts per key), and where it used mergesort the order is the same.
"""

import numpy as np

from ._jit import njit

RUN = 16  # insertion-sorted runs, then bottom-up merges


@njit
def argsort_stable(a):
    """Indices that sort the 1-D array ``a`` ascending; equal keys keep their order.

    Same result as ``np.argsort(a, kind="stable")`` for keys without NaN. The keys
    travel with their indices (no gather ``a[index]`` per comparison), so the merges
    read memory in order.
    """
    n = a.shape[0]
    src = np.arange(n)
    keys = a.copy()
    if n < 2:
        return src
    for s in range(0, n, RUN):
        e = min(s + RUN, n)
        for i in range(s + 1, e):
            v = src[i]
            key = keys[i]
            j = i - 1
            while j >= s and keys[j] > key:
                src[j + 1] = src[j]
                keys[j + 1] = keys[j]
                j -= 1
            src[j + 1] = v
            keys[j + 1] = key
    if n <= RUN:
        return src
    dst = np.empty(n, np.int64)
    kdst = np.empty_like(keys)
    width = RUN
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if keys[j] < keys[i]:  # strictly less: the left run wins ties
                    dst[k] = src[j]
                    kdst[k] = keys[j]
                    j += 1
                else:
                    dst[k] = src[i]
                    kdst[k] = keys[i]
                    i += 1
                k += 1
            while i < mid:
                dst[k] = src[i]
                kdst[k] = keys[i]
                i += 1
                k += 1
            while j < hi:
                dst[k] = src[j]
                kdst[k] = keys[j]
                j += 1
                k += 1
        src, dst = dst, src
        keys, kdst = kdst, keys
        width *= 2
    return src


# numba's own ``a.min()`` and ``a.max()`` compile for every array layout they meet
# (with an empty-array error message each): a second of the first run, for two loops.
@njit
def int_range(a):
    """``(min, max)`` of a non-empty 1-D int64 array, in one pass."""
    lo = hi = a[0]
    for i in range(1, a.shape[0]):
        v = a[i]
        if v < lo:
            lo = v
        elif v > hi:
            hi = v
    return lo, hi


@njit
def column_range(c, j):
    """``(min, max)`` of column ``j`` of a 2-D int64 array with at least one row."""
    lo = hi = c[0, j]
    for i in range(1, c.shape[0]):
        v = c[i, j]
        if v < lo:
            lo = v
        elif v > hi:
            hi = v
    return lo, hi
