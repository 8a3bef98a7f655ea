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
fitted component's leaf size), with its mean and covariance: together the sufficient
statistics (mass, sum, scatter) of those points, so that every merge is exact. A merge
replaces Gaussians by their moment-matched merge, which has exactly the mean and
covariance of their mass-weighted mixture (of all the points they stand for):

    M = sum m_i,   mu = sum m_i mu_i / M,
    Sigma = sum m_i (Sigma_i + (mu_i - mu)(mu_i - mu)^T) / M.

Which pairs merge is the ``merge`` rule:

``"criterion"`` (default)
    Each new component is tried against the map components within the gate
    ``merge_threshold`` (Hellinger 0.999 by default), nearest first, and merged into
    the first one for which the hierarchy's own criterion (the ``estimator``'s: E with
    its lambdas, AIC, BIC or the user's) scores the merged Gaussian at least as high as
    the pair: the split test of :class:`~sklearn_ihgmm.IHGaussianMixture` the other way
    round (:func:`criterion_prefers_merge`). The map never sees points, so the
    criterion scores fixed proxy points with exactly each part's moments. Two copies of
    one surface merge; two parallel surfaces a few noise widths apart, which the
    nearest rule thickens into one, stay apart. A new component that no single pair
    test accepts gets a second chance in context (:func:`context_prefers_merge`): the
    criterion compares its four nearest map components with it appended against the
    same neighbourhood with it merged into one of them, so that a surface the map
    already covers with several components stops growing new ones.
``"nearest"``
    GMMap's rule: a new component goes to the nearest map component (by the chosen
    distance, as the map was before the frame) if that distance is at most
    ``merge_threshold`` (Hellinger 0.9 by default). Several times faster, but
    components offset by pose error and sensor noise merge into thick Gaussians.

New components are never merged with each other, nor map components among themselves,
so adding the same frame twice leaves the map's components where they are (each new
component's nearest map component is its own copy, at distance 0) and doubles every
mass (weights unchanged). Candidate pairs are those within the bound
``D_B <= t`` implies ``|delta|^2 <= 8 t lambda_max(Sigma) <= 4 t (lambda_max(Sigma_1) +
lambda_max(Sigma_2))`` (the log-determinant term is never negative), tested for every
pair of a new and a map component, so no pair is missed and the distance itself is
computed only for those within it.

The global weights are the masses over their total, or with ``weights="surface"`` the
share of the grid's cells each component explains (:func:`surface_weights`: how a fit
on voxel-filtered points weighs its leaves, whatever how often a surface was seen).
Accuracy, size, growth and the
cost of ``add`` of both rules on real and synthetic sequences are measured by
``benchmarks/bench_fusion.py`` and tabulated in the user guide.

Versions and deltas
-------------------
Every ``add`` makes a new ``version_``;
:meth:`~sklearn_ihgmm.GaussianMixtureMap.delta` returns the components added or changed
since an older version (float64, CRC-checked, with digests of the base and new states; a
record of kind "delta" in version 2 of the wire format, body in
:mod:`sklearn_ihgmm._delta`), and :meth:`~sklearn_ihgmm.GaussianMixtureMap.apply_delta`
on a copy of the older map reproduces the newer one bit for bit, or refuses a damaged,
replayed, out-of-order or wrong-base delta and leaves the map unchanged.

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

from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import NotFittedError
from sklearn.utils import metadata_routing

from . import _delta
from ._checks import check_mixture
from ._compat import HasMethods, Interval, StrOptions
from ._kernels.fusion import PROXY_PAIR as _kernel_proxy_pair
from ._mixture import fitted_from_params, transform_params
from ._validation import validate_params_once
from ._wire import nbytes as _wire_nbytes
from ._wire import to_bytes as _wire_to_bytes
from .camera import Intrinsics

__all__ = [
    "GaussianMixtureMap",
    "context_prefers_merge",
    "criterion_prefers_merge",
    "gaussian_distance",
    "merge_moments",
    "surface_weights",
]

_DISTANCES = ("hellinger", "bhattacharyya")
_DEFAULT_HELLINGER = {"nearest": 0.9, "criterion": 0.999}
_MERGES = ("criterion", "nearest")
_WEIGHTS = ("mass", "surface")
_SURFACE_SAMPLES = 256  # samples of a component for weights="surface", at least
_SURFACE_SAMPLES_MAX = 16384  # and at most (four per cell of its footprint between)
_SURFACE_TOTAL_MAX = 1 << 21  # samples of all components together, at most (~50 MB)
_EMPTY_DIGEST = _delta.state_digest(
    np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 3)), 0, 0, 0.0
)


def _bhattacharyya(m1, c1, m2, c2, logdet1=None, logdet2=None):
    cov = 0.5 * (c1 + c2)
    delta = m1 - m2
    maha = np.einsum("ki,ki->k", delta, np.linalg.solve(cov, delta[..., None])[..., 0])
    logdet = np.linalg.slogdet(cov)[1]
    logdet1 = np.linalg.slogdet(c1)[1] if logdet1 is None else logdet1
    logdet2 = np.linalg.slogdet(c2)[1] if logdet2 is None else logdet2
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
        _, m, c = check_mixture(np.full(m.shape[0], 1.0 / m.shape[0]), m, c)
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
        raise ValueError(
            f"masses must be a non-empty 1-D array of finite positive numbers; "
            f"got {np.asarray(masses)!r:.80}."
        )
    with np.errstate(over="ignore"):
        total = m.sum()
    if not np.isfinite(total):
        raise ValueError("masses overflow: their sum is not finite.")
    _, mu_i, c_i = check_mixture(m / total, means, covariances)
    return _merge_moments(m, mu_i, c_i)


def _merge_moments(m, mu_i, c_i):
    """merge_moments of already checked float arrays (the map's hot loop)."""
    total = m.sum()
    mu = m @ mu_i / total
    dev = mu_i - mu
    cov = np.einsum("i,ijk->jk", m, c_i + dev[:, :, None] * dev[:, None, :]) / total
    return float(total), mu, 0.5 * (cov + cov.T)


def surface_weights(masses, means, covariances, grid_size=0.1):
    """Mixture weights by the surface each Gaussian explains (``weights="surface"``).

    Each component is represented by fixed samples (a pattern uniform in its
    ellipsoid with exactly its mean and covariance; 256, or four per cell of its
    footprint up to 16384 for a wide one), each sample weighing the component's mass
    over their number. Every cell of the grid (side ``grid_size``, aligned at
    its multiples) that holds a sample counts once, shared between the components in
    proportion to the mass they put in it; a component's weight is its total share
    over the number of cells. This is how a fit on voxel-filtered points weighs its
    leaves (by the cells they hold), whereas the masses count how often a surface was
    seen.

    Parameters
    ----------
    masses : array-like of shape (n,)
        Positive masses.
    means : array-like of shape (n, 3)
    covariances : array-like of shape (n, 3, 3)
    grid_size : float, default=0.1

    Returns
    -------
    weights : ndarray of shape (n,)
        Positive, summing to one.

    Notes
    -----
    Memory: the samples of all components are held at once, at least 256 per
    component (a peak of about 35 kB per component with their cells and shares,
    measured on 20,000 components: 0.7 GB), so a map of 100,000 components needs
    about 3.5 GB here; wide components get more samples only while the total stays
    below about two million.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.fusion import surface_weights
    >>> wall = np.diag([0.1, 0.1, 1e-4])  # two equal walls, one seen ten times as often
    >>> w = surface_weights([1000, 100], [[0, 0, 0], [0, 0, 1]], [wall, wall])
    >>> np.round(w, 2).tolist()
    [0.5, 0.5]
    """
    from .metrics import point_cells

    m = np.asarray(masses, dtype=float)
    if m.ndim != 1 or m.shape[0] == 0 or not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise ValueError("masses must be a non-empty 1-D array of finite positive numbers.")
    _, mu, c = check_mixture(m / m.sum(), means, covariances)
    if mu.shape[1] != 3:
        raise ValueError(f"surface_weights needs 3-D Gaussians; got {mu.shape[1]} features.")
    if isinstance(grid_size, bool) or not (isinstance(grid_size, Real) and grid_size > 0):
        raise ValueError(f"grid_size must be a positive number; got {grid_size!r}.")
    k = m.shape[0]
    # enough samples to reach every cell of a component's footprint: its ellipse (the
    # pattern's radius, sqrt 5 sigma, on its two largest axes) in cells, four times
    lam = np.linalg.eigvalsh(c)
    footprint = 5.0 * np.pi * np.sqrt(lam[:, 1] * lam[:, 2]) / grid_size**2 + 1.0
    steps = np.ceil(np.log(np.maximum(4.0 * footprint / _SURFACE_SAMPLES, 1.0)) / np.log(4.0))
    n = np.minimum(_SURFACE_SAMPLES * 4**steps, _SURFACE_SAMPLES_MAX).astype(np.int64)
    while n.sum() > max(_SURFACE_TOTAL_MAX, _SURFACE_SAMPLES * k) and n.max() > _SURFACE_SAMPLES:
        n = np.maximum(n // 4, _SURFACE_SAMPLES)  # bounded memory: a grid far finer than the map
    chol = np.linalg.cholesky(c)
    samples, sample_mass, owner = [], [], []
    for size in np.unique(n).tolist():
        rows = np.flatnonzero(n == size)
        pattern = _unit_pattern(size)
        samples.append(
            (mu[rows, None, :] + np.einsum("kij,nj->kni", chol[rows], pattern)).reshape(-1, 3)
        )
        sample_mass.append(np.repeat(m[rows] / size, size))
        owner.append(np.repeat(rows, size))
    cells, _ = point_cells(np.ascontiguousarray(np.vstack(samples)), float(grid_size))
    sample_mass = np.concatenate(sample_mass)
    cell_mass = np.bincount(cells, weights=sample_mass)
    share = sample_mass / cell_mass[cells]
    weights = np.bincount(np.concatenate(owner), weights=share, minlength=k)
    return weights / weights.sum()


# ------------------------------------------------ criterion-gated merges
_PAIR_BLOCK = 4096  # map components compared with a frame at once
_PROXY_PAIR = _kernel_proxy_pair  # proxy points of a pair at most (a cost cap)
_PATTERNS = {}
_PATTERN_TABLE = []  # [(PROXY_PAIR + 1, PROXY_PAIR, 3) array]: row n holds _unit_pattern(n)


def _pattern_table():
    """The unit patterns of 4..PROXY_PAIR points in one array, for the merge kernel."""
    if not _PATTERN_TABLE:
        table = np.zeros((_PROXY_PAIR + 1, _PROXY_PAIR, 3))
        for n in range(4, _PROXY_PAIR + 1):
            table[n, :n] = _unit_pattern(n)
        _PATTERN_TABLE.append(table)
    return _PATTERN_TABLE[0]


def _unit_pattern(n, d=3):
    """``n`` fixed points, uniform in a ball, whose mean is 0 and covariance exactly I.

    Scaled by a covariance's Cholesky factor and shifted by a mean, they are points
    with exactly that component's moments (its sufficient statistics), inside its
    2.3-sigma ellipsoid: what the criterion scores in place of the unseen points.
    """
    pattern = _PATTERNS.get((n, d))
    if pattern is None:
        rng = np.random.default_rng(n)
        p = rng.normal(size=(n, d))
        p *= (rng.uniform(0.0, 1.0, (n, 1)) ** (1.0 / d)) / np.linalg.norm(p, axis=1)[:, None]
        p -= p.mean(axis=0)
        pattern = p @ np.linalg.inv(np.linalg.cholesky(p.T @ p / n)).T
        pattern.flags.writeable = False
        _PATTERNS[(n, d)] = pattern
    return pattern


def _proxy_counts(ma, mb):
    scale = min(1.0, _PROXY_PAIR / (ma + mb))
    return max(4, int(ma * scale + 0.5)), max(4, int(mb * scale + 0.5))


def _candidate(X, counts, means, covs, grid_size, mass=None):
    from ._kernels.gaussian import precision_cholesky
    from .criteria import CandidateModel

    k = counts.shape[0]
    weights = counts / counts.sum()
    prec = np.array([precision_cholesky(covs[j], 0.0) for j in range(k)])
    maha = np.empty((X.shape[0], k))
    logp = np.empty((X.shape[0], k))
    for j in range(k):
        y = (X - means[j]) @ prec[j]
        maha[:, j] = np.einsum("ij,ij->i", y, y)
        logp[:, j] = (
            np.log(weights[j])
            + np.log(np.diagonal(prec[j])).sum()
            - 0.5 * (X.shape[1] * np.log(2 * np.pi) + maha[:, j])
        )
    top = logp.max(axis=1)
    log_lik = np.sum(top + np.log(np.exp(logp - top[:, None]).sum(axis=1)))
    labels = np.repeat(np.arange(k), counts)
    if mass is None:
        return CandidateModel(X, labels, weights, means, covs, prec, log_lik, maha, grid_size)
    cand = _MassCandidate(
        X, labels, weights, means, covs, prec, log_lik * mass / X.shape[0], maha, grid_size
    )
    cand.mass = mass
    return cand


def _mass_candidate_class():
    from .criteria import CandidateModel

    class MassCandidate(CandidateModel):
        """Proxy points standing for ``mass`` points: n_samples and log_likelihood scaled."""

        @property
        def n_samples(self):
            return self.mass

    return MassCandidate


def criterion_prefers_merge(criterion, masses, means, covariances, grid_size=0.1):
    """Whether ``criterion`` scores two Gaussians merged at least as high as the pair.

    The hierarchy of :class:`~sklearn_ihgmm.IHGaussianMixture` keeps a split only
    when the criterion scores it strictly higher than the node kept whole; this is
    the same test the other way round, on points that have exactly the moments of
    each part (a fixed pattern scaled by the part's covariance, as many as its share
    of the masses, at most 128 together), since the map never sees the points. The
    candidates stand for the parts' masses: ``n_samples`` is the total mass and
    ``log_likelihood`` the proxies' total scaled to it, so that the complexity term
    of E (components over points) and AIC/BIC count the points the parts stand for.

    Parameters
    ----------
    criterion : Criterion
    masses : array-like of shape (2,)
    means : array-like of shape (2, 3)
    covariances : array-like of shape (2, 3, 3)
    grid_size : float, default=0.1
        Cell size of the criterion's reconstruction accuracy.

    Returns
    -------
    prefers : bool
    merged : tuple (mass, mean, covariance)
        The moment-matched merge (:func:`merge_moments`).
    """
    masses = np.asarray(masses, dtype=float)
    merged = _merge_moments(masses, means, covariances)
    na, nb = _proxy_counts(masses[0], masses[1])
    d = np.shape(means)[1]
    X = np.vstack(
        [
            means[0] + _unit_pattern(na, d) @ np.linalg.cholesky(covariances[0]).T,
            means[1] + _unit_pattern(nb, d) @ np.linalg.cholesky(covariances[1]).T,
        ]
    )
    split = _candidate(X, np.array([na, nb]), means, covariances, grid_size, merged[0])
    whole = _candidate(
        X, np.array([na + nb]), merged[1][None], merged[2][None], grid_size, merged[0]
    )
    return not criterion.score(split) > criterion.score(whole), merged


_MassCandidate = _mass_candidate_class()
_CONTEXT = 4  # map components around a new one in the second-chance test
_PROXY_CONTEXT = 64  # proxy points per component there, at most on average


def _context_counts(masses):
    scale = min(1.0, _PROXY_CONTEXT * masses.shape[0] / masses.sum())
    return np.maximum(4, (masses * scale + 0.5).astype(np.int64))


def context_prefers_merge(criterion, masses, means, covariances, target, grid_size=0.1):
    """The second-chance test: is the last Gaussian better merged into ``target``,
    with the map components around it (the others) kept as they are?

    Where the map already covers a surface with several components, a new component
    of that surface may fit none of them alone (:func:`criterion_prefers_merge`
    rejects every pair) and yet add nothing the neighbourhood lacks. Here the
    criterion compares the neighbourhood with the new component appended against the
    neighbourhood with it merged into ``target``, on the proxy points of all of them
    (at most 64 a component on average, standing for the masses).

    Returns
    -------
    prefers : bool
    merged : tuple (mass, mean, covariance)
    """
    masses = np.asarray(masses, dtype=float)
    k, d = np.shape(means)
    new = k - 1
    counts = _context_counts(masses)
    parts = [
        means[i] + _unit_pattern(int(counts[i]), d) @ np.linalg.cholesky(covariances[i]).T
        for i in range(k)
    ]
    merged = _merge_moments(masses[[target, new]], means[[target, new]], covariances[[target, new]])
    appended = _candidate(np.vstack(parts), counts, means, covariances, grid_size, masses.sum())
    kept = [i for i in range(new)]
    m2, c2 = means[kept].copy(), covariances[kept].copy()
    m2[target], c2[target] = merged[1], merged[2]
    n2 = counts[kept].copy()
    n2[target] += counts[new]
    X2 = np.vstack([parts[i] if i != target else np.vstack([parts[i], parts[new]]) for i in kept])
    absorbed = _candidate(X2, n2, m2, c2, grid_size, masses.sum())
    return not criterion.score(appended) > criterion.score(absorbed), merged


def _kernel_codes():
    from ._kernels.hierarchy import CRIT_AIC, CRIT_BIC, CRIT_E
    from .criteria import AIC, BIC, EvaluationIndex

    return {EvaluationIndex: CRIT_E, AIC: CRIT_AIC, BIC: CRIT_BIC}


_KERNEL_CODES = _kernel_codes()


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
        Distance between two Gaussians; see the module docstring.
    merge : {"criterion", "nearest"}, default="criterion"
        Which pairs merge: those within ``merge_threshold`` that the estimator's
        criterion prefers merged (the nearest first), or GMMap's nearest map
        component within ``merge_threshold``. See the module docstring.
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
        put in it (:func:`surface_weights`). The masses, merges and deltas are the
        same either way; only the weights differ (R does not depend on them; the mean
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
    >>> from sklearn_ihgmm.fusion import GaussianMixtureMap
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
        from ._estimator import IHGaussianMixture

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
            from ._estimator import IHGaussianMixture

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
            :mod:`sklearn_ihgmm._delta`): a record of kind "delta" in version 2 of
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
        old = (
            (self._ids, self._masses, self._means, self._covs)
            if hasattr(self, "_masses")
            else (np.zeros(0, np.int64), np.zeros(0), np.zeros((0, d)), np.zeros((0, d, d)))
        )
        ids, masses, means, covs = (a.copy() for a in old)
        changed = self._changed.copy() if hasattr(self, "_changed") else np.zeros(0, np.int64)
        if f["removed"].shape[0]:
            gone = np.isin(ids, f["removed"])
            if gone.sum() != f["removed"].shape[0]:
                raise ValueError("Map delta removes a component this map does not hold.")
            ids, masses, means, covs, changed = (
                a[~gone] for a in (ids, masses, means, covs, changed)
            )
        pos = np.searchsorted(ids, f["ids"])
        known = (
            (pos < ids.shape[0]) & (ids[np.minimum(pos, max(ids.shape[0] - 1, 0))] == f["ids"])
            if ids.shape[0]
            else np.zeros(0, bool)
        )
        known = known if ids.shape[0] else np.zeros(f["ids"].shape[0], dtype=bool)
        masses[pos[known]] = f["masses"][known]
        means[pos[known]] = f["means"][known]
        covs[pos[known]] = f["covariances"][known]
        changed[pos[known]] = f["new_version"]
        fresh = ~known
        if fresh.any() and ids.shape[0] and f["ids"][fresh].min() <= ids.max():
            raise ValueError("Map delta adds a component id that this map already used.")
        ids = np.r_[ids, f["ids"][fresh]]
        order = np.argsort(ids, kind="stable")
        ids = ids[order]
        masses = np.r_[masses, f["masses"][fresh]][order]
        means = np.concatenate([means, f["means"][fresh]])[order]
        covs = np.concatenate([covs, f["covariances"][fresh]])[order]
        changed = np.r_[changed, np.full(int(fresh.sum()), f["new_version"])][order]
        if ids.shape[0] == 0:
            raise ValueError("Map delta would leave the map without components.")
        new_digest = _delta.state_digest(
            ids, masses, means, covs, f["n_frames"], f["n_merged"], f["mass_total"]
        )
        if new_digest != f["new_digest"]:
            raise ValueError(
                "Map delta does not reproduce the sender's map (digest "
                f"{new_digest:#010x}, expected {f['new_digest']:#010x})."
            )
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
                target = self._merge(masses, means, covs, threshold)
            else:
                target = self._merge_by_criterion(masses, means, covs, threshold)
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

    def _merge(self, masses, means, covs, threshold):
        """GMMap's rule: each new Gaussian into its nearest map component, moment matched."""
        target = np.full(masses.shape[0], -1, dtype=np.int64)
        cand_new, cand_map, _ = self._candidate_pairs(means, covs, threshold)
        if cand_new.shape[0]:
            first = np.concatenate([[True], cand_new[1:] != cand_new[:-1]])
            target[cand_new[first]] = cand_map[first]
        for t in np.unique(target[target >= 0]):
            js = np.nonzero(target == t)[0]
            self._masses[t], self._means[t], self._covs[t] = _merge_moments(
                np.concatenate([self._masses[t : t + 1], masses[js]]),
                np.vstack([self._means[t][None], means[js]]),
                np.concatenate([self._covs[t][None], covs[js]]),
            )
        return target

    def _criterion(self):
        from ._estimator import IHGaussianMixture

        est = self.estimator if self.estimator is not None else IHGaussianMixture()
        return est._make_criterion(), float(est.grid_size)

    def _candidate_pairs(self, means, covs, threshold):
        """(new, map, distance) of the pairs within the Bhattacharyya threshold.

        Sorted by new component, then nearest first, then lowest map index.
        """
        from ._kernels.fusion import candidate_pairs

        if means.shape[1] != 3:
            return self._candidate_pairs_numpy(means, covs, threshold)
        return candidate_pairs(means, covs, self._means, self._covs, float(threshold))

    def _candidate_pairs_numpy(self, means, covs, threshold):
        """_candidate_pairs of Gaussians in any dimension (the kernel's are 3-D)."""
        lam_map = np.linalg.eigvalsh(self._covs)[:, -1]
        lam_new = np.linalg.eigvalsh(covs)[:, -1]
        found = []
        for start in range(0, lam_map.shape[0], _PAIR_BLOCK):  # bounded memory
            mm, lm = self._means[start : start + _PAIR_BLOCK], lam_map[start : start + _PAIR_BLOCK]
            d2 = np.einsum("ijk,ijk->ij", means[:, None] - mm[None], means[:, None] - mm[None])
            bound = 4.0 * threshold * (lam_new[:, None] + lm[None]) * (1 + 1e-9)
            j, i = np.nonzero(d2 <= bound)
            found.append((j, i + start))
        cand_new = np.concatenate([j for j, _ in found])
        cand_map = np.concatenate([i for _, i in found])
        if not cand_new.shape[0]:
            return cand_new, cand_map, np.zeros(0)
        logdet_map = np.linalg.slogdet(self._covs)[1]  # per component, not per pair
        logdet_new = np.linalg.slogdet(covs)[1]
        dist = _bhattacharyya(
            self._means[cand_map],
            self._covs[cand_map],
            means[cand_new],
            covs[cand_new],
            logdet_map[cand_map],
            logdet_new[cand_new],
        )
        keep = dist <= threshold
        cand_new, cand_map, dist = cand_new[keep], cand_map[keep], dist[keep]
        order = np.lexsort((cand_map, dist, cand_new))
        return cand_new[order], cand_map[order], dist[order]

    def _merge_pair_python(self, criterion, grid, masses, means, covs, j, t, target):
        """The pair test of one candidate pair by the criterion's own score (any criterion)."""
        if target[j] >= 0:
            return  # merged into a nearer one already
        ok, (M, mu, C) = criterion_prefers_merge(
            criterion,
            np.r_[self._masses[t], masses[j]],
            np.stack([self._means[t], means[j]]),
            np.stack([self._covs[t], covs[j]]),
            grid,
        )
        if ok:
            self._masses[t], self._means[t], self._covs[t] = M, mu, C
            target[j] = t

    def _merge_by_criterion(self, masses, means, covs, threshold):
        """Merge each new Gaussian into the nearest map component the criterion accepts."""
        from ._kernels.fusion import context_first_merge, merge_pairs

        criterion, grid = self._criterion()
        code = _KERNEL_CODES.get(type(criterion)) if means.shape[1] == 3 else None
        if code is not None:
            lambdas = np.zeros(3)
            if code == 0:
                lambdas[:] = criterion.lambda_h, criterion.lambda_c, criterion.lambda_r
        target = np.full(masses.shape[0], -1, dtype=np.int64)
        cand_new, cand_map, _ = self._candidate_pairs(means, covs, threshold)
        python_pairs = range(cand_new.shape[0]) if code is None else ()
        if code is not None:  # the kernel walks the pairs; the Python path takes the
            start, patterns = 0, _pattern_table()  # pairs whose cells it cannot pack
            while start < cand_new.shape[0]:
                stop = merge_pairs(
                    self._masses,
                    self._means,
                    self._covs,
                    masses,
                    means,
                    covs,
                    cand_new,
                    cand_map,
                    start,
                    target,
                    patterns,
                    code,
                    lambdas,
                    grid,
                )
                if stop < 0:
                    break
                self._merge_pair_python(
                    criterion,
                    grid,
                    masses,
                    means,
                    covs,
                    int(cand_new[stop]),
                    int(cand_map[stop]),
                    target,
                )
                start = stop + 1
        for p in python_pairs:
            self._merge_pair_python(
                criterion, grid, masses, means, covs, int(cand_new[p]), int(cand_map[p]), target
            )
        # second chance, in context: merge into one of the nearest map components if the
        # neighbourhood is better with it absorbed than appended
        for j in np.unique(cand_new[target[cand_new] < 0]).tolist():
            around = cand_map[cand_new == j][:_CONTEXT]
            if around.shape[0] < 2:
                continue
            ms = np.concatenate([self._masses[around], masses[j : j + 1]])
            mus = np.vstack([self._means[around], means[j][None]])
            cs = np.concatenate([self._covs[around], covs[j][None]])
            if code is not None:
                counts = _context_counts(ms)
                pattern = np.vstack([_unit_pattern(int(c)) for c in counts])
                pos, M, mu, C = context_first_merge(
                    ms, mus, cs, counts, pattern, code, lambdas, grid
                )
                if pos >= 0:
                    t = int(around[pos])
                    self._masses[t], self._means[t], self._covs[t] = M, mu, C
                    target[j] = t
                if pos != -2:
                    continue  # -2: cells the kernel cannot pack, the Python path
            for pos, t in enumerate(around.tolist()):
                ok, (M, mu, C) = context_prefers_merge(criterion, ms, mus, cs, pos, grid)
                if ok:
                    self._masses[t], self._means[t], self._covs[t] = M, mu, C
                    target[j] = t
                    break
        return target

    @property
    def n_frames_(self):
        self._check_started()
        return self._n_frames

    @property
    def n_merged_(self):
        self._check_started()
        return self._n_merged
