"""Argument checks shared by the modules: one place, one message, for each kind of value.

- :func:`check_real`: a finite real number (optionally positive, non-negative or None);
- :func:`check_rigid_pose` and :func:`check_affine_pose`: camera-to-world transforms,
  rigid (a rotation, within :data:`ROTATION_TOL`, replaced by the nearest rotation) or
  any invertible-or-not affine map ``[[A, t], [0, 0, 0, 1]]``;
- :func:`kernel_array` and :func:`check_points`: the one array layout the numba
  kernels are compiled for;
- :func:`check_mixture` and :func:`mixture_arrays`: the parameters of a full-covariance
  Gaussian mixture, given as arrays or held by a fitted model (duck-typed on
  ``weights_``, ``means_``, ``covariances_``: no estimator class is imported here);
- :func:`validate_params_once`, :func:`plain_params_key` and :func:`bare_array_checked`:
  scikit-learn's per-call parameter and array validation, skipped where it was done
  already (a frame's budget is a few milliseconds).

A leaf module: it imports numpy only.
"""

from numbers import Real

import numpy as np

__all__ = [
    "ROTATION_TOL",
    "SYMMETRY_RTOL",
    "WEIGHT_SUM_TOL",
    "check_affine_pose",
    "check_mixture",
    "check_points",
    "check_real",
    "check_rigid_pose",
    "kernel_array",
    "mixture_arrays",
    "nearest_rotation",
    "bare_array_checked",
    "plain_params_key",
    "validate_params_once",
]

#: Relative tolerance of the symmetry check of covariances.
SYMMETRY_RTOL = 1e-8
#: Tolerance of the weight sum.
WEIGHT_SUM_TOL = 1e-6
#: Largest ``max |R^T R - I|`` of a rigid pose's rotation block: poses stored with 4 to 8
#: digits (a TUM quaternion at 4 decimals, a tracker's 4x4 at 6) reach 1e-4 to 2e-4.
#: Within it ``R`` is replaced by the nearest rotation; beyond it, it is a scaling or shear.
ROTATION_TOL = 1e-3
#: Rotation blocks orthonormal to this are used exactly as given (float64 rotations
#: built from angles or unit quaternions): no rounding is added to them.
_ORTHONORMAL_AS_IS = 1e-12
#: Tolerance of a homogeneous last row [0, ..., 0, 1].
_LAST_ROW_TOL = 1e-6


# ------------------------------------------------------------------- numbers
def check_real(value, name, *, positive=False, nonnegative=False, allow_none=False):
    """``value`` as a finite float, or a ValueError naming ``name``.

    Booleans and non-numbers (strings included) are refused; integers beyond
    float64 (``10**400``) are refused as not finite. ``allow_none`` passes None through.
    """
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a real number, got {value!r:.60}.")
    try:
        value = float(value)
    except OverflowError:  # e.g. an int beyond float64: 10**400
        raise ValueError(f"{name} must be finite, got {value!r:.25}... (beyond float64).") from None
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}.")
    if positive and value <= 0:
        raise ValueError(f"{name} must be positive, got {value!r}.")
    if nonnegative and value < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}.")
    return value


# --------------------------------------------------------------------- poses
def _pose_array(pose, d):
    try:
        arr = np.asarray(pose)
        if arr.dtype.kind not in "iufO":
            raise TypeError(f"dtype {arr.dtype}")
        arr = np.array(arr, dtype=np.float64, order="C")  # a private, writable copy
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(
            f"pose must be a {d + 1}x{d + 1} camera-to-world matrix of real numbers "
            f"[[R, t], [0, 1]]; could not read {type(pose).__name__} {pose!r:.80} as one "
            f"numeric matrix ({exc})."
        ) from None
    if arr.shape != (d + 1, d + 1):
        raise ValueError(
            f"pose must be a {d + 1}x{d + 1} camera-to-world matrix [[R, t], [0, 1]] "
            f"(a {d + 1}x{d + 1} homogeneous transform for {d}-D points); got shape {arr.shape}."
        )
    if not np.isfinite(arr).all():  # methods: no dispatch (poses are checked per frame)
        raise ValueError("pose must hold finite values; it contains NaN or inf.")
    last = np.zeros(d + 1)
    last[d] = 1.0
    if np.abs(arr[d] - last).max() > _LAST_ROW_TOL:
        raise ValueError(
            f"pose must be a homogeneous transform with last row [{'0, ' * d}1]; "
            f"got {arr[d].tolist()}."
        )
    arr[d] = last
    return arr


def check_affine_pose(pose):
    """A finite 4x4 affine camera-to-world map ``[[A, t], [0, 0, 0, 1]]``, as a float64 copy.

    ``A`` is used as given (not checked to be a rotation): back-projection applies it
    to points, which is right for any affine map.
    """
    return _pose_array(pose, 3)


def nearest_rotation(R):
    """The rotation nearest to ``R`` in the Frobenius norm (``U V^T`` of its SVD).

    ``R`` must be close to a rotation (``det R > 0``); the result is orthonormal to
    float64 rounding with determinant +1 (the polar factor of ``R``).
    """
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def check_rigid_pose(pose, n_features=3):
    """Validate a rigid homogeneous transform ``[[R, t], [0, 1]]``; return ``(R, t)``.

    Parameters
    ----------
    pose : array-like of shape (d + 1, d + 1)
        Finite, with last row ``[0, ..., 0, 1]`` and a rotation block ``R``
        orthonormal within :data:`ROTATION_TOL` = 1e-3 (``max |R^T R - I|``), with
        determinant +1 (a rotation, not a reflection). Poses as real data sets store
        them (4 to 8 digits) pass; a scaling or shear beyond the tolerance does not.
    n_features : int, default=3
        The dimension ``d`` of the points.

    Returns
    -------
    R : ndarray of shape (d, d)
        The nearest rotation to the given block (see :func:`nearest_rotation`), so
        that ``R C R^T`` stays a covariance; a block already orthonormal to 1e-12
        is returned unchanged, bit for bit.
    t : ndarray of shape (d,)

    Raises
    ------
    ValueError
        Wrong shape, non-finite values, a last row other than ``[0 .. 0 1]``,
        a scaling or shear (``R^T R`` differs from ``I`` by more than 1e-3), or a
        reflection (``det R < 0``).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm._checks import check_rigid_pose
    >>> R, t = check_rigid_pose(np.eye(4))
    >>> rounded = np.eye(4)
    >>> rounded[:3, :3] = np.round([[0.6, -0.8, 0.0], [0.8, 0.6, 0.0], [0, 0, 1]], 4) * 1.0001
    >>> R, t = check_rigid_pose(rounded)  # 2e-4 off: accepted, made orthonormal
    >>> bool(np.abs(R.T @ R - np.eye(3)).max() < 1e-12)
    True
    >>> check_rigid_pose(np.diag([2.0, 2.0, 2.0, 1.0]))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: pose is not rigid: its rotation block R is not orthonormal ...
    """
    d = int(n_features)
    arr = _pose_array(pose, d)
    R = arr[:d, :d].copy()
    t = arr[:d, d].copy()
    with np.errstate(all="ignore"):  # huge entries: R^T R overflows, and is no identity
        err = float(np.abs(R.T @ R - np.eye(d)).max())
    if not err <= ROTATION_TOL:
        raise ValueError(
            f"pose is not rigid: its rotation block R is not orthonormal (max |R^T R - I| = "
            f"{err:.3g}, tolerance {ROTATION_TOL:g}); scaling and shear are not allowed. "
            "If R is a rotation stored with too few digits, re-orthonormalise it, e.g. "
            "with scipy.spatial.transform.Rotation.from_matrix(R).as_matrix()."
        )
    if d == 3:  # the triple product: np.linalg.det costs more than the rest per frame
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
        det = (
            r00 * (r11 * r22 - r12 * r21)
            - r01 * (r10 * r22 - r12 * r20)
            + r02 * (r10 * r21 - r11 * r20)
        )
    else:
        det = np.linalg.det(R)
    if det < 0:
        raise ValueError(
            "pose is a reflection (det R = -1), not a rotation; a rigid pose needs det R = +1."
        )
    if err > _ORTHONORMAL_AS_IS:
        R = nearest_rotation(R)
    return R, t


# -------------------------------------------------------------------- arrays
def kernel_array(arr):
    """A C-contiguous, writable float64 array: the one layout the kernels are compiled for."""
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    return arr if arr.flags.writeable else arr.copy()  # numba types read-only arrays apart


def check_points(X, name, *, n_features=None):
    """Finite points (n, d), d >= 1, as a :func:`kernel_array`; a ValueError naming ``name``."""
    arr = np.asarray(X)
    if arr.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D array (n_points, n_features); got shape {arr.shape}."
        )
    if n_features is not None and arr.shape[1] != n_features:
        raise ValueError(f"{name} must have {n_features} columns (x, y, z); got shape {arr.shape}.")
    if arr.shape[1] == 0:
        raise ValueError(f"{name} must have at least one feature; got shape {arr.shape}.")
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be numeric; got dtype {arr.dtype}.")
    arr = kernel_array(arr)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite; it contains NaN or inf.")
    return arr


# ------------------------------------------------------------------ mixtures
def _float_array(value, name):
    try:
        arr = np.array(value, dtype=np.float64, order="C")  # always a private copy
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of real numbers ({exc}).") from None
    if arr.dtype.kind != "f":  # pragma: no cover - np.array(dtype=float) guarantees it
        raise ValueError(f"{name} must be numeric.")
    return arr


def check_mixture(weights, means, covariances):
    """Check and normalise the parameters of a full-covariance Gaussian mixture.

    Parameters
    ----------
    weights : array-like of shape (n_components,)
        Finite, non-negative, summing to one within ``1e-6``; they are
        renormalised to sum to one exactly (to rounding).
    means : array-like of shape (n_components, n_features)
        Finite component means.
    covariances : array-like of shape (n_components, n_features, n_features)
        Finite covariances, symmetric within a relative ``1e-8`` of their
        largest entry (they are then symmetrised exactly), and positive
        definite (a Cholesky factorisation must succeed).

    Returns
    -------
    weights : ndarray of shape (n_components,)
    means : ndarray of shape (n_components, n_features)
    covariances : ndarray of shape (n_components, n_features, n_features)
        Float64, C-contiguous, writable copies.

    Raises
    ------
    ValueError
        With a message naming the parameter and, for covariances, the first
        offending component.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm._checks import check_mixture
    >>> w, m, c = check_mixture([0.5, 0.5], np.zeros((2, 3)), np.stack([np.eye(3)] * 2))
    >>> w
    array([0.5, 0.5])
    >>> check_mixture([1.0], [[0.0, 0.0]], [[[1.0, 2.0], [2.0, 1.0]]])
    Traceback (most recent call last):
    ...
    ValueError: covariances[0] is not positive definite (Cholesky factorisation failed).
    """
    weights = _float_array(weights, "weights")
    means = _float_array(means, "means")
    covariances = _float_array(covariances, "covariances")
    if weights.ndim != 1 or weights.shape[0] == 0:
        raise ValueError(
            f"weights must be a non-empty 1-D array (n_components,); got shape {weights.shape}."
        )
    k = weights.shape[0]
    if means.ndim != 2 or means.shape[0] != k or means.shape[1] == 0:
        raise ValueError(
            f"means must have shape (n_components, n_features) = ({k}, d) with d >= 1; "
            f"got {means.shape}."
        )
    d = means.shape[1]
    if covariances.shape != (k, d, d):
        raise ValueError(
            f"covariances must have shape (n_components, n_features, n_features) = "
            f"({k}, {d}, {d}); got {covariances.shape}."
        )
    if not np.all(np.isfinite(weights)):
        raise ValueError("weights must be finite; they contain NaN or inf.")
    if np.any(weights < 0):
        raise ValueError(
            f"weights must be non-negative; weights[{int(np.argmin(weights))}] = {weights.min()!r}."
        )
    total = weights.sum()
    if abs(total - 1.0) > WEIGHT_SUM_TOL:
        raise ValueError(
            f"weights must sum to one (within {WEIGHT_SUM_TOL:g}); they sum to {total!r}."
        )
    weights /= total
    if not np.all(np.isfinite(means)):
        raise ValueError("means must be finite; they contain NaN or inf.")
    if not np.all(np.isfinite(covariances)):
        raise ValueError("covariances must be finite; they contain NaN or inf.")
    # all components at once; the loop below only finds the first offender's message
    sym = np.swapaxes(covariances, 1, 2)
    if np.all(
        np.max(np.abs(covariances - sym), axis=(1, 2))
        <= SYMMETRY_RTOL * np.max(np.abs(covariances), axis=(1, 2))
    ):
        covariances = 0.5 * (covariances + sym)
        try:
            np.linalg.cholesky(covariances)
            return weights, means, covariances
        except np.linalg.LinAlgError:
            pass
    for j in range(k):
        cov = covariances[j]
        scale = np.max(np.abs(cov))
        if np.max(np.abs(cov - cov.T)) > SYMMETRY_RTOL * scale:
            raise ValueError(
                f"covariances[{j}] is not symmetric (largest |C - C^T| = "
                f"{np.max(np.abs(cov - cov.T)):.3g}, relative tolerance {SYMMETRY_RTOL:g})."
            )
        covariances[j] = 0.5 * (cov + cov.T)
        try:
            np.linalg.cholesky(covariances[j])
        except np.linalg.LinAlgError:
            raise ValueError(
                f"covariances[{j}] is not positive definite (Cholesky factorisation failed)."
            ) from None
    return weights, means, covariances


def mixture_arrays(model, *, weighted=True):
    """:func:`check_mixture` of a fitted model's ``weights_``, ``means_``, ``covariances_``.

    Any mixture with those attributes works (IHGaussianMixture,
    ``GaussianMixture(covariance_type='full')``, GaussianMixtureMap); the weights are
    renormalised to sum to one first (a map's masses need not). With
    ``weighted=False`` the model needs no ``weights_`` (uniform weights are
    checked instead: for callers that use the components only). A TypeError names
    the missing attribute of an unfitted or foreign object; a ValueError starting
    "model is not a valid Gaussian mixture" what is wrong with the arrays.
    """
    for name in ("weights_", "means_", "covariances_")[0 if weighted else 1 :]:
        if not hasattr(model, name):
            raise TypeError(
                "model must be a fitted mixture with means_, covariances_ and weights_ "
                "(a fitted Gaussian mixture: IHGaussianMixture, "
                "GaussianMixture(covariance_type='full'), GaussianMixtureMap); "
                f"got {type(model).__name__} without {name}. Fit it first."
            )
    try:
        weights = np.asarray(model.weights_ if weighted else np.nan, dtype=np.float64)
        means = np.asarray(model.means_, dtype=np.float64)
        covs = np.asarray(model.covariances_, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"model is not a valid Gaussian mixture: {exc}") from None
    if means.ndim != 2 or means.shape[0] == 0 or means.shape[1] == 0:
        raise ValueError(
            f"model.means_ must have shape (n_components, n_features); got {means.shape}."
        )
    if covs.ndim != 3 or covs.shape[1:] != (means.shape[1], means.shape[1]):
        raise ValueError(
            "model.covariances_ must have shape (n_components, n_features, n_features); "
            f"got {covs.shape}. Use covariance_type='full'."
        )
    try:
        if not weighted:
            weights = np.full(means.shape[0], 1.0 / means.shape[0])
        with np.errstate(all="ignore"):  # NaN or zero sums: check_mixture says what is wrong
            weights = weights / weights.sum()
        return check_mixture(weights, means, covs)
    except ValueError as exc:
        raise ValueError(f"model is not a valid Gaussian mixture: {exc}") from None


# ----------------------------------- per-call shortcuts of scikit-learn's validation
_PLAIN_TYPES = (int, float, str, bool, type(None), np.integer, np.floating)
_VALID_PARAMS = set()  # keys of parameter sets that passed validation


def plain_params_key(estimator):
    """A hashable key of the constrained parameters, or None if one is not a plain value."""
    key = [type(estimator)]
    for name in estimator._parameter_constraints:
        value = getattr(estimator, name, None)
        if not isinstance(value, _PLAIN_TYPES):
            return None
        key.append((name, type(value), value))
    return tuple(key)


def validate_params_once(estimator, validate):
    """Run ``validate()`` (scikit-learn's ``_validate_params``) unless these plain
    parameter values passed it before.

    Checking a dozen parameters against their constraints costs about 0.05-0.1 ms,
    several per cent of a TUM frame's budget. Values are compared by type and value,
    so a changed parameter (``set_params``) is checked again; non-plain values
    (arrays, objects) are always checked.
    """
    key = plain_params_key(estimator)
    if key is not None and key in _VALID_PARAMS:
        return
    validate()
    if key is not None:
        if len(_VALID_PARAMS) >= 256:
            _VALID_PARAMS.clear()
        _VALID_PARAMS.add(key)


def bare_array_checked(estimator, X, *, reset):
    """Whether ``validate_data(estimator, X, reset=reset, skip_check_array=True)`` can be skipped.

    True for a 2-D ndarray when the estimator has no feature names and, unless
    ``reset``, ``X`` has the fitted width; ``n_features_in_`` is then set as
    ``validate_data`` would set it. Detecting dataframes costs about 0.03 ms a
    call, 1.5 % of a TUM frame's budget. False means: take ``validate_data``,
    which also gives scikit-learn's own messages for a wrong width.
    """
    if not (
        type(X) is np.ndarray
        and X.ndim == 2
        and getattr(estimator, "feature_names_in_", None) is None
        and (reset or X.shape[1] == getattr(estimator, "n_features_in_", None))
    ):
        return False
    if reset:
        estimator.n_features_in_ = X.shape[1]
    return True
