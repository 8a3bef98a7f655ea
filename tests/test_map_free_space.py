"""Free space inside GaussianMixtureMap: kinds, fusion of free with free only, queries."""

import copy
import pickle

import numpy as np
import pytest

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.depth import DepthMapTransformer
from sklearn_ihgmm.maps import GaussianMixtureMap
from sklearn_ihgmm.maps.free_space import free_space_gaussians
from sklearn_ihgmm.maps.occupancy import GaussianOccupancy

CAM = Intrinsics(fx=120.0, fy=120.0, cx=79.5, cy=59.5, depth_scale=1000.0)
WALL = np.full((120, 160), 2000, dtype=np.uint16)  # a wall 2 m away
FREE = {"margin": 0.05}


def _pose(dx):
    pose = np.eye(4)
    pose[0, 3] = dx
    return pose


def _wall_map(**params):
    gmap = GaussianMixtureMap(intrinsics=CAM, **params)
    for dx in (0.0, 0.05):  # two frames, the camera 5 cm to the right in the second
        gmap.add(WALL, pose=_pose(dx), free_space=FREE)
    return gmap


@pytest.fixture(scope="module")
def wall_map():
    return _wall_map()


def _wall_points():
    grid = np.linspace(-0.5, 0.5, 5)
    xy = np.array([[x, y] for x in grid for y in grid])
    front = np.c_[xy / 2.0, np.full(len(xy), 1.0)]
    on = np.c_[xy, np.full(len(xy), 2.0)]
    behind = np.c_[xy * 2, np.full(len(xy), 4.5)]
    return front, on, behind


def test_the_surfaces_are_those_of_a_map_without_free_space(wall_map):
    plain = GaussianMixtureMap(intrinsics=CAM)
    for dx in (0.0, 0.05):
        plain.add(WALL, pose=_pose(dx))
    assert wall_map.n_free_components_ > 0
    assert wall_map.n_components_ == plain.n_components_
    np.testing.assert_array_equal(wall_map.masses_, plain.masses_)
    np.testing.assert_array_equal(wall_map.means_, plain.means_)
    np.testing.assert_array_equal(wall_map.covariances_, plain.covariances_)
    np.testing.assert_array_equal(wall_map.weights_, plain.weights_)
    # the map's record holds both kinds; a mixture reader of it reads the surfaces
    surfaces = IHGaussianMixture.from_bytes(wall_map.to_bytes())
    np.testing.assert_array_equal(
        surfaces.means_, IHGaussianMixture.from_bytes(plain.to_bytes()).means_
    )
    np.testing.assert_array_equal(wall_map.model_.means_, plain.means_)
    assert plain.n_free_components_ == 0 and plain.free_masses_.shape == (0,)


def test_free_space_fuses_with_free_space_only(wall_map):
    # the reference: the frames' free space fused in a map of its own
    free_only = GaussianMixtureMap()
    for dx in (0.0, 0.05):
        free_only.add_components(*free_space_gaussians(WALL, CAM, pose=_pose(dx), **FREE))
    np.testing.assert_array_equal(wall_map.free_masses_, free_only.masses_)
    np.testing.assert_array_equal(wall_map.free_means_, free_only.means_)
    np.testing.assert_array_equal(wall_map.free_covariances_, free_only.covariances_)
    assert free_only.n_merged_ > 0  # free space merged across the two frames
    # the map grows with the explored volume: the same frame again adds no component
    again = copy.deepcopy(wall_map).add(WALL, pose=_pose(0.05), free_space=FREE)
    n_all = wall_map.n_components_ + wall_map.n_free_components_
    assert again.n_components_ + again.n_free_components_ == n_all


def test_a_frame_over_the_link_with_its_free_space(wall_map):
    gmap = GaussianMixtureMap()
    for dx in (0.0, 0.05):
        points = DepthMapTransformer.from_intrinsics(CAM, voxel_size=0.1).fit_transform(WALL)
        model = IHGaussianMixture().fit(points)
        free = free_space_gaussians(WALL, CAM, **FREE)  # in the camera frame, as sent
        gmap.add(model, pose=_pose(dx), free_space=free)
    assert gmap.n_free_components_ == wall_map.n_free_components_
    np.testing.assert_allclose(gmap.free_means_, wall_map.free_means_, atol=1e-9)
    np.testing.assert_allclose(gmap.free_masses_, wall_map.free_masses_, rtol=1e-9)
    assert gmap.n_components_ >= 1  # (the voxels of posed points differ: not compared)
    # a fitted mixture with masses_ (here a map of the free space) does the same
    holder = GaussianMixtureMap().add_components(*free)
    one = GaussianMixtureMap().add(model, free_space=holder)
    np.testing.assert_array_equal(one.free_masses_, holder.masses_)


def test_occupancy_through_the_map_free_in_front_occupied_on_it_unknown_behind(wall_map):
    front, on, behind = _wall_points()
    assert np.all(wall_map.classify(front) == 0)
    assert np.all(wall_map.classify(on) == 1)
    assert np.all(wall_map.occupancy(behind) == 0.5)
    # the same as GaussianOccupancy of the map's components (no free component lost)
    occ = GaussianOccupancy(
        np.r_[wall_map.masses_, wall_map.free_masses_],
        np.r_[wall_map.means_, wall_map.free_means_],
        np.r_[wall_map.covariances_, wall_map.free_covariances_],
        np.r_[np.zeros(wall_map.n_components_, bool), np.ones(wall_map.n_free_components_, bool)],
    )
    X = np.vstack([front, on, behind])
    np.testing.assert_allclose(wall_map.occupancy(X), occ.occupancy(X), rtol=1e-12, atol=1e-15)
    hit = wall_map.raycast([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]], 5.0)
    assert 1.8 < hit[0] < 2.05
    assert wall_map.segment_is_free([[0, 0, 0.5]], [[0, 0, 1.5]]).tolist() == [True]
    assert wall_map.segment_is_free([[0, 0, 0.5]], [[0, 0, 3.0]]).tolist() == [False]


def test_the_occupancy_is_rebuilt_after_an_add_only():
    gmap = GaussianMixtureMap(intrinsics=CAM).add(WALL, free_space=FREE)
    first = gmap.occupancy_model()
    assert gmap.occupancy_model() is first
    gmap.add(WALL, pose=_pose(0.05), free_space=FREE)
    assert gmap.occupancy_model() is not first


@pytest.mark.parametrize("clone", [lambda m: pickle.loads(pickle.dumps(m)), copy.deepcopy])
def test_pickled_and_copied_maps_keep_their_free_space(wall_map, clone):
    wall_map.occupancy_model()  # a cached one is not pickled, but rebuilt
    other = clone(wall_map)
    assert other.n_free_components_ == wall_map.n_free_components_
    np.testing.assert_array_equal(other.free_means_, wall_map.free_means_)
    X = np.vstack(_wall_points())
    np.testing.assert_array_equal(other.occupancy(X), wall_map.occupancy(X))
    other.add(WALL, pose=_pose(0.1), free_space=FREE)  # and keeps fusing
    assert other.n_free_components_ >= wall_map.n_free_components_


def test_a_map_pickled_before_free_space_reads_as_all_occupied():
    gmap = GaussianMixtureMap(intrinsics=CAM).add(WALL)
    state = gmap.__getstate__()
    del state["_kinds"], state["_n_free"]  # as maps without kinds were pickled
    old = GaussianMixtureMap.__new__(GaussianMixtureMap)
    old.__setstate__(state)
    assert old.n_free_components_ == 0
    np.testing.assert_array_equal(old.means_, gmap.means_)
    old.add(WALL, pose=_pose(0.05), free_space=FREE)
    assert old.n_free_components_ > 0


def test_region_queries_index_the_surfaces(wall_map):
    lower, upper = np.array([-0.3, -0.3, 0.0]), np.array([0.3, 0.3, 2.5])
    grown = copy.deepcopy(wall_map)
    grown.components_in_box(lower, upper)  # indexed at this version, then one more frame
    grown.add(WALL, pose=_pose(0.3), free_space=FREE)
    found = grown.components_in_box(lower, upper)
    ext = 3 * np.sqrt(np.diagonal(grown.covariances_, axis1=1, axis2=2))
    lo, hi = grown.means_ - ext, grown.means_ + ext
    brute = np.flatnonzero(np.all((lo <= upper) & (hi >= lower), axis=1))
    np.testing.assert_array_equal(found, brute)
    found = wall_map.components_in_box(lower, upper)
    ext = 3 * np.sqrt(np.diagonal(wall_map.covariances_, axis1=1, axis2=2))
    lo, hi = wall_map.means_ - ext, wall_map.means_ + ext
    brute = np.flatnonzero(np.all((lo <= upper) & (hi >= lower), axis=1))
    np.testing.assert_array_equal(found, brute)
    part = wall_map.crop(lower, upper)
    np.testing.assert_array_equal(part.means_, wall_map.means_[brute])
    np.testing.assert_array_equal(part.covariances_, wall_map.covariances_[brute])
    np.testing.assert_array_equal(part.masses_, wall_map.masses_[brute])
    np.testing.assert_array_equal(
        part.precisions_cholesky_, wall_map.model_.precisions_cholesky_[brute]
    )
    # in front (free space only), on the wall, in the middle, then far from everything
    pts = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0], [0.0, 0.0, 1.0], [9.0, 9.0, 9.0]])
    indptr, indices = wall_map.components_near(pts, 0.2)
    for p, got in zip(pts, np.split(indices, indptr[1:-1])):
        gap = np.maximum(np.maximum(lo - p, 0.0), p - hi)
        np.testing.assert_array_equal(got, np.flatnonzero((gap * gap).sum(axis=1) <= 0.04))


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda m: m.add(WALL, free_space="yes"), TypeError, "True or a dict"),
        (lambda m: m.add(WALL, free_space={"pose": np.eye(4)}), ValueError, "cannot set 'pose'"),
        (lambda m: m.add(m.model_, free_space=True), TypeError, "tuple"),
        (lambda m: m.add(m.model_, free_space=m.model_), ValueError, "needs masses_"),
        (
            lambda m: m.add(m.model_, free_space=(-np.ones(1), np.zeros((1, 3)), np.eye(3)[None])),
            ValueError,
            "finite and at least 0",
        ),
    ],
)
def test_bad_free_space_is_refused_and_the_map_unchanged(call, error, match):
    gmap = GaussianMixtureMap(intrinsics=CAM).add(WALL, free_space=FREE)
    _ = gmap.model_  # built now, not by the call
    before = pickle.dumps(gmap)
    with pytest.raises(error, match=match):
        call(gmap)
    assert pickle.dumps(gmap) == before


def test_deltas_carry_free_space_bit_for_bit():
    sender = GaussianMixtureMap(intrinsics=CAM)
    receiver = GaussianMixtureMap()
    for i, dx in enumerate((0.0, 0.05, 0.1)):
        sender.add(WALL, pose=_pose(dx), free_space=FREE if i != 1 else None)
        receiver.apply_delta(sender.delta(i))
        for name in ("masses_", "means_", "covariances_", "free_masses_", "free_means_"):
            np.testing.assert_array_equal(getattr(receiver, name), getattr(sender, name))
        assert receiver.n_free_components_ == sender.n_free_components_
    X = np.vstack(_wall_points())
    np.testing.assert_array_equal(receiver.occupancy(X), sender.occupancy(X))
    # one delta for the whole map: the free rows carry their kinds too
    whole = GaussianMixtureMap().apply_delta(sender.delta(0))
    np.testing.assert_array_equal(whole.free_covariances_, sender.free_covariances_)
    # a pickled receiver keeps applying them
    again = pickle.loads(pickle.dumps(receiver))
    sender.add(WALL, pose=_pose(0.15), free_space=FREE)
    again.apply_delta(sender.delta(3))
    np.testing.assert_array_equal(again.free_means_, sender.free_means_)


def test_the_free_space_block_of_a_delta():
    from sklearn_ihgmm._wire import read_header

    gmap = GaussianMixtureMap(intrinsics=CAM).add(WALL)
    plain = gmap.delta(0)
    assert plain[8] == 0 and read_header(plain).free is None  # no flag without free space
    gmap.add(WALL, pose=_pose(0.05), free_space=FREE)
    blob = gmap.delta(1)
    header = read_header(blob)
    assert blob[8] == 0x80  # flag bit 7: a free-space block, one bit per record
    rows = np.flatnonzero(gmap._changed > 1)  # the delta's records, in the map's order
    np.testing.assert_array_equal(header.free, gmap._kinds[rows] == 1)
    k = header.n_components
    assert len(blob) == len(plain) - 84 * read_header(plain).n_components + 84 * k + (k + 7) // 8


def test_a_damaged_or_unknown_free_space_block_is_refused():
    import struct
    import zlib

    from sklearn_ihgmm._wire import encode_components, from_bytes, pack_record

    def recrc(blob):
        crc = zlib.crc32(blob[24:], zlib.crc32(blob[:20])) & 0xFFFFFFFF
        return blob[:20] + struct.pack("<I", crc) + blob[24:]

    free = [True, False, True]
    body = encode_components(np.ones(3), np.zeros((3, 3)), np.tile(np.eye(3), (3, 1, 1)))
    blob = bytearray(pack_record("mixture", body, precision="float32", n_features=3,
                                 n_components=3, free=free))  # fmt: skip
    assert from_bytes(bytes(blob))[1].shape == (1, 3)  # the mixture of the surfaces
    blob[24] |= 0x80  # a padding bit
    with pytest.raises(ValueError, match="padding bits of the free-space block"):
        from_bytes(recrc(bytes(blob)))
    blob[8] |= 4  # a flag this reader does not know, as older readers see bit 7
    with pytest.raises(ValueError, match="unknown header flags 0x84"):
        from_bytes(recrc(bytes(blob)))
    with pytest.raises(ValueError, match="a bool for each of the 3 components"):
        pack_record("mixture", body, precision="float32", n_features=3, n_components=3,
                    free=[True])  # fmt: skip


def test_a_delta_that_changes_a_kind_is_refused():
    from sklearn_ihgmm.maps import _delta

    gmap = GaussianMixtureMap(intrinsics=CAM).add(WALL, free_space=FREE)
    f = _delta.decode(gmap.delta(0))
    state = (gmap._ids, gmap._masses, gmap._means, gmap._covs, gmap._changed)
    with pytest.raises(ValueError, match="changes a component's kind"):
        _delta.apply(f, *state, ~(gmap._kinds == 1))


def test_render_sees_the_surfaces_only(wall_map):
    from sklearn_ihgmm.render import render_depth

    plain = GaussianMixtureMap(intrinsics=CAM)
    for dx in (0.0, 0.05):
        plain.add(WALL, pose=_pose(dx))
    for far in (None, 5.0):  # every component, and the view's box through the index
        got = render_depth(wall_map, intrinsics=CAM, width=160, height=120, far=far)
        ref = render_depth(plain, intrinsics=CAM, width=160, height=120, far=far)
        assert np.isfinite(ref).any()
        np.testing.assert_array_equal(got, ref)
