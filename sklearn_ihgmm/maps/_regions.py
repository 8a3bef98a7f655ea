"""Region queries of a map: the components whose 3-sigma box meets a box or lies near
points, and the part of a map in a box as a fitted mixture.

The bodies of :meth:`GaussianMixtureMap.components_in_box
<sklearn_ihgmm.maps.GaussianMixtureMap.components_in_box>`, ``crop`` and
``components_near``: each function takes the map and reads its rows, asking its
spatial index in 3-D and testing every component's box in any other dimension.
"""

from numbers import Real

import numpy as np

from .._kernels.gaussian import gather_mixture
from .._mixture import set_fitted
from ._rows import OCCUPIED
from ._weights import surface_weights


def three_sigma_boxes(means, covs):
    """Each component's 3-sigma box: mean -+ 3 sqrt(diag(covariance))."""
    ext = 3.0 * np.sqrt(np.diagonal(covs, axis1=1, axis2=2))
    return means - ext, means + ext


def check_box(lower, upper, d):
    """The box's corners as float arrays, or a ValueError naming the bad one."""
    try:  # the common case in a microsecond: Python floats, no numpy reduction
        lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if lo.shape == hi.shape == (d,) and all(
            -np.inf < a <= b < np.inf for a, b in zip(lo.tolist(), hi.tolist())
        ):
            return np.ascontiguousarray(lo), np.ascontiguousarray(hi)
    except (TypeError, ValueError):
        pass
    corners = []
    for name, value in (("lower", lower), ("upper", upper)):
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"{name} must be an array of {d} numbers; got {value!r:.80}."
            ) from None
        if a.shape != (d,):
            raise ValueError(
                f"{name} must have shape ({d},), one coordinate per axis of the map; got {a.shape}."
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite (no NaN or inf); got {a.tolist()}.")
        corners.append(np.ascontiguousarray(a))
    lower, upper = corners
    if np.any(lower > upper):
        raise ValueError(
            f"lower must be at most upper on every axis; got lower {lower.tolist()}, "
            f"upper {upper.tolist()}."
        )
    return lower, upper


def check_points_and_radius(points, radius, d):
    """Query points as a C-contiguous (n_points, d) float array, or a ValueError."""
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"points must be an array of shape (n_points, {d}) of numbers; got {points!r:.80}."
        ) from None
    pts = pts[None] if pts.ndim == 1 else pts
    if pts.ndim != 2 or pts.shape[1] != d:
        raise ValueError(
            f"points must have shape (n_points, {d}) or ({d},), one coordinate per "
            f"axis of the map; got {np.shape(points)}."
        )
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite (no NaN or inf).")
    if (
        isinstance(radius, bool)
        or not isinstance(radius, Real)
        or not np.isfinite(radius)
        or radius < 0
    ):
        raise ValueError(f"radius must be a finite number >= 0; got {radius!r}.")
    return np.ascontiguousarray(pts)


def rows_in_box(gmap, lower, upper):
    """Ascending indices into the map's rows of the occupied components whose
    3-sigma box meets the box (its corners checked by :func:`check_box`)."""
    if gmap._means.shape[1] == 3:
        rows = gmap._spatial_index().box(gmap._means, gmap._covs, lower, upper)
    else:
        lo, hi = three_sigma_boxes(gmap._means, gmap._covs)
        rows = np.flatnonzero(np.all((lo <= upper) & (hi >= lower), axis=1))
    return rows[gmap._kinds[rows] == OCCUPIED] if gmap._n_free else rows


def crop(gmap, model, lower, upper):
    """Fit ``model`` (unfitted, of the map's estimator class) to the map's occupied
    components that meet the box, their masses as ``masses_``."""
    reg = float(getattr(model, "reg_covar", 1e-6))
    # what fitted_from_params(cls, weights, means, covs) builds, without checking
    # the map's own rows and the class's default parameters again: the query,
    # the rows, their weights and precisions in one kernel call
    state = gmap._masses, gmap._means, gmap._covs
    if gmap._means.shape[1] == 3:
        found = gmap._spatial_index().mixture(*state, gmap._kinds, OCCUPIED, lower, upper, reg)
    else:
        found = gather_mixture(rows_in_box(gmap, lower, upper), *state, reg)
    masses, weights, means, covs, prec_chol, precs = found
    if masses.shape[0] == 0:
        raise ValueError(
            f"The box from {lower.tolist()} to {upper.tolist()} meets no component "
            "of the map: there is no mixture to crop (components_in_box is empty "
            "there)."
        )
    if gmap.weights == "surface":
        weights = surface_weights(masses, means, covs, gmap._grid())
    set_fitted(model, weights, means, covs, prec_chol, precs)
    model.masses_ = masses
    return model


def components_near(gmap, pts, radius):
    """CSR ``indptr, indices`` of the occupied components within ``radius`` of each
    point (points and radius checked by :func:`check_points_and_radius`)."""
    if gmap._means.shape[1] == 3:
        indptr, rows = gmap._spatial_index().near(gmap._means, gmap._covs, pts, float(radius))
        if not gmap._n_free:
            return indptr, rows
        occupied = gmap._kinds[rows] == OCCUPIED
        point = np.repeat(np.arange(pts.shape[0]), np.diff(indptr))
        counts = np.bincount(point[occupied], minlength=pts.shape[0])
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return indptr, gmap._to_occupied(rows[occupied])
    lo, hi = three_sigma_boxes(gmap._means, gmap._covs)
    found = []
    for p in pts:
        gap = np.maximum(np.maximum(lo - p, 0.0), p - hi)
        found.append(np.flatnonzero((gap * gap).sum(axis=1) <= radius * radius))
    indptr = np.zeros(len(found) + 1, dtype=np.int64)
    indptr[1:] = np.cumsum([f.shape[0] for f in found])
    return indptr, np.concatenate(found).astype(np.int64)
