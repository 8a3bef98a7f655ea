"""One-pass checks of frame-sized arrays (numba).

Each replaces two or three numpy reductions, with their temporaries, by one
loop: a few microseconds a frame.
"""

import numpy as np

from ._jit import njit


@njit
def max_abs_if_finite(X):
    """The largest ``|x|`` of the 2-D array ``X``, or NaN if some value is NaN or inf."""
    top = 0.0
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            x = X[i, j]
            if not np.isfinite(x):
                return np.nan
            top = max(top, abs(x))
    return top


@njit
def indexable(means, size):
    """Whether every coordinate of ``means`` and its voxel index ``x / size`` are finite."""
    for x in means.flat:
        if not np.isfinite(x / size):  # NaN or inf for a non-finite x, too
            return False
    return True


@njit
def column_bounds(X):
    """``(X.min(axis=0), X.max(axis=0))`` of a non-empty 2-D array in one pass."""
    lo = X[0].copy()
    hi = X[0].copy()
    for i in range(1, X.shape[0]):
        for j in range(X.shape[1]):
            x = X[i, j]
            if x < lo[j]:
                lo[j] = x
            if x > hi[j]:
                hi[j] = x
    return lo, hi
