"""Fixed points with exactly a Gaussian's mean and covariance.

The map never sees the points its components stand for. Where a rule needs points
(the criterion's merge tests, the surface weights), it scales a fixed pattern by a
component's Cholesky factor and shifts it by its mean: points with exactly that
component's moments.
"""

import numpy as np

from .._kernels.fusion import PROXY_PAIR

_PATTERNS = {}
_PATTERN_TABLES = {}  # d -> (PROXY_PAIR + 1, PROXY_PAIR, d) array: row n holds unit_pattern(n, d)


def pattern_table(d=3):
    """The unit patterns of 4..PROXY_PAIR points in one array, for the merge kernels."""
    table = _PATTERN_TABLES.get(d)
    if table is None:
        table = np.zeros((PROXY_PAIR + 1, PROXY_PAIR, d))
        for n in range(max(4, d + 1), PROXY_PAIR + 1):  # d + 1 points span d dimensions
            table[n, :n] = unit_pattern(n, d)
        _PATTERN_TABLES[d] = table
    return table


def unit_pattern(n, d=3):
    """``n`` fixed points, uniform in a ball, whose mean is 0 and covariance exactly I.

    Scaled by a covariance's Cholesky factor and shifted by a mean, they are points
    with exactly that component's moments (its sufficient statistics), inside its
    2.3-sigma ellipsoid: what the criterion scores in place of the unseen points.
    """
    pattern = _PATTERNS.get((n, d))
    if pattern is None:
        rng = np.random.default_rng(n)
        p = rng.normal(size=(n, d))
        p *= (rng.uniform(0.0, 1.0, (n, 1)) ** (1.0 / d)) / np.linalg.norm(p, axis=1)[:, None]
        p -= p.mean(axis=0)
        pattern = p @ np.linalg.inv(np.linalg.cholesky(p.T @ p / n)).T
        pattern.flags.writeable = False
        _PATTERNS[(n, d)] = pattern
    return pattern
