"""One stable argsort for every kernel (numba kernel).

numba's ``np.argsort`` compiles its generic quicksort or mergesort (and the
string handling of ``kind=``) again for every key type and memory layout it
meets: a quarter of a minute of the first run's compile time for the package's
sorts. Every sort here is stable, so where a kernel used quicksort the ties it
may reorder are ones whose order the kernel's result does not depend on (unique
keys, or counts per key), and where it used mergesort the order is the same.
"""

import numpy as np
from numba import njit

RUN = 16  # insertion-sorted runs, then bottom-up merges


@njit(cache=True, nogil=True)
def argsort_stable(a):
    """Indices that sort the 1-D array ``a`` ascending; equal keys keep their order.

    Same result as ``np.argsort(a, kind="stable")`` for keys without NaN.
    """
    n = a.shape[0]
    src = np.arange(n)
    if n < 2:
        return src
    for s in range(0, n, RUN):
        e = min(s + RUN, n)
        for i in range(s + 1, e):
            v = src[i]
            key = a[v]
            j = i - 1
            while j >= s and a[src[j]] > key:
                src[j + 1] = src[j]
                j -= 1
            src[j + 1] = v
    if n <= RUN:
        return src
    dst = np.empty(n, np.int64)
    width = RUN
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if a[src[j]] < a[src[i]]:  # strictly less: the left run wins ties
                    dst[k] = src[j]
                    j += 1
                else:
                    dst[k] = src[i]
                    i += 1
                k += 1
            while i < mid:
                dst[k] = src[i]
                i += 1
                k += 1
            while j < hi:
                dst[k] = src[j]
                j += 1
                k += 1
        src, dst = dst, src
        width *= 2
    return src
