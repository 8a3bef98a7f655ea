"""Voxel-based scores of a Gaussian mixture against the points it models.

The grid is the paper's (Gao & Dong, 2024, Sec. III-A-3): cells of side
``grid_size`` aligned at integer multiples of it (a point ``p`` is in cell
``floor(p / grid_size)``). With the 3-sigma ellipsoid of every component:

- an *overlap* cell holds a point that lies inside some ellipsoid (count A);
- a *point-only* cell holds points, none inside any ellipsoid (A_point);
- a *model-only* cell holds no point and its centre lies inside some
  ellipsoid (A_model).

``R = 2A / (2A + A_model + A_point)`` and ``coverage = A / (A + A_point)``.
These are 3-D measures: ``X`` must have three columns.
"""

from collections import namedtuple
from numbers import Real

import numpy as np

from ._checks import mixture_arrays
from ._kernels.gaussian import precision_cholesky
from ._kernels.grid import (
    cell_ids_packed,
    ellipsoid_box_covariances,
    in_union,
    in_union_of,
    point_cell_counts,
    union_cell_count,
)

__all__ = [
    "VoxelCounts",
    "voxel_counts",
    "reconstruction_accuracy",
    "coverage_rate",
    "compression_rate",
]


class VoxelCounts(namedtuple("VoxelCounts", ["overlap", "point_only", "model_only", "exact"])):
    """Cell counts behind R and the coverage rate.

    ``exact`` is False when the ellipsoids span more than four million columns
    of cells (a grid far finer than the model), where ``model_only`` is
    estimated from the ellipsoids' volumes instead of counted.
    """

    __slots__ = ()

    @property
    def reconstruction_accuracy(self):
        """``R = 2A / (2A + A_model + A_point)``."""
        return 2.0 * self.overlap / (2.0 * self.overlap + self.model_only + self.point_only)

    @property
    def coverage_rate(self):
        """``A / (A + A_point)``."""
        return self.overlap / (self.overlap + self.point_only)


def point_cells(X, grid_size):
    """Index of each point's cell among the distinct cells, and their centres."""
    ids, centres, ok = cell_ids_packed(X, float(grid_size))
    if ok:
        return ids, centres
    # cells spread over more than 2**21 per axis
    return point_cells_by_numpy(X, grid_size)


def point_cells_by_numpy(X, grid_size):
    """:func:`point_cells` by a lexicographic unique of the float cell indices (they
    may be beyond int64), without a kernel."""
    with np.errstate(over="ignore"):
        keys = np.floor(X / grid_size)
    cells, ids = np.unique(keys, axis=0, return_inverse=True)
    centres = (cells + 0.5) * grid_size
    return np.ascontiguousarray(ids.ravel(), dtype=np.int64), np.ascontiguousarray(centres)


def counts_from_cells(
    covered, cell_ids, centres, means, covariances, prec_chol, grid_size, scratch=None, stamp=0
):
    """VoxelCounts of a mixture on points whose cells and coverage are known.

    ``covered[i]`` tells whether point ``i`` lies in some 3-sigma ellipsoid.
    ``scratch`` and ``stamp`` are as for the kernel ``point_cell_counts``; by
    default a fresh scratch is made.
    """
    if means.shape[0] <= _EVERY_COMPONENT:
        if scratch is None:
            scratch = np.full((2, centres.shape[0]), -1, dtype=np.int64)
        n_cells, n_overlap, n_centre_in = point_cell_counts(
            cell_ids, covered, centres, means, prec_chol, scratch, stamp
        )
    else:  # the same counts, each centre tested against the components near it only
        seen = np.unique(cell_ids)
        n_cells, n_overlap = seen.shape[0], np.unique(cell_ids[covered]).shape[0]
        n_centre_in = np.count_nonzero(in_ellipsoids(centres[seen], means, prec_chol))
    union, exact = union_cell_count(means, covariances, grid_size)
    model_only = max(union - n_centre_in, 0.0)
    return VoxelCounts(int(n_overlap), int(n_cells - n_overlap), model_only, bool(exact))


#: Components up to which a point is tested against every one (above: through an index).
_EVERY_COMPONENT = 64
#: Points per block of the index's candidate lists (their memory).
_BLOCK = 1 << 16


def in_ellipsoids(P, means, prec_chol):
    """Whether each point of ``P`` (n, 3) lies in some component's 3-sigma ellipsoid.

    The Mahalanobis expression of the kernels, so the same answer as the minimum
    over a points x components matrix, in memory of the points' size: with more
    than ``_EVERY_COMPONENT`` components each point is tested only against those
    whose ellipsoid's box holds it, found with a spatial index of the boxes, a
    block of points at a time.
    """
    P = np.ascontiguousarray(P, dtype=np.float64)
    if means.shape[0] <= _EVERY_COMPONENT:
        return in_union(P, means, prec_chol)
    from .maps._index import SpatialIndex

    boxes = ellipsoid_box_covariances(means, prec_chol)
    index = SpatialIndex.build(means, boxes, means.shape[0])
    out = np.empty(P.shape[0], dtype=bool)
    for start in range(0, P.shape[0], _BLOCK):
        block = P[start : start + _BLOCK]
        indptr, rows = index.near(means, boxes, block, 0.0)
        out[start : start + _BLOCK] = in_union_of(block, indptr, rows, means, prec_chol)
    return out


def _components_and_precisions(model):
    """(means, covariances, precisions_cholesky) of a fitted full-covariance mixture."""
    # finite, symmetric, positive definite: the kernels assume it
    _, means, covs = mixture_arrays(model, weighted=False)
    prec = np.empty_like(covs)
    for k in range(covs.shape[0]):
        prec[k] = precision_cholesky(covs[k], 0.0)
    return means, covs, prec


def _validate_points(X, model, grid_size):
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or X.shape[0] == 0:
        raise ValueError(
            "X must be a non-empty (n_points, 3) array of 3-D points: R and the coverage "
            f"rate are voxel measures in 3-D space; got shape {X.shape}."
        )
    if not np.all(np.isfinite(X)):
        raise ValueError("X contains NaN or infinity; drop invalid points first.")
    if (
        isinstance(grid_size, bool)
        or not isinstance(grid_size, Real)
        or not (np.isfinite(grid_size) and grid_size > 0)
    ):
        raise ValueError(f"grid_size must be a positive number of metres; got {grid_size!r}.")
    means, covs, prec = _components_and_precisions(model)
    if means.shape[1] != 3:
        raise ValueError(f"model has {means.shape[1]} features; R needs a 3-D model.")
    return np.ascontiguousarray(X), means, covs, prec


def voxel_counts(X, model, grid_size=0.1):
    """Overlap, point-only and model-only cell counts of ``model`` on ``X``.

    Parameters
    ----------
    X : array-like of shape (n_points, 3)
        The points the model describes.
    model : fitted mixture
        An :class:`~sklearn_ihgmm.IHGaussianMixture` or a
        :class:`sklearn.mixture.GaussianMixture` with full covariances.
    grid_size : float, default=0.1
        Side of the cubic cells, in the units of ``X``.

    Returns
    -------
    counts : VoxelCounts
        ``(overlap, point_only, model_only, exact)``.
    """
    X, means, covs, prec = _validate_points(X, model, grid_size)
    cell_ids, centres = point_cells(X, grid_size)
    covered = in_ellipsoids(X, means, prec)
    return counts_from_cells(covered, cell_ids, centres, means, covs, prec, grid_size)


def reconstruction_accuracy(X, model, grid_size=0.1):
    """Reconstruction accuracy R of a mixture on points (the paper's Eq. 14).

    ``R = 2A / (2A + A_model + A_point)``: 1 when the 3-sigma ellipsoids cover
    exactly the cells that hold points, lower for uncovered points and for
    ellipsoids that reach into empty space.

    Parameters
    ----------
    X : array-like of shape (n_points, 3)
        The points the model describes.
    model : fitted mixture
        An :class:`~sklearn_ihgmm.IHGaussianMixture` or a
        :class:`sklearn.mixture.GaussianMixture` with full covariances.
    grid_size : float, default=0.1
        Side of the cubic cells, in the units of ``X``.

    Returns
    -------
    R : float
        In [0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.mixture import GaussianMixture
    >>> from sklearn_ihgmm.metrics import reconstruction_accuracy
    >>> X = np.random.default_rng(0).normal(scale=0.2, size=(500, 3))
    >>> gm = GaussianMixture(1).fit(X)
    >>> 0.0 < reconstruction_accuracy(X, gm) <= 1.0
    True
    """
    return voxel_counts(X, model, grid_size).reconstruction_accuracy


def coverage_rate(X, model, grid_size=0.1):
    """Share of the point-holding cells that the model covers (the paper's Eq. 13).

    ``coverage = A / (A + A_point)``.

    Parameters
    ----------
    X : array-like of shape (n_points, 3)
        The points the model describes.
    model : fitted mixture
        An :class:`~sklearn_ihgmm.IHGaussianMixture` or a
        :class:`sklearn.mixture.GaussianMixture` with full covariances.
    grid_size : float, default=0.1
        Side of the cubic cells, in the units of ``X``.

    Returns
    -------
    coverage : float
        In [0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.mixture import GaussianMixture
    >>> from sklearn_ihgmm.metrics import coverage_rate
    >>> X = np.random.default_rng(0).normal(scale=0.2, size=(500, 3))
    >>> round(float(coverage_rate(X, GaussianMixture(1).fit(X))), 2)
    0.97
    """
    return voxel_counts(X, model, grid_size).coverage_rate


def compression_rate(X, model):
    """Bytes of the mixture over bytes of the points it replaces.

    Both in float32: ``1 + d + d (d + 1) / 2`` values per component (weight, mean,
    covariance triangle; 10 in 3-D) against ``d`` per point.

    Parameters
    ----------
    X : array-like of shape (n_points, n_features)
        The points the model describes (usually the voxel-filtered cloud).
    model : fitted mixture
        Anything with ``means_`` of shape (n_components, n_features).

    Returns
    -------
    rate : float
        0.1 means the mixture takes a tenth of the points' bytes.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.mixture import GaussianMixture
    >>> from sklearn_ihgmm.metrics import compression_rate
    >>> X = np.random.default_rng(0).normal(size=(100, 3))
    >>> float(compression_rate(X, GaussianMixture(3).fit(X)))
    0.1
    """
    shape = np.shape(X)
    if len(shape) != 2 or shape[0] == 0 or shape[1] == 0:
        raise ValueError(f"X must be a non-empty (n_points, n_features) array; got shape {shape}.")
    n, d = shape
    try:
        means_shape = np.shape(model.means_)
    except AttributeError as exc:
        raise TypeError(
            f"model must be a fitted mixture with means_; got {type(model).__name__}. Fit it first."
        ) from exc
    if len(means_shape) != 2 or means_shape[1] != d:
        raise ValueError(
            f"model.means_ must have shape (n_components, {d}) to match X; got {means_shape}."
        )
    k = means_shape[0]
    return k * (1 + d + d * (d + 1) // 2) / (n * d)
