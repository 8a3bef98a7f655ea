"""Depth-image pretreatment: back-projection and voxel filter (a frame -> points).

The paper's pretreatment (section IV-A) turns a depth image into a point
cloud and keeps the mean point of every occupied voxel; the Euclidean
segmentation that follows is :mod:`sklearn_ihgmm.segmentation` (its
:func:`euclidean_segments` is also importable from here, as before). The
functions here are public for users who hold point clouds already;
:class:`DepthMapTransformer` does both steps in one fused pass for pipelines.
"""

from numbers import Integral, Real

import numpy as np
from scipy import sparse
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from ._checks import (
    bare_array_checked,
    check_affine_pose,
    check_points,
    check_real,
    kernel_array,
    plain_params_key,
    validate_params_once,
)
from ._compat import Interval, check_feature_names_in, fit_context
from ._kernels.checks import indexable
from ._kernels.voxel import (
    backproject,
    depth_voxel_means,
    has_valid_pixel,
    sorted_voxel_means,
    uint16_reciprocal,
    voxel_means,
)
from ._plausible import warn_if_implausible
from .segmentation import euclidean_segments  # noqa: F401  (re-exported: defined here at first)

__all__ = ["depth_to_points", "voxel_filter", "euclidean_segments", "DepthMapTransformer"]


def _check_camera(fx, fy, cx, cy, depth_scale, min_depth, max_depth):
    """Validated floats (fx, fy, cx, cy, depth_scale, min_depth, max_depth)."""
    fx = check_real(fx, "fx (focal length in pixels)", positive=True)
    fy = check_real(fy, "fy (focal length in pixels)", positive=True)
    cx = check_real(cx, "cx (principal point column)")
    cy = check_real(cy, "cy (principal point row)")
    depth_scale = check_real(
        depth_scale,
        "depth_scale (stored depth units per metre: 1000 for millimetres, 5000 for TUM, "
        "1 for metres)",
        positive=True,
    )
    min_depth = check_real(min_depth, "min_depth (metres)", nonnegative=True)
    if max_depth is None or (isinstance(max_depth, Real) and max_depth == np.inf):
        max_depth = np.inf
    else:
        max_depth = check_real(max_depth, "max_depth (metres)", positive=True)
        if max_depth <= min_depth:
            raise ValueError(
                f"max_depth={max_depth!r} must be greater than min_depth={min_depth!r}; "
                "no pixel could be kept."
            )
    return fx, fy, cx, cy, depth_scale, min_depth, max_depth


def _check_pose(pose):
    """(4x4 float64 pose, whether to apply it); None means the camera frame."""
    if pose is None:
        return np.eye(4), False
    return check_affine_pose(pose), True


_RAY_LIMIT = 1e300  # pixel rays (and their sums in the kernels) stay far from overflow


def _check_rays(shape, camera, pose):
    """A clear error unless every pixel ray ``R ((u - cx) / fx, (v - cy) / fy, 1)`` is finite.

    The kernels compute the rays in float64; a focal length near 0 (e.g. a subnormal),
    a huge principal point or huge pose entries would overflow them into inf and NaN
    points. Costs O(H + W).
    """
    h, w = shape
    fx, fy, cx, cy = camera[:4]
    with np.errstate(all="ignore"):
        xf = np.max(np.abs((np.array([0.0, w - 1.0]) - cx) / fx))
        yf = np.max(np.abs((np.array([0.0, h - 1.0]) - cy) / fy))
        r = np.max(np.abs(pose[:3, :3]), axis=0)  # per column of R (identity without a pose)
        bound = xf * r[0] + yf * r[1] + r[2]
    if not bound < _RAY_LIMIT:
        raise ValueError(
            f"The camera parameters give pixel rays too large for float64: |(u - cx) / fx| "
            f"reaches {xf:.3g} and |(v - cy) / fy| {yf:.3g} for an image of shape {shape} "
            f"(fx={fx!r}, fy={fy!r}, cx={cx!r}, cy={cy!r}), with pose entries up to "
            f"{np.max(np.abs(pose[:3, :3])):.3g}. Check the intrinsics (focal lengths in "
            "pixels, e.g. 525 for a 640x480 Kinect) and the pose."
        )


def _check_finite_points(points, camera):
    """``points`` unless back-projection overflowed float64 (a clear ValueError then)."""
    if not np.all(np.isfinite(points)):
        fx, fy, cx, cy, scale, min_depth, max_depth = camera
        raise ValueError(
            "Back-projecting the depth image overflows float64 (points beyond 1.8e308): "
            f"depth values divided by depth_scale={scale!r} give absurd depths for "
            f"fx={fx!r}, fy={fy!r}, cx={cx!r}, cy={cy!r} and the pose. Check depth_scale "
            "and the camera parameters, or drop such values with max_depth."
        )
    return points


def _check_rank(shape, name):
    """A clear error unless ``shape`` is that of one depth image (H, W)."""
    if len(shape) == 3 and shape[-1] in (3, 4):
        raise ValueError(
            f"{name} has shape {shape}, which looks like a colour image "
            f"({'RGB' if shape[-1] == 3 else 'RGBA'}). Pass the single-channel depth "
            "image of shape (H, W), e.g. from sklearn_ihgmm.io.read_depth_png."
        )
    if len(shape) != 2:
        if len(shape) < 2:
            fix = "Reshape your data to (H, W), e.g. depth.reshape(480, 640)."
        elif len(shape) == 3 and shape[-1] == 1:
            fix = "Drop the channel axis: depth[..., 0]."
        else:
            fix = "Pass the frames one at a time."
        raise ValueError(
            f"{name} must be one depth image of shape (H, W); got an array of shape "
            f"{shape} ({len(shape)}-D). {fix}"
        )


def _check_depth_image(depth, name="depth"):
    """One depth image (H, W) of integers or floats, as a float64 C array."""
    arr = np.asarray(depth)
    _check_rank(arr.shape, name)
    if arr.dtype.kind not in "iuf":
        raise ValueError(
            f"{name} must hold integer or floating-point depth values; got dtype {arr.dtype}."
        )
    if arr.size == 0:
        raise ValueError(f"{name} is empty (shape {arr.shape}).")
    if arr.dtype == np.uint16 and arr.flags.c_contiguous and arr.flags.writeable:
        return arr  # sensors' own format: the kernels read it as is (exact in float64)
    return kernel_array(arr)


def depth_to_points(
    depth, fx, fy, cx, cy, depth_scale=1000.0, *, min_depth=0.0, max_depth=None, pose=None
):
    """Back-project a depth image into 3-D points (pinhole model).

    Pixel ``(v, u)`` (row, column) holding the value ``d`` becomes
    ``z = d / depth_scale``, ``x = z (u - cx) / fx``, ``y = z (v - cy) / fy``
    (camera frame: x right, y down, z forward), then ``R p + t`` if a
    camera-to-world ``pose`` is given.

    Parameters
    ----------
    depth : array-like of shape (H, W)
        One depth image, of any integer or float dtype (e.g. the uint16 values
        of a PNG, or float metres with ``depth_scale=1.0``).
    fx, fy : float
        Focal lengths in pixels, positive.
    cx, cy : float
        Principal point (column, row) in pixels.
    depth_scale : float, default=1000.0
        Stored depth units per metre (1000: millimetres; 5000: TUM RGB-D).
    min_depth : float, default=0.0
        Pixels with ``z <= min_depth`` metres are dropped.
    max_depth : float or None, default=None
        Pixels with ``z > max_depth`` metres are dropped; None keeps all.
    pose : array-like of shape (4, 4) or None, default=None
        Camera-to-world transform ``[[R, t], [0, 0, 0, 1]]`` applied to the
        points, finite, with that last row. ``R`` is applied as given (it is
        not checked to be a rotation), so an affine map also works.

    Returns
    -------
    points : ndarray of shape (n_valid, 3), dtype float64
        One row per valid pixel, in row-major pixel order; always finite.
        Pixels holding 0, a negative value, NaN or +-inf, or whose depth
        ``z`` is outside ``(min_depth, max_depth]`` or not finite (e.g.
        ``value / depth_scale`` overflowing), are dropped (never turned into
        points at the camera centre).

    Raises
    ------
    ValueError
        If the image is not one non-empty (H, W) array of integers or floats
        (colour images, stacks, booleans and object arrays are refused), if a
        camera parameter is not a finite real number in its range, if the
        pose is not a finite 4x4 homogeneous matrix, or if the parameters are
        so extreme that the rays or points overflow float64 (e.g. a focal
        length of 1e-300 pixels).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.depth import depth_to_points
    >>> depth = np.array([[0, 2000], [1000, 0]], dtype=np.uint16)
    >>> depth_to_points(depth, fx=500.0, fy=500.0, cx=0.0, cy=0.0)
    array([[0.004, 0.   , 2.   ],
           [0.   , 0.002, 1.   ]])
    """
    camera = _check_camera(fx, fy, cx, cy, depth_scale, min_depth, max_depth)
    pose, use_pose = _check_pose(pose)
    depth = _check_depth_image(depth)
    _check_rays(depth.shape, camera, pose)
    return _check_finite_points(backproject(depth, *camera, pose, use_pose, 1), camera)


def _voxel_means(points, size):
    """``voxel_means`` of finite points, safe at the ends of the float64 range.

    The voxel index ``floor(p / size)`` must be finite: a ValueError otherwise. When the
    sum of a voxel's points overflows (coordinates near 1e308; the points of one voxel
    share their signs, so the kernel's mean is then inf), numpy redoes the filter with
    means summed as ``p / count``, which cannot overflow.
    """
    n = points.shape[0]
    if n == 0:
        return voxel_means(points, size)
    top = float(np.max(np.abs(points)))
    with np.errstate(over="ignore"):
        cells_ok = np.isfinite(top / size)
    if not cells_ok:
        raise ValueError(
            f"voxel_size={size!r} is too small for points of magnitude up to {top:.3g}: "
            "the voxel indices floor(p / voxel_size) overflow float64. Use a larger "
            "voxel_size, or points in sensible units (metres)."
        )
    out = voxel_means(points, size)
    if np.all(np.isfinite(out)):
        return out
    cells = np.floor(points / size) + 0.0  # + 0.0: -0.0 is cell 0, as for the kernel
    _, inv, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    share = counts[inv]
    return np.stack(
        [np.bincount(inv, points[:, j] / share, minlength=counts.size) for j in range(3)], axis=1
    )


def voxel_filter(points, voxel_size=0.1):
    """Replace the points of every occupied voxel by their mean.

    Voxels are cubes at integer multiples of ``voxel_size``: a point ``p``
    lies in the voxel of index ``floor(p / voxel_size)`` (per axis).

    Parameters
    ----------
    points : array-like of shape (n_points, 3)
        Finite 3-D points.
    voxel_size : float, default=0.1
        Side of the voxels, in the units of ``points``; positive.

    Returns
    -------
    means : ndarray of shape (n_voxels, 3), dtype float64
        The mean point of each occupied voxel, sorted by voxel index
        lexicographically (x index, then y, then z). Finite, for any finite
        points (also near the ends of the float64 range).

    Raises
    ------
    ValueError
        If ``points`` is not a finite (n, 3) numeric array, ``voxel_size`` is
        not a positive finite number, or ``voxel_size`` is so small that a
        voxel index ``|p| / voxel_size`` overflows float64.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.depth import voxel_filter
    >>> voxel_filter([[0.25, 0.0, 0.0], [0.75, 0.5, 0.0], [1.5, 0.0, 0.0]], voxel_size=1.0)
    array([[0.5 , 0.25, 0.  ],
           [1.5 , 0.  , 0.  ]])
    """
    size = check_real(voxel_size, "voxel_size", positive=True)
    points = check_points(points, "points", n_features=3)
    return _voxel_means(points, size)


def _pixels_read(depth, stride):
    """The pixels a ``stride`` reads, as an array the kernels take (no copy for 1)."""
    return (
        depth
        if stride == 1
        else _check_depth_image(np.ascontiguousarray(depth[::stride, ::stride]))
    )


_INPUT_ATTRIBUTES = ("n_features_in_", "feature_names_in_")  # set by the input checks


def _input_attributes(estimator):
    """The attributes the input checks (re)set, as they are before a fit."""
    return {k: estimator.__dict__[k] for k in _INPUT_ATTRIBUTES if k in estimator.__dict__}


def _restore_input_attributes(estimator, before):
    for name in _INPUT_ATTRIBUTES:
        if name in before:
            setattr(estimator, name, before[name])
        else:
            estimator.__dict__.pop(name, None)


def _image_points(depth, camera, pose, use_pose, stride, size):
    """The points of a checked image: voxel means, or every valid pixel's (size None)."""
    pose = np.array(pose)  # writable even if unpickled as a read-only memmap
    depth = _pixels_read(depth, stride)
    if size is None:
        return _check_finite_points(backproject(depth, *camera, pose, use_pose, stride), camera)
    inv_scale = uint16_reciprocal(camera[4]) if depth.dtype == np.uint16 else 0.0
    out, packed = depth_voxel_means(depth, *camera, pose, use_pose, size, inv_scale, stride)
    if not packed:  # a voxel index beyond the packed key: sort the points instead
        out = sorted_voxel_means(backproject(depth, *camera, pose, use_pose, stride), size)
    if not indexable(out, size):
        # rare: points, voxel sums or voxel indices overflow float64; the two-step
        # path then raises a clear error, or scales the sums safely
        points = _check_finite_points(backproject(depth, *camera, pose, use_pose, stride), camera)
        out = _voxel_means(points, size)
    return out


class DepthMapTransformer(TransformerMixin, BaseEstimator):
    """Turn one depth image into voxel-filtered 3-D points.

    The pretreatment of the IH-GMM method: back-project the valid pixels of a
    depth image with the pinhole model (see :func:`depth_to_points`), then
    keep the mean point of every occupied voxel (see :func:`voxel_filter`),
    in one fused pass that never builds the full point cloud.

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels, positive.
    cx, cy : float
        Principal point (column, row) in pixels.
    depth_scale : float, default=1000.0
        Stored depth units per metre: 1000 for millimetre images (Kinect,
        Redwood), 5000 for TUM RGB-D and ICL-NUIM PNGs, 1.0 for float metres.
    min_depth : float, default=0.0
        Pixels with ``z <= min_depth`` metres are dropped.
    max_depth : float or None, default=None
        Pixels with ``z > max_depth`` metres are dropped; None keeps all.
    voxel_size : float or None, default=0.1
        Side of the voxels in metres (the paper uses 0.1); None returns every
        valid pixel's point, unfiltered.
    pose : array-like of shape (4, 4) or None, default=None
        Camera-to-world transform applied to the points; None keeps them in
        the camera frame (x right, y down, z forward).
    pixel_stride : int, default=1
        Read only every ``pixel_stride``-th pixel of every ``pixel_stride``-th
        row (rows and columns 0, s, 2s, ...); 1 reads every pixel. Each pixel
        read becomes exactly the point it gives without a stride. A speed
        option: 2 reads a quarter of the pixels, and the pretreatment takes
        about a third of the time; a 0.1 m voxel still gets many pixels at
        indoor depths, so the fit and R change little (measured in the
        :ref:`user guide <speed_options>`).

    Attributes
    ----------
    image_shape_ : tuple of int
        Shape (H, W) of the image seen in :meth:`fit`.
    n_features_in_ : int
        Image width W; :meth:`transform` requires the same width (the height
        may differ: rows are read as image rows 0..H-1).

    See Also
    --------
    depth_to_points : back-projection alone.
    voxel_filter : voxel means of a point cloud.
    sklearn_ihgmm.camera.Intrinsics : camera presets, see :meth:`from_intrinsics`.

    Notes
    -----
    The parameters are validated, and taken, at :meth:`fit`; :meth:`fit`
    raises if the image has no valid pixel. :meth:`transform` returns an
    empty (0, 3) array for an image without valid pixels.

    The output has one row per occupied voxel, not one per image row, so this
    is not a row-wise transformer; scikit-learn has no tag for that, and these
    common checks cannot apply: ``check_transformer_general`` (asserts as many
    output rows as input rows), ``check_methods_subset_invariance`` and
    ``check_methods_sample_order_invariance`` (compare outputs row by row for
    subsets or permutations of image rows, which move pixels and so change
    the cloud), and ``check_transformer_data_not_an_array`` (runs
    ``check_transformer_general``). NaN pixels are valid input (no
    measurement), declared with the ``allow_nan`` input tag; the output is
    always float64 (``preserves_dtype = ["float64"]``).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.depth import DepthMapTransformer
    >>> depth = np.full((480, 640), 2000, dtype=np.uint16)  # a wall 2 m away
    >>> depth[:, :100] = 0  # no measurement
    >>> points = DepthMapTransformer(525.0, 525.0, 319.5, 239.5).fit_transform(depth)
    >>> points.shape
    (440, 3)
    >>> bool(np.all(points[:, 2] == 2.0))
    True
    """

    _parameter_constraints = {
        "fx": [Interval(Real, 0, None, closed="neither")],
        "fy": [Interval(Real, 0, None, closed="neither")],
        "cx": [Interval(Real, None, None, closed="neither")],
        "cy": [Interval(Real, None, None, closed="neither")],
        "depth_scale": [Interval(Real, 0, None, closed="neither")],
        "min_depth": [Interval(Real, 0, None, closed="left")],
        "max_depth": [Interval(Real, 0, None, closed="right"), None],
        "voxel_size": [Interval(Real, 0, None, closed="neither"), None],
        "pose": ["array-like", None],
        "pixel_stride": [Interval(Integral, 1, None, closed="left")],
    }

    def __init__(
        self,
        fx,
        fy,
        cx,
        cy,
        depth_scale=1000.0,
        *,
        min_depth=0.0,
        max_depth=None,
        voxel_size=0.1,
        pose=None,
        pixel_stride=1,
    ):
        self.fx = fx
        self.fy = fy
        self.cx = cx
        self.cy = cy
        self.depth_scale = depth_scale
        self.min_depth = min_depth
        self.max_depth = max_depth
        self.voxel_size = voxel_size
        self.pose = pose
        self.pixel_stride = pixel_stride

    @classmethod
    def from_intrinsics(cls, intrinsics, **kwargs):
        """Build a transformer from an :class:`~sklearn_ihgmm.camera.Intrinsics`.

        Parameters
        ----------
        intrinsics : Intrinsics or str
            Camera intrinsics, or the name of a preset (e.g. ``"tum_fr1"``).
        **kwargs
            Other parameters (``min_depth``, ``max_depth``, ``voxel_size``, ``pose``,
            ``pixel_stride``).

        Returns
        -------
        transformer : DepthMapTransformer

        Examples
        --------
        >>> from sklearn_ihgmm.depth import DepthMapTransformer
        >>> DepthMapTransformer.from_intrinsics("tum_fr1", voxel_size=0.05)
        DepthMapTransformer(cx=318.6, cy=255.3, depth_scale=5000.0, fx=517.3, fy=516.5,
                            voxel_size=0.05)
        """
        from .camera import Intrinsics

        intrinsics = Intrinsics.coerce(intrinsics)
        return cls(
            intrinsics.fx,
            intrinsics.fy,
            intrinsics.cx,
            intrinsics.cy,
            intrinsics.depth_scale,
            **kwargs,
        )

    def _validate_image(self, X, reset):
        if (
            type(X) is np.ndarray
            and X.ndim == 2
            and X.dtype.kind in "iuf"
            and X.size
            and bare_array_checked(self, X, reset=reset)
        ):
            # the common case, per frame: only the width check of check_array matters
            return _check_depth_image(X, "X")
        if not sparse.issparse(X):  # explain a wrong rank before scikit-learn does
            _check_rank(X.shape if isinstance(X, np.ndarray) else np.asarray(X).shape, "X")
        X = validate_data(self, X, reset=reset, dtype="numeric", ensure_all_finite=False)
        return _check_depth_image(X, "X")

    @fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None):
        """Check the parameters and the depth image.

        Parameters
        ----------
        X : array-like of shape (H, W)
            One depth image, as read (e.g. uint16 PNG values).
        y : None
            Ignored.

        Returns
        -------
        self : DepthMapTransformer
            The fitted transformer.
        """
        before = _input_attributes(self)
        try:
            X, checked, fresh = self._fit_image(X)
            _, camera, _, stride, _ = checked
            # a kernel that stops at the first valid pixel: no image-sized temporaries
            if not has_valid_pixel(_pixels_read(X, stride), *camera[4:]):
                raise self._no_valid_pixel(camera)
        except Exception:
            _restore_input_attributes(self, before)  # a refused image changes nothing
            raise
        self._take(checked, fresh, X, stacklevel=5)
        return self

    @fit_context(prefer_skip_nested_validation=True)
    def fit_transform(self, X, y=None):
        """Fit to the depth image, then return its voxel-filtered points.

        The same as ``fit(X).transform(X)`` in one pass over the image (what a
        ``Pipeline`` calls every frame): the image and the parameters are
        checked once, and "no valid pixel" is seen in the points.

        Parameters
        ----------
        X : array-like of shape (H, W)
            One depth image, as read (e.g. uint16 PNG values).
        y : None
            Ignored.

        Returns
        -------
        points : ndarray of shape (n_points, 3), dtype float64
            As :meth:`transform` returns them.

        Raises
        ------
        ValueError
            As :meth:`fit` and :meth:`transform` raise; a refused image leaves
            the fit as it was.
        """
        before = _input_attributes(self)
        try:
            X, checked, fresh = self._fit_image(X)
            _, camera, (pose, use_pose), stride, voxel_size = checked
            out = _image_points(X, camera, pose, use_pose, stride, voxel_size)
            if out.shape[0] == 0:  # a valid pixel gives a point: as fit's check
                raise self._no_valid_pixel(camera)
        except Exception:
            _restore_input_attributes(self, before)  # a refused image changes nothing
            raise
        self._take(checked, fresh, X, stacklevel=6)  # under set_output's wrapper too
        return out

    def _fit_image(self, X):
        """(checked image, checked parameters, whether they were checked afresh)."""
        X = self._validate_image(X, reset=True)
        # a re-fit with the same plain parameters on an image of the same shape and
        # dtype (a Pipeline's, every frame) reuses the checked parameters: about 0.1 ms
        fit_key = (plain_params_key(self), X.shape, X.dtype)
        checked = getattr(self, "_checked", None)
        fresh = fit_key[0] is None or checked is None or checked[0] != fit_key
        if fresh:
            checked = (fit_key, *self._checked_parameters(X.shape))
        return X, checked, fresh

    @staticmethod
    def _no_valid_pixel(camera):
        _, _, _, _, scale, min_depth, max_depth = camera
        return ValueError(
            f"The depth image has no valid pixel: every value is 0, NaN, inf or outside "
            f"(min_depth, max_depth] = ({min_depth}, {max_depth}] metres after dividing by "
            f"depth_scale={scale}. Check depth_scale and the depth range."
        )

    def _take(self, checked, fresh, X, stacklevel):
        """Take the checked parameters for ``transform`` (scikit-learn takes them at fit).

        ``stacklevel`` of the implausible-camera warning: the caller of ``fit`` or
        ``fit_transform``, past scikit-learn's wrappers.
        """
        _, camera, pose, stride, voxel_size = checked
        if fresh:  # a valid camera that does not fit the image: once per camera and shape
            warn_if_implausible(X, *camera[:5], stacklevel=stacklevel)
        self._checked = checked
        self._camera = camera
        self._pose = pose
        self._stride = stride
        self._voxel_size = voxel_size
        self.image_shape_ = X.shape

    def _checked_parameters(self, shape):
        """(camera, (pose, use_pose), stride, voxel size), validated for images of ``shape``."""
        camera = _check_camera(
            self.fx, self.fy, self.cx, self.cy, self.depth_scale, self.min_depth, self.max_depth
        )
        pose, use_pose = _check_pose(self.pose)
        _check_rays(shape, camera, pose)
        # beyond any image the same as infinite (pixel (0, 0) only), and no int64 overflow
        stride = min(int(self.pixel_stride), 2**40)
        voxel_size = (
            None
            if self.voxel_size is None
            else check_real(self.voxel_size, "voxel_size (metres)", positive=True)  # e.g. 10**400
        )
        return camera, (pose, use_pose), stride, voxel_size

    def _validate_params(self):
        validate_params_once(self, super()._validate_params)  # 0.05 ms a frame otherwise

    def transform(self, X):
        """Back-project the depth image and voxel-filter its points.

        Parameters
        ----------
        X : array-like of shape (H, W)
            One depth image with the width seen in :meth:`fit`.

        Returns
        -------
        points : ndarray of shape (n_points, 3), dtype float64
            Voxel means sorted by voxel index (x, then y, then z), or every
            valid pixel's point in row-major order if ``voxel_size=None``;
            (0, 3) if the image has no valid pixel. Always finite.

        Raises
        ------
        ValueError
            For an image that is not one (H, W) numeric array of the fitted
            width, or when the points (or their voxel indices) overflow
            float64, as in :func:`depth_to_points` and :func:`voxel_filter`.
        """
        if not hasattr(self, "image_shape_"):  # the quick test; scikit-learn's raises
            check_is_fitted(self)
        X = self._validate_image(X, reset=False)
        pose, use_pose = self._pose
        if X.shape != self.image_shape_:  # fit checked its own shape; the height may differ
            _check_rays(X.shape, self._camera, pose)
        return _image_points(X, self._camera, pose, use_pose, self._stride, self._voxel_size)

    def get_feature_names_out(self, input_features=None):
        """Names of the output columns: ``["x", "y", "z"]``.

        Parameters
        ----------
        input_features : array-like of str or None, default=None
            Ignored apart from validation against the fitted input.

        Returns
        -------
        feature_names_out : ndarray of str objects
        """
        check_is_fitted(self)
        check_feature_names_in(self, input_features)
        return np.asarray(["x", "y", "z"], dtype=object)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = True  # NaN (and inf) pixels mean "no measurement"
        tags.transformer_tags.preserves_dtype = ["float64"]  # points are float64, always
        # No tag says "output rows are not input rows" (scikit-learn 1.9): the checks
        # that assume a row-wise mapping are listed as not applicable in the docstring.
        return tags
