"""Mixture arrays: validation, a fitted estimator from them, and rigid motion.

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

The checks themselves (:func:`~sklearn_ihgmm._checks.check_mixture`, formerly
``_params.validate_params``, and :func:`~sklearn_ihgmm._checks.check_rigid_pose`)
live in :mod:`sklearn_ihgmm._checks`, shared with the other modules.
"""

import numpy as np

from ._checks import check_mixture, check_rigid_pose
from ._compat import check_parameters
from ._kernels.gaussian import precision_cholesky, precisions_of

__all__ = [
    "check_mixture",
    "fitted_from_params",
    "floor_eigenvalues",
    "transform_params",
    "to_camera_frame",
]


def fitted_from_params(cls, weights, means, covariances, reg_covar=None, **params):
    """A fitted estimator of class ``cls`` holding the given mixture.

    Parameters
    ----------
    cls : type
        :class:`~sklearn_ihgmm.IHGaussianMixture` (or a subclass).
    weights, means, covariances : array-like
        See :func:`~sklearn_ihgmm._checks.check_mixture`.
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
    >>> from sklearn_ihgmm._mixture import fitted_from_params
    >>> gmm = fitted_from_params(IHGaussianMixture, [0.25, 0.75],
    ...                          [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
    ...                          [np.eye(3) * 0.01] * 2, random_state=0)
    >>> gmm.n_components_, gmm.predict([[0.9, 0.0, 0.1]]).tolist()
    (2, [1])
    >>> gmm.sample(4)[0].shape
    (4, 3)
    """
    weights, means, covariances = check_mixture(weights, means, covariances)
    if reg_covar is not None:
        params["reg_covar"] = reg_covar
    est = cls(**params)
    if hasattr(est, "_validate_params"):  # scikit-learn's check of the constructor parameters
        check_parameters(est)
    reg = float(getattr(est, "reg_covar", 1e-6))
    k, d = means.shape
    prec_chol = np.empty((k, d, d))
    for j in range(k):
        # the kernel of the fit: U with inv(C) = U U^T (C is PD, so it is not altered)
        prec_chol[j] = precision_cholesky(covariances[j], reg)
    return set_fitted(est, weights, means, covariances, prec_chol)


def set_fitted(est, weights, means, covariances, precisions_cholesky, precisions=None):
    """Store a mixture and its precisions' factors in the estimator ``est``, made
    with its constructor: the fitted attributes of :func:`fitted_from_params` (all
    arrays float64, used as given; ``precisions`` None: computed from the factors by
    :func:`~sklearn_ihgmm._kernels.gaussian.precisions_of`). Returns ``est``."""
    k, d = means.shape
    est.weights_ = weights
    est.means_ = means
    est.covariances_ = covariances
    est.precisions_cholesky_ = precisions_cholesky
    est.precisions_ = precisions_of(precisions_cholesky) if precisions is None else precisions
    est.n_components_ = int(k)
    est.n_features_in_ = int(d)
    est.converged_ = True
    est.n_iter_ = 0
    return est


def transform_params(weights, means, covariances, pose):
    """Move a Gaussian mixture by a rigid transform.

    A point ``x`` maps to ``R x + t``, so component ``k`` becomes
    ``N(R mu_k + t, R Sigma_k R^T)`` -- exactly the distribution of the
    moved points; weights are unchanged.

    Parameters
    ----------
    weights, means, covariances : array-like
        See :func:`~sklearn_ihgmm._checks.check_mixture`.
    pose : array-like of shape (d + 1, d + 1)
        Rigid transform, see :func:`~sklearn_ihgmm._checks.check_rigid_pose` (for a camera-frame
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
    >>> from sklearn_ihgmm._mixture import transform_params
    >>> pose = np.eye(4)
    >>> pose[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 degrees about z
    >>> pose[:3, 3] = [0.0, 0.0, 1.0]
    >>> _, m, c = transform_params([1.0], [[1.0, 0.0, 0.0]], [np.diag([4.0, 1.0, 1.0])], pose)
    >>> m.tolist(), np.diag(c[0]).tolist()
    ([[0.0, 1.0, 1.0]], [1.0, 4.0, 1.0])
    """
    weights, means, covariances = check_mixture(weights, means, covariances)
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


def floor_eigenvalues(covariances, min_variance):
    """Covariances whose eigenvalues are all at least ``min_variance``.

    A matrix already above the floor is returned as given (bit for bit); one below is
    rebuilt from its eigenvectors with its eigenvalues raised to the floor.

    Parameters
    ----------
    covariances : ndarray of shape (n, d, d)
        Symmetric.
    min_variance : float
        Positive.

    Returns
    -------
    covariances : ndarray of shape (n, d, d)
        A new array, symmetric to the last bit where rebuilt.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm._mixture import floor_eigenvalues
    >>> c = floor_eigenvalues(np.array([np.diag([1.0, 1e-8]), np.eye(2)]), 1e-4)
    >>> np.diag(c[0]).tolist(), np.diag(c[1]).tolist()
    ([1.0, 0.0001], [1.0, 1.0])
    """
    out = np.array(covariances, dtype=np.float64)
    if out.shape[0] == 0:
        return out
    try:  # all above the floor: the shifted matrices are positive definite (fast path)
        np.linalg.cholesky(out - min_variance * np.eye(out.shape[-1]))
        return out
    except np.linalg.LinAlgError:
        pass
    thin = np.linalg.eigvalsh(out)[:, 0] <= min_variance
    vals, vecs = np.linalg.eigh(out[thin])
    rebuilt = np.einsum("kij,kj,klj->kil", vecs, np.maximum(vals, min_variance), vecs)
    out[thin] = 0.5 * (rebuilt + rebuilt.transpose(0, 2, 1))
    return out


def merge_by_label(masses, means, covariances, labels):
    """The moment-matched merge of each label's components, all labels at once.

    ``labels`` are integers ``0 .. k-1``, each used; every label's masses must sum
    to more than 0. Returns the ``k`` masses, means ``(k, d)`` and covariances
    ``(k, d, d)``. The covariances sum each child's covariance and the outer product
    of its offset from the merged mean (no cancellation of raw second moments far
    from the origin).
    """
    k = int(labels.max()) + 1
    total = np.bincount(labels, masses, minlength=k)
    d = means.shape[1]
    mean = np.stack([np.bincount(labels, masses * means[:, a], k) for a in range(d)], 1)
    mean /= total[:, None]
    dev = means - mean[labels]
    cov = np.empty((k, d, d))
    for a, b in zip(*np.triu_indices(d)):
        spread = masses * (covariances[:, a, b] + dev[:, a] * dev[:, b])
        cov[:, a, b] = cov[:, b, a] = np.bincount(labels, spread, k) / total
    return total, mean, cov
