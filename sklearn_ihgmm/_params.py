"""Gaussian mixtures from raw parameters, and rigid changes of frame.

A robot that receives a map gets weights, means and covariances, not points:
:func:`fitted_from_params` turns them into a fitted estimator whose
inference methods (``score_samples``, ``predict``, ``sample``, ``aic``,
``bic``, ``to_gaussian_mixture``...) work as after a fit, and
:func:`transform_params` moves a mixture from one frame to another with a
rigid pose, exactly (a rigid map of a Gaussian is a Gaussian).

Fitted attributes set by :func:`fitted_from_params`
----------------------------------------------------
``weights_``, ``means_``, ``covariances_``, ``precisions_``,
``precisions_cholesky_``, ``n_components_``, ``n_features_in_``, plus the
neutral values ``converged_ = True`` and ``n_iter_ = 0`` that
:meth:`~sklearn_ihgmm.IHGaussianMixture.to_gaussian_mixture` copies. The
attributes that describe a hierarchy fit (``leaf_sizes_``, ``leaf_depths_``,
``leaf_segments_``, ``n_segments_``, ``n_splits_``, ``n_splits_rejected_``,
``n_em_runs_``, ``criterion_``) are left **absent**: no fit happened, and a
made-up value (e.g. leaf sizes) would be mistaken for a measurement.
"""

import numpy as np

from ._kernels.gaussian import precision_cholesky

__all__ = ["validate_params", "fitted_from_params", "transform_params", "check_rigid_pose",
           "to_camera_frame"]

#: Relative tolerance of the symmetry check of covariances.
SYMMETRY_RTOL = 1e-8
#: Tolerance of the weight sum and of the orthonormality of a pose's rotation.
WEIGHT_SUM_TOL = 1e-6
ROTATION_TOL = 1e-6


def _float_array(value, name):
    try:
        arr = np.array(value, dtype=np.float64, order="C")  # always a private copy
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of real numbers ({exc}).") from None
    if arr.dtype.kind != "f":  # pragma: no cover - np.array(dtype=float) guarantees it
        raise ValueError(f"{name} must be numeric.")
    return arr


def validate_params(weights, means, covariances):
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
    >>> from sklearn_ihgmm._params import validate_params
    >>> w, m, c = validate_params([0.5, 0.5], np.zeros((2, 3)), np.stack([np.eye(3)] * 2))
    >>> w
    array([0.5, 0.5])
    >>> validate_params([1.0], [[0.0, 0.0]], [[[1.0, 2.0], [2.0, 1.0]]])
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
            f"weights must be non-negative; weights[{int(np.argmin(weights))}] = "
            f"{weights.min()!r}."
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


def fitted_from_params(cls, weights, means, covariances, reg_covar=None, **params):
    """A fitted estimator of class ``cls`` holding the given mixture.

    Parameters
    ----------
    cls : type
        :class:`~sklearn_ihgmm.IHGaussianMixture` (or a subclass).
    weights, means, covariances : array-like
        See :func:`validate_params`.
    reg_covar : float or None, default=None
        Stored as the estimator's ``reg_covar`` parameter (None keeps the
        class default). The covariances are used as given: ``reg_covar`` is
        *not* added to them.
    **params
        Other constructor parameters, e.g. ``random_state`` for :meth:`sample`;
        checked like those of a fit (an invalid value raises scikit-learn's
        ``InvalidParameterError``, a ValueError).

    Returns
    -------
    estimator : cls
        With ``weights_``, ``means_``, ``covariances_``, ``precisions_``,
        ``precisions_cholesky_``, ``n_components_``, ``n_features_in_``,
        ``converged_ = True`` and ``n_iter_ = 0``; the attributes of a
        hierarchy fit (``leaf_sizes_`` and the like) are absent.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm import IHGaussianMixture
    >>> from sklearn_ihgmm._params import fitted_from_params
    >>> gmm = fitted_from_params(IHGaussianMixture, [0.25, 0.75],
    ...                          [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
    ...                          [np.eye(3) * 0.01] * 2, random_state=0)
    >>> gmm.n_components_, gmm.predict([[0.9, 0.0, 0.1]]).tolist()
    (2, [1])
    >>> gmm.sample(4)[0].shape
    (4, 3)
    """
    weights, means, covariances = validate_params(weights, means, covariances)
    if reg_covar is not None:
        params["reg_covar"] = reg_covar
    est = cls(**params)
    if hasattr(est, "_validate_params"):  # scikit-learn's check of the constructor parameters
        est._validate_params()
    reg = float(getattr(est, "reg_covar", 1e-6))
    k, d = means.shape
    prec_chol = np.empty((k, d, d))
    for j in range(k):
        # the kernel of the fit: U with inv(C) = U U^T (C is PD, so it is not altered)
        prec_chol[j] = precision_cholesky(covariances[j], reg)
    est.weights_ = weights
    est.means_ = means
    est.covariances_ = covariances
    est.precisions_cholesky_ = prec_chol
    est.precisions_ = np.einsum("kij,klj->kil", prec_chol, prec_chol)
    est.n_components_ = int(k)
    est.n_features_in_ = int(d)
    est.converged_ = True
    est.n_iter_ = 0
    return est


def check_rigid_pose(pose, n_features=3):
    """Validate a rigid homogeneous transform ``[[R, t], [0, 1]]``.

    Parameters
    ----------
    pose : array-like of shape (d + 1, d + 1)
        Finite; ``R`` orthonormal within ``1e-6`` (``max |R^T R - I|``) with
        determinant +1 (a rotation, not a reflection), last row
        ``[0, ..., 0, 1]``.
    n_features : int, default=3
        The dimension ``d`` of the points.

    Returns
    -------
    R : ndarray of shape (d, d)
    t : ndarray of shape (d,)

    Raises
    ------
    ValueError
        Wrong shape, non-finite values, a last row other than ``[0 .. 0 1]``,
        a scaling or shear (``R^T R != I``), or a reflection (``det R = -1``).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm._params import check_rigid_pose
    >>> R, t = check_rigid_pose(np.eye(4))
    >>> check_rigid_pose(np.diag([2.0, 2.0, 2.0, 1.0]))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: pose is not rigid: its rotation block R is not orthonormal ...
    """
    d = int(n_features)
    try:
        arr = np.array(pose, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"pose must be a {d + 1}x{d + 1} numeric matrix ({exc}).") from None
    if arr.shape != (d + 1, d + 1):
        raise ValueError(
            f"pose must be a {d + 1}x{d + 1} homogeneous transform [[R, t], [0, 1]] for "
            f"{d}-D components; got shape {arr.shape}."
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("pose must hold finite values; it contains NaN or inf.")
    last = np.zeros(d + 1)
    last[d] = 1.0
    if np.max(np.abs(arr[d] - last)) > ROTATION_TOL:
        raise ValueError(
            f"pose must have last row {last.tolist()} (a homogeneous rigid transform); "
            f"got {arr[d].tolist()}."
        )
    R = arr[:d, :d].copy()
    t = arr[:d, d].copy()
    err = np.max(np.abs(R.T @ R - np.eye(d)))
    if err > ROTATION_TOL:
        raise ValueError(
            f"pose is not rigid: its rotation block R is not orthonormal (max |R^T R - I| = "
            f"{err:.3g}, tolerance {ROTATION_TOL:g}); scaling and shear are not allowed."
        )
    if np.linalg.det(R) < 0:
        raise ValueError(
            "pose is a reflection (det R = -1), not a rotation; a rigid pose needs det R = +1."
        )
    return R, t


def transform_params(weights, means, covariances, pose):
    """Move a Gaussian mixture by a rigid transform.

    A point ``x`` maps to ``R x + t``, so component ``k`` becomes
    ``N(R mu_k + t, R Sigma_k R^T)`` -- exactly the distribution of the
    moved points; weights are unchanged.

    Parameters
    ----------
    weights, means, covariances : array-like
        See :func:`validate_params`.
    pose : array-like of shape (d + 1, d + 1)
        Rigid transform, see :func:`check_rigid_pose` (for a camera-frame
        model, the camera-to-world pose gives the world-frame model).

    Returns
    -------
    weights : ndarray of shape (n_components,)
    means : ndarray of shape (n_components, n_features)
    covariances : ndarray of shape (n_components, n_features, n_features)
        New arrays; covariances are symmetric to the last bit.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm._params import transform_params
    >>> pose = np.eye(4)
    >>> pose[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 degrees about z
    >>> pose[:3, 3] = [0.0, 0.0, 1.0]
    >>> _, m, c = transform_params([1.0], [[1.0, 0.0, 0.0]], [np.diag([4.0, 1.0, 1.0])], pose)
    >>> m.tolist(), np.diag(c[0]).tolist()
    ([[0.0, 1.0, 1.0]], [1.0, 4.0, 1.0])
    """
    weights, means, covariances = validate_params(weights, means, covariances)
    R, t = check_rigid_pose(pose, means.shape[1])
    new_means = means @ R.T + t
    new_covs = np.einsum("ij,kjl,ml->kim", R, covariances, R)
    new_covs = 0.5 * (new_covs + np.swapaxes(new_covs, 1, 2))
    return weights, np.ascontiguousarray(new_means), np.ascontiguousarray(new_covs)


def to_camera_frame(weights, means, covariances, pose):
    """World-frame parameters seen from a camera with camera-to-world ``pose``.

    Applies the inverse rigid transform ``R^T (x - t)``; the pose is checked
    as in :func:`transform_params`.
    """
    R, t = check_rigid_pose(pose)
    inverse = np.eye(4)
    inverse[:3, :3] = R.T
    inverse[:3, 3] = -R.T @ t
    return transform_params(weights, means, covariances, inverse)
