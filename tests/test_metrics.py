"""R and coverage against a brute-force count over every cell of a box."""

import numpy as np
import pytest
from sklearn.mixture import GaussianMixture

from sklearn_ihgmm._kernels.grid import union_cell_count
from sklearn_ihgmm.metrics import coverage_rate, reconstruction_accuracy, voxel_counts


def inside_any(P, means, covs):
    inside = np.zeros(len(P), dtype=bool)
    for m, c in zip(means, covs):
        d = P - m
        inside |= np.einsum("ij,jk,ik->i", d, np.linalg.inv(c), d) <= 9.0
    return inside


def brute_force_counts(X, means, covs, g):
    """Enumerate every cell of a box holding all points and all ellipsoids."""
    ext = 3.0 * np.sqrt(np.stack([np.diag(c) for c in covs]))
    lo = np.floor(np.minimum(X.min(0), (means - ext).min(0)) / g).astype(int) - 1
    hi = np.floor(np.maximum(X.max(0), (means + ext).max(0)) / g).astype(int) + 1
    grids = np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo, hi)], indexing="ij")
    cells = np.stack([gr.ravel() for gr in grids], axis=1)
    centre_in = inside_any((cells + 0.5) * g, means, covs)
    point_cells = {tuple(c) for c in np.floor(X / g).astype(int)}
    covered_cells = {tuple(c) for c in np.floor(X[inside_any(X, means, covs)] / g).astype(int)}
    is_point = np.array([tuple(c) in point_cells for c in cells])
    overlap = len(covered_cells)
    point_only = len(point_cells) - overlap
    model_only = int(np.sum(centre_in & ~is_point))
    return overlap, point_only, model_only, int(centre_in.sum())


def fitted_mixture(X, k, seed=0):
    return GaussianMixture(k, covariance_type="full", random_state=seed).fit(X)


CASES = {
    "blob": lambda r: r.normal(0.0, 0.15, (300, 3)),
    "two_blobs": lambda r: np.vstack(
        [r.normal(0.0, 0.1, (200, 3)), r.normal([0.3, 0.1, 0.0], 0.08, (150, 3))]
    ),
    "tilted_wall": lambda r: (
        lambda uv: uv @ np.array([[0.8, 0.1, 0.59], [-0.2, 0.9, 0.1]]) + r.normal(0, 0.01, (400, 3))
    )(r.uniform(-0.5, 0.5, (400, 2))),
    "far_from_origin": lambda r: r.normal(0.0, 0.2, (300, 3)) + [1e4, -2e3, 37.0],
}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("k", [1, 2, 3])
def test_voxel_counts_equal_brute_force(rng, case, k):
    X = CASES[case](rng)
    gm = fitted_mixture(X, k)
    expected = brute_force_counts(X, gm.means_, gm.covariances_, 0.1)
    got = voxel_counts(X, gm, grid_size=0.1)
    assert got.exact
    assert (got.overlap, got.point_only, got.model_only) == expected[:3]
    union, exact = union_cell_count(gm.means_, gm.covariances_, 0.1)
    assert exact and union == expected[3]
    a, p, m = expected[:3]
    assert reconstruction_accuracy(X, gm) == pytest.approx(2 * a / (2 * a + m + p))
    assert coverage_rate(X, gm) == pytest.approx(a / (a + p))


def test_other_grid_sizes(rng):
    X = CASES["two_blobs"](rng)
    gm = fitted_mixture(X, 2)
    for g in (0.03, 0.25):
        expected = brute_force_counts(X, gm.means_, gm.covariances_, g)
        got = voxel_counts(X, gm, grid_size=g)
        assert (got.overlap, got.point_only, got.model_only) == expected[:3]


def test_perfect_and_poor_models(rng):
    X = CASES["blob"](rng)
    gm = fitted_mixture(X, 1)
    assert coverage_rate(X, gm) > 0.9
    far = fitted_mixture(X + 100.0, 1)  # ellipsoid nowhere near the points
    assert coverage_rate(X, far) == 0.0
    assert reconstruction_accuracy(X, far) == 0.0


def test_huge_ellipsoid_is_estimated_not_enumerated():
    gm = GaussianMixture(1)
    gm.means_ = np.zeros((1, 3))
    gm.covariances_ = np.eye(3)[None] * 1e6  # sigma 1 km on a 0.1 m grid
    X = np.zeros((1, 3))
    c = voxel_counts(X, gm, grid_size=0.1)
    assert not c.exact
    expected = 4 / 3 * np.pi * 27 * 1e9 / 1e-3
    assert c.model_only == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((5, 2)), r"\(n_points, 3\)"),
        (np.full((5, 3), np.nan), "NaN"),
    ],
)
def test_bad_points(bad, match, rng):
    gm = fitted_mixture(rng.normal(size=(50, 3)), 1)
    with pytest.raises(ValueError, match=match):
        reconstruction_accuracy(bad, gm)


def test_bad_model_and_grid(rng):
    X = rng.normal(size=(50, 3))
    with pytest.raises(TypeError, match="fitted mixture"):
        coverage_rate(X, GaussianMixture(1))
    with pytest.raises(ValueError, match="grid_size must be a positive"):
        coverage_rate(X, fitted_mixture(X, 1), grid_size=0.0)
    diag = GaussianMixture(1, covariance_type="diag").fit(X)
    with pytest.raises(ValueError, match="covariance_type='full'"):
        coverage_rate(X, diag)
