"""The written-out 3-D twins of general kernel loops, against those loops.

Each twin claims the same operations in the same order as its general loop, so the
same bits; these tests compare them bit for bit on random and degenerate inputs.
Where the general loop sits behind a ``d == 3`` branch of the same kernel, the test
compiles that kernel's own source with the branch switched off (``general_loop``), so
the reference is the shipped loop, not a copy of it.

Two twins are not bit-identical, by design, and are tested against a stated bound:
``principal_axis_3d`` (a closed form, against LAPACK's ``eigh``) and ``_em_3d_two``
(reordered vectorised sums and moments about the old means, against ``e_step`` +
``m_step``).
"""

import inspect
import textwrap

import numpy as np
import pytest
from numba import njit

from sklearn_ihgmm._kernels.em import _em_3d_two, e_step, m_step
from sklearn_ihgmm._kernels.gaussian import (
    _labelled_moments_3d,
    labelled_moments,
    log_gaussian_and_mahalanobis,
    precision_cholesky,
    precision_cholesky_3d,
    precision_cholesky_at,
)
from sklearn_ihgmm._kernels.grid import SIGMA2, point_cell_counts
from sklearn_ihgmm._kernels.kmeans import _assign, _assign_3d, principal_axis_3d

EPS = np.finfo(np.float64).eps


def general_loop(kernel, branch):
    """``kernel`` compiled from its own source with the 3-D ``branch`` switched off."""
    source = textwrap.dedent(inspect.getsource(kernel.py_func))
    source = source[source.index("def ") :]  # without the decorator
    assert source.count(branch) == 1, f"{kernel.__name__} no longer has {branch!r}"
    namespace = dict(kernel.py_func.__globals__)
    exec(compile(source.replace(branch, "if False:"), kernel.__name__, "exec"), namespace)
    options = {k: v for k, v in kernel.targetoptions.items() if k not in ("cache", "nopython")}
    return njit(**options)(namespace[kernel.__name__])


def assert_same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()  # NaNs and signed zeros included


def random_spd(rng, scale):
    A = rng.normal(size=(3, 3))
    return scale * (A @ A.T + 1e-3 * np.eye(3))


def point_sets(rng, n_cases=120):
    """Random clouds at several scales and offsets, and the degenerate ones."""
    for t in range(n_cases):
        n = int(rng.integers(1, 80))
        X = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-4, 2)
        X += rng.choice([0.0, 1.0, 1e3, 1e6]) * rng.normal(size=3)
        kind = t % 6
        if kind == 1:
            X[:] = X[0]  # one point, repeated
        elif kind == 2:
            X[:, 2] = X[0, 2]  # flat
        elif kind == 3:
            X[:, 1:] = X[:, :1] * [2.0, -3.0]  # collinear
        elif kind == 4:
            X = np.round(X, 1)  # many exact ties
        yield X


def covariances(rng, n_cases=400):
    for t in range(n_cases):
        scale = 10.0 ** rng.uniform(-8, 8)
        kind = t % 5
        if kind == 0:
            yield random_spd(rng, scale)
        elif kind == 1:
            a = rng.normal(size=3)
            yield scale * np.outer(a, a)  # rank one: the twin must refuse it
        elif kind == 2:
            yield np.zeros((3, 3))
        elif kind == 3:
            yield scale * np.diag(rng.uniform(0.0, 1.0, 3)) + 1e-12 * scale
        else:
            c = random_spd(rng, scale)
            c[2, 2] = np.nan
            yield c


def test_assign_3d_is_assign(rng):
    for X in point_sets(rng):
        n = X.shape[0]
        centres = X[rng.integers(0, n, 2)] + rng.normal(size=(2, 3)) * 1e-3
        if rng.random() < 0.2:
            centres[1] = centres[0]  # equidistant: every tie to centre 0
        for first in (True, False):
            labels = rng.integers(0, 2, n).astype(np.int64)
            labels_3d, sums, sums_3d = labels.copy(), np.empty((2, 3)), np.empty((2, 3))
            assert _assign_3d(X, centres, labels_3d, sums_3d, first) == _assign(
                X, centres, labels, sums, first
            )
            assert_same_bits(labels_3d, labels)
            assert_same_bits(sums_3d, sums)


def test_labelled_moments_3d_is_the_general_loop(rng):
    general = general_loop(labelled_moments, "if general is None or (d == 3 and n_labels <= 2):")
    for X in point_sets(rng):
        n = X.shape[0]
        for n_labels in (1, 2):
            labels = rng.integers(0, n_labels, n).astype(np.int64)
            if n_labels == 2 and rng.random() < 0.2:
                labels[:] = 0  # an empty group
            for reg_covar in (1e-6, 0.0):
                twin = _labelled_moments_3d(X, labels, n_labels, reg_covar)
                ref = general(X, labels, n_labels, reg_covar, True)  # the general code
                for a, b in zip(twin, ref):
                    assert_same_bits(a, b)


def test_precision_cholesky_3d_is_the_general_loop(rng):
    general = general_loop(
        precision_cholesky_at, "if d == 3 and precision_cholesky_3d(covs, k, precs):"
    )
    accepted = 0
    for cov in covariances(rng):
        covs = cov[None].copy()
        twin = np.zeros((1, 3, 3))
        ok = precision_cholesky_3d(covs, 0, twin)
        ref_covs, ref = covs.copy(), np.zeros((1, 3, 3))
        general(ref_covs, 0, 1e-6, np.zeros((3, 3)), ref)
        if ok:  # the general loop took no diagonal raise and gives the same bits
            accepted += 1
            assert_same_bits(ref_covs, covs)
            assert_same_bits(twin, ref)
        else:  # refused exactly where the general loop must raise the diagonal
            assert not np.array_equal(ref_covs, covs, equal_nan=True)
            # and the dispatcher then gives the general loop's result
            covs2, out = covs.copy(), np.zeros((1, 3, 3))
            precision_cholesky_at(covs2, 0, 1e-6, np.zeros((3, 3)), out)
            assert_same_bits(covs2, ref_covs)
            assert_same_bits(out, ref)
    assert 100 < accepted < 400  # both outcomes were exercised


def test_log_gaussian_3d_branch_is_the_general_loop(rng):
    general = general_loop(log_gaussian_and_mahalanobis, "if d == 3:")
    for X in point_sets(rng):
        K = int(rng.integers(1, 4))
        means = X[rng.integers(0, X.shape[0], K)] + rng.normal(size=(K, 3))
        scale = max(X.std(), 1e-3) ** 2
        prec = np.stack([precision_cholesky(random_spd(rng, scale), 1e-6) for _ in range(K)])
        if rng.random() < 0.2:
            prec[0, 0, 1] = prec[0, 1, 2] = 0.0  # diagonal-ish factors, exact zeros
        twin = log_gaussian_and_mahalanobis(X, means, prec)
        ref = general(X, means, prec)
        assert_same_bits(twin[0], ref[0])
        assert_same_bits(twin[1], ref[1])


def test_point_cell_counts_mahalanobis_is_the_general_loop(rng):
    # Centres placed within a few ulps of the 3-sigma surface, on both sides: any
    # difference in rounding from the general loop would flip some decisions.
    general = general_loop(log_gaussian_and_mahalanobis, "if d == 3:")
    scratch = np.full((2, 1), -1, dtype=np.int64)
    stamp = 0
    inside = 0
    for _ in range(60):
        mean = rng.normal(size=(1, 3)) * 10.0 ** rng.uniform(-1, 3)
        prec = precision_cholesky(random_spd(rng, 10.0 ** rng.uniform(-4, 1)), 0.0)[None]
        direction = rng.normal(size=3)
        q = general(mean + direction, mean, prec)[1][0, 0]
        centre = mean + direction * np.sqrt(SIGMA2 / q)
        for _ in range(8):
            centre = np.nextafter(centre, centre + rng.choice([-1.0, 1.0], 3))
            stamp += 1
            _, _, n_in = point_cell_counts(
                np.zeros(1, dtype=np.int64), np.zeros(1, bool), centre, mean, prec, scratch, stamp
            )
            expected = general(centre, mean, prec)[1][0, 0] <= SIGMA2
            assert n_in == expected
            inside += n_in
    assert 50 < inside < 430  # both sides of the surface were exercised


# principal_axis_3d: a closed form, compared with LAPACK. Its errors grow as the top
# eigenvalue nears the second (gap g = l1 - l2, scale s = max |l|): the eigenvalue
# from the trigonometric cubic solution loses accuracy like sqrt(s / g), the vector
# (cross products of rows of c - lambda I) like (s / g)**1.5. Near-repeated top
# eigenvalues are handed to LAPACK (zero vector returned). Measured worst constants
# over 60 000 random matrices: 25 (vector), 45 (value).
PRINCIPAL_AXIS_C = 100.0


def test_principal_axis_3d_within_its_bound_of_eigh(rng):
    handed_over = 0
    for t in range(3000):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        lam = np.sort(rng.uniform(-1.0 if t % 5 == 4 else 0.0, 1.0, 3))
        if t % 5 == 1:
            lam[1] = lam[2] * (1 - 10.0 ** rng.uniform(-8, -1))  # nearly repeated top
        elif t % 5 == 2:
            lam[:2] = 0.0  # rank one
        elif t % 5 == 3:
            lam[:2] = lam[2] * 1e-12
        scale = 10.0 ** rng.uniform(-6, 6)
        c = (Q * (lam * scale)) @ Q.T
        c = (c + c.T) / 2
        if t % 7 == 0:
            c += scale * 1e3 * np.eye(3)  # a spread small against the entries
        axis, top = principal_axis_3d(c)
        vals, vecs = np.linalg.eigh(c)
        if not np.any(axis):
            handed_over += 1
            continue
        s = np.abs(vals).max()
        g = vals[2] - vals[1]
        assert np.linalg.norm(axis) == pytest.approx(1.0, abs=4 * EPS)
        sin_angle = np.linalg.norm(np.cross(axis, vecs[:, 2]))
        assert sin_angle <= PRINCIPAL_AXIS_C * EPS * (s / g) ** 1.5
        assert abs(top - vals[2]) <= PRINCIPAL_AXIS_C * EPS * s * np.sqrt(s / g)
    assert handed_over < 600  # mostly the nearly repeated ones (1 in 5)


def test_principal_axis_3d_degenerate_inputs():
    axis, top = principal_axis_3d(np.zeros((3, 3)))
    assert not np.any(axis) and top == 0.0  # no spread: LAPACK decides
    axis, top = principal_axis_3d(2.5 * np.eye(3))
    assert not np.any(axis) and top == 2.5  # isotropic: no principal axis
    axis, top = principal_axis_3d(np.diag([0.0, 0.0, 4.0]))
    assert_same_bits(np.abs(axis), np.array([0.0, 0.0, 1.0]))
    assert top == pytest.approx(4.0, rel=4 * EPS)


# _em_3d_two against e_step + m_step, one iteration from the same parameters. With
# L = 1 + max |log(w_k N_k(x_i))| (the responsibilities' absolute error is ~eps L),
# S2 = max ||x_i - m_k||^2, M = max |m| + sqrt(S2) and n_k the total responsibility:
#   |d lower|, |d w_k| <= C eps L
#   |d m_k|            <= C eps L M / min(n_k, 1)
#   |d cov_k|          <= C (eps L (S2 + reg) / min(n_k, 1) + (10 eps M / n_k)**2)
# The last term: both add 10 eps to n_k (as scikit-learn), which pulls a nearly empty
# component's mean towards the origin in m_step but towards its old mean here.
# Excluded: components whose every responsibility is below exp(-708), where
# exp_neg_abs floors and np.exp underflows to 0 (m_step then puts the mean at 0).
# Measured worst constants over 3000 cases: 27 (lower), 10 (w), 15 (m), 15 (cov).
EM_C = 64.0


def test_em_3d_two_within_its_bound_of_e_step_plus_m_step(rng):
    checked = 0
    for t, X in enumerate(point_sets(rng, 300)):
        n = X.shape[0]
        if n < 2:
            continue
        s = max(X.std(), 1e-3)
        weights = np.array([0.5, 0.5]) if t % 7 else np.array([1 - 1e-9, 1e-9])
        means = X[rng.integers(0, n, 2)] + rng.normal(size=(2, 3)) * s
        prec = np.stack([precision_cholesky(random_spd(rng, s * s), 0.0) for _ in range(2)])
        reg = 1e-6 if t % 2 else 1e-3
        log_resp = np.empty((n, 2))
        lower = e_step(X, weights, means, prec, log_resp)
        resp = np.exp(log_resp)
        if resp.max(0).min() < 1e-300:
            continue
        w_ref, m_ref, c_ref, _ = m_step(X, log_resp, reg)
        w, m, p, c = weights.copy(), means.copy(), prec.copy(), np.empty((2, 3, 3))
        x, y, z = (np.ascontiguousarray(X[:, j]) for j in range(3))
        lower_3d, n_iter, _ = _em_3d_two(
            x,
            y,
            z,
            w,
            m,
            c,
            p,
            reg,
            np.empty((3, n)),
            np.empty(n, dtype=np.int64),
            np.empty(10),
            np.empty((3, 3)),
            1,
            0.0,
        )
        assert n_iter == 1
        log_dens, _ = log_gaussian_and_mahalanobis(X, means, prec)
        L = 1.0 + np.abs(log_dens + np.log(weights)).max()
        S2 = ((X[:, None, :] - means[None]) ** 2).sum(-1).max()
        M = np.abs(means).max() + np.sqrt(S2)
        nk = resp.sum(0) + 10 * EPS
        assert abs(lower_3d - lower) <= EM_C * EPS * L
        assert np.all(np.abs(w - w_ref) <= EM_C * EPS * L)
        assert np.all(np.abs(m - m_ref).max(1) <= EM_C * EPS * L * M / np.minimum(nk, 1))
        cov_bound = EM_C * (EPS * L * (S2 + reg) / np.minimum(nk, 1) + (10 * EPS * M / nk) ** 2)
        assert np.all(np.abs(c - c_ref).max((1, 2)) <= cov_bound)
        checked += 1
    assert checked > 200
