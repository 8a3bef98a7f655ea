"""The merge test of GaussianMixtureMap(merge="criterion") for the built-in criteria.

``merge_scores`` is :func:`sklearn_ihgmm.maps.criterion_prefers_merge` in one kernel:
the two parts' proxy points (a fixed pattern scaled by each part's covariance), the
pair and the merged Gaussian as candidates, and their E, AIC or BIC scores, with the
candidates standing for the parts' masses. Same numbers as the Python path, which
user criteria take.
"""

import numpy as np

from ._jit import njit
from .gaussian import n_parameters, precision_cholesky, precision_cholesky_3d
from .grid import (
    INT64_MAX,
    INT64_MIN,
    SIGMA2,
    ellipsoid_cell_count,
    pair_intersection_count,
    union_cell_count,
)
from .sort import argsort_stable

_LOG_2PI = np.log(2.0 * np.pi)
_NO_EXP = -37.0  # exp(-37) = 8.5e-17 < 2**-53: 1 + exp(x) == 1 below it
PROXY_PAIR = 128  # proxy points of a pair at most (a cost cap; see merge_pairs)


@njit
def _maha_at(X, i, means, precs, k):
    """Squared Mahalanobis distance of ``X[i]`` to component ``k`` (``precs``: upper
    Cholesky factors of the precisions), on elements: no row views."""
    s = 0.0
    for j in range(3):
        t = 0.0
        for a in range(j + 1):
            t += (X[i, a] - means[k, a]) * precs[k, a, j]
        s += t * t
    return s


@njit
def _place(X, row, mean, cov, pattern):
    _place_l(X, row, mean, np.linalg.cholesky(cov), pattern)


@njit
def _place_l(X, row, mean, L, pattern):
    """Proxy points ``mean + L p`` of the unit ``pattern`` into ``X[row:]``."""
    for i in range(pattern.shape[0]):
        for j in range(3):
            s = mean[j]
            for k in range(j + 1):
                s += L[j, k] * pattern[i, k]
            X[row + i, j] = s


@njit
def _centre_in(x, y, z, means, precs):
    """Whether a cell centre lies in the union of the 3-sigma ellipsoids (as
    point_cell_counts tests it)."""
    for k in range(means.shape[0]):
        u, v, w = x - means[k, 0], y - means[k, 1], z - means[k, 2]
        t0 = u * precs[k, 0, 0]
        t1 = u * precs[k, 0, 1] + v * precs[k, 1, 1]
        t2 = u * precs[k, 0, 2] + v * precs[k, 1, 2] + w * precs[k, 2, 2]
        if t0 * t0 + t1 * t1 + t2 * t2 <= SIGMA2:
            return True
    return False


@njit
def _r_one(X, covered, means, covs, precs, g):
    """``_r`` of one candidate on the proxies ``X`` (see :func:`_r_pair`); NaN when
    the cells cannot be packed."""
    n = X.shape[0]
    size = 16
    while size < 2 * n:
        size *= 2
    slot_key = np.empty((size, 3), dtype=np.int64)
    used = np.zeros(size, dtype=np.bool_)
    hit = np.zeros(size, dtype=np.bool_)
    lo = np.full(3, INT64_MAX)
    hi = np.full(3, INT64_MIN)
    key = np.empty(3, dtype=np.int64)
    n_cells = n_overlap = n_in = 0
    for i in range(n):
        for j in range(3):
            q = np.floor(X[i, j] / g)
            if not abs(q) < 2.0**62:
                return np.nan
            key[j] = int(q)
            lo[j] = min(lo[j], key[j])
            hi[j] = max(hi[j], key[j])
        h = ((key[0] * 73856093) ^ (key[1] * 19349663) ^ (key[2] * 83492791)) & (size - 1)
        while used[h] and not (
            slot_key[h, 0] == key[0] and slot_key[h, 1] == key[1] and slot_key[h, 2] == key[2]
        ):
            h = (h + 1) & (size - 1)
        if not used[h]:
            used[h] = True
            slot_key[h, 0], slot_key[h, 1], slot_key[h, 2] = key[0], key[1], key[2]
            n_cells += 1
            n_in += _centre_in(
                (key[0] + 0.5) * g, (key[1] + 0.5) * g, (key[2] + 0.5) * g, means, precs
            )
        if covered[i] and not hit[h]:
            hit[h] = True
            n_overlap += 1
    for j in range(3):
        if hi[j] - lo[j] >= 1 << 21:
            return np.nan
    union, _ = union_cell_count(means, covs, g)
    model_only = max(union - n_in, 0.0)
    return 2.0 * n_overlap / (2.0 * n_overlap + model_only + (n_cells - n_overlap))


@njit
def _r_pair(
    X,
    cov_split,
    cov_whole,
    means2,
    covs2,
    precs2,
    means1,
    covs1,
    precs1,
    g,
    count_a,
    exact_a,
    count_b,
    exact_b,
):
    """:func:`_r_pair_into` with a table of its own."""
    work = _pair_work(X.shape[0])
    return _r_pair_into(
        X,
        cov_split,
        cov_whole,
        means2,
        covs2,
        precs2,
        means1,
        covs1,
        precs1,
        g,
        count_a,
        exact_a,
        count_b,
        exact_b,
        work[5],
        work[6],
    )


@njit
def _pair_work(n):
    """Scratch of one pair test of up to ``n`` proxies, made once per ``merge_pairs``:
    (proxies, coverage flags, 3x3 blocks, 3-vectors, log-determinants, hash keys,
    hash flags)."""
    size = 16
    while size < 2 * n:
        size *= 2
    return (
        np.empty((n, 3)),
        np.empty((2, n), dtype=np.bool_),
        np.empty((6, 3, 3)),
        np.empty((6, 3)),
        np.empty(3),
        np.empty((size, 3), dtype=np.int64),
        np.zeros((3, size), dtype=np.bool_),
    )


@njit
def _r_pair_into(
    X,
    cov_split,
    cov_whole,
    means2,
    covs2,
    precs2,
    means1,
    covs1,
    precs1,
    g,
    count_a,
    exact_a,
    count_b,
    exact_b,
    slot_key,
    flags,
):
    """``_r`` of the pair and of the merge on the same proxies ``X``, in one pass.

    The counts of ``cell_ids_packed`` + ``point_cell_counts`` (distinct cells, covered cells,
    cells whose centre is in the union), found without sorting with a small
    open-addressing table. ``count_a``, ``exact_a`` (and b) are the parts'
    ``ellipsoid_cell_count``. ``(NaN, NaN)`` when the cells span more than ``2**21``
    per axis, where ``cell_ids_packed`` gives up too (the caller's Python path).
    ``slot_key`` (size, 3) and ``flags`` (3, size), ``size`` a power of two of at least
    ``2 n``, are the table's scratch (:func:`_pair_work`); ``flags`` is cleared here.
    """
    n = X.shape[0]
    size = flags.shape[1]
    for h in range(size):
        flags[0, h] = flags[1, h] = flags[2, h] = False
    used, hit_split, hit_whole = flags[0], flags[1], flags[2]
    lo0 = lo1 = lo2 = INT64_MAX
    hi0 = hi1 = hi2 = INT64_MIN
    n_cells = 0
    overlap_split = overlap_whole = in_split = in_whole = 0
    for i in range(n):
        q0, q1, q2 = np.floor(X[i, 0] / g), np.floor(X[i, 1] / g), np.floor(X[i, 2] / g)
        if not (abs(q0) < 2.0**62 and abs(q1) < 2.0**62 and abs(q2) < 2.0**62):
            return np.nan, np.nan
        k0, k1, k2 = int(q0), int(q1), int(q2)
        lo0, lo1, lo2 = min(lo0, k0), min(lo1, k1), min(lo2, k2)
        hi0, hi1, hi2 = max(hi0, k0), max(hi1, k1), max(hi2, k2)
        h = ((k0 * 73856093) ^ (k1 * 19349663) ^ (k2 * 83492791)) & (size - 1)
        while used[h] and not (
            slot_key[h, 0] == k0 and slot_key[h, 1] == k1 and slot_key[h, 2] == k2
        ):
            h = (h + 1) & (size - 1)
        if not used[h]:  # a new cell
            used[h] = True
            slot_key[h, 0], slot_key[h, 1], slot_key[h, 2] = k0, k1, k2
            n_cells += 1
            x, y, z = (k0 + 0.5) * g, (k1 + 0.5) * g, (k2 + 0.5) * g
            in_split += _centre_in(x, y, z, means2, precs2)
            in_whole += _centre_in(x, y, z, means1, precs1)
        if cov_split[i] and not hit_split[h]:
            hit_split[h] = True
            overlap_split += 1
        if cov_whole[i] and not hit_whole[h]:
            hit_whole[h] = True
            overlap_whole += 1
    if hi0 - lo0 >= 1 << 21 or hi1 - lo1 >= 1 << 21 or hi2 - lo2 >= 1 << 21:
        return np.nan, np.nan
    union_split = 0.0  # union_cell_count(means2, covs2, g) with the parts' own counts
    union_split += count_a
    union_split += count_b
    if exact_a and exact_b:
        union_split -= pair_intersection_count(means2, covs2, g)
    union_whole, _ = union_cell_count(means1, covs1, g)
    model_split = max(union_split - in_split, 0.0)
    model_whole = max(union_whole - in_whole, 0.0)
    return (
        2.0 * overlap_split / (2.0 * overlap_split + model_split + (n_cells - overlap_split)),
        2.0 * overlap_whole / (2.0 * overlap_whole + model_whole + (n_cells - overlap_whole)),
    )


@njit
def _score(code, lambdas, log_lik, k, mass, r):
    if code == 0:  # E, on the mean log-likelihood of the proxies
        e = lambdas[0] * log_lik / mass - lambdas[1] * k / mass
        if lambdas[2] != 0.0:
            e += lambdas[2] * r
        return e
    if code == 1:  # AIC
        return 2.0 * log_lik - 2.0 * n_parameters(k, 3)
    return 2.0 * log_lik - n_parameters(k, 3) * np.log(mass)  # BIC


@njit
def merge_scores(ma, mua, ca, mb, mub, cb, pa, pb, code, lambdas, g):
    """Scores of the pair and of the merge, and the merge: (split, whole, M, mu, C).

    ``split`` is NaN when the proxies' cells cannot be packed (a huge spread; the
    caller then takes the Python path).
    """
    count_a, exact_a = ellipsoid_cell_count(mua, ca, g)
    count_b, exact_b = ellipsoid_cell_count(mub, cb, g)
    split, whole, M, mu, C = _merge_scores(
        ma,
        mua,
        ca,
        np.linalg.cholesky(ca),
        count_a,
        exact_a,
        mb,
        mub,
        cb,
        np.linalg.cholesky(cb),
        count_b,
        exact_b,
        pa,
        pb,
        code,
        lambdas,
        g,
        _pair_work(pa.shape[0] + pb.shape[0]),
    )
    return split, whole, M, mu.copy(), C.copy()


@njit
def _merge_scores(
    ma,
    mua,
    ca,
    La,
    count_a,
    exact_a,
    mb,
    mub,
    cb,
    Lb,
    count_b,
    exact_b,
    pa,
    pb,
    code,
    lambdas,
    g,
    work,
):
    """merge_scores with each part's Cholesky factor and ``ellipsoid_cell_count`` given,
    in the scratch ``work`` (:func:`_pair_work` of at least ``na + nb`` proxies; the
    returned ``mu`` and ``C`` are views of it, valid until its next use)."""
    blocks, vectors = work[2], work[3]
    C, covs2, precs2, precs1 = blocks[0], blocks[1:3], blocks[3:5], blocks[5:6]
    covs1 = blocks[0:1]  # C as a one-component stack
    mu, da, db, means2, means1 = vectors[0], vectors[1], vectors[2], vectors[3:5], vectors[5:6]
    M = ma + mb
    for i in range(3):  # the same operations as the array expressions: the same bits
        mu[i] = (ma * mua[i] + mb * mub[i]) / M
        da[i], db[i] = mua[i] - mu[i], mub[i] - mu[i]
    for i in range(3):
        for j in range(3):
            C[i, j] = (ma * (ca[i, j] + da[i] * da[j]) + mb * (cb[i, j] + db[i] * db[j])) / M
    for i in range(3):  # C = 0.5 (C + C^T)
        for j in range(i + 1, 3):
            C[i, j] = C[j, i] = 0.5 * (C[i, j] + C[j, i])
        C[i, i] = 0.5 * (C[i, i] + C[i, i])
    na, nb = pa.shape[0], pb.shape[0]
    n = na + nb
    X = work[0][:n]
    _place_l(X, 0, mua, La, pa)
    _place_l(X, na, mub, Lb, pb)
    for i in range(3):
        means2[0, i], means2[1, i], means1[0, i] = mua[i], mub[i], mu[i]
        for j in range(3):
            covs2[0, i, j], covs2[1, i, j] = ca[i, j], cb[i, j]
    if not precision_cholesky_3d(covs2, 0, precs2):  # as precision_cholesky: same bits
        precs2[0] = precision_cholesky(ca.copy(), 0.0)
    if not precision_cholesky_3d(covs2, 1, precs2):
        precs2[1] = precision_cholesky(cb.copy(), 0.0)
    if not precision_cholesky_3d(covs1, 0, precs1):
        precs1[0] = precision_cholesky(C.copy(), 0.0)
    logdet = work[4]  # log det U of a, b, merged
    for k in range(3):
        s = 0.0
        for j in range(3):
            s += np.log(precs2[k, j, j] if k < 2 else precs1[0, j, j])
        logdet[k] = s
    lwa, lwb = np.log(na / n), np.log(nb / n)
    ll_split = 0.0
    ll_whole = 0.0
    cov_split, cov_whole = work[1][0, :n], work[1][1, :n]
    for i in range(n):  # element access, no row views (refcounts: see _kernels)
        qa = _maha_at(X, i, means2, precs2, 0)
        qb = _maha_at(X, i, means2, precs2, 1)
        qm = _maha_at(X, i, means1, precs1, 0)
        la = lwa + logdet[0] - 0.5 * (3 * _LOG_2PI + qa)
        lb = lwb + logdet[1] - 0.5 * (3 * _LOG_2PI + qb)
        top = max(la, lb)
        # exp(0) is 1 exactly: one exp fewer, the same bits; below exp(-37) < 2**-53,
        # 1 + exp(gap) rounds to 1 and its log is 0: no exp, no log, the same bits
        gap = (lb if la >= lb else la) - top
        ll_split += top if gap < _NO_EXP else top + np.log(1.0 + np.exp(gap))
        ll_whole += logdet[2] - 0.5 * (3 * _LOG_2PI + qm)
        cov_split[i] = min(qa, qb) <= SIGMA2
        cov_whole[i] = qm <= SIGMA2
    r_split = r_whole = 0.0
    if code == 0 and lambdas[2] != 0.0:
        r_split, r_whole = _r_pair_into(
            X,
            cov_split,
            cov_whole,
            means2,
            covs2,
            precs2,
            means1,
            covs1,
            precs1,
            g,
            count_a,
            exact_a,
            count_b,
            exact_b,
            work[5],
            work[6],
        )
        if r_split != r_split:
            return np.nan, np.nan, M, mu, C
    scale = M / n  # the proxies stand for the parts' masses
    return (
        _score(code, lambdas, ll_split * scale, 2, M, r_split),
        _score(code, lambdas, ll_whole * scale, 1, M, r_whole),
        M,
        mu,
        C,
    )


@njit
def _mixture_score(X, counts, means, covs, code, lambdas, g, mass):
    """Score of the candidate ``(counts, means, covs)`` on the proxies ``X``."""
    k = means.shape[0]
    n = X.shape[0]
    precs = np.empty((k, 3, 3))
    logw = np.empty(k)
    for c in range(k):
        precs[c] = precision_cholesky(covs[c].copy(), 0.0)
        s = 0.0
        for j in range(3):
            s += np.log(precs[c, j, j])
        logw[c] = np.log(counts[c] / n) + s - 1.5 * _LOG_2PI
    covered = np.empty(n, dtype=np.bool_)
    lp = np.empty(k)
    ll = 0.0
    for i in range(n):
        qmin = np.inf
        top = -np.inf
        for c in range(k):
            q = _maha_at(X, i, means, precs, c)
            qmin = min(qmin, q)
            lp[c] = logw[c] - 0.5 * q
            top = max(top, lp[c])
        s = 0.0
        for c in range(k):
            # once s >= 1 (the top term is in), a term below exp(-37) leaves it unchanged
            if not (s >= 1.0 and lp[c] - top < _NO_EXP):
                s += np.exp(lp[c] - top)
        ll += top + np.log(s)
        covered[i] = qmin <= SIGMA2
    r = 0.0
    if code == 0 and lambdas[2] != 0.0:
        r = _r_one(X, covered, means, covs, precs, g)
    return _score(code, lambdas, ll * mass / n, k, mass, r)


@njit
def _context_points(means, covs, counts, pattern):
    """The neighbourhood's proxies one component after the other, and their row starts."""
    k = means.shape[0]
    X = np.empty((pattern.shape[0], 3))
    start = np.zeros(k + 1, dtype=np.int64)
    for c in range(k):
        start[c + 1] = start[c] + counts[c]
        _place(X, start[c], means[c], covs[c], pattern[start[c] : start[c + 1]])
    return X, start


@njit
def _absorbed(X, start, masses, means, covs, counts, target, code, lambdas, g, mass):
    """Score of the neighbourhood with its last Gaussian merged into ``target``:
    (absorbed, M, mu, C)."""
    k = masses.shape[0]
    new = k - 1
    n = X.shape[0]
    ma, mb = masses[target], masses[new]
    M = ma + mb
    mu = (ma * means[target] + mb * means[new]) / M
    da, db = means[target] - mu, means[new] - mu
    C = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            C[i, j] = (
                ma * (covs[target, i, j] + da[i] * da[j]) + mb * (covs[new, i, j] + db[i] * db[j])
            ) / M
    C = 0.5 * (C + C.T)
    # the absorbed candidate: the new component's proxies after the target's
    X2 = np.empty((n, 3))
    counts2 = np.empty(k - 1, dtype=np.int64)
    means2 = np.empty((k - 1, 3))
    covs2 = np.empty((k - 1, 3, 3))
    row = 0
    for c in range(k - 1):
        for i in range(start[c], start[c + 1]):
            X2[row] = X[i]
            row += 1
        counts2[c] = counts[c]
        means2[c] = means[c]
        covs2[c] = covs[c]
        if c == target:
            for i in range(start[new], start[new + 1]):
                X2[row] = X[i]
                row += 1
            counts2[c] += counts[new]
            means2[c] = mu
            covs2[c] = C
    return _mixture_score(X2, counts2, means2, covs2, code, lambdas, g, mass), M, mu, C


@njit
def context_scores(masses, means, covs, counts, pattern, target, code, lambdas, g, evidence):
    """Scores of a neighbourhood with its last Gaussian appended, and with it merged
    into ``target`` (``fusion.context_prefers_merge``): (appended, absorbed, M, mu, C).

    ``pattern`` holds the unit proxy patterns of the components one after the other
    (``counts`` rows each). ``evidence`` is the mass the candidates stand for (each
    map component's at most a few times the new one's: ``maps._merge``); the merge is
    of the true ``masses``. ``appended`` is NaN when the cells cannot be packed.
    """
    X, start = _context_points(means, covs, counts, pattern)
    mass = evidence
    appended = _mixture_score(X, counts, means, covs, code, lambdas, g, mass)
    absorbed, M, mu, C = _absorbed(
        X, start, masses, means, covs, counts, target, code, lambdas, g, mass
    )
    if appended != appended or absorbed != absorbed:  # cells beyond the packed range
        return np.nan, np.nan, M, mu, C
    return appended, absorbed, M, mu, C


@njit
def context_first_merge(masses, means, covs, counts, pattern, code, lambdas, g, evidence):
    """:func:`context_scores` for each target in turn (the appended score once):
    (first target whose merge the criterion prefers, M, mu, C). The target is -1
    when none is, and -2 when the cells cannot be packed (the caller's Python path).
    """
    X, start = _context_points(means, covs, counts, pattern)
    mass = evidence
    appended = _mixture_score(X, counts, means, covs, code, lambdas, g, mass)
    M, mu, C = 0.0, np.zeros(3), np.zeros((3, 3))
    for target in range(masses.shape[0] - 1):
        absorbed, M, mu, C = _absorbed(
            X, start, masses, means, covs, counts, target, code, lambdas, g, mass
        )
        if appended != appended or absorbed != absorbed:
            return -2, M, mu, C
        if not appended > absorbed:
            return target, M, mu, C
    return -1, M, mu, C


@njit
def _chol3(C, L):
    """Cholesky factor of a 3x3 positive-definite ``C`` into ``L``; returns log det C."""
    for j in range(3):
        s = C[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, 3):
            t = C[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return 2.0 * (np.log(L[0, 0]) + np.log(L[1, 1]) + np.log(L[2, 2]))


@njit
def candidate_pairs(means, covs, map_means, map_covs, threshold):
    """(new, map, distance) of the pairs within the Bhattacharyya ``threshold``, over
    every pair (the brute force that the map's spatial index replaces).

    A pair is tested only within the bound ``|delta|^2 <= 4 t (tr Sigma_1 + tr Sigma_2)``
    (the trace bounds the largest eigenvalue, so no pair within the threshold is
    missed). Sorted by new component, then nearest first, then lowest map index.
    """
    indptr, rows = bound_pairs(means, covs, map_means, map_covs, threshold)
    return pair_distances(means, covs, map_means, map_covs, threshold, indptr, rows)


@njit
def bound_pairs(means, covs, map_means, map_covs, threshold):
    """For each new component ``j``, the map components ``i`` within the bound
    ``|delta|^2 <= 4 t (tr Sigma_j + tr Sigma_i) (1 + 1e-9)``, ascending, as CSR
    (indptr, indices): every pair tested
    (``_kernels.spatial.pair_rows`` finds the same with the map's grid)."""
    n, m = means.shape[0], map_means.shape[0]
    tr_map = np.empty(m)
    for i in range(m):
        tr_map[i] = map_covs[i, 0, 0] + map_covs[i, 1, 1] + map_covs[i, 2, 2]
    indptr = np.empty(n + 1, dtype=np.int64)
    indptr[0] = 0
    cap = 64
    out = np.empty(cap, dtype=np.int64)
    count = 0
    for j in range(n):
        mx, my, mz = means[j, 0], means[j, 1], means[j, 2]
        tj = covs[j, 0, 0] + covs[j, 1, 1] + covs[j, 2, 2]
        for i in range(m):
            dx, dy, dz = map_means[i, 0] - mx, map_means[i, 1] - my, map_means[i, 2] - mz
            d2 = dx * dx + dy * dy + dz * dz
            if d2 > 4.0 * threshold * (tj + tr_map[i]) * (1 + 1e-9):
                continue
            if count == cap:
                cap *= 2
                out = np.concatenate((out, np.empty(cap - count, dtype=np.int64)))
            out[count] = i
            count += 1
        indptr[j + 1] = count
    return indptr, out[:count]


@njit
def pair_distances(means, covs, map_means, map_covs, threshold, indptr, rows):
    """(new, map, distance) of the pairs within the Bhattacharyya ``threshold`` among
    the candidates ``rows[indptr[j]:indptr[j + 1]]`` of each new component ``j``
    (ascending map indices). Sorted by new component, then nearest first, then
    lowest map index."""
    n = means.shape[0]
    L = np.zeros((3, 3))
    ld_new = np.empty(n)
    for j in range(n):
        ld_new[j] = _chol3(covs[j], L)
    cap = 64
    out_new = np.empty(cap, dtype=np.int64)
    out_map = np.empty(cap, dtype=np.int64)
    out_d = np.empty(cap)
    count = 0
    cov = np.empty((3, 3))
    delta = np.empty(3)
    y = np.empty(3)
    for j in range(n):
        mx, my, mz = means[j, 0], means[j, 1], means[j, 2]
        for p in range(indptr[j], indptr[j + 1]):
            i = rows[p]
            dx, dy, dz = map_means[i, 0] - mx, map_means[i, 1] - my, map_means[i, 2] - mz
            delta[0], delta[1], delta[2] = dx, dy, dz
            ld_map = _chol3(map_covs[i], L)
            for a in range(3):
                for b in range(3):
                    cov[a, b] = 0.5 * (map_covs[i, a, b] + covs[j, a, b])
            logdet = _chol3(cov, L)
            maha = 0.0  # L y = delta: maha = |y|^2
            for a in range(3):
                s = delta[a]
                for b in range(a):
                    s -= L[a, b] * y[b]
                y[a] = s / L[a, a]
                maha += y[a] * y[a]
            dist = max(maha / 8.0 + 0.5 * logdet - 0.25 * (ld_map + ld_new[j]), 0.0)
            if dist > threshold:
                continue
            if count == cap:
                cap *= 2
                out_new = np.concatenate((out_new, np.empty(cap - count, dtype=np.int64)))
                out_map = np.concatenate((out_map, np.empty(cap - count, dtype=np.int64)))
                out_d = np.concatenate((out_d, np.empty(cap - count)))
            out_new[count], out_map[count], out_d[count] = j, i, dist
            count += 1
        # this new component's pairs, found in ascending map index: nearest first, ties
        # by map index (a stable sort), as np.lexsort((map, dist, new)) orders them
        first = count
        while first > 0 and out_new[first - 1] == j:
            first -= 1
        if count - first > 1:
            order = argsort_stable(out_d[first:count]) + first
            sorted_map, sorted_d = out_map[order], out_d[order]
            for q in range(count - first):  # a loop: a slice assignment compiles numba's
                out_map[first + q] = sorted_map[q]  # shape-error formatting
                out_d[first + q] = sorted_d[q]
    return out_new[:count], out_map[:count], out_d[:count]


@njit
def merge_pairs(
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
    g,
):
    """The pair test of ``merge="criterion"`` over the candidate pairs from ``start``.

    Each new component merges into the first of its (nearest first) map components
    whose :func:`merge_scores` prefer the merge; the map arrays are updated in place
    and ``target`` records where each new component went. ``cand_slot[p]`` numbers
    the distinct map components of the pairs from 0 (``np.unique``'s inverse), so
    that what is cached per map component takes memory in proportion to the pairs,
    not to the map. ``patterns[n, :n]`` is the unit proxy pattern of ``n`` points.
    Returns the index of the first pair whose cells cannot be packed (the caller
    tests it in Python and resumes after it), or -1 when all pairs were tested.
    """
    cap = float(PROXY_PAIR)
    work = _pair_work(PROXY_PAIR + 8)  # na + nb <= PROXY_PAIR + 5 (rounding, at least 4)
    chol_new = np.empty((means.shape[0], 3, 3))  # Cholesky factors, once per component
    have_new = np.zeros(means.shape[0], dtype=np.bool_)
    count_new = np.empty(means.shape[0])
    exact_new = np.empty(means.shape[0], dtype=np.bool_)
    n_slots = 0
    for p in range(cand_slot.shape[0]):
        n_slots = max(n_slots, cand_slot[p] + 1)
    chol_map = np.empty((n_slots, 3, 3))
    have_map = np.zeros(n_slots, dtype=np.bool_)
    count_map = np.empty(n_slots)
    exact_map = np.empty(n_slots, dtype=np.bool_)
    for p in range(start, cand_new.shape[0]):
        j, t, q = cand_new[p], cand_map[p], cand_slot[p]
        if target[j] >= 0:
            continue
        ma, mb = map_masses[t], masses[j]
        scale = min(1.0, cap / (ma + mb))
        na = max(4, int(ma * scale + 0.5))
        nb = max(4, int(mb * scale + 0.5))
        if not have_map[q]:
            chol_map[q] = np.linalg.cholesky(map_covs[t])
            count_map[q], exact_map[q] = ellipsoid_cell_count(map_means[t], map_covs[t], g)
            have_map[q] = True
        if not have_new[j]:
            chol_new[j] = np.linalg.cholesky(covs[j])
            count_new[j], exact_new[j] = ellipsoid_cell_count(means[j], covs[j], g)
            have_new[j] = True
        split, whole, M, mu, C = _merge_scores(
            ma,
            map_means[t],
            map_covs[t],
            chol_map[q],
            count_map[q],
            exact_map[q],
            mb,
            means[j],
            covs[j],
            chol_new[j],
            count_new[j],
            exact_new[j],
            patterns[na, :na],
            patterns[nb, :nb],
            code,
            lambdas,
            g,
            work if na + nb <= work[0].shape[0] else _pair_work(na + nb),
        )
        if split != split:
            return p
        if not split > whole:
            have_map[q] = False  # its covariance changes
            map_masses[t] = M
            map_means[t] = mu
            map_covs[t] = C
            target[j] = t
    return -1


@njit
def absorb_covered(
    map_masses, map_means, map_covs, masses, means, covs, cand_new, cand_map, target, patterns, r2
):
    """The absorption test of ``merge="criterion"``: each new component still unmerged
    (``target[j] < 0``) whose proxy points all lie within the Mahalanobis radius
    ``sqrt(r2)`` of one of its candidate map components is absorbed into them.

    The proxies (``patterns[n, :n]``, ``n`` its mass rounded, ``max(4, d + 1)`` to ``PROXY_PAIR``)
    go each to the candidate nearest to it in that candidate's own metric (the
    nearest candidate first on ties), and each candidate merges its share (the
    proxies' count over ``n`` of the mass, their mean and scatter) by moment
    matching, in place. The shares' moments sum to the new component's, so the map's
    total mass, mean and scatter are what appending it would give. ``target[j]``
    becomes the candidate of the largest share (the nearest on ties). The pairs are
    ``pairs_within``'s, sorted by new component, nearest first.
    """
    d = means.shape[1]
    n_pairs = cand_new.shape[0]
    cap = patterns.shape[1]
    X = np.empty((cap, d))
    owner = np.empty(cap, dtype=np.int64)
    z = np.empty(d)
    p = 0
    while p < n_pairs:
        j = cand_new[p]
        q = p
        while q < n_pairs and cand_new[q] == j:
            q += 1
        k = q - p
        if target[j] < 0:
            n = min(cap, max(4, d + 1, int(masses[j] + 0.5)))
            L = np.linalg.cholesky(covs[j])
            for i in range(n):  # the proxies: mean + L u
                for a in range(d):
                    s = means[j, a]
                    for b in range(a + 1):
                        s += L[a, b] * patterns[n, i, b]
                    X[i, a] = s
            best = np.full(n, np.inf)
            for c in range(k):  # each proxy's nearest candidate, in the candidate's metric
                t = cand_map[p + c]
                Lt = np.linalg.cholesky(map_covs[t])
                for i in range(n):
                    m2 = 0.0  # |Lt^-1 (x - mu_t)|^2 by forward substitution
                    for a in range(d):
                        s = X[i, a] - map_means[t, a]
                        for b in range(a):
                            s -= Lt[a, b] * z[b]
                        z[a] = s / Lt[a, a]
                        m2 += z[a] * z[a]
                    if m2 < best[i]:
                        best[i], owner[i] = m2, c
            covered = True
            for i in range(n):
                covered = covered and best[i] <= r2
            if covered:
                largest, most = -1, 0
                for c in range(k):
                    count = 0
                    mu = np.zeros(d)
                    for i in range(n):
                        if owner[i] == c:
                            count += 1
                            for a in range(d):
                                mu[a] += X[i, a]
                    if count == 0:
                        continue
                    for a in range(d):
                        mu[a] /= count
                    scatter = np.zeros((d, d))
                    for i in range(n):
                        if owner[i] == c:
                            for a in range(d):
                                for b in range(d):
                                    scatter[a, b] += (X[i, a] - mu[a]) * (X[i, b] - mu[b])
                    t = cand_map[p + c]
                    share = masses[j] * count / n
                    M = map_masses[t] + share
                    mean = (map_masses[t] * map_means[t] + share * mu) / M
                    da, db = map_means[t] - mean, mu - mean
                    C = np.empty((d, d))
                    for a in range(d):
                        for b in range(d):
                            C[a, b] = (
                                map_masses[t] * (map_covs[t, a, b] + da[a] * da[b])
                                + share * (scatter[a, b] / count + db[a] * db[b])
                            ) / M
                    for a in range(d):
                        for b in range(d):
                            map_covs[t, a, b] = 0.5 * (C[a, b] + C[b, a])
                        map_means[t, a] = mean[a]
                    map_masses[t] = M
                    if count > most:
                        largest, most = t, count
                target[j] = largest
        p = q
