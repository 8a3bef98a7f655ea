"""The map: its state (masses, means, covariances), versions and deltas, and ``add``.

The estimator checks its arguments and keeps the state; the work is in modules of one
job each: which Gaussians merge, the rules of :mod:`sklearn_ihgmm.maps._merge`; a frame
as components to fuse, ``_intake``; the region queries, ``_regions``; the map's own
wire record, ``_records``; the deltas' bytes, :mod:`sklearn_ihgmm.maps._delta`, and
their application to a map, ``_delta_apply``.
"""

from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.exceptions import NotFittedError
from sklearn.utils import metadata_routing

from .. import _wire
from .._checks import check_mixture, validate_params_once
from .._compat import HasMethods, Interval, StrOptions
from .._mixture import fitted_from_params
from ..camera import Intrinsics
from . import _delta, _delta_apply, _intake, _records, _regions
from ._digest import StateDigest
from ._distance import _DISTANCES, pairs_within
from ._index import SpatialIndex
from ._merge import merge_by_criterion, merge_nearest
from ._rows import FREE, OCCUPIED
from ._rows import ROWS as _ROWS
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
        deltas are the same either way; only the weights differ (R does not depend on
        them; the mean
        log-likelihood of the frames' points rises, see the user guide). Computed
        when first asked for after a change (tens of milliseconds for a few hundred
        components), never in :meth:`add`; 3-D maps only.
    absorb : float or None, default=None
        ``merge="criterion"`` only: a new component that neither test merges but
        whose proxy points (as many as its mass, with exactly its moments) all lie
        within ``absorb`` standard deviations of the map components within
        ``merge_threshold`` of it (each in its own metric; 3 is the coverage of
        :func:`~sklearn_ihgmm.metrics.reconstruction_accuracy`) adds no surface the
        map lacks: it is absorbed, each proxy's share of its mass, mean and scatter
        merged into the map component it lies nearest to. None (the default) appends
        it. 3.0 takes a few more components off a map seen again and again: on a
        building toured twice 5,687 components against 6,605 (the second pass
        +8.8 % against +9.7 %), R 0.868 against 0.867; TUM fr1/xyz 76 against 78,
        R 0.921 against 0.920 (the user guide's fusion tables, :doc:`/large_maps`).
        See :mod:`sklearn_ihgmm.maps`.

    Attributes
    ----------
    masses_ : ndarray of shape (n_components,)
        Points each component stands for.
    weights_ : ndarray of shape (n_components,)
        ``masses_ / masses_.sum()``, or the surface shares (``weights="surface"``).
    means_ : ndarray of shape (n_components, 3)
    covariances_ : ndarray of shape (n_components, 3, 3)
        ``masses_``, ``means_`` and ``covariances_`` are views of the map's own rows,
        not copies: later merges change them (copy them to keep a snapshot), and
        writing into them would corrupt the map.
        They are the map's surfaces (occupied components), as are ``weights_``,
        ``model_`` and the region queries; in a map with free space they are copies
        of the occupied rows (:meth:`to_bytes` writes both kinds).
    free_masses_ : ndarray of shape (n_free_components,)
    free_means_ : ndarray of shape (n_free_components, 3)
    free_covariances_ : ndarray of shape (n_free_components, 3, 3)
        The free-space components (``add(..., free_space=...)``); empty without.
    n_free_components_ : int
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
        Size of the map in the float32 wire format (:meth:`to_bytes`), its free
        space included.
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

    _use_index = True  # False: every pair tested, as before the index (the tests' reference)

    # add()'s keywords are not metadata to route (no set_partial_fit_request)
    __metadata_request__partial_fit = {
        "pose": metadata_routing.UNUSED,
        "intrinsics": metadata_routing.UNUSED,
        "n_points": metadata_routing.UNUSED,
        "free_space": metadata_routing.UNUSED,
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
        "absorb": [Interval(Real, 0, None, closed="neither"), None],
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
        absorb=None,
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
        self.absorb = absorb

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

    def _occupied(self, rows):
        """The occupied rows of a state array: the array itself when the map holds
        no free space (a view, as always), else a copy of those rows."""
        return rows if not self._n_free else rows[self._kinds == OCCUPIED]

    def _free(self, rows):
        return rows[self._kinds == FREE]

    def _to_occupied(self, indices):
        """Indices into all rows, ascending -> the occupied ones' indices into ``means_``."""
        if not self._n_free:
            return indices
        cached = getattr(self, "_rank", None)
        if cached is None or cached[0] != self._version:  # once per version, not per query
            occupied = self._kinds == OCCUPIED
            self._rank = cached = (self._version, occupied, np.cumsum(occupied) - 1)
        _, occupied, rank = cached
        return rank[indices[occupied[indices]]]

    @property
    def masses_(self):
        self._check_started()
        return self._occupied(self._masses)

    @property
    def free_masses_(self):
        """Masses of the free-space components (empty when the map has none)."""
        self._check_started()
        return self._free(self._masses)

    @property
    def free_means_(self):
        """Means of the free-space components, one row each."""
        self._check_started()
        return self._free(self._means)

    @property
    def free_covariances_(self):
        """Covariances of the free-space components, one (3, 3) matrix each."""
        self._check_started()
        return self._free(self._covs)

    @property
    def n_free_components_(self):
        """Free-space components of the map."""
        self._check_started()
        return self._n_free

    @property
    def weights_(self):
        self._check_started()
        return self._weights().copy()

    def _weights(self):
        masses = self._occupied(self._masses)
        if self.weights == "mass":
            return masses / masses.sum()
        if self.weights != "surface":  # set after the first add (set_params, or by hand)
            raise ValueError(f"weights must be 'mass' or 'surface'; got {self.weights!r}.")
        grid = self._grid()
        if self._surface is None or self._surface[0] != grid:  # cached for this grid only
            if self._means.shape[1] != 3:
                raise ValueError(
                    f"weights='surface' needs a 3-D map; this one has {self._means.shape[1]} "
                    "features. Use weights='mass'."
                )
            occupied = (self._occupied(a) for a in (self._masses, self._means, self._covs))
            self._surface = (grid, surface_weights(*occupied, grid))
        return self._surface[1]

    def _grid(self):
        from .._estimator import IHGaussianMixture

        est = self.estimator if self.estimator is not None else IHGaussianMixture()
        return float(est.grid_size)

    @property
    def means_(self):
        self._check_started()
        return self._occupied(self._means)

    @property
    def covariances_(self):
        self._check_started()
        return self._occupied(self._covs)

    @property
    def n_components_(self):
        self._check_started()
        return int(self._masses.shape[0]) - self._n_free

    @property
    def nbytes_(self):
        self._check_started()
        k, d = self._means.shape
        return _wire.nbytes(k, d, "float32", free_space=self._n_free > 0)

    @property
    def model_(self):
        self._check_started()
        key = (self.weights, self._grid() if self.weights == "surface" else None)
        if self._model is None or self._model_weights != key:
            from .._estimator import IHGaussianMixture

            cls = type(self.estimator) if self.estimator is not None else IHGaussianMixture
            means, covs = self._occupied(self._means), self._occupied(self._covs)
            self._model = fitted_from_params(cls, self._weights(), means, covs)
            self._model_weights = key
        return self._model

    def to_bytes(self, precision="float32"):
        """The map in the wire format of :meth:`~sklearn_ihgmm.IHGaussianMixture.to_bytes`.

        A map without free space is written as the mixture of its ``weights_``,
        ``means_`` and ``covariances_``, exactly as before free space existed. A map
        with free space is written as one version-2 mixture record of all its
        components in the map's order, with the wire format's free-space block (a bit
        per component, 1 for free space, as in :meth:`delta`) and each component's
        mass, not its weight, since occupancy weighs the masses against the fixed
        weight of "unknown": :meth:`from_bytes` gives the map back, its free space
        included, and every mixture reader (``IHGaussianMixture.from_bytes``,
        ``ihgmm render``) reads its surfaces. Layout in ``sklearn_ihgmm._wire``.

        Parameters
        ----------
        precision : {"float32", "float16", "float64", "quantized"}, default="float32"
            As for :meth:`IHGaussianMixture.to_bytes
            <sklearn_ihgmm.IHGaussianMixture.to_bytes>`; with free space, float16 holds
            masses up to 65504 only.

        Returns
        -------
        blob : bytes
            ``nbytes_`` bytes in float32.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_ihgmm.maps import GaussianMixtureMap
        >>> wall = np.full((480, 640), 2000, dtype=np.uint16)  # a wall 2 m away
        >>> gmap = GaussianMixtureMap(intrinsics="kinect").add(wall, free_space=True)
        >>> copy = GaussianMixtureMap.from_bytes(gmap.to_bytes())
        >>> copy.n_free_components_ == gmap.n_free_components_ > 0
        True
        >>> copy.classify([[0, 0, 1.0], [0, 0, 2.0], [0, 0, 9.0]]).tolist()
        [0, 1, -1]
        """
        self._check_started()
        if not self._n_free:  # the mixture of the surfaces, the same bytes as always
            return _wire.to_bytes(self.weights_, self.means_, self.covariances_, precision)
        return _records.encode(
            self._masses, self._means, self._covs, self._kinds == FREE, precision
        )

    @classmethod
    def from_bytes(cls, data, **params):
        """A map from a blob of :meth:`to_bytes`, with its free space.

        Parameters
        ----------
        data : bytes-like
            A mixture record: a map's (with or without free space) or any mixture's.
        **params
            Parameters of the new map (``GaussianMixtureMap(**params)``).

        Returns
        -------
        gmap : GaussianMixtureMap
            The record's components as one frame (``n_frames_`` and ``version_`` 1,
            nothing merged), in the record's order, each of its kind. Their masses are
            the record's: a map's masses when it holds free space; a record without
            free space holds weights (summing to one), which become the masses.

        Raises
        ------
        ValueError
            A malformed or damaged blob (as :func:`IHGaussianMixture.from_bytes
            <sklearn_ihgmm.IHGaussianMixture.from_bytes>`), or a map delta.
        """
        masses, means, covs, kinds = _records.decode(data)
        gmap = cls(**params)
        threshold = gmap._bhattacharyya_threshold()  # an empty map merges nothing
        return gmap._add_components(masses, means, covs, threshold, checked=True, kinds=kinds)

    # ------------------------------------------------------------ occupancy
    def occupancy_model(self):
        """The map's occupied and free components as a
        :class:`~sklearn_ihgmm.maps.occupancy.GaussianOccupancy` (built once per version).

        :meth:`occupancy`, :meth:`classify`, :meth:`raycast`, :meth:`segment_is_free`
        and :meth:`to_octomap` ask it; a map without free space knows no free point.

        Returns
        -------
        occupancy : GaussianOccupancy
        """
        self._check_started()
        if self._means.shape[1] != 3:
            raise ValueError(
                f"Occupancy needs a 3-D map; this one has {self._means.shape[1]} features."
            )
        cached = getattr(self, "_occupancy", None)
        if cached is None or cached[0] != self._version:
            from .occupancy import GaussianOccupancy

            occ = GaussianOccupancy(self._masses, self._means, self._covs, self._kinds == FREE)
            self._occupancy = cached = (self._version, occ)
        return cached[1]

    def occupancy(self, X):
        """Probability that each point is occupied; exactly 0.5 where nothing is known.

        See :meth:`GaussianOccupancy.occupancy
        <sklearn_ihgmm.maps.occupancy.GaussianOccupancy.occupancy>`.

        Parameters
        ----------
        X : array-like of shape (n, 3)
            Finite points.

        Returns
        -------
        p : ndarray of shape (n,)
            In [0, 1].

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_ihgmm.maps import GaussianMixtureMap
        >>> gmap = GaussianMixtureMap(intrinsics="kinect")
        >>> wall = np.full((480, 640), 2000, dtype=np.uint16)  # a wall 2 m away
        >>> p = gmap.add(wall, free_space=True).occupancy([[0, 0, 1.0], [0, 0, 2.0], [0, 0, 9]])
        >>> (p < 0.2).tolist(), bool(p[1] > 0.8), float(p[2])
        ([True, False, False], True, 0.5)
        """
        return self.occupancy_model().occupancy(X)

    def classify(self, X, free_below=0.2, occupied_above=0.8):
        """-1 unknown, 0 free, 1 occupied: see :meth:`GaussianOccupancy.classify
        <sklearn_ihgmm.maps.occupancy.GaussianOccupancy.classify>`.

        Parameters
        ----------
        X : array-like of shape (n, 3)
        free_below, occupied_above : float, default=0.2, 0.8

        Returns
        -------
        labels : ndarray of shape (n,), int8
        """
        return self.occupancy_model().classify(X, free_below, occupied_above)

    def raycast(self, origins, directions, max_range, **kwargs):
        """Distance along each ray to the first occupied point (inf if none): see
        :meth:`GaussianOccupancy.raycast
        <sklearn_ihgmm.maps.occupancy.GaussianOccupancy.raycast>`.

        Parameters
        ----------
        origins, directions : array-like of shape (n, 3)
        max_range : float or array-like of shape (n,)
        **kwargs
            ``occupied_above``, ``step``.

        Returns
        -------
        distances : ndarray of shape (n,)
        """
        return self.occupancy_model().raycast(origins, directions, max_range, **kwargs)

    def segment_is_free(self, starts, ends, **kwargs):
        """Whether every point of each segment is free: see
        :meth:`GaussianOccupancy.segment_is_free
        <sklearn_ihgmm.maps.occupancy.GaussianOccupancy.segment_is_free>`.

        Parameters
        ----------
        starts, ends : array-like of shape (n, 3)
        **kwargs
            ``free_below``, ``occupied_above``, ``unknown_is_free``, ``step``.

        Returns
        -------
        free : ndarray of shape (n,), bool
        """
        return self.occupancy_model().segment_is_free(starts, ends, **kwargs)

    def to_octomap(self, path=None, resolution=0.05, **kwargs):
        """The map as an OctoMap ``.bt``: see :meth:`GaussianOccupancy.to_octomap
        <sklearn_ihgmm.maps.occupancy.GaussianOccupancy.to_octomap>`.

        Parameters
        ----------
        path : str, path-like or None, default=None
        resolution : float, default=0.05
        **kwargs
            ``free_below``, ``occupied_above``.

        Returns
        -------
        tree : octomap.OcTree
        """
        return self.occupancy_model().to_octomap(path, resolution, **kwargs)

    # -------------------------------------------------------------- regions
    def components_in_box(self, lower, upper):
        """Indices of the components whose 3-sigma box meets a box.

        A component's 3-sigma box is ``mean +- 3 sqrt(diag(covariance))``, the box
        around its 3-sigma ellipsoid. Found with the map's spatial index in time
        that depends on what is near the box, not on the size of the map.

        Parameters
        ----------
        lower, upper : array-like of shape (n_features,)
            Corners of the closed, axis-aligned box: finite, ``lower <= upper``.

        Returns
        -------
        indices : ndarray of shape (n_found,), int64
            Ascending indices into ``means_``, ``covariances_`` and ``masses_``;
            empty when no component meets the box.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_ihgmm.maps import GaussianMixtureMap
        >>> covs = np.tile(np.eye(3) * 0.01, (3, 1, 1))  # 3-sigma boxes: 0.3 m each way
        >>> gmap = GaussianMixtureMap().add_components(
        ...     [1.0, 1.0, 1.0], [[0, 0, 0], [2, 0, 0], [5, 0, 0]], covs)
        >>> gmap.components_in_box([1.0, -1.0, -1.0], [1.8, 1.0, 1.0]).tolist()
        [1]
        """
        self._check_started()
        lower, upper = _regions.check_box(lower, upper, self._means.shape[1])
        return self._to_occupied(_regions.rows_in_box(self, lower, upper))

    def crop(self, lower, upper):
        """The part of the map whose components meet a box, as a fitted mixture.

        Parameters
        ----------
        lower, upper : array-like of shape (n_features,)
            Corners of the closed, axis-aligned box (see :meth:`components_in_box`).

        Returns
        -------
        model : IHGaussianMixture
            A fitted mixture of the components :meth:`components_in_box` finds, in
            its order (the ``estimator``'s class, as ``model_``). Its
            ``weights_`` are their masses over their total (``weights="surface"``:
            their surface weights among themselves), and ``masses_`` holds the
            map's masses, so that ``GaussianMixtureMap().add(crop)`` counts the points
            they stand for.

        Raises
        ------
        ValueError
            No component meets the box (a mixture needs one), or a bad box.

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_ihgmm.maps import GaussianMixtureMap
        >>> covs = np.tile(np.eye(3) * 0.01, (3, 1, 1))
        >>> gmap = GaussianMixtureMap().add_components(
        ...     [1.0, 3.0, 4.0], [[0, 0, 0], [2, 0, 0], [5, 0, 0]], covs)
        >>> part = gmap.crop([-1.0, -1.0, -1.0], [2.0, 1.0, 1.0])
        >>> part.masses_.tolist(), part.weights_.tolist()
        ([1.0, 3.0], [0.25, 0.75])
        """
        self._check_started()
        lower, upper = _regions.check_box(lower, upper, self._means.shape[1])
        from .._estimator import IHGaussianMixture

        cls = type(self.estimator) if self.estimator is not None else IHGaussianMixture
        return _regions.crop(self, cls(), lower, upper)

    def components_near(self, points, radius):
        """For each point, the components whose 3-sigma box lies within ``radius``.

        A component is near a point when the distance from the point to its 3-sigma
        box (``mean +- 3 sqrt(diag(covariance))``; 0 inside it) is at most
        ``radius``: the components a sphere of that radius around the point meets,
        measured by their boxes.

        Parameters
        ----------
        points : array-like of shape (n_points, n_features) or (n_features,)
            Finite query points (one point for a 1-D array).
        radius : float
            Finite, at least 0.

        Returns
        -------
        indptr : ndarray of shape (n_points + 1,), int64
        indices : ndarray of shape (indptr[-1],), int64
            CSR layout, as in :class:`scipy.sparse.csr_array`: the components near
            point ``p`` are ``indices[indptr[p]:indptr[p + 1]]``, ascending
            (``np.split(indices, indptr[1:-1])`` gives one array per point).

        Examples
        --------
        >>> import numpy as np
        >>> from sklearn_ihgmm.maps import GaussianMixtureMap
        >>> covs = np.tile(np.eye(3) * 0.01, (3, 1, 1))  # boxes 0.3 m each way
        >>> gmap = GaussianMixtureMap().add_components(
        ...     [1.0, 1.0, 1.0], [[0, 0, 0], [2, 0, 0], [5, 0, 0]], covs)
        >>> indptr, indices = gmap.components_near([[1.0, 0, 0], [4.0, 0, 0]], 0.75)
        >>> [a.tolist() for a in np.split(indices, indptr[1:-1])]
        [[0, 1], [2]]
        """
        self._check_started()
        pts = _regions.check_points_and_radius(points, radius, self._means.shape[1])
        return _regions.components_near(self, pts, radius)

    def _drawn_weights(self, rows, rounds):
        """``weights_[rows]`` divided ``rounds`` times by the sum of the whole vector,
        as ``rounds`` normalisations of all of ``weights_`` would give them (the same
        bits): the sums are kept per version, so a view costs what it draws."""
        key = (self._version, self.weights, self._grid() if self.weights == "surface" else None)
        cached = getattr(self, "_weight_sums", None)
        if cached is None or cached[0] != key or len(cached[2]) < rounds:
            first = weights = self._weights()
            sums = []
            for _ in range(rounds):
                sums.append(weights.sum())
                weights = weights / sums[-1]
            self._weight_sums = cached = (key, first, sums)
        weights = cached[1][rows]
        for total in cached[2][:rounds]:
            weights = weights / total
        return weights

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
            the wire format, 64 + 84 bytes a component in 3-D, plus a bit per
            component (a free-space block) when some of them are free space.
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
            free=self._kinds[rows] == FREE,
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
        _delta_apply.apply(self, f)
        return self

    # ------------------------------------------------------------------ add
    def add(self, model_or_depth, pose=None, *, intrinsics=None, n_points=None, free_space=None):
        """Add one frame to the map, and its free space if given.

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
        free_space : bool, dict, tuple, fitted mixture or None, default=None
            The frame's free space, fused with the map's free-space components only
            (never into a surface), by the same merge rules and spatial index. For a
            depth image: True, or a dict of options of
            :func:`~sklearn_ihgmm.maps.free_space.free_space_gaussians` (its
            ``min_depth`` and ``max_depth`` default to the map's), computes it from
            the image. For a model (a frame that arrived over the link): the
            frame's free-space Gaussians in the same frame as the model (``pose``
            applies to both), as the tuple ``(masses, means, covariances)`` that
            ``free_space_gaussians`` returns, or a fitted mixture with ``masses_``.
            None or False: no free space.

        Returns
        -------
        self : GaussianMixtureMap
        """
        threshold = self._bhattacharyya_threshold()
        masses, means, covs, kinds = _intake.frame(
            self, model_or_depth, pose, intrinsics, n_points, free_space
        )
        self._add_components(masses, means, covs, threshold, checked=True, kinds=kinds)
        return self

    def partial_fit(self, X, y=None, *, pose=None, intrinsics=None, n_points=None, free_space=None):
        """Add one frame: the scikit-learn spelling of :meth:`add`.

        Parameters
        ----------
        X : fitted mixture or array-like of shape (H, W)
            A fitted model of the frame or its depth image, as for :meth:`add`.
        y : None
            Ignored.
        pose, intrinsics, n_points, free_space
            As for :meth:`add`.

        Returns
        -------
        self : GaussianMixtureMap
        """
        return self.add(X, pose, intrinsics=intrinsics, n_points=n_points, free_space=free_space)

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

    def _add_components(self, masses, means, covariances, threshold, checked=False, kinds=None):
        """``kinds``: each new component's kind (None: all occupied); a free one
        merges only with the map's free ones."""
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
        means, covs = np.ascontiguousarray(means), np.ascontiguousarray(covs)
        target = np.full(masses.shape[0], -1, dtype=np.int64)
        touched = np.zeros(0, dtype=np.int64)
        saved = (self._masses[touched], self._means[touched], self._covs[touched])
        if self._masses.shape[0]:
            index = self._spatial_index() if self._use_index else None
            cand_new, cand_map, _ = pairs_within(
                means, covs, self._means, self._covs, threshold, index
            )
            if kinds is not None or self._n_free:  # free merges with free only
                new_kinds = kinds if kinds is not None else np.zeros(masses.shape[0], np.uint8)
                same = new_kinds[cand_new] == self._kinds[cand_map]
                cand_new, cand_map = cand_new[same], cand_map[same]
            # the merges write only rows among the pairs: their rollback, and the old
            # bytes of the digest's patch
            touched = np.unique(cand_map)
            saved = (self._masses[touched], self._means[touched], self._covs[touched])
            try:  # a criterion that raises leaves the map as it was
                if self.merge == "nearest":
                    target = merge_nearest(self._state(), masses, means, covs, (cand_new, cand_map))
                else:
                    criterion, grid = self._criterion()
                    target = merge_by_criterion(
                        self._state(),
                        masses,
                        means,
                        covs,
                        (cand_new, cand_map),
                        criterion,
                        grid,
                        self.absorb,
                    )
            except BaseException:
                self._masses[touched], self._means[touched], self._covs[touched] = saved
                raise
        new = target < 0
        n_new = int(new.sum())
        # the rows the merges wrote (an absorbed component may write several): every
        # merge adds mass
        merged_into = touched[self._masses[touched] != saved[0]]
        self._version += 1
        self._changed[merged_into] = self._version
        self._append_rows(
            masses[new],
            means[new],
            covs[new],
            np.arange(self._next_id, self._next_id + n_new),
            np.full(n_new, self._version),
            np.zeros(n_new, np.uint8) if kinds is None else kinds[new],
        )
        self._n_free += 0 if kinds is None else int(kinds[new].sum())
        self._next_id += n_new
        self._n_merged += int((~new).sum())
        self._n_frames += 1
        # the mean frame's mass (for models without sizes) counts surfaces only
        self._frame_mass_total += float(masses.sum() if kinds is None else masses[kinds == 0].sum())
        where = np.searchsorted(touched, merged_into)
        self._digest_state.update(
            merged_into, tuple(a[where] for a in saved), self._ids, *self._state()
        )
        self._digests[self._version] = self._digest()
        if self._index is not None:
            self._index.move(self._means, self._covs, merged_into)
            self._index.extend(self._means, self._covs, self._masses.shape[0])
        self._model = self._surface = None
        return self

    def _set_rows(self, buffers):
        """The state's arrays (``_ROWS``: their first rows filled, the others room to
        grow); the attributes are views of the filled rows."""
        self._buffers = buffers
        for name in _ROWS:
            setattr(self, name, buffers[name])

    def _append_rows(self, *rows):
        """Append rows to the state (``_ROWS`` order), doubling the capacity when full:
        amortised time per row, no copy of the map per frame."""
        n, k = self._masses.shape[0], rows[0].shape[0]
        capacity = self._buffers["_ids"].shape[0]
        if n + k > capacity:
            while capacity < n + k:
                capacity = max(16, 2 * capacity)
            for name in _ROWS:
                old = self._buffers[name]
                grown = np.empty((capacity,) + old.shape[1:], dtype=old.dtype)
                grown[:n] = old[:n]
                self._buffers[name] = grown
        for name, part in zip(_ROWS, rows):
            self._buffers[name][n : n + k] = part
            setattr(self, name, self._buffers[name][: n + k])

    def _spatial_index(self):
        """The map's spatial index (3-D maps), built on first use."""
        if self._index is None and self._means.shape[1] == 3:
            self._index = SpatialIndex.build(
                self._means, self._covs, self._masses.shape[0], self._buffers["_ids"].shape[0]
            )
        return self._index

    def __getstate__(self):
        state = dict(super().__getstate__())  # a copy: Python 3.11's is __dict__ itself
        state.pop("_buffers", None)  # the views pickle as arrays of their rows only
        state.pop("_occupancy", None)  # rebuilt on first use
        state.pop("_rank", None)
        state.pop("_weight_sums", None)
        if state.get("_index") is not None:
            state["_index"] = state["_index"].trimmed()
        return state

    def __setstate__(self, state):
        super().__setstate__(state)
        if hasattr(self, "_masses"):  # the pickled rows are the state, without room
            self.__dict__.setdefault("_index", None)
            self.__dict__.setdefault("absorb", None)  # pickled before absorption: none
            if "_kinds" not in state:  # pickled before free space: all occupied
                self._kinds = np.zeros(self._masses.shape[0], dtype=np.uint8)
            self._n_free = int(np.count_nonzero(self._kinds))
            self._set_rows({name: np.ascontiguousarray(getattr(self, name)) for name in _ROWS})
            if "_digest_state" not in state:  # pickled before the incremental digest
                self._digest_state = StateDigest(self._ids, *self._state())

    def _reset_state(self, d):
        self._set_rows(
            dict(
                _masses=np.zeros(0),
                _means=np.zeros((0, d)),
                _covs=np.zeros((0, d, d)),
                _ids=np.zeros(0, dtype=np.int64),  # stable id of each component, ascending
                _changed=np.zeros(0, dtype=np.int64),  # version that last wrote each one
                _kinds=np.zeros(0, dtype=np.uint8),  # OCCUPIED or FREE
            )
        )
        self._digest_state = StateDigest(self._ids, self._masses, self._means, self._covs)
        self._index = None  # the SpatialIndex, built on first use
        self._n_free = 0  # rows of kind FREE
        self._next_id, self._version = 0, 0
        self._n_frames, self._frame_mass_total, self._n_merged = 0, 0.0, 0
        self._removed = {}  # id -> version that removed it
        self._digests = {0: self._digest()}
        self._model = self._surface = None

    def _digest(self):
        """``_delta.state_digest`` of the state, from the CRCs kept up to date."""
        return self._digest_state.value(self._n_frames, self._n_merged, self._frame_mass_total)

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
