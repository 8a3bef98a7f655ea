"""Fuse per-frame Gaussian mixtures into one global map.

A robot compresses every depth frame into a mixture (:class:`~sklearn_ihgmm.IHGaussianMixture`),
moves it into the world frame with the frame's camera-to-world pose, and adds it to a
:class:`GaussianMixtureMap`. Components of the new frame that describe a surface the map
already holds are merged into the map's component; the others are appended. The map
therefore grows with the explored surface, not with the number of frames.

Distances between two Gaussians
-------------------------------
With ``Sigma = (Sigma_1 + Sigma_2) / 2`` and ``delta = mu_1 - mu_2``, the
**Bhattacharyya distance** is

    D_B = 1/8 delta^T Sigma^-1 delta + 1/2 ln( det Sigma / sqrt(det Sigma_1 det Sigma_2) ),

zero for identical Gaussians and unbounded; the **Hellinger distance** is

    H = sqrt(1 - exp(-D_B))  in [0, 1)

(``exp(-D_B)`` is the Bhattacharyya coefficient ``integral sqrt(p_1 p_2)``). For two
equal covariances offset by ``delta`` along an axis of standard deviation ``sigma``,
``D_B = delta^2 / (8 sigma^2)``: ``H = 0.9`` (the default threshold) is an offset of
3.6 sigma, ``H = 0.5`` of 1.5 sigma.

Merging
-------
Each component of the map carries a **mass**, the number of points it stands for (a
fitted component's leaf size). A new component is compared with the map's components
as they were before the frame, and goes to the nearest one (by the chosen distance) if
that distance is at most ``merge_threshold``. A map component and the new components
sent to it are replaced by their moment-matched merge, which has exactly the mean and
covariance of their mass-weighted mixture:

    M = sum m_i,   mu = sum m_i mu_i / M,
    Sigma = sum m_i (Sigma_i + (mu_i - mu)(mu_i - mu)^T) / M.

New components are never merged with each other, nor map components among themselves,
so adding the same frame twice leaves the map's components where they are (each new
component's nearest map component is its own copy, at distance 0) and doubles every
mass (weights unchanged). Candidate pairs come from a k-d tree (``scipy.spatial.cKDTree``)
on the map's means: ``D_B <= t`` implies
``|delta|^2 <= 8 t lambda_max(Sigma) <= 4 t (lambda_max(Sigma_1) + lambda_max(Sigma_2))``
(the log-determinant term is never negative), so the ball query of that radius misses
no pair.

The global weights are the masses over their total.

Measured on TUM fr1/xyz
-----------------------
The 30 shared frames with their ground-truth poses (``read_tum_folder``, intrinsics
preset ``"tum_fr1"``, depth scale 5000); each frame is voxel filtered at 0.1 m in the
world frame and fitted with ``IHGaussianMixture()``; R is
:func:`~sklearn_ihgmm.metrics.reconstruction_accuracy` on all 30 frames' points together
(world frame, voxel filtered at 0.1 m) and H their mean log-likelihood: the table is in
the documentation (docs/exchange.rst, from ``benchmarks/bench_exchange.py``).

The default map holds 13% of the components of the frames, and its growth flattens as
the camera revisits the same surfaces: 43, 61, 79, 85 and 90 components after 1, 5, 10,
20 and 30 frames (Hellinger 0.5: 43, 164, 272, 349, 376). Its R is above that of the
concatenated frames but below a refit on all the points: merging components that are
offset by pose and sensor noise makes them thicker, and their 3-sigma ellipsoids reach
into empty cells. Adding the 30 fitted models takes about 60 ms in total (2 ms a
frame); adding the 30 depth images, fits included, 0.25 s.

Examples
--------
>>> import numpy as np
>>> from sklearn_ihgmm import IHGaussianMixture
>>> from sklearn_ihgmm.fusion import GaussianMixtureMap
>>> rng = np.random.default_rng(0)
>>> X = np.vstack([rng.normal(c, 0.05, (300, 3)) for c in ((0, 0, 2), (1, 0, 2))])
>>> frame = IHGaussianMixture().fit(X)
>>> gmap = GaussianMixtureMap().add(frame).add(frame)
>>> gmap.n_frames_, gmap.n_components_ == frame.n_components_
(2, True)
>>> bool(np.allclose(gmap.model_.weights_, frame.weights_))
True
"""

from numbers import Real

import numpy as np
from scipy.spatial import cKDTree
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import NotFittedError

from ._params import fitted_from_params, transform_params, validate_params
from ._wire import nbytes as _wire_nbytes
from ._wire import to_bytes as _wire_to_bytes

__all__ = ["GaussianMixtureMap", "gaussian_distance", "merge_moments"]

_DISTANCES = ("hellinger", "bhattacharyya")
_DEFAULT_HELLINGER = 0.9


def _bhattacharyya(m1, c1, m2, c2):
    cov = 0.5 * (c1 + c2)
    delta = m1 - m2
    maha = np.einsum("ki,ki->k", delta, np.linalg.solve(cov, delta[..., None])[..., 0])
    logdet = np.linalg.slogdet(cov)[1]
    logdet1 = np.linalg.slogdet(c1)[1]
    logdet2 = np.linalg.slogdet(c2)[1]
    return np.maximum(maha / 8.0 + 0.5 * logdet - 0.25 * (logdet1 + logdet2), 0.0)


def _gaussians(means, covariances, which):
    """(n, d) means and (n, d, d) positive-definite covariances, or a ValueError."""
    m = np.asarray(means, dtype=float)
    c = np.asarray(covariances, dtype=float)
    m = m[None] if m.ndim == 1 else m
    c = c[None] if c.ndim == 2 else c
    if m.ndim != 2 or m.shape[0] == 0:
        raise ValueError(f"means{which} must have shape (n_pairs, d) or (d,); got {m.shape}.")
    try:
        _, m, c = validate_params(np.full(m.shape[0], 1.0 / m.shape[0]), m, c)
    except ValueError as exc:
        raise ValueError(f"Gaussians {which}: {exc}") from None
    return m, c


def gaussian_distance(means1, covariances1, means2, covariances2, distance="hellinger"):
    """Hellinger or Bhattacharyya distance between pairs of Gaussians.

    Parameters
    ----------
    means1, means2 : array-like of shape (n_pairs, d) or (d,)
    covariances1, covariances2 : array-like of shape (n_pairs, d, d) or (d, d)
        Positive definite.
    distance : {"hellinger", "bhattacharyya"}, default="hellinger"
        See the module docstring for the formulas.

    Returns
    -------
    dist : ndarray of shape (n_pairs,), or float for single Gaussians

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.fusion import gaussian_distance
    >>> I = np.eye(3)
    >>> float(gaussian_distance([0, 0, 0], I, [0, 0, 0], I))
    0.0
    >>> round(float(gaussian_distance([0, 0, 0], I, [2, 0, 0], I, "bhattacharyya")), 6)
    0.5
    """
    if distance not in _DISTANCES:
        raise ValueError(f"distance must be one of {_DISTANCES}; got {distance!r}.")
    single = np.ndim(means1) == 1
    m1, c1 = _gaussians(means1, covariances1, "1")
    m2, c2 = _gaussians(means2, covariances2, "2")
    if m1.shape != m2.shape:
        raise ValueError(
            f"means1 and means2 must have the same shape (n_pairs, d); got {m1.shape} "
            f"and {m2.shape}."
        )
    d = _bhattacharyya(m1, c1, m2, c2)
    if distance == "hellinger":
        d = np.sqrt(-np.expm1(-d))
    return float(d[0]) if single else d


def merge_moments(masses, means, covariances):
    """Moment-matched merge of weighted Gaussians into one.

    Parameters
    ----------
    masses : array-like of shape (n,)
        Positive masses (point counts).
    means : array-like of shape (n, d)
    covariances : array-like of shape (n, d, d)

    Returns
    -------
    mass : float
        ``sum(masses)``.
    mean : ndarray of shape (d,)
    covariance : ndarray of shape (d, d)
        The mean and covariance of the mixture ``sum m_i N(mu_i, Sigma_i) / M``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.fusion import merge_moments
    >>> M, mu, C = merge_moments([1, 1], [[-1.0, 0.0], [1.0, 0.0]], [np.eye(2)] * 2)
    >>> M, mu.tolist(), C.tolist()
    (2.0, [0.0, 0.0], [[2.0, 0.0], [0.0, 1.0]])
    """
    m = np.asarray(masses, dtype=float)
    if m.ndim != 1 or m.shape[0] == 0 or not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise ValueError(f"masses must be a non-empty 1-D array of finite positive numbers; "
                         f"got {np.asarray(masses)!r:.80}.")
    with np.errstate(over="ignore"):
        total = m.sum()
    if not np.isfinite(total):
        raise ValueError("masses overflow: their sum is not finite.")
    _, mu_i, c_i = validate_params(m / total, means, covariances)
    return _merge_moments(m, mu_i, c_i)


def _merge_moments(m, mu_i, c_i):
    """merge_moments of already checked float arrays (the map's hot loop)."""
    total = m.sum()
    mu = m @ mu_i / total
    dev = mu_i - mu
    cov = np.einsum("i,ijk->jk", m, c_i + dev[:, :, None] * dev[:, None, :]) / total
    return float(total), mu, 0.5 * (cov + cov.T)


class GaussianMixtureMap(BaseEstimator):
    """A global Gaussian mixture map accumulated from frames.

    Parameters
    ----------
    merge_threshold : float or None, default=None
        Largest distance at which a new component is merged into a map component.
        For ``distance="hellinger"`` a number in (0, 1); for ``"bhattacharyya"`` a
        positive number. None means Hellinger 0.9, that is Bhattacharyya
        ``-ln(1 - 0.81) = 1.66``.
    distance : {"hellinger", "bhattacharyya"}, default="hellinger"
        Distance between two Gaussians; see the module docstring.
    estimator : IHGaussianMixture or None, default=None
        Fits depth images passed to :meth:`add` (cloned per frame); None means
        ``IHGaussianMixture()``.
    intrinsics : Intrinsics, str or None, default=None
        Camera of depth images passed to :meth:`add` (an
        :class:`~sklearn_ihgmm.camera.Intrinsics` or a preset name such as
        ``"tum_fr1"``); can also be given per call.
    voxel_size : float, default=0.1
        Voxel filter of depth images, metres.
    min_depth, max_depth : float, float or None
        Depth range of depth images, metres (see
        :class:`~sklearn_ihgmm.depth.DepthMapTransformer`).

    Attributes
    ----------
    masses_ : ndarray of shape (n_components,)
        Points each component stands for.
    weights_ : ndarray of shape (n_components,)
        ``masses_ / masses_.sum()``.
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

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.fusion import GaussianMixtureMap
    >>> depth = np.full((48, 64), 2000, dtype=np.uint16)  # a wall 2 m away
    >>> gmap = GaussianMixtureMap(intrinsics="kinect")
    >>> pose = np.eye(4)
    >>> pose[0, 3] = 0.05  # the camera moved 5 cm to the right
    >>> _ = gmap.add(depth).add(depth, pose=pose)
    >>> gmap.n_frames_, gmap.nbytes_ == 16 + 40 * gmap.n_components_
    (2, True)
    """

    def __init__(
        self,
        merge_threshold=None,
        distance="hellinger",
        *,
        estimator=None,
        intrinsics=None,
        voxel_size=0.1,
        min_depth=0.0,
        max_depth=None,
    ):
        self.merge_threshold = merge_threshold
        self.distance = distance
        self.estimator = estimator
        self.intrinsics = intrinsics
        self.voxel_size = voxel_size
        self.min_depth = min_depth
        self.max_depth = max_depth

    # ----------------------------------------------------------- parameters
    def _bhattacharyya_threshold(self):
        if self.distance not in _DISTANCES:
            raise ValueError(f"distance must be one of {_DISTANCES}; got {self.distance!r}.")
        t = self.merge_threshold
        if t is None:
            t = _DEFAULT_HELLINGER if self.distance == "hellinger" else -np.log1p(-0.81)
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
            raise NotFittedError(
                "This GaussianMixtureMap holds no frame yet; call add() first."
            )

    @property
    def masses_(self):
        self._check_started()
        return self._masses.copy()

    @property
    def weights_(self):
        self._check_started()
        return self._masses / self._masses.sum()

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
        if self._model is None:
            from ._estimator import IHGaussianMixture

            cls = type(self.estimator) if self.estimator is not None else IHGaussianMixture
            self._model = fitted_from_params(cls, self.weights_, self._means, self._covs)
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
        weights, means, covs = validate_params(
            np.asarray(model.weights_, dtype=float) / np.sum(model.weights_),
            model.means_, model.covariances_,
        )
        if pose is not None:
            weights, means, covs = transform_params(weights, means, covs, pose)
        masses = self._frame_masses(model, weights, n_points)
        keep = masses > 0  # a zero-weight component stands for no point: nothing to add
        if not keep.any():
            raise ValueError("The frame's components all have zero mass (weights times "
                             "n_points); there is nothing to add.")
        self._add_components(masses[keep], means[keep], covs[keep], threshold)
        return self

    def _fit_depth(self, depth, pose, intrinsics):
        from ._estimator import IHGaussianMixture
        from .camera import Intrinsics
        from .depth import DepthMapTransformer

        intr = intrinsics if intrinsics is not None else self.intrinsics
        if intr is None:
            raise ValueError(
                "A depth image needs camera intrinsics: pass intrinsics= to add() or to "
                "GaussianMixtureMap (an Intrinsics or a preset name such as 'tum_fr1')."
            )
        if isinstance(intr, str):
            intr = Intrinsics.preset(intr)
        transformer = DepthMapTransformer.from_intrinsics(
            intr, voxel_size=self.voxel_size, pose=pose,
            min_depth=self.min_depth, max_depth=self.max_depth,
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

    def _add_components(self, masses, means, covariances, threshold):
        masses = np.array(masses, dtype=float)
        if masses.ndim != 1 or not np.all(np.isfinite(masses)) or np.any(masses <= 0):
            raise ValueError("masses must be a 1-D array of finite positive numbers.")
        _, means, covs = validate_params(masses / masses.sum(), means, covariances)
        if not hasattr(self, "_masses"):
            self._masses, self._means, self._covs = masses, means, covs
            self._n_frames, self._frame_mass_total, self._n_merged = 0, 0.0, 0
        elif means.shape[1] != self._means.shape[1]:
            raise ValueError(
                f"The frame has {means.shape[1]} features; "
                f"the map has {self._means.shape[1]}."
            )
        else:
            self._merge(masses, means, covs, threshold)
        self._n_frames += 1
        self._frame_mass_total += float(masses.sum())
        self._model = None
        return self

    def _merge(self, masses, means, covs, threshold):
        n_map, n_new = self._masses.shape[0], masses.shape[0]
        lam_map = np.linalg.eigvalsh(self._covs)[:, -1]
        lam_new = np.linalg.eigvalsh(covs)[:, -1]
        radii = np.sqrt(4.0 * threshold * (lam_new + lam_map.max())) * (1 + 1e-9)
        lists = cKDTree(self._means).query_ball_point(means, radii)
        cand_new = np.repeat(np.arange(n_new), [len(x) for x in lists])
        cand_map = np.fromiter((i for x in lists for i in x), dtype=np.int64,
                               count=cand_new.shape[0])
        target = np.full(n_new, -1, dtype=np.int64)
        if cand_new.shape[0]:
            dist = _bhattacharyya(self._means[cand_map], self._covs[cand_map],
                                  means[cand_new], covs[cand_new])
            keep = dist <= threshold
            cand_new, cand_map, dist = cand_new[keep], cand_map[keep], dist[keep]
        if cand_new.shape[0]:
            order = np.lexsort((cand_map, dist, cand_new))  # nearest first, then lowest index
            cand_new, cand_map = cand_new[order], cand_map[order]
            first = np.r_[True, cand_new[1:] != cand_new[:-1]]
            target[cand_new[first]] = cand_map[first]
        merged = target >= 0
        for t in np.unique(target[merged]):
            js = np.nonzero(target == t)[0]
            self._masses[t], self._means[t], self._covs[t] = _merge_moments(
                np.r_[self._masses[t], masses[js]],
                np.vstack([self._means[t][None], means[js]]),
                np.concatenate([self._covs[t][None], covs[js]]),
            )
        new = ~merged
        self._masses = np.concatenate([self._masses, masses[new]])
        self._means = np.concatenate([self._means, means[new]])
        self._covs = np.concatenate([self._covs, covs[new]])
        self._n_merged += int(merged.sum())
        assert self._masses.shape[0] == n_map + int(new.sum())

    @property
    def n_frames_(self):
        self._check_started()
        return self._n_frames

    @property
    def n_merged_(self):
        self._check_started()
        return self._n_merged
