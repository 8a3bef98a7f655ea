"""GaussianMixtureMap(weights="surface") and fusion.surface_weights."""

import numpy as np
import pytest
from sklearn.utils._param_validation import InvalidParameterError

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._wire import from_bytes
from sklearn_ihgmm.depth import voxel_filter
from sklearn_ihgmm.fusion import GaussianMixtureMap, surface_weights


def rectangle(rng, origin, size, n=4000, noise=0.003):
    """Points uniform on an axis-aligned rectangle in the plane z = origin[2]."""
    xy = rng.uniform(0.0, 1.0, (n, 2)) * size
    return np.column_stack([xy, rng.normal(0.0, noise, n)]) + origin


def cells(X, g=0.1):
    return np.unique(np.floor(X / g), axis=0).shape[0]


def test_surface_weights_are_the_cell_shares_whatever_the_masses(rng):
    # two walls, one twice the other's area; the small one seen 20 times as often
    walls = [rectangle(rng, (0, 0, 0.05), (2.0, 1.0)), rectangle(rng, (0, 2, 1.05), (1.0, 1.0))]
    means = np.array([w.mean(axis=0) for w in walls])
    covs = np.array([np.cov(w.T) for w in walls])
    w = surface_weights([100.0, 2000.0], means, covs)
    # the reference: the share of 0.1 m cells the walls' own points occupy
    ref = np.array([cells(x) for x in walls], dtype=float)
    np.testing.assert_allclose(w, ref / ref.sum(), atol=0.05)
    assert w.sum() == pytest.approx(1.0)


def test_a_map_of_one_frame_weighs_its_components_as_the_fit_does(rng):
    # the fit on voxel-filtered points weighs each leaf by its cells
    X = voxel_filter(
        np.vstack(
            [
                rectangle(rng, (0, 0, 2.0), (1.5, 1.0), n=20000),
                rectangle(rng, (-1, 0, 3.0), (0.5, 1.0), n=20000),
            ]
        ),
        0.1,
    )
    frame = IHGaussianMixture().fit(X)
    gmap = GaussianMixtureMap(weights="surface").add(frame).add(frame)
    assert np.abs(gmap.weights_ - frame.weights_).sum() < 0.25
    assert np.all(gmap.weights_ > 0)


def test_surface_weights_change_nothing_but_the_weights(rng):
    frames = [
        IHGaussianMixture().fit(rectangle(rng, (0.05 * i, 0, 2.0), (1.5, 1.0), n=800))
        for i in range(3)
    ] + [IHGaussianMixture().fit(rectangle(rng, (0, 0, 3.0), (1.0, 1.0), n=800))]
    maps = [GaussianMixtureMap(weights=w) for w in ("mass", "surface")]
    for gmap in maps:
        for frame in frames:
            gmap.add(frame)
    mass, surface = maps
    np.testing.assert_array_equal(mass.masses_, surface.masses_)
    np.testing.assert_array_equal(mass.means_, surface.means_)
    np.testing.assert_array_equal(mass.covariances_, surface.covariances_)
    np.testing.assert_allclose(mass.weights_, mass.masses_ / mass.masses_.sum())
    assert not np.allclose(surface.weights_, mass.weights_)
    np.testing.assert_allclose(surface.model_.weights_, surface.weights_)
    np.testing.assert_allclose(from_bytes(surface.to_bytes("float64"))[0], surface.weights_)
    surface.set_params(weights="mass")  # the model follows the parameter
    np.testing.assert_allclose(surface.model_.weights_, mass.weights_)
    # a receiver of the deltas weighs the same
    receiver = GaussianMixtureMap(weights="surface").apply_delta(maps[0].delta(0))
    np.testing.assert_array_equal(receiver.weights_, surface.set_params(weights="surface").weights_)


def test_surface_weights_refuse_bad_input():
    with pytest.raises(InvalidParameterError, match="weights"):
        GaussianMixtureMap(weights="area").add_components([1.0], [[0, 0, 0]], [np.eye(3)])
    flat = GaussianMixtureMap(weights="surface").add_components([1.0], [[0.0, 0.0]], [np.eye(2)])
    with pytest.raises(ValueError, match="3-D map"):
        _ = flat.weights_
    with pytest.raises(ValueError, match="masses"):
        surface_weights([0.0], [[0, 0, 0]], [np.eye(3)])
    with pytest.raises(ValueError, match="3-D"):
        surface_weights([1.0], [[0, 0]], [np.eye(2)])
    with pytest.raises(ValueError, match="grid_size"):
        surface_weights([1.0], [[0, 0, 0]], [np.eye(3)], grid_size=0)


def test_surface_weights_of_huge_components_on_a_fine_grid_stay_bounded():
    # 200 walls of 1 m on a 1 mm grid: 16384 samples each would be 3.3 million
    rng = np.random.default_rng(0)
    means = rng.uniform(-5, 5, (200, 3))
    covs = np.tile(np.diag([0.1, 0.1, 1e-4]), (200, 1, 1))
    w = surface_weights(np.ones(200), means, covs, grid_size=0.001)
    assert w.shape == (200,) and np.all(w > 0) and w.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(w, 1 / 200, rtol=0.05)  # equal walls, apart: equal shares


def test_surface_weights_of_degenerate_components_are_finite():
    # a point-like component (a one-pixel cluster) beside a wall, and a huge one
    covs = np.array([np.eye(3) * 1e-300, np.diag([0.1, 0.1, 1e-4]), np.eye(3) * 1e12])
    w = surface_weights([4.0, 1000.0, 10.0], [[0, 0, 0], [0, 0, 0], [0, 0, 0]], covs)
    assert np.all(np.isfinite(w)) and np.all(w > 0) and w.sum() == pytest.approx(1.0)
    assert w[2] > w[1] > w[0]  # the huge one reaches the most cells, the point one cell
