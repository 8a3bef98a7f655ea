"""Frame intake: a frame given to :meth:`GaussianMixtureMap.add
<sklearn_ihgmm.maps.GaussianMixtureMap.add>` as the components the map fuses.

A fitted model is posed and checked; a depth image is voxel filtered and fitted with
the map's estimator; either one's free space (``free_space=``) is computed or posed.
Each component gets its mass (points it stands for) and kind (surface or free space).
"""

from numbers import Real

import numpy as np
from sklearn.base import clone

from .._checks import check_mixture
from .._mixture import transform_params
from ..camera import Intrinsics
from ._rows import FREE, OCCUPIED


def frame(gmap, model_or_depth, pose, intrinsics, n_points, free_space):
    """The frame's ``(masses, means, covariances, kinds)`` in the world frame, checked
    (exactly symmetric covariances), without its zero-mass components; ``kinds`` is
    None when all are surfaces. ``gmap`` gives the parameters and the mean frame mass."""
    free = None
    intr = intrinsics if intrinsics is not None else gmap.intrinsics
    if hasattr(model_or_depth, "means_") and hasattr(model_or_depth, "covariances_"):
        model = model_or_depth
        if free_space is not None and free_space is not False:
            free = free_of_model(free_space, pose)
    else:
        if free_space is not None and free_space is not False:
            free = free_of_depth(
                model_or_depth, free_space, pose, intr, gmap.min_depth, gmap.max_depth
            )
        model = fit_depth(model_or_depth, pose, camera(intr), gmap)
        pose = None  # the points were posed already
    weights = np.asarray(model.weights_, dtype=float) / np.sum(model.weights_)
    if pose is not None:  # checks the parameters, as check_mixture does
        weights, means, covs = transform_params(weights, model.means_, model.covariances_, pose)
    else:
        weights, means, covs = check_mixture(weights, model.means_, model.covariances_)
    total = getattr(gmap, "_frame_mass_total", 0.0)
    mean_mass = gmap._frame_mass_total / gmap._n_frames if total > 0 else None
    masses = frame_masses(model, weights, n_points, mean_mass)
    keep = masses > 0  # a zero-weight component stands for no point: nothing to add
    if not keep.any():
        raise ValueError(
            "The frame's components all have zero mass (weights times "
            "n_points); there is nothing to add."
        )
    masses, means, covs = masses[keep], means[keep], covs[keep]
    kinds = None
    if free is not None and free[0].shape[0]:
        if means.shape[1] != 3:
            raise ValueError(f"free_space needs a 3-D frame; this one has {means.shape[1]}.")
        kinds = np.repeat(np.array([OCCUPIED, FREE], np.uint8), [masses.shape[0], len(free[0])])
        masses, means, covs = (np.concatenate([a, b]) for a, b in zip((masses, means, covs), free))
    return masses, means, covs, kinds


def camera(intrinsics):
    """The camera of a depth image: an Intrinsics, a preset name, or a ValueError."""
    if intrinsics is None:
        raise ValueError(
            "A depth image needs camera intrinsics: pass intrinsics= to add() or to "
            "GaussianMixtureMap (an Intrinsics or a preset name such as 'tum_fr1')."
        )
    return Intrinsics.preset(intrinsics) if isinstance(intrinsics, str) else intrinsics


def fit_depth(depth, pose, camera, gmap):
    """A fit of a depth image's voxel-filtered world points with (a clone of) the map's
    estimator, the filter and depth range the map's parameters."""
    from .._estimator import IHGaussianMixture
    from ..depth import DepthMapTransformer

    transformer = DepthMapTransformer.from_intrinsics(
        camera,
        voxel_size=gmap.voxel_size,
        pose=pose,
        min_depth=gmap.min_depth,
        max_depth=gmap.max_depth,
    )
    points = transformer.fit_transform(depth)
    est = clone(gmap.estimator) if gmap.estimator is not None else IHGaussianMixture()
    return est.fit(points)


def frame_masses(model, weights, n_points, mean_mass):
    """Points each component stands for: ``weights * n_points``, else the model's own
    sizes, else ``weights`` times the mean frame mass (None: the first frame, 1.0)."""
    if n_points is not None:
        if isinstance(n_points, bool) or not isinstance(n_points, Real) or not n_points > 0:
            raise ValueError(f"n_points must be a positive number; got {n_points!r}.")
        return weights * float(n_points)
    sizes = getattr(model, "masses_", None)  # another map
    if sizes is None:
        sizes = getattr(model, "leaf_sizes_", None)
    if sizes is not None and np.shape(sizes) == weights.shape:
        return np.asarray(sizes, dtype=float)
    if mean_mass is not None:
        return weights * mean_mass
    return weights.copy()


def free_of_depth(depth, free_space, pose, intrinsics, min_depth, max_depth):
    """``free_space_gaussians`` of a depth image, in the world frame."""
    from .free_space import free_space_gaussians

    if free_space is True:
        options = {}
    elif isinstance(free_space, dict):
        options = dict(free_space)
    else:
        raise TypeError(
            "With a depth image, free_space must be True or a dict of "
            f"free_space_gaussians options; got {type(free_space).__name__}."
        )
    for name in ("depth", "intrinsics", "pose"):
        if name in options:
            raise ValueError(
                f"free_space options cannot set {name!r}: add() passes the frame's own."
            )
    options.setdefault("min_depth", min_depth)
    options.setdefault("max_depth", max_depth)
    masses, means, covs = free_space_gaussians(depth, camera(intrinsics), pose=pose, **options)
    keep = masses > 0
    return masses[keep], means[keep], covs[keep]


def free_of_model(free_space, pose):
    """A frame's free-space Gaussians as given with a model, posed and checked."""
    if isinstance(free_space, tuple) and len(free_space) == 3:
        masses, means, covs = free_space
    elif hasattr(free_space, "means_") and hasattr(free_space, "covariances_"):
        if getattr(free_space, "masses_", None) is None:
            raise ValueError(
                "free_space as a fitted mixture needs masses_ (the free space each "
                "component stands for); or pass the tuple (masses, means, covariances)."
            )
        masses, means, covs = free_space.masses_, free_space.means_, free_space.covariances_
    else:
        raise TypeError(
            "With a model, free_space must be the tuple (masses, means, covariances) "
            "of free_space_gaussians or a fitted mixture with masses_; got "
            f"{type(free_space).__name__}."
        )
    masses = np.array(masses, dtype=float).reshape(-1)
    if not np.all(np.isfinite(masses)) or np.any(masses < 0):
        raise ValueError("free_space masses must be finite and at least 0.")
    keep = masses > 0
    if not keep.any():
        return masses[keep], np.zeros((0, 3)), np.zeros((0, 3, 3))
    weights = masses / masses.sum()
    if pose is not None:
        _, means, covs = transform_params(weights, means, covs, pose)
    else:
        _, means, covs = check_mixture(weights, means, covs)
    return masses[keep], means[keep], covs[keep]
