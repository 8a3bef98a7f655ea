"""Merge rules: which Gaussians of a new frame merge into which map components.

``merge="nearest"`` (:func:`merge_nearest`) is GMMap's rule; ``merge="criterion"``
(:func:`merge_by_criterion`) asks the hierarchy's criterion, pair by pair
(:func:`criterion_prefers_merge`) and then in context (:func:`context_prefers_merge`).
Every merge is the moment-matched merge of :func:`merge_moments`. The rules and their
formulas are described in :mod:`sklearn_ihgmm.maps`.
"""

import numpy as np

from .._checks import check_mixture
from .._kernels.fusion import PROXY_PAIR
from ._patterns import pattern_table, unit_pattern

__all__ = [
    "context_prefers_merge",
    "criterion_prefers_merge",
    "merge_by_criterion",
    "merge_moments",
    "merge_nearest",
]

_PROXY_PAIR = PROXY_PAIR  # proxy points of a pair at most (a cost cap)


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
    >>> from sklearn_ihgmm.maps import merge_moments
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


def _proxy_counts(ma, mb, d=3):
    scale = min(1.0, _PROXY_PAIR / (ma + mb))
    least = max(4, d + 1)  # d + 1 points span d dimensions
    return max(least, int(ma * scale + 0.5)), max(least, int(mb * scale + 0.5))


def _candidate(X, counts, means, covs, grid_size, mass=None):
    from .._kernels.gaussian import precision_cholesky
    from ..criteria import CandidateModel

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
    from ..criteria import CandidateModel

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
    d = np.shape(means)[1]
    na, nb = _proxy_counts(masses[0], masses[1], d)
    X = np.vstack(
        [
            means[0] + unit_pattern(na, d) @ np.linalg.cholesky(covariances[0]).T,
            means[1] + unit_pattern(nb, d) @ np.linalg.cholesky(covariances[1]).T,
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
CONTEXT_EVIDENCE = 5.0  # a map component there counts at most this times the new one


def _context_evidence(masses):
    """The masses the context test weighs: each map component's (all but the last)
    at most ``CONTEXT_EVIDENCE`` times the new (last) one's.

    The criterion's complexity term is components over points: weighed with the
    thousands of points a map component has gathered, it vanishes, and a small
    re-observation of a surface the map already has would be appended however well
    the neighbourhood covers it. The new Gaussian is the only evidence of the test;
    weighed at most a few times its mass, the neighbourhood is judged as the frame's
    hierarchy judges a node of that size.
    """
    return np.minimum(masses, CONTEXT_EVIDENCE * masses[-1])


def _context_counts(masses, d=3):
    scale = min(1.0, _PROXY_CONTEXT * masses.shape[0] / masses.sum())
    return np.maximum(max(4, d + 1), (masses * scale + 0.5).astype(np.int64))


def context_prefers_merge(criterion, masses, means, covariances, target, grid_size=0.1):
    """The second-chance test: is the last Gaussian better merged into ``target``,
    with the map components around it (the others) kept as they are?

    Where the map already covers a surface with several components, a new component
    of that surface may fit none of them alone (:func:`criterion_prefers_merge`
    rejects every pair) and yet add nothing the neighbourhood lacks. Here the
    criterion compares the neighbourhood with the new component appended against the
    neighbourhood with it merged into ``target``, on the proxy points of all of them
    (at most 64 a component on average). The proxies stand for the masses with each
    map component's counted at most ``CONTEXT_EVIDENCE`` (5) times the new one's, so
    that a component the map has watched for thousands of points does not drown
    the complexity term (components over points) of a small re-observation; the
    merge itself is of the true masses.

    Returns
    -------
    prefers : bool
    merged : tuple (mass, mean, covariance)
    """
    masses = np.asarray(masses, dtype=float)
    k, d = np.shape(means)
    new = k - 1
    evidence = _context_evidence(masses)
    counts = _context_counts(evidence, d)
    parts = [
        means[i] + unit_pattern(int(counts[i]), d) @ np.linalg.cholesky(covariances[i]).T
        for i in range(k)
    ]
    merged = _merge_moments(masses[[target, new]], means[[target, new]], covariances[[target, new]])
    appended = _candidate(np.vstack(parts), counts, means, covariances, grid_size, evidence.sum())
    kept = [i for i in range(new)]
    m2, c2 = means[kept].copy(), covariances[kept].copy()
    m2[target], c2[target] = merged[1], merged[2]
    n2 = counts[kept].copy()
    n2[target] += counts[new]
    X2 = np.vstack([parts[i] if i != target else np.vstack([parts[i], parts[new]]) for i in kept])
    absorbed = _candidate(X2, n2, m2, c2, grid_size, evidence.sum())
    return not criterion.score(appended) > criterion.score(absorbed), merged


def _kernel_codes():
    from .._kernels.hierarchy import CRIT_AIC, CRIT_BIC, CRIT_E
    from ..criteria import AIC, BIC, EvaluationIndex

    return {EvaluationIndex: CRIT_E, AIC: CRIT_AIC, BIC: CRIT_BIC}


_KERNEL_CODES = _kernel_codes()


def merge_nearest(state, masses, means, covs, pairs):
    """GMMap's rule: each new Gaussian into its nearest map component, moment matched.

    ``state`` is the map's (masses, means, covariances), changed in place (only its
    rows among the pairs); ``pairs`` the (new, map) candidate pairs within the
    threshold, nearest first (:func:`~sklearn_ihgmm.maps._distance.pairs_within`).
    Returns each new Gaussian's map component, or -1 for one to append.
    """
    map_masses, map_means, map_covs = state
    target = np.full(masses.shape[0], -1, dtype=np.int64)
    cand_new, cand_map = pairs
    if cand_new.shape[0]:
        first = np.concatenate([[True], cand_new[1:] != cand_new[:-1]])
        target[cand_new[first]] = cand_map[first]
    for t in np.unique(target[target >= 0]):
        js = np.nonzero(target == t)[0]
        map_masses[t], map_means[t], map_covs[t] = _merge_moments(
            np.concatenate([map_masses[t : t + 1], masses[js]]),
            np.vstack([map_means[t][None], means[js]]),
            np.concatenate([map_covs[t][None], covs[js]]),
        )
    return target


def _merge_pair_python(state, criterion, grid, masses, means, covs, j, t, target):
    """The pair test of one candidate pair by the criterion's own score (any criterion)."""
    map_masses, map_means, map_covs = state
    if target[j] >= 0:
        return  # merged into a nearer one already
    ok, (M, mu, C) = criterion_prefers_merge(
        criterion,
        np.r_[map_masses[t], masses[j]],
        np.stack([map_means[t], means[j]]),
        np.stack([map_covs[t], covs[j]]),
        grid,
    )
    if ok:
        map_masses[t], map_means[t], map_covs[t] = M, mu, C
        target[j] = t


def merge_by_criterion(state, masses, means, covs, pairs, criterion, grid, absorb=None):
    """Merge each new Gaussian into the nearest map component the criterion accepts.

    ``state`` is the map's (masses, means, covariances), changed in place (only its
    rows among the pairs); ``pairs`` as for :func:`merge_nearest`; ``criterion`` and
    ``grid`` are the estimator's; ``absorb`` the radius in standard deviations of the
    absorption test (:func:`absorb_covered`; None: none). Returns each new Gaussian's
    map component (for one absorbed into several, that of its largest share), or -1
    for one to append.
    """
    from .._kernels.fusion import context_first_merge, merge_pairs

    map_masses, map_means, map_covs = state
    code = _KERNEL_CODES.get(type(criterion)) if means.shape[1] == 3 else None
    if code is not None:
        lambdas = np.zeros(3)
        if code == 0:
            lambdas[:] = criterion.lambda_h, criterion.lambda_c, criterion.lambda_r
    target = np.full(masses.shape[0], -1, dtype=np.int64)
    cand_new, cand_map = pairs
    cand_slot = np.unique(cand_map, return_inverse=True)[1].astype(np.int64)
    python_pairs = range(cand_new.shape[0]) if code is None else ()
    if code is not None:  # the kernel walks the pairs; the Python path takes the
        start, patterns = 0, pattern_table()  # pairs whose cells it cannot pack
        while start < cand_new.shape[0]:
            stop = merge_pairs(
                map_masses,
                map_means,
                map_covs,
                masses,
                means,
                covs,
                cand_new,
                cand_map,
                cand_slot,
                start,
                target,
                patterns,
                code,
                lambdas,
                grid,
            )
            if stop < 0:
                break
            _merge_pair_python(
                state,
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
        _merge_pair_python(
            state, criterion, grid, masses, means, covs, int(cand_new[p]), int(cand_map[p]), target
        )
    # second chance, in context: merge into one of the nearest map components if the
    # neighbourhood is better with it absorbed than appended
    for j in np.unique(cand_new[target[cand_new] < 0]).tolist():
        around = cand_map[cand_new == j][:_CONTEXT]
        if around.shape[0] < 2:
            continue
        ms = np.concatenate([map_masses[around], masses[j : j + 1]])
        mus = np.vstack([map_means[around], means[j][None]])
        cs = np.concatenate([map_covs[around], covs[j][None]])
        if code is not None:
            evidence = _context_evidence(ms)
            counts = _context_counts(evidence)
            pattern = np.vstack([unit_pattern(int(c)) for c in counts])
            pos, M, mu, C = context_first_merge(
                ms, mus, cs, counts, pattern, code, lambdas, grid, evidence.sum()
            )
            if pos >= 0:
                t = int(around[pos])
                map_masses[t], map_means[t], map_covs[t] = M, mu, C
                target[j] = t
            if pos != -2:
                continue  # -2: cells the kernel cannot pack, the Python path
        for pos, t in enumerate(around.tolist()):
            ok, (M, mu, C) = context_prefers_merge(criterion, ms, mus, cs, pos, grid)
            if ok:
                map_masses[t], map_means[t], map_covs[t] = M, mu, C
                target[j] = t
                break
    if absorb is not None:
        absorb_covered(state, masses, means, covs, pairs, target, absorb)
    return target


def absorb_covered(state, masses, means, covs, pairs, target, radius):
    """The absorption test: a new Gaussian that the map already covers is absorbed.

    Each new Gaussian still unmerged (``target`` -1) whose proxy points (as many as
    its mass, 4 to 128, with exactly its moments) all lie within ``radius`` standard
    deviations of its candidate map components (in each one's own metric) is shared
    among them: every proxy goes to the candidate it lies nearest to in that metric,
    and each candidate merges its share (the proxies' part of the mass, their mean
    and scatter) by moment matching. The map's total mass, mean and scatter are then
    what appending the Gaussian would give. ``state``, ``pairs`` and ``target`` as
    for :func:`merge_by_criterion`, changed in place.
    """
    from .._kernels.fusion import absorb_covered as kernel

    map_masses, map_means, map_covs = state
    cand_new, cand_map = pairs
    kernel(
        map_masses,
        map_means,
        map_covs,
        masses,
        means,
        covs,
        cand_new,
        cand_map,
        target,
        pattern_table(means.shape[1]),
        float(radius) ** 2,
    )
