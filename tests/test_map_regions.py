"""Region queries of a map (components_in_box, crop, components_near) against brute
force, and their refusals."""

import functools
import operator

import numpy as np
import pytest

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._mixture import fitted_from_params
from sklearn_ihgmm.maps import GaussianMixtureMap

from .test_map_index import boxes_of, brute_box, brute_near, random_gaussians


@pytest.fixture
def random_map(rng):
    means, covs = random_gaussians(rng, 800)
    masses = rng.uniform(1.0, 50.0, 800)
    gmap = GaussianMixtureMap(merge="nearest", merge_threshold=0.0)
    gmap.add_components(masses[:500], means[:500], covs[:500])
    gmap.add_components(masses[500:], means[500:], covs[500:])
    return gmap


def _boxes(rng, gmap):
    lo, hi = boxes_of(gmap.means_, gmap.covariances_)
    boxes = [
        (c - w, c + w) for c, w in zip(rng.uniform(-7, 7, (40, 3)), rng.uniform(0, 2, (40, 3)))
    ]
    boxes += [(hi[i], hi[i] + 1.0) for i in range(5)]  # touching a component's box
    boxes += [(lo[i] - 1.0, np.nextafter(lo[i], -np.inf)) for i in range(5)]  # just short
    boxes += [(np.full(3, 40.0), np.full(3, 41.0))]  # empty
    return boxes


def test_components_in_box_is_the_brute_force(rng, random_map):
    means, covs = random_map.means_, random_map.covariances_
    for lower, upper in _boxes(rng, random_map):
        got = random_map.components_in_box(lower, upper)
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, brute_box(means, covs, lower, upper))
    assert random_map.components_in_box(np.full(3, 40.0), np.full(3, 41.0)).shape == (0,)


def test_crop_is_the_components_in_the_box(rng, random_map):
    means, covs = random_map.means_, random_map.covariances_
    masses = random_map.masses_
    lower, upper = np.full(3, -2.0), np.full(3, 1.5)
    rows = brute_box(means, covs, lower, upper)
    part = random_map.crop(lower, upper)
    assert isinstance(part, IHGaussianMixture)
    np.testing.assert_array_equal(part.means_, means[rows])
    np.testing.assert_array_equal(part.covariances_, covs[rows])
    np.testing.assert_array_equal(part.masses_, masses[rows])
    np.testing.assert_allclose(part.weights_, masses[rows] / masses[rows].sum(), rtol=1e-15)
    # the precisions of one batched call: those of the map's model, bit for bit
    np.testing.assert_array_equal(
        part.precisions_cholesky_, random_map.model_.precisions_cholesky_[rows]
    )
    assert part.score_samples(means[rows[:3]]).shape == (3,)
    with pytest.raises(ValueError, match="no component"):
        random_map.crop(np.full(3, 40.0), np.full(3, 41.0))


def _slow_crop(gmap, rows, cls=IHGaussianMixture):
    """The crop as fitted_from_params builds it from the map's public rows, checked;
    its weights are the masses over their total summed in order (check_mixture divides
    them once more by their sum, one rounding away)."""
    masses = gmap.masses_[rows]
    weights = masses / functools.reduce(operator.add, masses.tolist(), 0.0)
    model = fitted_from_params(cls, weights, gmap.means_[rows], gmap.covariances_[rows])
    np.testing.assert_allclose(model.weights_, weights, rtol=1e-14)
    model.weights_, model.masses_ = weights, masses
    return model


_FITTED = (
    "weights_", "means_", "covariances_", "precisions_cholesky_", "precisions_",
    "n_components_", "n_features_in_", "converged_", "n_iter_", "masses_",
)  # fmt: skip


def assert_same_estimator(got, ref):
    assert type(got) is type(ref)
    assert sorted(vars(got)) == sorted(vars(ref))  # no attribute more or less
    for name in _FITTED:
        a, b = getattr(got, name), getattr(ref, name)
        assert type(a) is type(b), name
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.flags.c_contiguous, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert got.get_params() == ref.get_params()


@pytest.mark.parametrize("estimator", [None, IHGaussianMixture(reg_covar=1e-3)])
def test_crop_is_the_fitted_mixture_of_its_rows(rng, random_map, estimator):
    """crop builds its estimator without fitted_from_params' checks: the same
    estimator, attribute for attribute and bit for bit, and a valid fitted one."""
    from sklearn.base import clone
    from sklearn.utils.validation import check_is_fitted

    gmap = random_map.set_params(estimator=estimator)
    means, covs = gmap.means_, gmap.covariances_
    X = rng.uniform(-3, 3, (50, 3))
    for lower, upper in _boxes(rng, gmap)[:-1] + [(np.full(3, -9.0), np.full(3, 9.0))]:
        rows = brute_box(means, covs, lower, upper)
        if rows.shape[0] == 0:
            continue
        part = gmap.crop(lower, upper)
        ref = _slow_crop(gmap, rows)  # the class's defaults, as model_ (not estimator's)
        assert_same_estimator(part, ref)
        check_is_fitted(part)
        np.testing.assert_array_equal(part.score_samples(X), ref.score_samples(X))
        np.testing.assert_array_equal(part.predict(X), ref.predict(X))
        assert clone(part).get_params() == ref.get_params()
    np.testing.assert_array_equal(gmap.means_, means)  # the map's rows untouched


def test_crop_of_a_2d_map_is_the_fitted_mixture_of_its_rows(rng):
    means = rng.uniform(-3, 3, (50, 2))
    covs = np.tile(np.eye(2) * 0.01, (50, 1, 1))
    gmap = GaussianMixtureMap().add_components(rng.uniform(1, 5, 50), means, covs)
    lo, hi = means - 0.3, means + 0.3
    rows = np.flatnonzero(np.all((lo <= 1.0) & (hi >= 0.0), axis=1))
    assert_same_estimator(gmap.crop([0.0, 0.0], [1.0, 1.0]), _slow_crop(gmap, rows))


def test_a_crop_adds_to_another_map_with_its_masses(random_map):
    part = random_map.crop(np.full(3, -1.0), np.full(3, 1.0))
    other = GaussianMixtureMap().add(part)
    np.testing.assert_array_equal(other.masses_, part.masses_)


def test_components_near_is_the_brute_force(rng, random_map):
    means, covs = random_map.means_, random_map.covariances_
    points = np.vstack([rng.uniform(-7, 7, (30, 3)), np.full((1, 3), 60.0)])
    for radius in (0.0, 0.25, 1.5):
        indptr, indices = random_map.components_near(points, radius)
        assert indptr.shape == (points.shape[0] + 1,) and indptr[0] == 0
        for p, point in enumerate(points):
            np.testing.assert_array_equal(
                indices[indptr[p] : indptr[p + 1]], brute_near(means, covs, point, radius)
            )
    indptr, indices = random_map.components_near(points[0], 0.5)  # one point
    np.testing.assert_array_equal(indices, brute_near(means, covs, points[0], 0.5))
    assert indptr.tolist() == [0, indices.shape[0]]


def test_region_queries_of_a_2d_map(rng):
    means = rng.uniform(-3, 3, (50, 2))
    covs = np.tile(np.eye(2) * 0.01, (50, 1, 1))
    gmap = GaussianMixtureMap().add_components(np.ones(50), means, covs)
    lo, hi = means - 0.3, means + 0.3
    rows = np.flatnonzero(np.all((lo <= 1.0) & (hi >= 0.0), axis=1))
    np.testing.assert_array_equal(gmap.components_in_box([0.0, 0.0], [1.0, 1.0]), rows)
    indptr, indices = gmap.components_near([[0.5, 0.5]], 0.2)
    gap = np.maximum(np.maximum(lo - 0.5, 0.0), 0.5 - hi)
    np.testing.assert_array_equal(indices, np.flatnonzero((gap**2).sum(1) <= 0.04))


@pytest.mark.parametrize(
    "lower, upper, match",
    [
        ([1.0, 0.0, 0.0], [0.0, 1.0, 1.0], "lower must be at most upper"),
        ([0.0, np.nan, 0.0], [1.0, 1.0, 1.0], "lower must be finite"),
        ([0.0, 0.0, 0.0], [1.0, np.inf, 1.0], "upper must be finite"),
        ([0.0, 0.0], [1.0, 1.0, 1.0], r"lower must have shape \(3,\)"),
        ([0.0, 0.0, 0.0], [[1.0, 1.0, 1.0]], r"upper must have shape \(3,\)"),
        (["a", 0, 0], [1.0, 1.0, 1.0], "lower must be"),
    ],
)
def test_bad_boxes_are_refused_and_the_map_unchanged(random_map, lower, upper, match):
    before = (random_map.masses_.copy(), random_map.means_.copy(), random_map.version_)
    for query in (random_map.components_in_box, random_map.crop):
        with pytest.raises(ValueError, match=match):
            query(lower, upper)
    np.testing.assert_array_equal(random_map.masses_, before[0])
    np.testing.assert_array_equal(random_map.means_, before[1])
    assert random_map.version_ == before[2]


@pytest.mark.parametrize(
    "points, radius, match",
    [
        ([[0.0, 0.0, 0.0]], -0.1, "radius must be a finite number >= 0"),
        ([[0.0, 0.0, 0.0]], np.nan, "radius must be a finite number >= 0"),
        ([[0.0, 0.0, 0.0]], "1", "radius must be a finite number >= 0"),
        ([[0.0, 0.0]], 1.0, r"points must have shape \(n_points, 3\)"),
        ([[0.0, np.inf, 0.0]], 1.0, "points must be finite"),
    ],
)
def test_bad_near_queries_are_refused(random_map, points, radius, match):
    version = random_map.version_
    with pytest.raises(ValueError, match=match):
        random_map.components_near(points, radius)
    assert random_map.version_ == version


def test_queries_need_a_started_map():
    from sklearn.exceptions import NotFittedError

    with pytest.raises(NotFittedError):
        GaussianMixtureMap().components_in_box(np.zeros(3), np.ones(3))
