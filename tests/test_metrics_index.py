"""The voxel counts of a large model, in memory of the points' size (an index of the
ellipsoids' boxes, blocks of points), against the dense points x components
computation they replace, bit for bit."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import IHGaussianMixture, metrics
from sklearn_ihgmm._kernels.gaussian import log_gaussian_and_mahalanobis, precision_cholesky
from sklearn_ihgmm._kernels.grid import SIGMA2, point_cell_counts, union_cell_count
from sklearn_ihgmm._mixture import fitted_from_params


def dense_counts(X, model, grid_size):
    """voxel_counts as computed before: the points x components Mahalanobis matrix,
    then every cell centre against every component."""
    X, means, covs, prec = metrics._validate_points(X, model, grid_size)
    cell_ids, centres = metrics.point_cells(X, grid_size)
    _, maha = log_gaussian_and_mahalanobis(X, means, prec)
    covered = maha.min(axis=1) <= SIGMA2
    scratch = np.full((2, centres.shape[0]), -1, dtype=np.int64)
    n_cells, n_overlap, n_in = point_cell_counts(
        cell_ids, covered, centres, means, prec, scratch, 0
    )
    union, exact = union_cell_count(means, covs, grid_size)
    counts = metrics.VoxelCounts(n_overlap, n_cells - n_overlap, max(union - n_in, 0.0), exact)
    return counts, covered


def random_model(rng, k, flat=1e-3):
    """Rotated ellipsoids of 2-30 cm, a third of them flat (``flat`` of their size
    across), some of them huge."""
    R = Rotation.random(k, random_state=int(rng.integers(1 << 31))).as_matrix()
    sd = rng.uniform(0.02, 0.3, (k, 3))
    sd[: k // 3, 2] *= flat
    sd[-3:] *= 20.0
    covs = np.einsum("kij,kj,klj->kil", R, sd**2, R)
    means = rng.uniform(-3, 3, (k, 3))
    return fitted_from_params(IHGaussianMixture, np.full(k, 1.0 / k), means, covs)


def points_on_and_near(rng, model, n):
    """Points inside, outside and on the ellipsoids' surfaces (within rounding)."""
    means, covs = model.means_, model.covariances_
    k = rng.integers(0, means.shape[0], n)
    z = rng.normal(size=(n, 3))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    r = 3.0 * rng.choice([0.5, 1 - 1e-12, 1.0, 1 + 1e-12, 1.5], n)
    L = np.linalg.cholesky(covs)[k]
    return means[k] + r[:, None] * np.einsum("nij,nj->ni", L, z)


@pytest.mark.parametrize("k, flat", [(40, 1e-3), (300, 1e-3), (300, 1e-6)])
def test_counts_are_the_dense_computation(rng, k, flat):
    model = random_model(rng, k, flat)
    X = np.vstack([points_on_and_near(rng, model, 6000), rng.uniform(-4, 4, (3000, 3))])
    for grid_size in (0.1, 0.25):
        expected, covered = dense_counts(X, model, grid_size)
        assert metrics.voxel_counts(X, model, grid_size) == expected
        _, means, _, prec = metrics._validate_points(X, model, grid_size)
        np.testing.assert_array_equal(metrics.in_ellipsoids(X, means, prec), covered)
        assert 0 < covered.sum() < X.shape[0]


def test_blocks_of_points_give_the_same_answer(rng, monkeypatch):
    model = random_model(rng, 200)
    X = points_on_and_near(rng, model, 5000)
    _, means, _, prec = metrics._validate_points(X, model, 0.1)
    whole = metrics.in_ellipsoids(X, means, prec)
    monkeypatch.setattr(metrics, "_BLOCK", 777)
    np.testing.assert_array_equal(metrics.in_ellipsoids(X, means, prec), whole)


def test_the_boxes_hold_the_ellipsoids(rng):
    """Each ellipsoid's box, from its factor: its 3-sigma reach along each axis,
    widened by a millionth."""
    from sklearn_ihgmm._kernels.grid import ellipsoid_box_covariances

    model = random_model(rng, 50, 1e-3)
    means, covs = model.means_, model.covariances_
    prec = np.stack([precision_cholesky(c.copy(), 0.0) for c in covs])
    box = np.sqrt(np.diagonal(ellipsoid_box_covariances(means, prec), axis1=1, axis2=2))
    reach = np.sqrt(
        np.diagonal(np.linalg.inv(np.einsum("kij,klj->kil", prec, prec)), axis1=1, axis2=2)
    )
    assert np.all(box >= reach * (1 + 0.99e-6)) and np.all(box <= reach * (1 + 1.01e-6) + 1e-11)
