"""Distances between Gaussians, and the pairs of a frame and a map within a threshold.

See :mod:`sklearn_ihgmm.maps` for the Bhattacharyya and Hellinger distances and the
bound that finds every pair within a threshold without computing every distance.
"""

import numpy as np

from .._checks import check_mixture

__all__ = ["gaussian_distance", "pairs_within"]

_DISTANCES = ("hellinger", "bhattacharyya")
_PAIR_BLOCK = 4096  # map components compared with a frame at once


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
    >>> from sklearn_ihgmm.maps import gaussian_distance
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


def pairs_within(means, covs, map_means, map_covs, threshold):
    """(new, map, distance) of the pairs within the Bhattacharyya threshold.

    Sorted by new component, then nearest first, then lowest map index.
    """
    from .._kernels.fusion import candidate_pairs

    if means.shape[1] != 3:
        return _pairs_within_numpy(means, covs, map_means, map_covs, threshold)
    return candidate_pairs(means, covs, map_means, map_covs, float(threshold))


def _pairs_within_numpy(means, covs, map_means, map_covs, threshold):
    """pairs_within of Gaussians in any dimension (the kernel's are 3-D)."""
    lam_map = np.linalg.eigvalsh(map_covs)[:, -1]
    lam_new = np.linalg.eigvalsh(covs)[:, -1]
    found = []
    for start in range(0, lam_map.shape[0], _PAIR_BLOCK):  # bounded memory
        mm, lm = map_means[start : start + _PAIR_BLOCK], lam_map[start : start + _PAIR_BLOCK]
        d2 = np.einsum("ijk,ijk->ij", means[:, None] - mm[None], means[:, None] - mm[None])
        bound = 4.0 * threshold * (lam_new[:, None] + lm[None]) * (1 + 1e-9)
        j, i = np.nonzero(d2 <= bound)
        found.append((j, i + start))
    cand_new = np.concatenate([j for j, _ in found])
    cand_map = np.concatenate([i for _, i in found])
    if not cand_new.shape[0]:
        return cand_new, cand_map, np.zeros(0)
    logdet_map = np.linalg.slogdet(map_covs)[1]  # per component, not per pair
    logdet_new = np.linalg.slogdet(covs)[1]
    dist = _bhattacharyya(
        map_means[cand_map],
        map_covs[cand_map],
        means[cand_new],
        covs[cand_new],
        logdet_map[cand_map],
        logdet_new[cand_new],
    )
    keep = dist <= threshold
    cand_new, cand_map, dist = cand_new[keep], cand_map[keep], dist[keep]
    order = np.lexsort((cand_map, dist, cand_new))
    return cand_new[order], cand_map[order], dist[order]
