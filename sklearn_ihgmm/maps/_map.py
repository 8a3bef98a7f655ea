"""The map: its state (masses, means, covariances), versions and deltas, and ``add``.

Which Gaussians merge is decided by the rules of :mod:`sklearn_ihgmm.maps._merge`;
the deltas' bytes are :mod:`sklearn_ihgmm.maps._delta`.
"""

from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import NotFittedError
from sklearn.utils import metadata_routing

from .._checks import check_mixture, validate_params_once
from .._compat import HasMethods, Interval, StrOptions
from .._mixture import fitted_from_params, transform_params
from .._wire import nbytes as _wire_nbytes
from .._wire import to_bytes as _wire_to_bytes
from ..camera import Intrinsics
from . import _delta
from ._distance import _DISTANCES
from ._merge import merge_by_criterion, merge_nearest
from ._weights import surface_weights

__all__ = ["GaussianMixtureMap"]

_DEFAULT_HELLINGER = {"nearest": 0.9, "criterion": 0.999}
_MERGES = ("criterion", "nearest")
_WEIGHTS = ("mass", "surface")
_EMPTY_DIGEST = _delta.state_digest(
    np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 3)), 0, 0, 0.0
)


class GaussianMixtureMap(BaseEstimator):
    """A global Gaussian mixture map accumulated from frames.

    Parameters
    ----------
    merge_threshold : float or None, default=None
        Largest distance at which a new component is merged into a map component
        (``merge="nearest"``), or tried for a merge (``"criterion"``).
        For ``distance="hellinger"`` a number in (0, 1); for ``"bhattacharyya"`` a
        positive number. None means Hellinger 0.999 for ``"criterion"`` and 0.9 for
        ``"nearest"`` (Bhattacharyya ``-ln(1 - h^2)``: 6.2 and 1.66).
    distance : {"hellinger", "bhattacharyya"}, default="hellinger"
        Distance between two Gaussians; see :mod:`sklearn_ihgmm.maps`.
    merge : {"criterion", "nearest"}, default="criterion"
        Which pairs merge: those within ``merge_threshold`` that the estimator's
        criterion prefers merged (the nearest first), or GMMap's nearest map
        component within ``merge_threshold``. See :mod:`sklearn_ihgmm.maps`.
    estimator : IHGaussianMixture or None, default=None
        Fits depth images passed to :meth:`add` (cloned per frame), and its
        criterion and ``grid_size`` decide the merges of ``merge="criterion"``;
        None means ``IHGaussianMixture()``.
    intrinsics : Intrinsics, str or None, default=None
        Camera of depth images passed to :meth:`add` (an
        :class:`~sklearn_ihgmm.camera.Intrinsics` or a preset name such as
        ``"tum_fr1"``); can also be given per call.
    voxel_size : float, default=0.1
        Voxel filter of depth images, metres.
    min_depth, max_depth : float, float or None
        Depth range of depth images, metres (see
        :class:`~sklearn_ihgmm.depth.DepthMapTransformer`).
    weights : {"mass", "surface"}, default="mass"
        The weights of the map's mixture (``weights_``, ``model_``, :meth:`to_bytes`).
        ``"mass"``: the masses over their total, so a surface seen in many frames
        weighs as many times more. ``"surface"``: the share of the surface each
        component explains, as a fit on voxel-filtered points weighs its leaves: fixed
        samples of every component (at least 256, each weighing its share of the
        component's mass) are put in the cells of the estimator's ``grid_size``, every
        cell counts once, shared between the components in proportion to the mass they
        put in it (:func:`~sklearn_ihgmm.maps.surface_weights`). The masses, merges and
        deltas are the same either way; only the weights differ (R does not depend on them; the mean
        log-likelihood of the frames' points rises, see the user guide). Computed
        when first asked for after a change (tens of milliseconds for a few hundred
        components), never in :meth:`add`; 3-D maps only.

    Attributes
    ----------
    masses_ : ndarray of shape (n_components,)
        Points each component stands for.
    weights_ : ndarray of shape (n_components,)
        ``masses_ / masses_.sum()``, or the surface shares (``weights="surface"``).
    means_ : ndarray of shape (n_components, 3)
    covariances_ : ndarray of shape (n_components, 3, 3)
    n_components_ : int
    n_frames_ : int
        Frames added.
    n_merged_ : int
        New components merged into map components so far.
    model_ : IHGaussianMixture
        The map as a fitted estimator (built by
        :meth:`~sklearn_ihgmm.IHGaussianMixture.from_params`): ``score_samples``,
        ``sample``, ``predict`` work on it.
    nbytes_ : int
        Size of the map in the float32 wire format (:meth:`to_bytes`).
    version_ : int
        One more after every :meth:`add` (and as :meth:`apply_delta` says).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.maps import GaussianMixtureMap
    >>> depth = np.full((480, 640), 2000, dtype=np.uint16)  # a wall 2 m away
    >>> gmap = GaussianMixtureMap(intrinsics="kinect")
    >>> pose = np.eye(4)
    >>> pose[0, 3] = 0.05  # the camera moved 5 cm to the right
    >>> _ = gmap.add(depth).add(depth, pose=pose)
    >>> gmap.n_frames_, gmap.nbytes_ == 16 + 40 * gmap.n_components_
    (2, True)
    """

    # add()'s keywords are not metadata to route (no set_partial_fit_request)
    __metadata_request__partial_fit = {
        "pose": metadata_routing.UNUSED,
        "intrinsics": metadata_routing.UNUSED,
        "n_points": metadata_routing.UNUSED,
    }

    _parameter_constraints: dict = {
        "merge_threshold": [Interval(Real, 0, None, closed="left"), None],
        "distance": [StrOptions(set(_DISTANCES))],
        "merge": [StrOptions(set(_MERGES))],
        "estimator": [HasMethods(["fit"]), None],
        "intrinsics": [Intrinsics, str, None],
        "voxel_size": [Interval(Real, 0, None, closed="neither"), None],
        "min_depth": [Interval(Real, 0, None, closed="left")],
        "max_depth": [Interval(Real, 0, None, closed="neither"), None],
        "weights": [StrOptions(set(_WEIGHTS))],
    }

    def __init__(
        self,
        merge_threshold=None,
        distance="hellinger",
        *,
        merge="criterion",
        estimator=None,
        intrinsics=None,
        voxel_size=0.1,
        min_depth=0.0,
        max_depth=None,
        weights="mass",
    ):
        self.merge_threshold = merge_threshold
        self.distance = distance
        self.merge = merge
        self.estimator = estimator
        self.intrinsics = intrinsics
        self.voxel_size = voxel_size
        self.min_depth = min_depth
        self.max_depth = max_depth
        self.weights = weights

    # ----------------------------------------------------------- parameters
    def _bhattacharyya_threshold(self):
        validate_params_once(self, self._validate_params)
        if self.distance not in _DISTANCES:
            raise ValueError(f"distance must be one of {_DISTANCES}; got {self.distance!r}.")
        if self.merge not in _MERGES:
            raise ValueError(f"merge must be one of {_MERGES}; got {self.merge!r}.")
        if self.weights not in _WEIGHTS:
            raise ValueError(f"weights must be one of {_WEIGHTS}; got {self.weights!r}.")
        t = self.merge_threshold
        if t is None:
            h = _DEFAULT_HELLINGER[self.merge]
            t = h if self.distance == "hellinger" else -np.log1p(-h * h)
        if isinstance(t, bool) or not isinstance(t, Real) or not np.isfinite(t) or t < 0:
            raise ValueError(f"merge_threshold must be a finite number >= 0; got {t!r}.")
        if self.distance == "hellinger":
            if t >= 1:
                raise ValueError(
                    f"merge_threshold must be below 1 for the Hellinger distance; got {t!r}."
                )
            return float(-np.log1p(-t * t))
        return float(t)

    # ------------------------------------------------------------ the state
    def _check_started(self):
        if not hasattr(self, "_masses"):
            raise NotFittedError("This GaussianMixtureMap holds no frame yet; call add() first.")

    @property
    def masses_(self):
        self._check_started()
        return self._masses.copy()

    @property
    def weights_(self):
        self._check_started()
        return self._weights().copy()

    def _weights(self):
        if self.weights == "mass":
            return self._masses / self._masses.sum()
        if self.weights != "surface":  # set after the first add (set_params, or by hand)
            raise ValueError(f"weights must be 'mass' or 'surface'; got {self.weights!r}.")
        grid = self._grid()
        if self._surface is None or self._surface[0] != grid:  # cached for this grid only
            if self._means.shape[1] != 3:
                raise ValueError(
                    f"weights='surface' needs a 3-D map; this one has {self._means.shape[1]} "
                    "features. Use weights='mass'."
                )
            self._surface = (grid, surface_weights(self._masses, self._means, self._covs, grid))
        return self._surface[1]

    def _grid(self):
        from .._estimator import IHGaussianMixture

        est = self.estimator if self.estimator is not None else IHGaussianMixture()
        return float(est.grid_size)

    @property
    def means_(self):
        self._check_started()
        return self._means.copy()

    @property
    def covariances_(self):
        self._check_started()
        return self._covs.copy()

    @property
    def n_components_(self):
        self._check_started()
        return int(self._masses.shape[0])

    @property
    def nbytes_(self):
        self._check_started()
        return _wire_nbytes(self._masses.shape[0], self._means.shape[1], "float32")

    @property
    def model_(self):
        self._check_started()
        key = (self.weights, self._grid() if self.weights == "surface" else None)
        if self._model is None or self._model_weights != key:
            from .._estimator import IHGaussianMixture

            cls = type(self.estimator) if self.estimator is not None else IHGaussianMixture
            self._model = fitted_from_params(cls, self._weights(), self._means, self._covs)
            self._model_weights = key
        return self._model

    def to_bytes(self, precision="float32"):
        """The map in the wire format of :meth:`~sklearn_ihgmm.IHGaussianMixture.to_bytes`.

        Parameters
        ----------
        precision : {"float32", "float16", "float64"}, default="float32"

        Returns
        -------
        blob : bytes
        """
        self._check_started()
        return _wire_to_bytes(self.weights_, self._means, self._covs, precision=precision)

    # --------------------------------------------------------------- deltas
    @property
    def version_(self):
        """Map version: 0 before the first frame, then one more per ``add``."""
        self._check_started()
        return self._version

    def delta(self, since):
        """What changed since version ``since``, as bytes for a receiver's copy.

        Parameters
        ----------
        since : int
            A version this map went through (``version_`` when the receiver's copy
            was taken); 0 is the empty map, so ``delta(0)`` is the whole map.

        Returns
        -------
        blob : bytes
            The components added or changed since then (id, mass, mean,
            covariance in float64), the ids removed, the base and new versions and
            digests of the map's state, CRC-checked (layout in
            :mod:`sklearn_ihgmm.maps._delta`): a record of kind "delta" in version 2 of
            the wire format, 64 + 84 bytes a component in 3-D.
            :meth:`apply_delta` on the older map reproduces this one bit for bit.
        """
        self._check_started()
        if (
            isinstance(since, bool)
            or not isinstance(since, Integral)
            or not (0 <= since <= self._version)
        ):
            raise ValueError(
                f"since must be a version between 0 and version_ = {self._version}; got {since!r}."
            )
        if since not in self._digests:
            raise ValueError(
                f"This map has no record of version {since} (it received "
                "that version range as one delta); use a version it was at."
            )
        if since == self._version:
            raise ValueError(f"since = version_ = {since}: nothing changed; send nothing.")
        rows = np.flatnonzero(self._changed > since)
        removed = sorted(i for i, v in self._removed.items() if v > since)
        return _delta.encode(
            base_version=since,
            new_version=self._version,
            base_digest=self._digests[since],
            new_digest=self._digests[self._version],
            n_frames=self._n_frames,
            n_merged=self._n_merged,
            mass_total=self._frame_mass_total,
            ids=self._ids[rows],
            masses=self._masses[rows],
            means=self._means[rows],
            covariances=self._covs[rows],
            removed=removed,
        )

    def apply_delta(self, blob):
        """Apply a :meth:`delta` of the map this one is a copy of.

        Parameters
        ----------
        blob : bytes
            A delta whose base is this map's current version and state.

        Returns
        -------
        self : GaussianMixtureMap
            Now equal to the sender's map at the delta's new version.

        Raises
        ------
        ValueError
            A damaged blob (CRC, length, values), a delta for another version (one
            already applied, or with a gap before it) or for another map (the base
            digest differs). The map is unchanged after a refusal.
        """
        f = _delta.decode(blob)
        version = getattr(self, "_version", 0)
        digest = self._digests[version] if hasattr(self, "_digests") else _EMPTY_DIGEST
        if f["base_version"] != version:
            why = (
                "it was applied already, or an older delta arrived late"
                if f["base_version"] < version
                else "an earlier delta is missing"
            )
            raise ValueError(
                f"Map delta out of order: it applies to version "
                f"{f['base_version']}, this map is at version {version} ({why})."
            )
        if f["base_digest"] != digest:
            raise ValueError(
                f"Map delta for another map: its base (version "
                f"{f['base_version']}) has digest {f['base_digest']:#010x}, this "
                f"map's state has {digest:#010x}."
            )
        d = f["d"]
        if hasattr(self, "_masses") and self._means.shape[1] != d:
            raise ValueError(f"Map delta has {d} features; the map has {self._means.shape[1]}.")
        state = (
            (self._ids, self._masses, self._means, self._covs, self._changed)
            if hasattr(self, "_masses")
            else (
                np.zeros(0, np.int64),
                np.zeros(0),
                np.zeros((0, d)),
                np.zeros((0, d, d)),
                np.zeros(0, np.int64),
            )
        )
        ids, masses, means, covs, changed, new_digest = _delta.apply(f, *state)
        # every check passed: commit
        if not hasattr(self, "_masses"):
            self._reset_state(d)
        self._ids, self._masses, self._means, self._covs, self._changed = (
            ids,
            masses,
            means,
            covs,
            changed,
        )
        for i in f["removed"]:
            self._removed[int(i)] = f["new_version"]
        self._next_id = max(self._next_id, int(ids.max()) + 1)
        self._version = f["new_version"]
        self._n_frames, self._n_merged = f["n_frames"], f["n_merged"]
        self._frame_mass_total = f["mass_total"]
        self._digests[self._version] = new_digest
        self._model = self._surface = None
        return self

    # ------------------------------------------------------------------ add
    def add(self, model_or_depth, pose=None, *, intrinsics=None, n_points=None):
        """Add one frame to the map.

        Parameters
        ----------
        model_or_depth : fitted mixture or array-like of shape (H, W)
            Either a fitted full-covariance mixture with ``weights_``, ``means_``
            and ``covariances_`` (an :class:`~sklearn_ihgmm.IHGaussianMixture`, or
            a :class:`sklearn.mixture.GaussianMixture`), or one depth image of
            stored values, which is voxel filtered and fitted with ``estimator``.
        pose : array-like of shape (4, 4) or None, default=None
            Camera-to-world pose of the frame. For a model: applied to it (None:
            the model is already in the world frame). For a depth image: applied to
            its points (None: the camera frame is the world frame).
        intrinsics : Intrinsics, str or None, default=None
            Camera of a depth image; defaults to the ``intrinsics`` parameter.
        n_points : float or None, default=None
            Points the model stands for, so that its masses are
            ``weights_ * n_points``. None uses the model's ``leaf_sizes_`` when it
            has them (a fit), or its ``masses_`` (another map), else the mean
            mass of the frames added so far (1.0 for the first frame), so that
            such a frame (e.g. decoded from bytes) counts as much as an average
            one.

        Returns
        -------
        self : GaussianMixtureMap
        """
        threshold = self._bhattacharyya_threshold()
        if hasattr(model_or_depth, "means_") and hasattr(model_or_depth, "covariances_"):
            model = model_or_depth
        else:
            model = self._fit_depth(model_or_depth, pose, intrinsics)
            pose = None  # the points were posed already
        weights = np.asarray(model.weights_, dtype=float) / np.sum(model.weights_)
        if pose is not None:  # checks the parameters, as check_mixture does
            weights, means, covs = transform_params(weights, model.means_, model.covariances_, pose)
        else:
            weights, means, covs = check_mixture(weights, model.means_, model.covariances_)
        masses = self._frame_masses(model, weights, n_points)
        keep = masses > 0  # a zero-weight component stands for no point: nothing to add
        if not keep.any():
            raise ValueError(
                "The frame's components all have zero mass (weights times "
                "n_points); there is nothing to add."
            )
        self._add_components(masses[keep], means[keep], covs[keep], threshold, checked=True)
        return self

    def partial_fit(self, X, y=None, *, pose=None, intrinsics=None, n_points=None):
        """Add one frame: the scikit-learn spelling of :meth:`add`.

        Parameters
        ----------
        X : fitted mixture or array-like of shape (H, W)
            A fitted model of the frame or its depth image, as for :meth:`add`.
        y : None
            Ignored.
        pose, intrinsics, n_points
            As for :meth:`add`.

        Returns
        -------
        self : GaussianMixtureMap
        """
        return self.add(X, pose, intrinsics=intrinsics, n_points=n_points)

    def _fit_depth(self, depth, pose, intrinsics):
        from .._estimator import IHGaussianMixture
        from ..camera import Intrinsics
        from ..depth import DepthMapTransformer

        intr = intrinsics if intrinsics is not None else self.intrinsics
        if intr is None:
            raise ValueError(
                "A depth image needs camera intrinsics: pass intrinsics= to add() or to "
                "GaussianMixtureMap (an Intrinsics or a preset name such as 'tum_fr1')."
            )
        if isinstance(intr, str):
            intr = Intrinsics.preset(intr)
        transformer = DepthMapTransformer.from_intrinsics(
            intr,
            voxel_size=self.voxel_size,
            pose=pose,
            min_depth=self.min_depth,
            max_depth=self.max_depth,
        )
        points = transformer.fit_transform(depth)
        est = clone(self.estimator) if self.estimator is not None else IHGaussianMixture()
        return est.fit(points)

    def _frame_masses(self, model, weights, n_points):
        if n_points is not None:
            if isinstance(n_points, bool) or not isinstance(n_points, Real) or not n_points > 0:
                raise ValueError(f"n_points must be a positive number; got {n_points!r}.")
            return weights * float(n_points)
        sizes = getattr(model, "masses_", None)  # another map
        if sizes is None:
            sizes = getattr(model, "leaf_sizes_", None)
        if sizes is not None and np.shape(sizes) == weights.shape:
            return np.asarray(sizes, dtype=float)
        if getattr(self, "_frame_mass_total", 0.0) > 0:
            return weights * (self._frame_mass_total / self._n_frames)
        return weights.copy()

    def add_components(self, masses, means, covariances):
        """Add world-frame components with their masses, as one frame.

        Parameters
        ----------
        masses : array-like of shape (n,)
            Positive masses (point counts).
        means : array-like of shape (n, d)
        covariances : array-like of shape (n, d, d)

        Returns
        -------
        self : GaussianMixtureMap
        """
        return self._add_components(masses, means, covariances, self._bhattacharyya_threshold())

    def _add_components(self, masses, means, covariances, threshold, checked=False):
        masses = np.array(masses, dtype=float)
        if masses.ndim != 1 or not np.all(np.isfinite(masses)) or np.any(masses <= 0):
            raise ValueError("masses must be a 1-D array of finite positive numbers.")
        if checked:  # check_mixture or transform_params made them exactly symmetric
            covs = covariances
        else:  # check_mixture: exactly symmetric, as deltas store them
            _, means, covs = check_mixture(masses / masses.sum(), means, covariances)
        if not hasattr(self, "_masses"):
            self._reset_state(means.shape[1])
        elif means.shape[1] != self._means.shape[1]:
            raise ValueError(
                f"The frame has {means.shape[1]} features; the map has {self._means.shape[1]}."
            )
        saved = (self._masses.copy(), self._means.copy(), self._covs.copy())
        try:  # a criterion that raises leaves the map as it was
            if self._masses.shape[0] == 0:
                target = np.full(masses.shape[0], -1, dtype=np.int64)
            elif self.merge == "nearest":
                target = merge_nearest(self._state(), masses, means, covs, threshold)
            else:
                criterion, grid = self._criterion()
                target = merge_by_criterion(
                    self._state(), masses, means, covs, threshold, criterion, grid
                )
        except BaseException:
            self._masses, self._means, self._covs = saved
            raise
        new = target < 0
        n_new = int(new.sum())
        self._version += 1
        self._changed[np.unique(target[~new])] = self._version
        self._masses = np.concatenate([self._masses, masses[new]])
        self._means = np.concatenate([self._means, means[new]])
        self._covs = np.concatenate([self._covs, covs[new]])
        self._ids = np.concatenate([self._ids, np.arange(self._next_id, self._next_id + n_new)])
        self._changed = np.concatenate([self._changed, np.full(n_new, self._version)])
        self._next_id += n_new
        self._n_merged += int((~new).sum())
        self._n_frames += 1
        self._frame_mass_total += float(masses.sum())
        self._digests[self._version] = self._digest()
        self._model = self._surface = None
        return self

    def _reset_state(self, d):
        self._masses, self._means, self._covs = np.zeros(0), np.zeros((0, d)), np.zeros((0, d, d))
        self._ids = np.zeros(0, dtype=np.int64)  # stable id of each component, ascending
        self._changed = np.zeros(0, dtype=np.int64)  # version that last wrote each one
        self._next_id, self._version = 0, 0
        self._n_frames, self._frame_mass_total, self._n_merged = 0, 0.0, 0
        self._removed = {}  # id -> version that removed it
        self._digests = {0: self._digest()}
        self._model = self._surface = None

    def _digest(self):
        return _delta.state_digest(
            self._ids,
            self._masses,
            self._means,
            self._covs,
            self._n_frames,
            self._n_merged,
            self._frame_mass_total,
        )

    def _state(self):
        """The arrays the merge rules change in place."""
        return self._masses, self._means, self._covs

    def _criterion(self):
        from .._estimator import IHGaussianMixture

        est = self.estimator if self.estimator is not None else IHGaussianMixture()
        return est._make_criterion(), float(est.grid_size)

    @property
    def n_frames_(self):
        self._check_started()
        return self._n_frames

    @property
    def n_merged_(self):
        self._check_started()
        return self._n_merged
