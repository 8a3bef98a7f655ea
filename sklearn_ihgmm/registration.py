"""Rigid registration of Gaussian mixtures: align frames and maps without known poses.

:func:`register` finds the rigid motion ``x -> R x + t`` that carries a source
mixture onto a target mixture; :func:`track` chains it over a sequence of frames
(odometry). Either side may be a fitted :class:`~sklearn_ihgmm.IHGaussianMixture`,
a :class:`~sklearn_ihgmm.GaussianMixtureMap`, any object with full-covariance
``weights_``, ``means_`` and ``covariances_``, or an ``(n, 3)`` point array (each
point becomes a Gaussian with the covariance of its 20 nearest neighbours, as in
generalized ICP).

The objective
-------------
For ``p = sum_i w_i N(mu_i, S_i)`` moved by the pose and ``q = sum_j v_j N(nu_j, T_j)``,
the L2 distance ``integral (p - q)^2`` has a closed form, as the product of two
Gaussians integrates to a Gaussian of the difference of their means::

    ||p - q||^2 = <p, p> + <q, q> - 2 <p, q>,
    <p, q> = sum_ij w_i v_j N(R mu_i + t - nu_j; 0, R S_i R^T + T_j).

``<p, p>`` and ``<q, q>`` do not change with a rigid motion, so minimising the L2
distance is maximising the cross term ``<p, q>`` (``method="l2"``, the default).
It is symmetric (``register(b, a)`` is the inverse of ``register(a, b)``), has its
global maximum at the true motion for two copies of one mixture, and needs no
correspondences: every pair of components closer than 3 standard deviations (plus a
margin) contributes, found with a k-d tree (:class:`scipy.spatial.cKDTree`) on the
target's means. ``method="likelihood"`` instead maximises the expected
log-likelihood ``sum_i w_i log(sum_j v_j N(...) + outlier_density)`` of the source
under the target (each source component counts by its weight; the uniform outlier
density bounds the pull of components that have no partner), measured as the
alternative in the registration benchmark.

With ``robust=True`` (the default; ``"l2"`` only), the L2 optimum is followed by one
more exact stage in which every component of both sides counts by its weight times
``1 / (1 + d / 5)^2`` (Geman-McClure), ``d`` its squared Mahalanobis distance
``r^T (S_i + T_j)^-1 r`` to its nearest partner on the other side at that optimum:
parts seen by one side only (the edges of a field of view) pull less. The weights are
symmetric in the two sides, and for two copies of one mixture (``d = 0``) nothing
changes. ``objective``, ``fitness`` and ``information`` stay those of the plain
``<p, q>``.

Optimisation: Levenberg-Marquardt on SE(3) with left perturbations
``exp(xi) [R | t]``, the exact gradient (including the rotation of the source
covariances) and the Gauss-Newton curvature ``sum_ij f_ij J^T (C_ij)^-1 J``, in numba
(``sklearn_ihgmm._kernels.registration``). Coarse to fine: every pair covariance
is first widened by ``scales[0]^2 I`` (a wider basin), then by the next scale, down
to 0 (the exact objective).

``fitness`` is the normalised overlap ``<p, q> / sqrt(<p, p> <q, q>)`` at the
returned pose, in [0, 1] (Cauchy-Schwarz): 1 for identical mixtures, 0 without any
overlap. ``1 - fitness`` is the squared L2 distance of the two mixtures scaled to
unit norm, divided by two.

Without a guess (``global_search=True``, e.g. two robots' maps): both mixtures are
merged into coarse ones (components moment-matched per cell of ``coarse_size``
metres); a deterministic set of rotations spread evenly over SO(3) (a
super-Fibonacci spiral, Alexa 2022), each with the translation that aligns the
centroids, is refined on the coarse mixtures at a wide scale; the best few
candidates by overlap are refined on the full mixtures, and the best of those
is returned.
"""

import time
import warnings
from numbers import Integral, Real

import numpy as np
from scipy.spatial import cKDTree

from ._checks import check_rigid_pose
from ._kernels import registration as _k

__all__ = ["register", "track", "RegistrationResult", "RegistrationWarning", "rotation_grid"]

_METHODS = ("l2", "likelihood")
_DEFAULT_SCALES = (0.02, 0.0)
#: Pairs further apart than this many standard deviations (of the widest axes) are
#: left out: their terms are below exp(-4.5) = 1 % of their peak.
_N_SIGMA = 3.0
#: How far the source may move before its candidate pairs are searched again (metres).
_MARGIN = 0.05
#: Step tolerance of the widened stages (radians and metres): 1e-3 and 3e-3 give the
#: same errors on the TUM pairs to 0.001 cm, 3e-3 in fewer steps.
_COARSE_TOL = 3e-3
#: Up to this many component pairs, all are checked directly instead of by a k-d tree.
_BRUTE_FORCE = 65536
#: A mixture whose smallest standard deviation is below this fraction of its largest
#: is one plane (a wall, a floor): measured 0.004-0.009 for fitted planes, at least
#: 0.11 on the shared TUM frames.
_FLAT = 0.05
#: Smallest curvature of -log <p, q> per point, in units of 1 / extent^2 of the source
#: (rotations scaled by the extent), below which a direction counts as undetermined.
#: Measured: a single plane or a two-wall corridor 0.27-0.29, a cube corner 170, the
#: weakest of the shared TUM frame pairs 1.5, TUM frames against a map of the frames
#: before them 0.6 and more.
_DEGENERATE_CURVATURE = 0.35
#: Geman-McClure scale of ``robust`` (squared Mahalanobis distance): a component whose
#: nearest partner is d away counts by 1 / (1 + d / 5)^2. Chosen on the shared TUM pairs
#: (3, 5, 9, 15, 30 tried: 5 best in median translation at both gaps and in odometry).
_ROBUST_SCALE = 5.0
#: Step tolerance of the plain exact stage before ``robust``: the weights need its
#: optimum only roughly (1e-6, 1e-5, 1e-4, 3e-4, 1e-3 tried: the same errors to 0.01 cm
#: in median up to 1e-4, at 0.92 times the time of 1e-5; 0.02 cm worse at 1e-3).
_WEIGHTS_TOL = 1e-4


class RegistrationWarning(UserWarning):
    """The registration did not determine the pose (no overlap, too little structure)."""


class RegistrationResult:
    """The outcome of :func:`register`.

    Attributes
    ----------
    pose : ndarray of shape (4, 4)
        Rigid transform ``[[R, t], [0, 1]]`` carrying source coordinates to target
        coordinates; ``R`` is orthonormal to rounding with ``det R = +1``.
    fitness : float
        Normalised overlap ``<p, q> / sqrt(<p, p> <q, q>)`` of the moved source and
        the target in [0, 1] (1: identical; 0: no overlap).
    objective : float
        The value of the optimised objective at ``pose`` (the L2 cross term
        ``<p, q>`` for ``method="l2"``, the expected log-likelihood for
        ``"likelihood"``).
    converged : bool
        True when the optimiser stopped on a step below ``tol`` and the pose is
        determined (enough overlap, all six directions constrained).
    n_iter : int
        Accepted Levenberg-Marquardt steps, over all stages (and candidates of a
        global search).
    information : ndarray of shape (6, 6)
        Curvature of ``-log <p, q>`` at the pose (Gauss-Newton, the mean of
        ``J^T C_ij^-1 J`` over the pairs weighted by their terms; for
        ``method="likelihood"`` that of the negative expected log-likelihood, its
        own per-point scale), times the number of points the source
        stands for (the sum of its ``leaf_sizes_`` or ``masses_`` if it has them,
        else its number of components). Parameters are ``(rx, ry, rz, tx, ty, tz)``
        of a left perturbation ``exp(xi) pose`` (radians, metres; rotation about the
        target's origin). Treating points as independent, it overstates the
        information of real, correlated measurements.
    covariance : ndarray of shape (6, 6)
        Pseudo-inverse of ``information`` (computed when read).
    n_pairs : int
        Candidate component pairs at the last stage.
    message : str
        Why the optimiser stopped, or why the pose is not determined.
    time : float
        Seconds spent.
    """

    def __init__(
        self, pose, fitness, objective, converged, n_iter, information, n_pairs, message, seconds
    ):
        self.pose = pose
        self._fitness = fitness  # a float, or a function computing it when first read
        self.objective = float(objective)
        self.converged = bool(converged)
        self.n_iter = int(n_iter)
        self.information = information
        self.n_pairs = int(n_pairs)
        self.message = message
        self.time = float(seconds)

    @property
    def fitness(self):
        """Normalised overlap in [0, 1] (see the class docstring)."""
        if callable(self._fitness):  # <p, p> and <q, q> cost a pass over each mixture
            self._fitness = float(self._fitness())
        return self._fitness

    def __getstate__(self):  # pickle the number, not the function that computes it
        state = self.__dict__.copy()
        state["_fitness"] = self.fitness
        return state

    @property
    def covariance(self):
        """Pseudo-inverse of ``information`` (6, 6)."""
        return np.linalg.pinv(self.information, hermitian=True)

    def __repr__(self):
        return (
            f"RegistrationResult(fitness={self.fitness:.4f}, converged={self.converged}, "
            f"n_iter={self.n_iter}, message={self.message!r})"
        )


# ------------------------------------------------------------------ inputs
class _Mixture:
    """Float64 C-contiguous arrays of a 3-D full-covariance mixture, plus what the
    optimiser reuses: the largest eigenvalue of each covariance, the centroid, the
    flatness, the number of points it stands for, ``<p, p>``."""

    def __init__(self, weights, means, covs, n_points, name="mixture"):
        self.w, self.m, self.c = weights, means, covs
        self.lmax = np.empty(weights.shape[0])
        self.centroid = np.empty(3)
        all_pd, self.flatness, self.extent = _k.summarise(
            weights, means, covs, self.lmax, self.centroid
        )
        if not all_pd:
            raise ValueError(f"{name}: a covariance is not positive definite.")
        self.n_points = float(n_points)
        self._tree = None
        self._norm2 = None

    @property
    def tree(self):
        if self._tree is None:
            self._tree = cKDTree(self.m)
        return self._tree

    @property
    def norm2(self):
        """``<p, p>``, which a rigid motion does not change."""
        if self._norm2 is None:
            self._norm2 = _k.self_overlap(self.w, self.m, self.c, self.lmax, _N_SIGMA)
        return self._norm2

    @property
    def n(self):
        return self.w.shape[0]


def _point_gaussians(points, name, n_neighbors=20):
    n = points.shape[0]
    if n < 4:
        raise ValueError(
            f"{name}: a point array needs at least 4 points to estimate local covariances; got {n}."
        )
    k = min(n_neighbors, n)
    _, idx = cKDTree(points).query(points, k=k)
    nb = points[idx]
    dev = nb - nb.mean(axis=1, keepdims=True)
    covs = np.einsum("nki,nkj->nij", dev, dev) / k
    covs += 1e-6 * np.eye(3)  # 1 mm: a flat or repeated neighbourhood stays positive definite
    return _Mixture(np.full(n, 1.0 / n), points.copy(), np.ascontiguousarray(covs), n, name)


def _as_mixture(obj, name):
    """A :class:`_Mixture` from a fitted mixture (duck-typed) or an (n, 3) point array."""
    if hasattr(obj, "weights_") and hasattr(obj, "means_") and hasattr(obj, "covariances_"):
        try:
            w = np.array(obj.weights_, dtype=np.float64)
            m = np.ascontiguousarray(obj.means_, dtype=np.float64)
            c = np.ascontiguousarray(obj.covariances_, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"{name}: its weights_, means_ and covariances_ must be numeric arrays ({exc})."
            ) from None
        if w.ndim != 1 or w.shape[0] == 0 or m.shape != (w.shape[0], 3):
            raise ValueError(
                f"{name} must be a non-empty 3-D mixture: weights_ (k,), means_ "
                f"(k, 3); got {w.shape} and {m.shape}."
            )
        if c.shape != (w.shape[0], 3, 3):
            raise ValueError(
                f"{name} must have full covariances_ of shape ({w.shape[0]}, 3, 3) "
                f"(covariance_type='full'); got {c.shape}."
            )
        status, total = _k.check_parameters(w, m, c)  # one pass in numba: per call
        if status == 1:
            raise ValueError(f"{name}: its parameters contain NaN or inf.")
        if status == 2:
            raise ValueError(f"{name}: its weights_ must be non-negative with a positive sum.")
        sizes = getattr(obj, "masses_", None)
        if sizes is None:
            sizes = getattr(obj, "leaf_sizes_", None)
        n_points = float(np.sum(sizes)) if sizes is not None else float(w.shape[0])
        w /= total
        return _Mixture(w, m, c, n_points, name)
    try:
        points = np.array(obj, dtype=np.float64, order="C")
    except (TypeError, ValueError):
        raise TypeError(
            f"{name} must be a fitted mixture (weights_, means_, covariances_) "
            f"or an (n, 3) point array; got {type(obj).__name__}."
        ) from None
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(
            f"{name} must be a fitted mixture or an (n, 3) point array; got an "
            f"array of shape {points.shape}."
        )
    if not np.isfinite(points).all():
        raise ValueError(f"{name}: the points contain NaN or inf.")
    return _point_gaussians(points, name)


def _check_pose(init):
    if init is None:
        return np.eye(3), np.zeros(3)
    try:  # the package's rule: R within 1e-3 of a rotation, made exact
        R, t = check_rigid_pose(init)
    except ValueError as exc:
        raise ValueError(
            f"init must be rigid, a finite 4x4 transform [[R, t], [0, 0, 0, 1]]: {exc}"
        ) from None
    return _orthonormal(R), t


def _orthonormal(R):
    """``R`` made exactly orthonormal (to rounding), det +1."""
    return _k.orthonormalise(np.ascontiguousarray(R, dtype=np.float64))


def _pose(R, t):
    T = np.eye(4)
    T[:3, :3] = _orthonormal(R)
    T[:3, 3] = t
    return T


def _check_scales(scales):
    if scales is _DEFAULT_SCALES:  # the common case (the default), without numpy's cost
        return np.array(_DEFAULT_SCALES)
    try:
        arr = np.array(scales, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        arr = np.array([np.nan])
    if arr.shape[0] == 0 or not np.isfinite(arr).all() or np.any(arr < 0):
        raise ValueError(
            f"scales must be a non-empty sequence of finite numbers >= 0 (metres); got {scales!r}."
        )
    return arr


# ---------------------------------------------------------------- the core
def _pairs(src, tgt, R, t, s2, margin=_MARGIN):
    """Candidate pairs (CSR) of the source moved by ``(R, t)``: those closer than
    ``3 sqrt(l_i + l_j + s2) + margin`` (``l`` the largest covariance eigenvalues).

    Large mixtures take the candidates within the largest such radius from a k-d tree
    on the target's means (:meth:`scipy.spatial.cKDTree.sparse_distance_matrix`);
    below ``_BRUTE_FORCE`` pairs, checking every pair in numba is faster.
    """
    if src.n * tgt.n <= _BRUTE_FORCE:
        return _k.all_pairs_moved(R, t, src.m, src.lmax, tgt.m, tgt.lmax, s2, _N_SIGMA, margin)
    moved = np.ascontiguousarray(src.m @ R.T + t)
    radius = _N_SIGMA * np.sqrt(src.lmax.max() + tgt.lmax.max() + s2) + margin
    found = cKDTree(moved).sparse_distance_matrix(tgt.tree, radius, output_type="ndarray")
    order = np.lexsort((found["j"], found["i"]))
    ii = found["i"][order].astype(np.int64)
    indices = np.ascontiguousarray(found["j"][order], dtype=np.int64)
    indptr = np.zeros(src.n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ii, minlength=src.n), out=indptr[1:])
    return _k.prune_pairs(moved, src.lmax, tgt.m, tgt.lmax, indptr, indices, s2, _N_SIGMA, margin)


def _refine(src, tgt, R, t, scales, outlier, max_iter, tol, weights=None):
    """Coarse-to-fine optimisation from ``(R, t)`` (updated in place), with the
    mixtures' own weights or ``weights = (source's, target's)``.

    Returns ``(objective, n_iter, status, hess, pairs)`` of the last stage, ``pairs``
    the CSR ``(indptr, indices)`` of its candidates.
    """
    ws, wt = (src.w, tgt.w) if weights is None else weights
    work_m = np.empty_like(src.m)
    work_c = np.empty_like(src.c)
    grad = np.zeros(6)
    hess = np.zeros((6, 6))
    n_iter, f, status = 0, 0.0, 3
    pairs = (np.zeros(src.n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64))
    for stage, scale in enumerate(scales):
        s2 = float(scale) ** 2
        # a widened stage only brings the pose into the basin of the next one
        stage_tol = tol if stage == len(scales) - 1 else max(tol, _COARSE_TOL)
        for _ in range(50):  # pair refreshes; each after a move of _MARGIN
            pairs = indptr, indices = _pairs(src, tgt, R, t, s2)
            if indices.shape[0] == 0:
                return 0.0, n_iter, 3, np.zeros((6, 6)), pairs
            f, n, status = _k.optimise(
                R,
                t,
                ws,
                src.m,
                src.c,
                wt,
                tgt.m,
                tgt.c,
                indptr,
                indices,
                s2,
                outlier,
                max(max_iter - n_iter, 1),
                stage_tol,
                src.centroid,
                _MARGIN,
                work_m,
                work_c,
                grad,
                hess,
            )
            n_iter += n
            if status != 2:
                break
    return f, n_iter, status, hess, pairs


def _reweighted(src, tgt, R, t, refined, max_iter, tol):
    """One more exact stage from the L2 optimum with both sides' weights scaled by
    Geman-McClure of each component's distance to its nearest partner (see
    ``robust`` of :func:`register`); returns :func:`_refine`'s tuple with ``f`` and
    the curvature of the plain ``<p, q>`` (the mixtures' own weights) at the new pose."""
    f, n_iter, status, hess, (indptr, indices) = refined
    if indices.shape[0] == 0 or status < 0:
        return refined
    work_m, work_c = np.empty_like(src.m), np.empty_like(src.c)
    _k.move_mixture(R, t, src.m, src.c, work_m, work_c)
    ws, wt = np.empty(src.n), np.empty(tgt.n)
    _k.robust_weights(
        src.w, work_m, work_c, tgt.w, tgt.m, tgt.c, indptr, indices, _ROBUST_SCALE, ws, wt
    )
    R0, t0 = R.copy(), t.copy()
    _, n, status, hess, pairs = _refine(
        src, tgt, R, t, (0.0,), -1.0, max(max_iter - n_iter, 1), tol, (ws, wt)
    )
    if status < 0 or pairs[1].shape[0] == 0:  # pragma: no cover - keep the start
        R[:, :], t[:] = R0, t0
        pairs = _pairs(src, tgt, R, t, 0.0)
    _k.move_mixture(R, t, src.m, src.c, work_m, work_c)
    grad = np.empty(6)
    f = _k.cross_term(
        src.w, work_m, work_c, tgt.w, tgt.m, tgt.c, pairs[0], pairs[1], 0.0, -1.0, True, grad, hess
    )
    return f, n_iter + n, status, hess, pairs


def _overlap(src, tgt, R, t, pairs=None):
    """``<p, q>`` (exact, s = 0) at ``(R, t)``, over ``pairs`` or fresh candidates."""
    ip, ix = pairs if pairs is not None else _pairs(src, tgt, R, t, 0.0, 0.0)
    work_m, work_c = np.empty_like(src.m), np.empty_like(src.c)
    _k.move_mixture(R, t, src.m, src.c, work_m, work_c)
    g, h = np.empty(6), np.empty((6, 6))
    return _k.cross_term(src.w, work_m, work_c, tgt.w, tgt.m, tgt.c, ip, ix, 0.0, -1.0, False, g, h)


def _fitness(src, tgt, pq):
    denominator = np.sqrt(src.norm2 * tgt.norm2)
    return float(np.clip(pq / denominator, 0.0, 1.0)) if denominator > 0 else 0.0


def _degeneracy(src, info):
    """Why the pose is not determined by ``info`` (a message), or None."""
    # rotation scaled by the source's extent, so that both blocks are in 1/m^2
    weakest, largest = _k.weakest_curvature(info, max(src.extent, 1e-6))
    if not largest > 0:
        return "the two mixtures do not overlap at the pose"
    if weakest < _DEGENERATE_CURVATURE:
        return (
            f"the overlap does not constrain all six degrees of freedom (weakest "
            f"curvature {max(weakest, 0.0):.2g} / extent^2 < {_DEGENERATE_CURVATURE:g}; "
            "e.g. a single plane or a corridor)"
        )
    return None


def _check_options(method, scales, outlier_density, max_iter, tol):
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}; got {method!r}.")
    scales = _check_scales(scales)
    if (
        isinstance(outlier_density, bool)
        or not isinstance(outlier_density, Real)
        or not np.isfinite(outlier_density)
        or outlier_density <= 0
    ):
        raise ValueError(
            f"outlier_density must be a finite number > 0 (per cubic metre); "
            f"got {outlier_density!r}."
        )
    if isinstance(max_iter, bool) or not isinstance(max_iter, Integral) or max_iter < 1:
        raise ValueError(f"max_iter must be a positive integer; got {max_iter!r}.")
    if isinstance(tol, bool) or not isinstance(tol, Real) or not np.isfinite(tol) or tol <= 0:
        raise ValueError(f"tol must be a finite number > 0; got {tol!r}.")
    outlier = -1.0 if method == "l2" else float(outlier_density)
    return scales, outlier, int(max_iter), float(tol)


def register(
    source,
    target,
    init=None,
    *,
    method="l2",
    scales=_DEFAULT_SCALES,
    global_search=False,
    robust=True,
    outlier_density=1.0,
    max_iter=100,
    tol=1e-6,
    coarse_size=0.5,
    n_rotations=256,
    margin=None,
):
    """The rigid motion that carries ``source`` onto ``target``.

    Parameters
    ----------
    source, target : fitted mixture or array-like of shape (n, 3)
        A fitted :class:`~sklearn_ihgmm.IHGaussianMixture`, a
        :class:`~sklearn_ihgmm.GaussianMixtureMap`, any object with 3-D
        full-covariance ``weights_``, ``means_`` and ``covariances_``, or a point
        array (each point becomes a Gaussian with the covariance of its 20 nearest
        neighbours plus 1 mm^2). A ``target`` with a spatial index (a
        :class:`~sklearn_ihgmm.fusion.GaussianMixtureMap`: any object with methods
        ``components_in_box(lower, upper)`` and ``crop(lower, upper)``) is cropped to
        the source's surroundings at ``init`` first (see ``margin``): the time follows
        the size of the source, not of the map.
    init : array-like of shape (4, 4) or None, default=None
        Initial guess of the pose (source to target); None is the identity.
        Ignored by a global search except as one more candidate.
    method : {"l2", "likelihood"}, default="l2"
        Maximise the L2 cross term ``<p, q>`` (minimise the L2 distance) or the
        expected log-likelihood of the source under the target; see the module
        docstring.
    scales : sequence of float, default=(0.02, 0.0)
        Coarse-to-fine widening of every pair covariance (standard deviations in
        metres, added as ``s^2 I``); the last should be 0 (the exact objective).
    global_search : bool, default=False
        Search over rotations for a pose without a guess (e.g. two robots' maps of
        the same place); see the module docstring. Costs about 0.05-0.3 s.
    robust : bool, default=True
        With ``method="l2"`` and a last scale of 0: from the L2 optimum, one more
        stage in which every component of both sides counts by its weight times
        ``1 / (1 + d / 5)^2`` (Geman-McClure), ``d`` the squared Mahalanobis
        distance ``r^T (S_i + T_j)^-1 r`` to its nearest partner on the other side,
        so that parts seen by only one side (the edges of the field of view) pull
        less. Symmetric; for two copies of one mixture it changes nothing.
        ``objective``, ``fitness`` and ``information`` are those of the plain
        ``<p, q>`` at the returned pose. False stops at the plain L2 optimum: on
        the TUM frames less accurate in median (0.69 against 0.63 cm one frame
        apart, 1.17 against 1.08 cm five apart) and in odometry, in about 0.6
        times the time; see the docs page "Registration".
    outlier_density : float, default=1.0
        Uniform outlier density (per cubic metre) of ``method="likelihood"``.
    max_iter : int, default=100
        Largest number of accepted optimiser steps per candidate.
    tol : float, default=1e-6
        Convergence: a step below ``tol`` (radians and metres) at the last scale.
    coarse_size : float, default=0.5
        Cell size (metres) of the coarse mixtures of a global search.
    n_rotations : int, default=256
        Rotations tried by a global search (evenly spread over SO(3)).
    margin : float or None, default=None
        With an indexed map as ``target``: the map is cropped to the box of the
        source's 3-sigma boxes moved by ``init``, grown by ``margin`` metres on every
        side, and the source registered against that crop (the same pose as
        ``register(source, target.crop(lower, upper), init)``). None: 0.5 m plus 0.1
        times the source's largest side, so that an ``init`` off by 0.5 m, or by
        0.1 rad (6 deg) seen from the source's far end, still finds its partners.
        A global search on a map more than four times the source's size refuses:
        crop the map to where the source may be first.

    Returns
    -------
    result : RegistrationResult
        ``pose``, ``fitness``, ``converged``, ``n_iter``, ``information``,
        ``covariance``...; when the pose is not determined (no overlap, a single
        component, a single plane...) ``converged`` is False, a
        :class:`~sklearn_ihgmm.registration.RegistrationWarning` says why, and
        ``pose`` is the best found (the initial guess if nothing was found); it is
        never NaN.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm import IHGaussianMixture
    >>> from sklearn_ihgmm.registration import register
    >>> rng = np.random.default_rng(0)
    >>> corner = np.vstack([rng.uniform(0, 1, (400, 3)) * s for s in
    ...                     ([1, 1, 0.01], [1, 0.01, 1], [0.01, 1, 1])])
    >>> target = IHGaussianMixture().fit(corner)
    >>> motion = np.eye(4)
    >>> motion[:3, 3] = [0.03, -0.02, 0.01]
    >>> result = register(target.apply_pose(motion), target)
    >>> result.converged, bool(np.allclose(result.pose @ motion, np.eye(4), atol=1e-6))
    (True, True)
    """
    start = time.perf_counter()
    scales, outlier, max_iter, tol = _check_options(method, scales, outlier_density, max_iter, tol)
    if not isinstance(robust, (bool, np.bool_)):
        raise ValueError(f"robust must be True or False; got {robust!r}.")
    src = _as_mixture(source, "source")
    R, t = _check_pose(init)
    if _indexed(target):
        target = _near_source(target, src, R, t, margin, global_search)
    elif margin is not None:
        raise ValueError(
            "margin applies to a target with a spatial index (components_in_box and crop, "
            f"a GaussianMixtureMap); this target is a {type(target).__name__}."
        )
    tgt = _as_mixture(target, "target")
    if global_search:
        R, t, n_iter = _global(
            src, tgt, R, t, outlier, scales, max_iter, tol, coarse_size, n_rotations
        )
        refined = _refine(src, tgt, R, t, scales[-1:], outlier, max_iter, tol)
        n_iter += refined[1]
        refined = refined[:1] + (n_iter,) + refined[2:]
    else:
        refined = None
    exact_l2 = outlier < 0 and scales[-1] == 0
    if refined is None:
        # robust: the weights need the exact optimum only roughly (_WEIGHTS_TOL)
        refined = _refine(
            src,
            tgt,
            R,
            t,
            scales,
            outlier,
            max_iter,
            max(tol, _WEIGHTS_TOL) if robust and exact_l2 else tol,
        )
        n_iter = refined[1]
    if robust and exact_l2:
        refined = _reweighted(src, tgt, R, t, refined, max_iter, tol)
        n_iter = refined[1]
    f, _, status, hess, pairs = refined
    if not (np.isfinite(R).all() and np.isfinite(t).all()):  # pragma: no cover - guard
        R, t = _check_pose(init)
        status = 3
    return _result(src, tgt, R, t, f, n_iter, status, hess, pairs, exact_l2, start)


def _indexed(target):
    return callable(getattr(target, "components_in_box", None)) and callable(
        getattr(target, "crop", None)
    )


#: A global search refuses a map more than this many times the source's size.
_GLOBAL_SCALE = 4.0


def _near_source(gmap, src, R, t, margin, global_search):
    """The part of an indexed map that the source, moved by ``(R, t)``, can pair with:
    the crop to its 3-sigma boxes grown by ``margin``; the whole map for a global search
    on a map of at most ``_GLOBAL_SCALE`` times the source's size."""
    moved = src.m @ R.T + t
    reach = _N_SIGMA * np.sqrt(np.einsum("ij,kjl,il->ki", R, src.c, R))  # sd of R S R^T
    lower, upper = (moved - reach).min(axis=0), (moved + reach).max(axis=0)
    size = float(np.max(upper - lower))
    if global_search:
        means = np.asarray(gmap.means_, dtype=np.float64)
        across = float(np.max(np.ptp(means, axis=0))) if means.size else 0.0
        if across > _GLOBAL_SCALE * max(size, 1e-9):
            raise ValueError(
                f"global_search=True on a map {across:.3g} m across, against a source "
                f"{size:.3g} m across: the search aligns centroids over rotations and "
                f"does not scale beyond {_GLOBAL_SCALE:g} times the source's size. Crop "
                "the map to where the source may be first (gmap.crop(lower, upper)), or "
                "pass init= without global_search."
            )
        return gmap
    if margin is None:
        margin = 0.5 + 0.1 * size
    elif (
        isinstance(margin, (bool, np.bool_))
        or not isinstance(margin, Real)
        or not np.isfinite(margin)
        or margin < 0
    ):
        raise ValueError(f"margin must be a finite number >= 0 (metres); got {margin!r}.")
    lower, upper = lower - margin, upper + margin
    if np.asarray(gmap.components_in_box(lower, upper)).shape[0] == 0:
        raise ValueError(
            f"target: the map has no component within margin={margin:.3g} m of the source "
            f"moved by init (box {np.round(lower, 3).tolist()} to "
            f"{np.round(upper, 3).tolist()}); check init, or pass a larger margin."
        )
    return gmap.crop(lower, upper)


_STATUS = {
    0: "converged",
    1: "max_iter reached",
    2: "moved beyond the pair search",
    3: "no step increases the objective",
    -1: "a pair covariance is not positive definite",
}


def _result(src, tgt, R, t, f, n_iter, status, hess, pairs, exact_l2, start):
    R = _orthonormal(R)
    f = float(f) if np.isfinite(f) else 0.0
    n_pairs = pairs[1].shape[0]
    # the last stage's f and curvature are those of <p, q> when it was exact L2
    pq = f if exact_l2 else (_overlap(src, tgt, R, t, pairs) if n_pairs else 0.0)

    def fitness():
        return _fitness(src, tgt, pq)

    if exact_l2:
        info = hess / f if f > 0 else np.zeros((6, 6))
    else:
        info = hess.copy()
    info = 0.5 * (info + info.T)
    message = _STATUS[status]
    problem = None
    if src.n < 2 or tgt.n < 2:
        problem = (
            f"the {'source' if src.n < 2 else 'target'} has a single component: one "
            "Gaussian does not determine a pose"
        )
    elif n_pairs == 0 or not pq > 0:
        problem = "the two mixtures do not overlap (no component pair within 3 sigma)"
    elif min(src.flatness, tgt.flatness) < _FLAT:
        which = "source" if src.flatness <= tgt.flatness else "target"
        problem = (
            f"the {which} is a single plane (thickness / extent "
            f"{min(src.flatness, tgt.flatness):.2g} < {_FLAT:g}): sliding and "
            "turning in the plane are not determined"
        )
    else:
        problem = _degeneracy(src, info)
    if problem is not None:
        warnings.warn(
            f"register: {problem}; the pose is not determined (converged=False).",
            RegistrationWarning,
            stacklevel=3,
        )
        message = problem
    converged = status == 0 and problem is None
    return RegistrationResult(
        _pose(R, t),
        fitness,
        f,
        converged,
        n_iter,
        info * src.n_points,
        n_pairs,
        message,
        time.perf_counter() - start,
    )


# ----------------------------------------------------------- global search
def rotation_grid(n):
    """``n`` rotations spread evenly over SO(3) (super-Fibonacci spiral, Alexa 2022).

    Parameters
    ----------
    n : int
        Number of rotations.

    Returns
    -------
    rotations : ndarray of shape (n, 3, 3)

    Examples
    --------
    >>> from sklearn_ihgmm.registration import rotation_grid
    >>> R = rotation_grid(64)
    >>> R.shape, bool(abs(np.linalg.det(R) - 1).max() < 1e-12)
    ((64, 3, 3), True)
    """
    phi = np.sqrt(2.0)
    psi = 1.533751168755204288118041
    s = np.arange(n) + 0.5
    r = np.sqrt(s / n)
    big = np.sqrt(1.0 - s / n)
    alpha = 2.0 * np.pi * s / phi
    beta = 2.0 * np.pi * s / psi
    x, y = r * np.sin(alpha), r * np.cos(alpha)
    z, w = big * np.sin(beta), big * np.cos(beta)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        1,
    )


def _coarse(mix, size):
    """The mixture with its components moment-matched per cell of ``size`` metres."""
    from ._mixture import merge_by_label

    keys = np.floor(mix.m / size).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    w, mean, cov = merge_by_label(mix.w, mix.m, mix.c, inv.ravel())
    cov += 1e-6 * np.eye(3)
    return _Mixture(
        w, np.ascontiguousarray(mean), np.ascontiguousarray(cov), mix.n_points, "coarse mixture"
    )


def _global(src, tgt, R0, t0, outlier, scales, max_iter, tol, coarse_size, n_rotations):
    """The best pose over a rotation grid: coarse candidates, then the full refinement."""
    if (
        isinstance(coarse_size, bool)
        or not isinstance(coarse_size, Real)
        or not coarse_size > 0
        or not np.isfinite(coarse_size)
    ):
        raise ValueError(f"coarse_size must be a finite number > 0; got {coarse_size!r}.")
    if isinstance(n_rotations, bool) or not isinstance(n_rotations, Integral) or n_rotations < 1:
        raise ValueError(f"n_rotations must be a positive integer; got {n_rotations!r}.")
    cs, ct = _coarse(src, coarse_size), _coarse(tgt, coarse_size)
    wide = (coarse_size / 2.0,)
    candidates = [(R0, t0)] + [
        (Rc, ct.centroid - Rc @ cs.centroid) for Rc in rotation_grid(int(n_rotations))
    ]
    scored = []
    n_iter = 0
    for Rc, tc in candidates:
        R, t = Rc.copy(), tc.copy()
        f, n, _, _, _ = _refine(cs, ct, R, t, wide, -1.0, 10, 1e-4)
        n_iter += n
        scored.append((f if np.isfinite(f) else -np.inf, R, t))
    scored.sort(key=lambda x: -x[0])
    best = None
    for _, R, t in scored[:4]:
        f, n, _, _, _ = _refine(
            src, tgt, R, t, (coarse_size / 4.0,) + tuple(scales[:-1]), outlier, max_iter, 1e-6
        )
        n_iter += n
        score = _fitness(src, tgt, _overlap(src, tgt, R, t))
        if best is None or score > best[0]:
            best = (score, R, t)
    return best[1], best[2], n_iter


# ---------------------------------------------------------------- odometry
def track(frames, *, map=None, initial_pose=None, return_results=False, **options):
    """Odometry: the camera-to-world pose of every frame, by registering each to the last.

    Each frame is registered to the previous one (``map=None``), from the
    constant-velocity prediction (the previous relative motion), or to a growing
    map in the world frame: ``map`` is then an empty
    :class:`~sklearn_ihgmm.GaussianMixtureMap` (or any object with
    ``add(model, pose=...)`` and the mixture attributes), to which every frame
    is added at its pose.

    Parameters
    ----------
    frames : iterable of fitted mixtures or (n, 3) point arrays
        Frames in their camera coordinates, in time order (e.g. one
        ``IHGaussianMixture`` per depth image); fitted mixtures only with ``map``.
    map : GaussianMixtureMap or None, default=None
        Frame-to-map tracking into this (empty) map, which holds the fused frames
        afterwards; None tracks frame to frame.
    initial_pose : array-like of shape (4, 4) or None, default=None
        Pose of the first frame; None is the identity.
    return_results : bool, default=False
        Also return the :class:`~sklearn_ihgmm.registration.RegistrationResult` of
        every frame after the first.
    **options
        Passed to :func:`register` (``method``, ``scales``, ``tol``...).

    Returns
    -------
    poses : ndarray of shape (n_frames, 4, 4)
        Camera-to-world poses (the world frame is the first camera's, or
        ``initial_pose``).
    results : list of RegistrationResult
        Only with ``return_results=True``. A registration that did not converge
        warns (:class:`~sklearn_ihgmm.registration.RegistrationWarning`) and keeps
        its best pose.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm import IHGaussianMixture
    >>> from sklearn_ihgmm.registration import track
    >>> rng = np.random.default_rng(0)
    >>> room = np.vstack([rng.uniform(0, 1, (400, 3)) * s for s in
    ...                   ([1, 1, 0.01], [1, 0.01, 1], [0.01, 1, 1])])
    >>> first = IHGaussianMixture().fit(room)
    >>> step = np.eye(4)
    >>> step[:3, 3] = [0.02, 0.0, 0.01]  # the camera moves 2 cm, 1 cm per frame
    >>> frames = [first, first.apply_pose(np.linalg.inv(step)),
    ...           first.apply_pose(np.linalg.inv(step @ step))]
    >>> poses = track(frames)
    >>> (np.round(poses[:, :3, 3], 5) + 0.0).tolist()  # + 0.0: no -0.0
    [[0.0, 0.0, 0.0], [0.02, 0.0, 0.01], [0.04, 0.0, 0.02]]
    """
    if "init" in options or "global_search" in options:
        raise TypeError(
            "track() chooses each registration's init itself; init and "
            "global_search are not options of track()."
        )
    current = np.eye(4) if initial_pose is None else _pose(*_check_pose(initial_pose))
    poses, results = [current], []
    previous, motion = None, np.eye(4)
    for k, frame in enumerate(frames):
        if map is not None and not hasattr(frame, "means_"):
            raise ValueError(
                f"frame {k}: frame-to-map tracking adds fitted mixtures to the "
                "map; fit the points first (e.g. IHGaussianMixture().fit), or "
                "track point arrays with map=None."
            )
        if k == 0:
            if map is not None:
                map.add(frame, pose=current)
            previous = frame
            continue
        if map is None:  # frame to previous frame, from the constant-velocity guess
            result = register(frame, previous, init=motion, **options)
            motion = result.pose
            current = poses[-1] @ motion
        else:  # frame to map, in world coordinates
            guess = poses[-1] @ motion
            result = register(frame, map, init=guess, **options)
            current = result.pose
            motion = np.linalg.inv(poses[-1]) @ current
            map.add(frame, pose=current)
        poses.append(current)
        if return_results:  # fitness now: the result then no longer holds both mixtures
            _ = result.fitness
            results.append(result)
        previous = frame
    if previous is None:
        raise ValueError("track() needs at least one frame.")
    poses = np.stack(poses)
    return (poses, results) if return_results else poses
