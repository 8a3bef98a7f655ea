"""IHGaussianMixture: the IH-GMM estimator with a scikit-learn interface."""

import warnings
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, DensityMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted, validate_data

from ._checks import bare_array_checked, check_real, kernel_array, validate_params_once
from ._compat import Interval, StrOptions, fit_context
from ._hierarchy import build_hierarchy
from ._kernels.checks import column_bounds, max_abs_if_finite
from ._kernels.gaussian import mixture_log_prob, n_parameters, precisions_of
from .criteria import BUILTIN_CRITERIA, Criterion, kernel_code, make_criterion
from .segmentation import segment_labels

# fit statistics that a rigid motion does not change
_POSE_INVARIANT = (
    "leaf_sizes_",
    "leaf_depths_",
    "leaf_segments_",
    "n_segments_",
    "n_splits_",
    "n_splits_rejected_",
    "n_iter_",
    "n_em_runs_",
    "converged_",
    "criterion_",
    "feature_names_in_",
)


#: Largest coordinate magnitude ``fit`` accepts: squared distances and the
#: covariance sums of larger values overflow float64 (inf, then NaN).
MAX_ABS_COORDINATE = 1e150
_INT64_MAX = int(np.iinfo(np.int64).max)


def _kernel_int(value):
    """An int parameter for the kernels: Python ints beyond int64 mean "unbounded"."""
    return min(int(value), _INT64_MAX)


class _CheckedCriterion:
    """A user criterion whose scores are checked to be real numbers (not NaN).

    Forwards every attribute to the wrapped criterion; ``score`` raises a
    ValueError naming the criterion for a NaN score and a TypeError for
    anything that is not a real number, instead of a NaN silently meaning
    "never split" or an obscure comparison error deep in the fit.
    """

    def __init__(self, criterion):
        self._criterion = criterion

    def __getattr__(self, name):
        return getattr(self._criterion, name)

    def score(self, candidate):
        value = self._criterion.score(candidate)
        name = type(self._criterion).__name__
        if isinstance(value, np.ndarray) and value.shape == ():
            value = value[()]
        if (
            isinstance(value, (bool, np.bool_))
            or not isinstance(value, (Real, np.number))
            or isinstance(value, np.complexfloating)
        ):
            raise TypeError(
                f"{name}.score(candidate) must return a real number (higher is better); "
                f"got {type(value).__name__} {str(value)[:60]!r}."
            )
        value = float(value)
        if np.isnan(value):
            raise ValueError(
                f"{name}.score(candidate) returned NaN for a {candidate.n_components}-"
                f"component candidate of {candidate.n_samples} points; a score must be a "
                "real number (+-inf allowed). Guard the criterion against degenerate "
                "nodes (e.g. duplicate or collinear points)."
            )
        return value


SLAB_FRACTION = 0.5  # held-out points outside the fitted box: a fold of another region


def _warn_if_slab(estimator, X):
    """Warn when most scored points lie outside the box of the fitted ones (see ``score``)."""
    box = getattr(estimator, "_fit_box", None)
    X = np.asarray(X)
    if box is None or X.ndim != 2 or X.shape[1] != box[0].shape[0] or X.shape[0] == 0:
        return
    outside = np.any((X < box[0]) | (X > box[1]), axis=1)
    if outside.mean() > SLAB_FRACTION:
        warnings.warn(
            "Most of the points scored lie outside the bounding box of the points fitted: "
            "held-out points from another part of the scene. GridSearchCV's default folds "
            "are unshuffled, and DepthMapTransformer emits points sorted by position, so "
            "each fold is a slab of the room and the search prefers models that "
            "extrapolate. Shuffle the folds: GridSearchCV(..., cv=KFold(3, shuffle=True, "
            "random_state=0)) (sklearn.model_selection.KFold).",
            UserWarning,
            stacklevel=3,
        )


def _validated(estimator, X, *, reset):
    """``validate_data`` with a fast lane for clean float arrays.

    A 2-D float64/float32 ndarray of finite values with enough rows (what the
    depth transformer produces, frame after frame) skips ``check_array``'s
    conversions; anything else takes the full path, which also produces
    scikit-learn's standard error messages.
    """
    min_samples = 2 if reset else 1
    largest = np.nan
    if (
        type(X) is np.ndarray
        and X.ndim == 2
        and X.dtype in (np.float64, np.float32)
        and X.shape[0] >= min_samples
        and X.shape[1] >= 1
    ):
        largest = max_abs_if_finite(X)  # NaN if some value is not finite
    if not (largest == largest and bare_array_checked(estimator, X, reset=reset)):
        X = validate_data(
            estimator,
            X,
            dtype=[np.float64, np.float32],
            reset=reset,
            ensure_min_samples=min_samples,
        )
        largest = max(float(X.max()), -float(X.min())) if reset else 0.0
    X = kernel_array(X)
    if reset and largest > MAX_ABS_COORDINATE:
        raise ValueError(
            f"X holds a coordinate of magnitude {largest:.3g}, beyond the "
            f"{MAX_ABS_COORDINATE:g} that IHGaussianMixture can fit: squared distances "
            "and covariances would overflow float64. Rescale X (e.g. to metres) or "
            "drop the outliers."
        )
    return X


class IHGaussianMixture(DensityMixin, BaseEstimator):
    """Gaussian mixture fitted by integrated hierarchical clustering (IH-GMM).

    The number of components is chosen by the fit. Points are first cut into
    Euclidean segments; each segment is then split in two again and again,
    by K-means while a node has more than ``split_threshold`` points and by
    K-means followed by two-component EM below that, and a split is kept only
    when ``criterion`` prefers the two halves to the node kept whole. Each
    leaf becomes one full-covariance Gaussian, weighted by its share of the
    points. This is the method of Gao & Dong, "An Integrated Hierarchical
    Approach for Real-time Mapping with Gaussian Mixture Model", IEEE RA-L
    2024; the defaults are the paper's.

    Read more in the :ref:`User Guide <user_guide>`.

    Parameters
    ----------
    criterion : {"E", "aic", "bic"} or Criterion, default="E"
        When to keep a split. ``"E"`` is the paper's evaluation index
        ``lambda_h H - lambda_c C + lambda_r R`` (see
        :class:`~sklearn_ihgmm.criteria.EvaluationIndex`); ``"aic"`` and
        ``"bic"`` the information criteria with the full-covariance parameter
        count; or an instance of a :class:`~sklearn_ihgmm.criteria.Criterion`
        subclass.
    lambda_h : float, default=1.0
        Weight of the mean log-likelihood per point ``H`` in ``"E"``.
    lambda_c : float, default=150.0
        Weight of the complexity ``C`` (components over points) in ``"E"``.
    lambda_r : float, default=100.0
        Weight of the reconstruction accuracy ``R`` in ``"E"``. ``R`` is a
        voxel measure of 3-D space: on data with another number of features,
        ``"E"`` uses ``H`` and ``C`` only.
    grid_size : float, default=0.1
        Side of the voxel cells behind ``R``, in the units of ``X``.
    split_threshold : int, default=200
        ``N_t``: nodes with more points are split by K-means alone, smaller
        ones by K-means followed by EM. 0 gives hierarchical K-means; a very
        large value hierarchical EM.
    min_samples_leaf : int, default=4
        Smallest number of points in a child; a split that leaves a child
        with fewer is rejected. Four is the fewest points whose covariance
        can be full rank in 3-D (one, two or three points always lie on a
        point, a line or a plane).
    segment_distance : float or None, default=0.3
        Points closer than this are connected, and each connected set is
        clustered on its own. ``None`` treats all points as one set.
    reg_covar : float, default=1e-6
        Added to the diagonal of every covariance, so that flat, collinear
        and duplicate points give positive-definite Gaussians.
    max_iter : int, default=100
        Most iterations of each K-means and each EM run.
    tol : float, default=1e-3
        EM stops when the mean log-likelihood changes by less than this.
    init : {"pca", "k-means++"}, default="pca"
        How each K-means starts: ``"pca"`` at the mean plus and minus one
        standard deviation along the principal axis (deterministic),
        ``"k-means++"`` by seeding from ``random_state``.
    random_state : int, RandomState instance or None, default=None
        Seeds ``"k-means++"`` and :meth:`sample`. Pass an int for
        reproducible output across calls.

    Attributes
    ----------
    weights_ : ndarray of shape (n_components,)
        Share of the training points in each component.
    means_ : ndarray of shape (n_components, n_features)
        Mean of each component.
    covariances_ : ndarray of shape (n_components, n_features, n_features)
        Maximum-likelihood covariance of each component plus ``reg_covar``.
    precisions_ : ndarray of shape (n_components, n_features, n_features)
        Inverse covariances.
    precisions_cholesky_ : ndarray of shape (n_components, n_features, n_features)
        Upper-triangular ``U`` with ``precisions_[k] = U @ U.T``, as in
        :class:`sklearn.mixture.GaussianMixture`.
    n_components_ : int
        Number of components the hierarchy produced.
    criterion_ : Criterion
        The criterion instance used in the fit.
    leaf_sizes_ : ndarray of shape (n_components,)
        Training points in each component's leaf.
    leaf_depths_ : ndarray of shape (n_components,)
        Depth of each leaf in its segment's hierarchy (0: the segment itself).
    leaf_segments_ : ndarray of shape (n_components,)
        Segment of each component.
    n_segments_ : int
        Number of Euclidean segments.
    n_splits_ : int
        Splits kept (``n_components_ - n_segments_``).
    n_splits_rejected_ : int
        Splits tried and rejected by the criterion.
    n_iter_ : int
        K-means and EM iterations over all nodes.
    n_em_runs_ : int
        Nodes split with EM.
    converged_ : bool
        True when every K-means and EM run converged within ``max_iter``.
    n_features_in_ : int
        Number of features seen during fit.
    feature_names_in_ : ndarray of shape (n_features_in,)
        Names of features seen during fit, when ``X`` has string column names.
    camera_ : CameraInfo
        Only on an estimator made by :meth:`from_bytes` from a blob that stores
        a camera: the camera, image size and pose frame of the model.

    See Also
    --------
    sklearn.mixture.GaussianMixture : EM with a fixed number of components.

    Notes
    -----
    Cross-validating the weights on the points of one frame: the points of
    :class:`~sklearn_ihgmm.depth.DepthMapTransformer` come sorted by position, so
    shuffle the folds, ``GridSearchCV(IHGaussianMixture(), grid, cv=KFold(3,
    shuffle=True, random_state=0))``; with the default unshuffled folds each fold is a
    slab of the room, and :meth:`score` warns.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm import IHGaussianMixture
    >>> rng = np.random.default_rng(0)
    >>> X = np.vstack([rng.normal(c, 0.05, size=(300, 3)) for c in (0.0, 1.0)])
    >>> gmm = IHGaussianMixture().fit(X)
    >>> gmm.n_segments_
    2
    >>> bool(np.isclose(gmm.weights_.sum(), 1.0))
    True
    >>> gmm.predict(X[:3]).shape
    (3,)
    """

    _parameter_constraints: dict = {
        "criterion": [StrOptions(set(BUILTIN_CRITERIA)), Criterion],
        "lambda_h": [Interval(Real, 0, None, closed="left")],
        "lambda_c": [Interval(Real, 0, None, closed="left")],
        "lambda_r": [Interval(Real, 0, None, closed="left")],
        "grid_size": [Interval(Real, 0, None, closed="neither")],
        "split_threshold": [Interval(Integral, 0, None, closed="left")],
        "min_samples_leaf": [Interval(Integral, 1, None, closed="left")],
        "segment_distance": [Interval(Real, 0, None, closed="neither"), None],
        "reg_covar": [Interval(Real, 0, None, closed="neither")],
        "max_iter": [Interval(Integral, 1, None, closed="left")],
        "tol": [Interval(Real, 0, None, closed="left")],
        "init": [StrOptions({"pca", "k-means++"})],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        criterion="E",
        *,
        lambda_h=1.0,
        lambda_c=150.0,
        lambda_r=100.0,
        grid_size=0.1,
        split_threshold=200,
        min_samples_leaf=4,
        segment_distance=0.3,
        reg_covar=1e-6,
        max_iter=100,
        tol=1e-3,
        init="pca",
        random_state=None,
    ):
        self.criterion = criterion
        self.lambda_h = lambda_h
        self.lambda_c = lambda_c
        self.lambda_r = lambda_r
        self.grid_size = grid_size
        self.split_threshold = split_threshold
        self.min_samples_leaf = min_samples_leaf
        self.segment_distance = segment_distance
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.tol = tol
        self.init = init
        self.random_state = random_state

    # ------------------------------------------------------------------ fit
    def _make_criterion(self):
        return make_criterion(self.criterion, self.lambda_h, self.lambda_c, self.lambda_r)

    @fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None):
        """Fit the mixture by integrated hierarchical clustering.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Points, usually a voxel-filtered 3-D point cloud in metres.
        y : None
            Ignored; present for API consistency.

        Returns
        -------
        self : IHGaussianMixture
            The fitted estimator.
        """
        X = _validated(self, X, reset=True)
        self.criterion_ = self._make_criterion()
        criterion = self.criterion_
        if kernel_code(criterion) is None:  # a user's: check its scores
            criterion = _CheckedCriterion(criterion)
        segments = self._segments(X)
        result = build_hierarchy(
            X,
            segments,
            criterion,
            split_threshold=_kernel_int(self.split_threshold),
            min_samples_leaf=_kernel_int(self.min_samples_leaf),
            reg_covar=self.reg_covar,
            max_iter=_kernel_int(self.max_iter),
            tol=self.tol,
            init=self.init,
            grid_size=self.grid_size,
            rng=self._kmeanspp_rng(),
        )
        self._store(result, X.shape[0])
        self._fit_box = column_bounds(X)  # for score's fold check (one pass: 2 us, not 18)
        if result.n_unconverged:
            warnings.warn(
                f"{result.n_unconverged} K-means or EM run(s) did not converge within "
                f"max_iter={self.max_iter}, or stopped as EM's likelihood overflowed or "
                "cycled (nearly equal points with a tiny reg_covar); increase max_iter, tol "
                "or reg_covar.",
                ConvergenceWarning,
            )
        return self

    def _kmeanspp_rng(self):
        """The generator of the k-means++ draws; None for the deterministic "pca" init."""
        if self.init != "k-means++":
            return None
        seed = check_random_state(self.random_state).randint(np.iinfo(np.int32).max)
        return np.random.default_rng(seed)

    def _validate_params(self):
        validate_params_once(self, super()._validate_params)  # 0.1 ms a frame otherwise

    def _segments(self, X):
        if self.segment_distance is None:
            return np.zeros(X.shape[0], dtype=np.int64)
        # X is checked already; True is 1.0, as elsewhere
        return segment_labels(
            X, check_real(float(self.segment_distance), "distance", positive=True)
        )

    def _store(self, result, n):
        self.leaf_sizes_ = result.leaf_sizes
        self.leaf_depths_ = result.leaf_depths
        self.leaf_segments_ = result.leaf_segments
        self.weights_ = result.leaf_sizes / n
        self.means_ = result.means
        self.covariances_ = result.covariances
        self.precisions_cholesky_ = result.precisions_cholesky
        self.precisions_ = precisions_of(self.precisions_cholesky_)
        self.n_components_ = len(result.leaf_sizes)
        self.n_segments_ = int(self.leaf_segments_.max()) + 1
        self.n_splits_ = result.n_splits_kept
        self.n_splits_rejected_ = result.n_splits_tried - result.n_splits_kept
        self.n_iter_ = result.n_iter
        self.n_em_runs_ = result.n_em_runs
        self.converged_ = result.n_unconverged == 0

    # ------------------------------------------------------------ inference
    def _validate_X(self, X):
        check_is_fitted(self)
        return _validated(self, X, reset=False)

    def _log_prob(self, X):
        return mixture_log_prob(X, self.weights_, self.means_, self.precisions_cholesky_)

    def score_samples(self, X):
        """Log-density of each sample under the mixture.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Points.

        Returns
        -------
        log_prob : ndarray of shape (n_samples,)
            ``log p(x)`` of each row of ``X``.
        """
        return self._log_prob(self._validate_X(X))[0]

    def score(self, X, y=None):
        """Mean log-likelihood per sample.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Points.
        y : None
            Ignored; present for API consistency.

        Returns
        -------
        log_likelihood : float
            Mean of :meth:`score_samples` over ``X``.

        Warns
        -----
        UserWarning
            When most of ``X`` lies outside the bounding box of the points
            :meth:`fit` saw: held-out points from another part of the scene,
            which is what :class:`~sklearn.model_selection.GridSearchCV`'s
            default (unshuffled) folds give on the points of
            :class:`~sklearn_ihgmm.depth.DepthMapTransformer`, sorted by voxel
            index, i.e. by position. Shuffle the folds:
            ``GridSearchCV(..., cv=KFold(3, shuffle=True, random_state=0))``.
        """
        log_prob = self.score_samples(X)
        _warn_if_slab(self, X)
        return float(log_prob.mean())

    def predict_proba(self, X):
        """Posterior probability of each component for each sample.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Points.

        Returns
        -------
        resp : ndarray of shape (n_samples, n_components)
            Rows sum to one.
        """
        return np.exp(self._log_prob(self._validate_X(X))[1])

    def predict(self, X):
        """Most probable component of each sample.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Points.

        Returns
        -------
        labels : ndarray of shape (n_samples,)
            Component indices.
        """
        return self._log_prob(self._validate_X(X))[1].argmax(axis=1)

    def fit_predict(self, X, y=None):
        """Fit, then return the most probable component of each training sample.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Points.
        y : None
            Ignored; present for API consistency.

        Returns
        -------
        labels : ndarray of shape (n_samples,)
            Component indices, equal to ``fit(X).predict(X)``.
        """
        return self.fit(X, y).predict(X)

    def sample(self, n_samples=1):
        """Draw random samples from the fitted mixture.

        Parameters
        ----------
        n_samples : int, default=1
            Number of samples.

        Returns
        -------
        X : ndarray of shape (n_samples, n_features)
            Samples, grouped by component.
        y : ndarray of shape (n_samples,)
            Component of each sample.
        """
        check_is_fitted(self)
        if not isinstance(n_samples, Integral) or n_samples < 1:
            raise ValueError(
                f"Invalid value for 'n_samples': {n_samples!r}. The sampling requires "
                "at least one sample."
            )
        if n_samples > _INT64_MAX:
            raise ValueError(
                f"Invalid value for 'n_samples': {n_samples!r}. At most {_INT64_MAX} "
                "samples can be drawn at once."
            )
        rng = check_random_state(self.random_state)
        counts = rng.multinomial(n_samples, self.weights_)
        X = np.vstack(
            [
                rng.multivariate_normal(mean, cov, int(c))
                for mean, cov, c in zip(self.means_, self.covariances_, counts)
            ]
        )
        y = np.concatenate([np.full(c, k, dtype=int) for k, c in enumerate(counts)])
        return X, y

    def _n_parameters(self):
        return n_parameters(*self.means_.shape)

    def bic(self, X):
        """Bayesian information criterion of the model on ``X``; lower is better.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Points.

        Returns
        -------
        bic : float
            ``-2 log L + p log n``.
        """
        X = self._validate_X(X)
        return float(-2 * self._log_prob(X)[0].sum() + self._n_parameters() * np.log(X.shape[0]))

    def aic(self, X):
        """Akaike information criterion of the model on ``X``; lower is better.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Points.

        Returns
        -------
        aic : float
            ``-2 log L + 2 p``.
        """
        X = self._validate_X(X)
        return float(-2 * self._log_prob(X)[0].sum() + 2 * self._n_parameters())

    def to_gaussian_mixture(self):
        """An equivalent fitted :class:`sklearn.mixture.GaussianMixture`.

        Returns
        -------
        gm : GaussianMixture
            Full covariances, the same weights, means and covariances; its
            ``score_samples`` and ``predict`` agree with this estimator's.
        """
        from sklearn.mixture import GaussianMixture

        check_is_fitted(self)
        gm = GaussianMixture(
            n_components=self.n_components_,
            covariance_type="full",
            reg_covar=self.reg_covar,
            random_state=self.random_state,
        )
        gm.weights_ = self.weights_.copy()
        gm.means_ = self.means_.copy()
        gm.covariances_ = self.covariances_.copy()
        gm.precisions_cholesky_ = self.precisions_cholesky_.copy()
        gm.precisions_ = self.precisions_.copy()
        gm.converged_ = self.converged_
        gm.n_iter_ = self.n_iter_
        gm.n_features_in_ = self.n_features_in_
        if hasattr(self, "feature_names_in_"):
            gm.feature_names_in_ = self.feature_names_in_
        return gm

    # ------------------------------------------------------------ exchange
    def to_bytes(self, precision="float32", camera=None):
        """The fitted mixture in the compact wire format.

        The layout (little-endian, a header then the components) is
        documented in the user guide (:ref:`exchange`).

        Parameters
        ----------
        precision : {"float32", "float16", "float64", "quantized"}, default="float32"
            Storage of the values; ``"quantized"`` is 16 bytes a component (3-D).
        camera : CameraInfo or None, default=None
            The camera the model was made with (intrinsics, image size, pose
            frame), stored in the blob for ``ihgmm info`` and ``ihgmm render``.

        Returns
        -------
        blob : bytes
            ``16 + 40 * n_components_`` bytes in float32 (3-D) without a camera,
            ``24 + 52 + 16 * n_components_`` quantized (``+ 48`` with a camera).
        """
        from ._wire import to_bytes

        check_is_fitted(self)
        return to_bytes(
            self.weights_, self.means_, self.covariances_, precision=precision, camera=camera
        )

    @classmethod
    def from_bytes(cls, data, **params):
        """A fitted estimator from a blob written by :meth:`to_bytes`.

        Parameters
        ----------
        data : bytes-like
            The blob.
        **params
            Constructor parameters, e.g. ``random_state`` for :meth:`sample`.

        Returns
        -------
        estimator : IHGaussianMixture
            Fitted; raises ValueError for any malformed or corrupted blob. When
            the blob stores a camera, it is the attribute ``camera_`` (a
            :class:`~sklearn_ihgmm.camera.CameraInfo`; absent otherwise, and
            not carried over by :meth:`apply_pose`, which changes the frame).

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_ihgmm import IHGaussianMixture
        >>> from sklearn_ihgmm.camera import CameraInfo
        >>> X = np.random.default_rng(0).normal(0, 0.05, (300, 3))
        >>> gmm = IHGaussianMixture().fit(X)
        >>> IHGaussianMixture.from_bytes(gmm.to_bytes()).n_components_ == gmm.n_components_
        True
        >>> blob = gmm.to_bytes("quantized", camera=CameraInfo("kinect", 640, 480))
        >>> IHGaussianMixture.from_bytes(blob).camera_.intrinsics.depth_scale
        1000.0
        """
        from ._mixture import fitted_from_params
        from ._wire import from_bytes

        *mixture, header = from_bytes(data, return_header=True)
        estimator = fitted_from_params(cls, *mixture, **params)
        if header.camera is not None:
            estimator.camera_ = header.camera
        return estimator

    @classmethod
    def from_params(cls, weights, means, covariances, **params):
        """A fitted estimator holding the given full-covariance mixture.

        Parameters
        ----------
        weights : array-like of shape (n_components,)
            Non-negative, summing to one (within 1e-6; renormalised).
        means : array-like of shape (n_components, n_features)
            Component means.
        covariances : array-like of shape (n_components, n_features, n_features)
            Symmetric positive-definite covariances.
        **params
            Constructor parameters (``reg_covar``, ``random_state``...).

        Returns
        -------
        estimator : IHGaussianMixture
            Inference methods work; fit-history attributes (``leaf_sizes_``...)
            are absent.
        """
        from ._mixture import fitted_from_params

        return fitted_from_params(cls, weights, means, covariances, **params)

    def apply_pose(self, pose):
        """A new fitted estimator moved by a rigid 4x4 pose (``R x + t``).

        Parameters
        ----------
        pose : array-like of shape (4, 4)
            Rigid transform, e.g. camera-to-world for a camera-frame model.
            Poses as files store them (4 to 8 digits) are accepted: a rotation
            block within ``max |R^T R - I| <= 1e-3`` is replaced by the nearest
            rotation, so the covariances stay exactly symmetric; a scaling,
            shear or reflection raises a ValueError.

        Returns
        -------
        moved : IHGaussianMixture
            Means ``R mu + t``, covariances ``R Sigma R^T``; the same parameters
            and fit statistics (``leaf_sizes_``...).
        """
        from ._mixture import fitted_from_params, transform_params

        check_is_fitted(self)
        weights, means, covs = transform_params(self.weights_, self.means_, self.covariances_, pose)
        moved = fitted_from_params(type(self), weights, means, covs, **self.get_params(deep=False))
        for name in _POSE_INVARIANT:
            if hasattr(self, name):
                setattr(moved, name, getattr(self, name))
        return moved
