"""The global map: fuse per-frame Gaussian mixtures into one map.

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
    already covers with several components stops growing new ones. There each map
    component counts at most 5 times the new one's mass (the merge itself is of the
    true masses): the new Gaussian is the test's only new evidence, and weighed with
    the thousands of points a long-watched component has gathered, the criterion's
    complexity term (components over points) would vanish and keep every small
    re-observation apart. A new component
    that neither test merges can be absorbed when the map already covers it
    (``absorb=3.0``; off by default): when its proxy
    points all lie within ``absorb`` standard deviations of its candidate map
    components (each in its own metric), each proxy goes to the one it lies nearest
    to, and each of them merges its share of the new component's mass, mean and
    scatter by moment matching (the shares' moments sum to the new component's).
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
:mod:`sklearn_ihgmm.maps._delta`), and :meth:`~sklearn_ihgmm.GaussianMixtureMap.apply_delta`
on a copy of the older map reproduces the newer one bit for bit, or refuses a damaged,
replayed, out-of-order or wrong-base delta and leaves the map unchanged.

Examples
--------
>>> import numpy as np
>>> from sklearn_ihgmm import IHGaussianMixture
>>> from sklearn_ihgmm.maps import GaussianMixtureMap
>>> rng = np.random.default_rng(0)
>>> X = np.vstack([rng.normal(c, 0.05, (300, 3)) for c in ((0, 0, 2), (1, 0, 2))])
>>> frame = IHGaussianMixture().fit(X)
>>> gmap = GaussianMixtureMap().add(frame).add(frame)
>>> gmap.n_frames_, gmap.n_components_ == frame.n_components_
(2, True)
>>> bool(np.allclose(gmap.model_.weights_, frame.weights_))
True
"""

from ._distance import gaussian_distance
from ._map import GaussianMixtureMap
from ._merge import context_prefers_merge, criterion_prefers_merge, merge_moments
from ._weights import surface_weights

__all__ = [
    "GaussianMixtureMap",
    "context_prefers_merge",
    "criterion_prefers_merge",
    "gaussian_distance",
    "merge_moments",
    "surface_weights",
]
