"""Euclidean segmentation: points -> segments (the paper's pretreatment, section IV-A).

Two points are linked when they are closer than a distance (0.3 m in the paper);
a segment is a connected component of that graph, compressed on its own by the
hierarchy. :func:`euclidean_segments` is the public function (also importable
from :mod:`sklearn_ihgmm.depth`, where it was first); ``segment_labels`` is the
same for points and a distance that are checked already (the estimator's path).
"""

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ._checks import check_points, check_real
from ._kernels.checks import max_abs_if_finite
from ._kernels.segment import euclidean_labels

__all__ = ["euclidean_segments"]  # segment_labels: for the package (inputs unchecked)

_GRID_LIMIT = 1e7  # the 3-D grid kernel needs |X| / distance below this


def _first_seen(labels):
    """Renumber labels 0..S-1 in order of each label's first occurrence."""
    _, first = np.unique(labels, return_index=True)
    rank = np.empty(first.shape[0], dtype=np.int64)
    rank[np.argsort(first)] = np.arange(first.shape[0])
    return rank[labels]


def _segments_kdtree(X, distance, p=2.0):
    """Any dimension: pairs from a k-d tree, kept when strictly closer than distance."""
    n = X.shape[0]
    # a hair wider than distance, so rounding in the tree never loses a pair
    pairs = cKDTree(X).query_pairs(r=distance * (1 + 1e-9), p=p, output_type="ndarray")
    with np.errstate(over="ignore"):  # differences of huge coordinates: inf, never close
        diff = X[pairs[:, 0]] - X[pairs[:, 1]]
        pairs = pairs[np.einsum("ij,ij->i", diff, diff) < distance * distance]
    graph = sparse.coo_matrix(
        (np.ones(pairs.shape[0], dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n)
    )
    _, labels = connected_components(graph, directed=False)
    return _first_seen(labels)


def euclidean_segments(X, distance=0.3):
    """Label the connected components of points closer than ``distance``.

    Two points are linked when their Euclidean distance is strictly less than
    ``distance``; a segment is a connected component of that graph.

    Parameters
    ----------
    X : array-like of shape (n_points, n_features)
        Finite points, any number of features.
    distance : float, default=0.3
        Link distance, positive (metres for depth-map points).

    Returns
    -------
    labels : ndarray of shape (n_points,), dtype int64
        Segment of each point, numbered 0..S-1 in order of each segment's
        lowest point index (segment 0 holds point 0).

    Raises
    ------
    ValueError
        If ``X`` is not a finite 2-D numeric array with at least one feature,
        if ``distance`` is not a positive finite number, or if ``distance`` is
        so small that ``|X| / distance`` overflows float64.

    Notes
    -----
    Any distance and coordinates in the float64 range are handled (a distance
    outside (1e-150, 1e150) is first brought near 1 by an exact power-of-two
    scaling of the problem). Up to 3 features (and coordinates below 1e7
    distances) a numba grid kernel runs in near-linear time; otherwise a k-d
    tree lists the close pairs, which for dense data at a large distance can
    need much memory.

    Examples
    --------
    >>> from sklearn_ihgmm.segmentation import euclidean_segments
    >>> euclidean_segments([[0.0, 0.0], [5.0, 0.0], [0.2, 0.0], [5.1, 0.0]], distance=0.3)
    array([0, 1, 0, 1])
    """
    distance = check_real(distance, "distance", positive=True)
    return segment_labels(check_points(X, "X"), distance)


def segment_labels(X, distance):
    """:func:`euclidean_segments` of points and a distance that are already checked.

    ``X`` must be a finite float64 C array (see ``_checks.check_points``) and
    ``distance`` a positive finite float; the estimator calls this on its validated
    input.
    """
    n, d = X.shape
    if n == 0:
        return np.empty(0, dtype=np.int64)
    if not 1e-150 < distance < 1e150:
        # distance**2 would underflow (or overflow): scale the problem by a power of
        # two, which is exact, so that the distance is about 1
        X, distance = _rescaled(X, distance)
    top = max_abs_if_finite(X)  # X is finite here
    if top > 1e300:  # the k-d tree's box widths would overflow: scale down, exactly
        k = int(np.frexp(top)[1]) - 996
        with np.errstate(under="ignore"):
            X, distance = np.ldexp(X, -k), float(np.ldexp(distance, -k))
        top = max_abs_if_finite(X)
    if d <= 3 and top < _GRID_LIMIT * distance:
        if d < 3:  # zero coordinates change no distance
            X = np.concatenate([X, np.zeros((n, 3 - d))], axis=1)
        return euclidean_labels(X, distance)
    # beyond 1e150 the k-d tree's squared distances would overflow: use the max-norm
    # there (never larger than the Euclidean one, so no close pair is lost)
    return _segments_kdtree(X, distance, p=2.0 if top < 1e150 else np.inf)


def _rescaled(X, distance):
    """``(X, distance)`` times the power of two that brings distance into [0.5, 1)."""
    e = int(np.frexp(distance)[1])
    with np.errstate(over="ignore", under="ignore"):
        scaled = np.ldexp(X, -e)
    if not np.all(np.isfinite(scaled)):
        raise ValueError(
            f"distance={distance!r} is too small for coordinates up to "
            f"{np.max(np.abs(X)):.3g}: |X| / distance must stay below about 1e308 "
            "(float64). Use a larger distance, or coordinates in sensible units."
        )
    return scaled, float(np.ldexp(distance, -e))
