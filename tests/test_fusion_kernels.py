"""The numba kernels of GaussianMixtureMap.add against plain references."""

import numpy as np
import pytest

from sklearn_ihgmm._kernels.fusion import _r_one, _r_pair, candidate_pairs
from sklearn_ihgmm._kernels.gaussian import precision_cholesky
from sklearn_ihgmm._kernels.grid import (
    cell_ids_packed,
    ellipsoid_cell_count,
    point_cell_counts,
    union_cell_count,
)
from sklearn_ihgmm.fusion import gaussian_distance


def _components(rng, n, spread=2.0):
    means = rng.uniform(-spread, spread, (n, 3))
    A = rng.normal(size=(n, 3, 3)) * rng.uniform(0.01, 0.3, (n, 1, 3))
    covs = A @ np.swapaxes(A, 1, 2) + 1e-4 * np.eye(3)
    return means, 0.5 * (covs + np.swapaxes(covs, 1, 2))


@pytest.mark.parametrize("threshold", [1.0, 6.2])
def test_candidate_pairs_are_all_pairs_within_the_threshold(rng, threshold):
    mn, cn = _components(rng, 30, spread=1.0)
    mm, cm = _components(rng, 50, spread=1.0)
    new, old, dist = candidate_pairs(mn, cn, mm, cm, threshold)
    j, i = np.meshgrid(np.arange(30), np.arange(50), indexing="ij")
    ref = gaussian_distance(
        mn[j.ravel()], cn[j.ravel()], mm[i.ravel()], cm[i.ravel()], "bhattacharyya"
    )
    within = ref <= threshold
    assert 0 < within.sum() < ref.shape[0]
    assert set(zip(new.tolist(), old.tolist())) == set(
        zip(j.ravel()[within].tolist(), i.ravel()[within].tolist())
    )
    np.testing.assert_allclose(dist, ref.reshape(30, 50)[new, old], rtol=1e-10, atol=1e-12)
    # ordered by new component, then nearest first, then map index
    np.testing.assert_array_equal(np.lexsort((old, dist, new)), np.arange(new.shape[0]))


def _reference_r(X, covered, means, covs, g):
    """R terms through the sorting cell kernels the hierarchy uses."""
    precs = np.array([precision_cholesky(c.copy(), 0.0) for c in covs])
    ids, centres, ok = cell_ids_packed(X, g)
    assert ok
    scratch = np.full((2, centres.shape[0]), -1, dtype=np.int64)
    n_cells, n_overlap, n_in = point_cell_counts(ids, covered, centres, means, precs, scratch, 0)
    union, _ = union_cell_count(means, covs, g)
    model_only = max(union - n_in, 0.0)
    return 2.0 * n_overlap / (2.0 * n_overlap + model_only + (n_cells - n_overlap)), precs


def test_hashed_cell_counts_equal_the_sorted_ones(rng):
    for _ in range(20):
        means, covs = _components(rng, 3, spread=0.3)
        X = np.vstack([rng.multivariate_normal(m, c, 60) for m, c in zip(means, covs)])
        covered = rng.uniform(size=X.shape[0]) < 0.7
        ref2, precs2 = _reference_r(X, covered, means[:2], covs[:2], 0.1)
        ref1, precs1 = _reference_r(X, ~covered, means[2:], covs[2:], 0.1)
        assert _r_one(X, covered, means[:2], covs[:2], precs2, 0.1) == ref2
        (ca, ea), (cb, eb) = (ellipsoid_cell_count(means[i], covs[i], 0.1) for i in (0, 1))
        assert _r_pair(
            X,
            covered,
            ~covered,
            means[:2],
            covs[:2],
            precs2,
            means[2:],
            covs[2:],
            precs1,
            0.1,
            ca,
            ea,
            cb,
            eb,
        ) == (ref2, ref1)
