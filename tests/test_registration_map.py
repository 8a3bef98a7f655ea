"""register(source, map, init): against the map's components near the source."""

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._params import fitted_from_params
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.depth import DepthMapTransformer
from sklearn_ihgmm.fusion import GaussianMixtureMap
from sklearn_ihgmm.registration import register


class IndexedMap:
    """A map's stand-in: arrays, a brute-force ``components_in_box`` and ``crop``."""

    def __init__(self, masses, means, covariances):
        self.masses_, self.means_, self.covariances_ = masses, means, covariances
        self.weights_ = masses / masses.sum()
        self.crops = []

    def components_in_box(self, lower, upper):
        sd = np.sqrt(np.diagonal(self.covariances_, axis1=1, axis2=2))
        lo, hi = self.means_ - 3.0 * sd, self.means_ + 3.0 * sd
        return np.flatnonzero(np.all((hi >= lower) & (lo <= upper), axis=1)).astype(np.int64)

    def crop(self, lower, upper):
        self.crops.append((np.array(lower), np.array(upper)))
        i = self.components_in_box(lower, upper)
        m = self.masses_[i]
        model = fitted_from_params(
            IHGaussianMixture, m / m.sum(), self.means_[i], self.covariances_[i]
        )
        model.masses_ = m
        return model


def _box(source, pose, margin):
    """The source's 3-sigma boxes moved by ``pose``, grown by ``margin`` (numpy)."""
    R, t = pose[:3, :3], pose[:3, 3]
    moved = source.means_ @ R.T + t
    sd = np.sqrt(np.diagonal(R @ source.covariances_ @ R.T, axis1=1, axis2=2))
    lower, upper = (moved - 3 * sd).min(axis=0), (moved + 3 * sd).max(axis=0)
    return lower - margin, upper + margin, float(np.max(upper - lower))


@pytest.fixture(scope="module")
def scene():
    """Frame models of a room (camera frame) with their poses, and a map of the room
    with 24 copies of it 15 m apart (a floor of identical rooms)."""
    data = make_depth_sequence(6, width=160, height=120, seed=0, noise=None)
    transformer = DepthMapTransformer(
        fx=data.fx, fy=data.fy, cx=data.cx, cy=data.cy, depth_scale=data.depth_scale
    )
    models = [IHGaussianMixture().fit(transformer.fit_transform(d)) for d in data.depth]
    world = [m.apply_pose(p) for m, p in zip(models[::2], data.poses[::2])]
    means = np.vstack([m.means_ for m in world])
    covs = np.concatenate([m.covariances_ for m in world])
    masses = np.concatenate([m.weights_ * m.leaf_sizes_.sum() for m in world])
    room = IndexedMap(masses, means, covs)
    shifts = [np.array([15.0 * i, 15.0 * j, 0.0]) for i in range(5) for j in range(5)]
    floor = IndexedMap(
        np.tile(masses, 25), np.vstack([means + s for s in shifts]), np.tile(covs, (25, 1, 1))
    )
    return models, data.poses, room, floor


def _guess(pose, seed):
    rng = np.random.default_rng(seed)
    init = pose.copy()
    turn = Rotation.from_rotvec(rng.normal(size=3) * 0.02).as_matrix()
    init[:3, :3] = turn @ pose[:3, :3]
    init[:3, 3] += rng.normal(size=3) * 0.03
    return init


@pytest.mark.parametrize("frame", [1, 3])
def test_map_registers_as_its_crop(scene, frame):
    models, poses, _, floor = scene
    source, init = models[frame], _guess(poses[frame], frame)
    for margin in (0.3, None):
        result = register(source, floor, init, margin=margin)
        lower, upper, size = _box(source, init, 0.3 if margin is not None else 0.0)
        if margin is None:
            lower, upper = lower - (0.5 + 0.1 * size), upper + (0.5 + 0.1 * size)
        np.testing.assert_allclose(floor.crops[-1][0], lower, rtol=0, atol=1e-12)
        np.testing.assert_allclose(floor.crops[-1][1], upper, rtol=0, atol=1e-12)
        against_crop = register(source, floor.crop(lower, upper), init)
        np.testing.assert_array_equal(result.pose, against_crop.pose)
        assert result.fitness == against_crop.fitness
        assert result.converged
        # the frame was seen from its pose: it lands there (to the fit's accuracy)
        assert np.linalg.norm(result.pose[:3, 3] - poses[frame][:3, 3]) < 0.03
    # the crop is the room the frame is in: a 25th of the floor at most
    assert len(floor.components_in_box(*floor.crops[-1])) <= floor.means_.shape[0] / 20


def test_global_search_refuses_a_floor_and_searches_a_room(scene):
    models, poses, room, floor = scene
    with pytest.raises(ValueError, match=r"global_search=True on a map .* Crop the map"):
        register(models[1], floor, global_search=True)
    # a room-sized map: searched whole, as its arrays would be
    plain = fitted_from_params(IHGaussianMixture, room.weights_, room.means_, room.covariances_)
    plain.masses_ = room.masses_
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = register(models[1], room, global_search=True, n_rotations=16)
        b = register(models[1], plain, global_search=True, n_rotations=16)
    np.testing.assert_array_equal(a.pose, b.pose)


def test_bad_margin_and_nothing_near(scene):
    models, poses, room, floor = scene
    for bad in (-0.1, np.nan, "1", True):
        with pytest.raises(ValueError, match="margin must be a finite number >= 0"):
            register(models[1], floor, poses[1], margin=bad)
    with pytest.raises(ValueError, match="margin applies to a target with a spatial index"):
        register(models[1], models[2], margin=0.5)
    far_away = poses[1].copy()
    far_away[:3, 3] += [7.5, 7.5, 0.0]  # between the rooms
    with pytest.raises(ValueError, match="the map has no component within margin=0.1 m"):
        register(models[1], floor, far_away, margin=0.1)


@pytest.mark.skipif(
    not hasattr(GaussianMixtureMap, "components_in_box"), reason="the map has no index yet"
)
def test_real_map_registers_as_its_crop(scene):
    models, poses, _, _ = scene
    gmap = GaussianMixtureMap()
    for model, pose in zip(models[::2], poses[::2]):
        gmap.add(model, pose)
    init = _guess(poses[3], 3)
    lower, upper, _ = _box(models[3], init, 0.4)
    np.testing.assert_array_equal(
        register(models[3], gmap, init, margin=0.4).pose,
        register(models[3], gmap.crop(lower, upper), init).pose,
    )
