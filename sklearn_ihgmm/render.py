"""Expected depth images of a Gaussian mixture seen by a pinhole camera.

A robot that receives a mixture map can turn it back into the depth image a camera
at a given pose would see (for display, for comparison with its own sensor, or for
planning code that wants images). The ray of pixel ``(u, v)`` (column, row; pixel
centres at integer coordinates) is ``t ((u - cx) / fx, (v - cy) / fy, 1)`` in the camera
frame (x right, y down, z forward), so the ray parameter ``t`` *is* the depth ``z``.
Along it, component ``k`` has the squared Mahalanobis distance
``q_k(t) = a t^2 - 2 b t + c``, a parabola with minimum ``q*`` at ``t* = b / a``, and the
ray meets the component's ``n_sigma`` ellipsoid ``q <= n_sigma^2`` on the chord
``t* -+ sqrt((n_sigma^2 - q*) / a)``.

Methods
-------
``"mode"`` (default)
    The most likely depth on the ray: ``t*`` of the component with the highest
    peak density on the ray, ``log w_k - log det(Sigma_k) / 2 - q*_k / 2`` (the
    mixture's mode along the ray, neglecting the overlap of the components'
    peaks), among the components whose ``n_sigma`` ellipsoid the ray meets.
``"first"``
    The ellipsoid the ray enters first (smallest entry depth) is the visible
    surface, and the depth is that component's most likely depth on the ray,
    ``t*`` (the middle of its chord): occlusion as in a sensor.
``"entry"``
    The depth at which the ray first enters any ellipsoid: the front of the
    ``n_sigma`` ellipsoids, biased toward the camera by half a chord.

All three cost the same, one pass of a numba kernel. ``"mode"`` is the default
because it is the most accurate on real and synthetic frames (table below): with
``"first"`` and ``"entry"`` the outer shell of a component (where its density is
low) hides the surface behind it wherever ellipsoids overlap at depth
discontinuities, and the error grows quickly with ``n_sigma``; the density term of
``"mode"`` hands such pixels to the component that actually lies there. Its weak
point is a thin, sparse occluder in front of a dense surface.

Each component is only evaluated on the pixels of the exact bounding box of its
ellipsoid's image (from the planes through the camera centre tangent to the
ellipsoid); ``n_sigma`` decides how far the ellipsoids reach, and so trades empty
pixels for overfilled ones. The default 3 is the ellipsoid of
:func:`~sklearn_ihgmm.metrics.reconstruction_accuracy` and of
:func:`~sklearn_ihgmm.mesh.to_trimesh`.

Pixels that no ellipsoid covers (in front of ``near``) are **0**, the "no
measurement" value of depth sensors and of the depth PNGs the package reads, so a
rendered image goes straight back into :func:`~sklearn_ihgmm.depth.depth_to_points`
(with ``depth_scale=1``). Components that contain the camera centre are not drawn
(no visible surface).

Measured
--------
The error against the original frames (MAE, RMSE, pixels left empty or overfilled)
for every method and ``n_sigma`` on TUM and synthetic frames
are measured by ``benchmarks/bench_exchange.py`` and tabled in the documentation
(docs/exchange.rst). TUM pixels without a measurement are mostly near depth edges and
beyond the sensor's range, where the model extends the surfaces; the synthetic room is
closed, so every pixel is valid.

Examples
--------
>>> import numpy as np
>>> from sklearn_ihgmm import IHGaussianMixture
>>> from sklearn_ihgmm.render import render_depth
>>> rng = np.random.default_rng(0)
>>> wall = np.c_[rng.uniform(-1, 1, (2000, 2)), np.full(2000, 2.0)]  # z = 2 m
>>> gmm = IHGaussianMixture().fit(wall)
>>> depth = render_depth(gmm, 50.0, 50.0, 31.5, 23.5, width=64, height=48)
>>> depth.shape, depth.dtype, round(float(depth[24, 32]), 3)
((48, 64), dtype('float64'), 2.0)
"""

import math
from numbers import Real

import numpy as np

from ._checks import check_mixture, check_real, check_rigid_pose, mixture_arrays
from ._kernels.render import ellipsoid_boxes, meets_frustum, render_components
from ._mixture import to_camera_frame

__all__ = ["render_depth", "depth_preview", "RENDER_METHODS"]

#: Method name -> kernel code.
RENDER_METHODS = {"first": 0, "entry": 1, "mode": 2}


#: Largest image render_depth allocates (two float64 buffers of this many pixels).
MAX_PIXELS = 2**28


def _camera(fx, fy, cx, cy, intrinsics):
    if intrinsics is not None:
        from .camera import Intrinsics

        intrinsics = Intrinsics.coerce(intrinsics)
        if any(v is not None for v in (fx, fy, cx, cy)):
            raise ValueError("Pass either fx, fy, cx, cy or intrinsics, not both.")
        return intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    if any(v is None for v in (fx, fy, cx, cy)):
        raise ValueError("Pass the camera: fx, fy, cx and cy, or intrinsics=.")
    return (
        check_real(fx, "fx", positive=True),
        check_real(fy, "fy", positive=True),
        check_real(cx, "cx"),
        check_real(cy, "cy"),
    )


def render_depth(
    model,
    fx=None,
    fy=None,
    cx=None,
    cy=None,
    width=640,
    height=480,
    pose=None,
    *,
    intrinsics=None,
    n_sigma=3.0,
    method="mode",
    near=1e-3,
    far=None,
):
    """Expected depth image of a 3-D Gaussian mixture from a pinhole camera.

    Parameters
    ----------
    model : fitted mixture
        An :class:`~sklearn_ihgmm.IHGaussianMixture`, a
        :class:`sklearn.mixture.GaussianMixture` with full covariances, or a
        :class:`~sklearn_ihgmm.GaussianMixtureMap`; 3-D, in the world frame
        (the camera frame if ``pose`` is None).
    fx, fy, cx, cy : float
        Pinhole intrinsics in pixels; or give ``intrinsics`` instead.
    width, height : int, default=640, 480
        Image size.
    pose : array-like of shape (4, 4) or None, default=None
        Rigid camera-to-world pose of the camera; None renders the model as if in
        the camera frame.
    intrinsics : Intrinsics or str, optional
        Camera intrinsics (or a preset name) instead of ``fx, fy, cx, cy``; its
        ``depth_scale`` is not used (the output is in metres).
    n_sigma : float, default=3.0
        Extent of each component, in standard deviations (the ``n_sigma``
        ellipsoids are what the camera sees).
    method : {"mode", "first", "entry"}, default="mode"
        Depth along each ray; see the module docstring.
    near : float, default=1e-3
        Depths at or below this (metres) are not drawn.
    far : float or None, default=None
        Depths above this (metres) are not drawn; None draws every depth. With a
        finite ``far`` and ``n_sigma <= 3``, a map with a spatial index (a
        :class:`~sklearn_ihgmm.fusion.GaussianMixtureMap`: any model with a
        ``components_in_box(lower, upper)`` method) is asked only for the
        components near the view, and those whose ellipsoid misses the view's
        frustum between ``near`` and ``far`` are left out before anything else is
        computed: the time follows what the camera sees, not the size of the map, and
        the image is the same to the last bit as the one drawn from every component.

    Returns
    -------
    depth : ndarray of shape (height, width), dtype float64
        Depth ``z`` in the camera frame, metres; 0 where the model leaves the
        pixel empty.

    See Also
    --------
    sklearn_ihgmm.datasets.render_depth_image : the depth image of a triangle *mesh*
        (synthetic sensor data, uint16 in sensor units), not of a mixture.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm import IHGaussianMixture
    >>> from sklearn_ihgmm._mixture import fitted_from_params
    >>> from sklearn_ihgmm.render import render_depth
    >>> gmm = fitted_from_params(IHGaussianMixture, [1.0], [[0.0, 0.0, 2.0]],
    ...                          [np.diag([0.01, 0.01, 0.0025])])  # sigma_z = 5 cm
    >>> d = render_depth(gmm, 20.0, 20.0, 10.0, 10.0, width=21, height=21, n_sigma=3.0,
    ...                  method="entry")
    >>> round(float(d[10, 10]), 6), float(d[0, 0])  # 2 - 3 x 0.05 on the central ray
    (1.85, 0.0)
    """
    if method not in RENDER_METHODS:
        raise ValueError(f"method must be one of {sorted(RENDER_METHODS)}; got {method!r}.")
    fx, fy, cx, cy = _camera(fx, fy, cx, cy, intrinsics)
    for name, v in (("width", width), ("height", height)):
        if (
            isinstance(v, bool)
            or not isinstance(v, Real)
            or not math.isfinite(v)
            or int(v) != v
            or int(v) < 1
        ):
            raise ValueError(f"{name} must be a positive integer; got {v!r}.")
    width, height = int(width), int(height)
    if width * height > MAX_PIXELS:
        raise ValueError(
            f"A {width}x{height} image is too large to render ({width * height} pixels, "
            f"at most {MAX_PIXELS}); render it in tiles (cx, cy shifted) instead."
        )
    n_sigma = check_real(n_sigma, "n_sigma", positive=True)
    near = check_real(near, "near", nonnegative=True)
    far = np.inf if far is None else check_real(far, "far")
    if far <= near:
        raise ValueError(f"far must be greater than near = {near!r}; got {far!r}.")
    camera = (fx, fy, cx, cy, width, height)
    if far < np.inf and n_sigma <= 3.0 and callable(getattr(model, "components_in_box", None)):
        visible = _visible_components(model, pose, camera, near, far, n_sigma)
        if visible is None:
            return np.zeros((height, width))
        weights, means, covs = visible
    else:
        weights, means, covs = mixture_arrays(model)
        if means.shape[1] != 3:
            raise ValueError(
                f"render_depth needs a 3-D model; this one has {means.shape[1]} features."
            )
        if pose is not None:
            weights, means, covs = to_camera_frame(weights, means, covs, pose)
    precs = np.ascontiguousarray(np.linalg.inv(covs))
    precs = 0.5 * (precs + np.swapaxes(precs, 1, 2))
    with np.errstate(divide="ignore"):
        scores = np.log(weights) - 0.5 * np.linalg.slogdet(covs)[1]
    boxes = ellipsoid_boxes(means, covs, n_sigma, fx, fy, cx, cy, width, height, near)
    return render_components(
        means,
        np.ascontiguousarray(precs),
        scores,
        boxes,
        n_sigma,
        fx,
        fy,
        cx,
        cy,
        width,
        height,
        near,
        far,
        RENDER_METHODS[method],
    )


#: Relative slack of the frustum test (far above rounding): it keeps, never drops.
_FRUSTUM_SLACK = 1e-9


def _frustum(pose, camera, near, far):
    """World-frame corners (8, 3) of the view between ``near`` and ``far`` and its six
    planes ``normals @ x >= offsets`` (the pixel centres' rays bound it)."""
    fx, fy, cx, cy, width, height = camera
    R, t = (np.eye(3), np.zeros(3)) if pose is None else check_rigid_pose(pose)
    x0, x1 = -cx / fx, (width - 1 - cx) / fx
    y0, y1 = -cy / fy, (height - 1 - cy) / fy
    corners = np.array([[x * z, y * z, z] for z in (near, far) for x in (x0, x1) for y in (y0, y1)])
    # camera frame: x >= x0 z, x <= x1 z, the same in y, z <= far, z >= near
    normals = np.array(
        [
            [1.0, 0.0, -x0],
            [-1.0, 0.0, x1],
            [0.0, 1.0, -y0],
            [0.0, -1.0, y1],
            [0.0, 0.0, -1.0],
            [0.0, 0.0, 1.0],
        ]
    )
    offsets = np.array([0.0, 0.0, 0.0, 0.0, -far, near])
    # in the world: n_c . R^T (x - t) >= d  <=>  (R n_c) . x >= d + (R n_c) . t
    world_normals = np.ascontiguousarray(normals @ R.T)
    return corners @ R.T + t, world_normals, offsets + world_normals @ t


def _visible_components(model, pose, camera, near, far, n_sigma):
    """``(weights, means, covariances)`` in the camera frame of the components of an
    indexed map that may reach the view, as :func:`render_depth` would compute them from
    the whole map (the same numbers to the last bit), or None if there are none."""
    corners, normals, offsets = _frustum(pose, camera, near, far)
    pad = _FRUSTUM_SLACK * (1.0 + np.abs(corners).max())
    lower, upper = corners.min(axis=0) - pad, corners.max(axis=0) + pad
    # every component whose n_sigma <= 3 ellipsoid meets the view has its 3-sigma box in here
    index = np.asarray(model.components_in_box(lower, upper), dtype=np.int64)
    if index.shape[0] == 0:
        return None
    means = np.asarray(model.means_, dtype=np.float64)
    if means.ndim != 2 or means.shape[1] != 3:
        raise ValueError(
            f"render_depth needs a 3-D model; this one has means of shape {means.shape}."
        )
    means = np.ascontiguousarray(means[index])
    covs = np.ascontiguousarray(np.asarray(model.covariances_, dtype=np.float64)[index])
    rows = meets_frustum(means, covs, normals, offsets, n_sigma, _FRUSTUM_SLACK)
    if rows.shape[0] == 0:
        return None
    # the weights as mixture_arrays and to_camera_frame normalise them (two, three times)
    rounds = 2 if pose is None else 3
    drawn = getattr(model, "_drawn_weights", None)  # a map's: the drawn ones only
    if drawn is not None:
        weights = drawn(index[rows], rounds)
    else:
        weights = np.asarray(model.weights_, dtype=np.float64)
        if not (np.all(np.isfinite(weights)) and np.all(weights >= 0) and weights.sum() > 0):
            raise ValueError(
                "model is not a valid Gaussian mixture: its weights_ must be finite and "
                "non-negative with a positive sum."
            )
        for _ in range(rounds):
            weights = weights / weights.sum()
        weights = weights[index[rows]]
    uniform = np.full(rows.shape[0], 1.0 / rows.shape[0])  # checked, then not used
    _, means, covs = check_mixture(uniform, means[rows], covs[rows])
    if pose is not None:
        _, means, covs = to_camera_frame(uniform, means, covs, pose)
    return weights, means, covs


# Turbo colour map (Mikhailov, Google AI blog 2019, Apache 2.0): its polynomial fit,
# coefficients of 1, x, ..., x^5 for red, green and blue
_TURBO = np.array(
    [
        [0.13572138, 4.61539260, -42.66032258, 132.13108234, -152.94239396, 59.28637943],
        [0.09140261, 2.19418839, 4.84296658, -14.18503333, 4.27729857, 2.82956604],
        [0.10667330, 12.64194608, -60.58204836, 110.36276771, -89.90310912, 27.34824973],
    ]
)


def depth_preview(depth):
    """A colour picture of a depth image, for people: near red, far blue, empty black.

    A 16-bit depth PNG looks black in an image viewer (its values are small
    next to 65535); this maps the filled pixels' depths, from their 1st to
    their 99th percentile, onto the Turbo colour map.

    Parameters
    ----------
    depth : array-like of shape (H, W)
        Depths in any unit; 0, negative and non-finite values are empty.

    Returns
    -------
    rgb : ndarray of shape (H, W, 3), dtype uint8

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.render import depth_preview
    >>> rgb = depth_preview(np.array([[0.0, 1.0], [2.0, 3.0]]))
    >>> rgb.shape, rgb.dtype, rgb[0, 0].tolist()
    ((2, 2, 3), dtype('uint8'), [0, 0, 0])
    """
    z = np.asarray(depth, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"depth must be one image of shape (H, W); got shape {z.shape}.")
    filled = np.isfinite(z) & (z > 0)
    rgb = np.zeros(z.shape + (3,), np.uint8)
    if not filled.any():
        return rgb
    lo, hi = np.percentile(z[filled], [1, 99])
    x = (hi - z[filled]) / (hi - lo) if hi > lo else np.full(int(filled.sum()), 0.5)
    x = np.clip(x, 0.0, 1.0)  # 1 (red) near, 0 (blue) far
    powers = x[:, None] ** np.arange(6)
    rgb[filled] = np.rint(255 * np.clip(powers @ _TURBO.T, 0.0, 1.0)).astype(np.uint8)
    return rgb
