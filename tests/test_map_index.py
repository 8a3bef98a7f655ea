"""The map's spatial index and incremental digest against brute force and zlib."""

import zlib

import numpy as np
import pytest

from sklearn_ihgmm._kernels import crc
from sklearn_ihgmm._kernels.fusion import bound_pairs, pair_distances


def _index_class():
    from sklearn_ihgmm.maps._index import SpatialIndex

    return SpatialIndex


def random_gaussians(rng, n, spread=6.0, scale=-2.5):
    """Means uniform in a cube, covariances of random shape and a log-normal size."""
    means = rng.uniform(-spread, spread, (n, 3))
    a = rng.normal(size=(n, 3, 3)) * rng.lognormal(scale, 1.0, (n, 1, 1))
    covs = a @ a.transpose(0, 2, 1) + 1e-6 * np.eye(3)
    return np.ascontiguousarray(means), np.ascontiguousarray(0.5 * (covs + covs.swapaxes(1, 2)))


def boxes_of(means, covs):
    ext = 3.0 * np.sqrt(np.diagonal(covs, axis1=1, axis2=2))
    return means - ext, means + ext


def brute_box(means, covs, lower, upper):
    lo, hi = boxes_of(means, covs)
    return np.flatnonzero(np.all((lo <= upper) & (hi >= lower), axis=1))


def brute_near(means, covs, point, radius):
    lo, hi = boxes_of(means, covs)
    gap = np.maximum(np.maximum(lo - point, 0.0), point - hi)
    return np.flatnonzero((gap * gap).sum(axis=1) <= radius * radius)


def brute_bound(means, covs, map_means, map_covs, t):
    d2 = ((means[:, None] - map_means[None]) ** 2).sum(axis=-1)
    tr = np.trace(map_covs, axis1=1, axis2=2)
    tn = np.trace(covs, axis1=1, axis2=2)
    return [np.flatnonzero(~(d2[j] > 4.0 * t * (tn[j] + tr) * (1 + 1e-9))) for j in range(len(tn))]


@pytest.fixture
def grid_map(rng):
    means, covs = random_gaussians(rng, 1500)
    index = _index_class().build(means, covs, 1000)
    index.extend(means, covs, 1500)  # in two steps: the table grows
    return means, covs, index


def test_box_query_is_the_brute_force(rng, grid_map):
    means, covs, index = grid_map
    lo, hi = boxes_of(means, covs)
    queries = [rng.uniform(-7, 6, 3) for _ in range(100)]
    boxes = [(q, q + rng.uniform(0, 3, 3)) for q in queries]
    boxes += [(lo[i], lo[i]) for i in range(10)]  # a corner of a component's box
    boxes += [(hi[i] + 1e-12, hi[i] + 1.0) for i in range(10)]  # just beyond one
    boxes += [(np.full(3, 50.0), np.full(3, 51.0)), (np.full(3, -1e3), np.full(3, 1e3))]
    for lower, upper in boxes:
        got = index.box(means, covs, lower, upper)
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, brute_box(means, covs, lower, upper))
    assert index.box(means, covs, np.full(3, 50.0), np.full(3, 51.0)).shape == (0,)


def test_near_query_is_the_brute_force(rng, grid_map):
    means, covs, index = grid_map
    points = np.vstack([rng.uniform(-7, 7, (40, 3)), np.full((1, 3), 100.0)])
    for radius in (0.0, 0.3, 2.0):
        indptr, rows = index.near(means, covs, points, radius)
        assert indptr.shape == (points.shape[0] + 1,)
        for p in range(points.shape[0]):
            np.testing.assert_array_equal(
                rows[indptr[p] : indptr[p + 1]], brute_near(means, covs, points[p], radius)
            )


@pytest.mark.parametrize("t", [0.0, 1.66, 6.2, 60.0])
def test_pair_query_is_the_bound_over_every_pair(rng, grid_map, t):
    means, covs, index = grid_map
    new_means, new_covs = random_gaussians(rng, 60)
    new_means[:30] = means[:30] + rng.normal(0, 0.02, (30, 3))  # some pairs close
    new_means[30] = means[31]  # an exact copy's mean
    indptr, rows = index.pairs(means, covs, new_means, new_covs, t)
    ref_ptr, ref_rows = bound_pairs(new_means, new_covs, means, covs, t)
    np.testing.assert_array_equal(indptr, ref_ptr)
    np.testing.assert_array_equal(rows, ref_rows)
    for j, ref in enumerate(brute_bound(new_means, new_covs, means, covs, t)):
        np.testing.assert_array_equal(rows[indptr[j] : indptr[j + 1]], ref)
    got = pair_distances(new_means, new_covs, means, covs, t, indptr, rows)
    ref = pair_distances(new_means, new_covs, means, covs, t, ref_ptr, ref_rows)
    for a, b in zip(got, ref):
        np.testing.assert_array_equal(a, b)


def test_moved_components_are_found_where_they_are(rng, grid_map):
    means, covs, index = grid_map
    rows = rng.choice(means.shape[0], 400, replace=False)
    means[rows] += rng.normal(0, 2.0, (400, 3))
    covs[rows[:200]] *= 30.0  # to a coarser level
    covs[rows[200:]] /= 30.0  # to a finer one
    index.move(means, covs, rows)
    for _ in range(60):
        lower = rng.uniform(-8, 6, 3)
        upper = lower + rng.uniform(0, 4, 3)
        np.testing.assert_array_equal(
            index.box(means, covs, lower, upper), brute_box(means, covs, lower, upper)
        )
    assert int(index.level_count.sum()) == means.shape[0]


def test_far_and_huge_components(rng):
    """Coordinates far beyond the wrapped cell range and components wider than the
    coarsest levels: still the brute force."""
    means, covs = random_gaussians(rng, 300)
    means[:50] *= 1e7  # beyond 2**19 cells per axis
    covs[50:60] *= 1e8  # kilometres wide
    index = _index_class().build(means, covs, 300)
    for lower, upper in [
        (means[3] - 1.0, means[3] + 1.0),
        (np.full(3, -1.0), np.full(3, 1.0)),
        (np.full(3, -1e9), np.full(3, 1e9)),
    ]:
        np.testing.assert_array_equal(
            index.box(means, covs, lower, upper), brute_box(means, covs, lower, upper)
        )


def test_crc_kernels_are_zlibs(rng):
    data = rng.integers(0, 256, 2000).astype(np.uint8)
    assert crc.crc32(data, 0, 2000, 0) == zlib.crc32(data.tobytes())
    assert crc.crc32(data, 7, 900, 12345) == zlib.crc32(data[7:900].tobytes(), 12345)
    head, tail = zlib.crc32(data[:555].tobytes()), zlib.crc32(data[555:].tobytes())
    assert crc.combine(head, tail, 2000 - 555) == zlib.crc32(data.tobytes())
    changed = data.copy()
    rows = np.array([0, 13, 249])
    old = np.concatenate([data[r * 8 : (r + 1) * 8] for r in rows])
    for r in rows:
        changed[r * 8 : (r + 1) * 8] = rng.integers(0, 256, 8)
    patched = crc.patch_rows(zlib.crc32(data.tobytes()), old, changed, rows, 8)
    assert patched == zlib.crc32(changed.tobytes())


def test_incremental_digest_is_the_full_hash(rng):
    from sklearn_ihgmm.maps._delta import state_digest
    from sklearn_ihgmm.maps._digest import StateDigest

    n = 300
    ids, masses = np.arange(n), rng.random(n)
    means, covs = rng.random((n, 3)), rng.random((n, 3, 3))
    digest = StateDigest(ids, masses, means, covs)
    assert digest.value(3, 4, 5.5) == state_digest(ids, masses, means, covs, 3, 4, 5.5)
    for step in range(3):
        rows = np.sort(rng.choice(ids.shape[0], 5, replace=False))
        old = (masses[rows].copy(), means[rows].copy(), covs[rows].copy())
        masses[rows[:2]] += 1.0
        means[rows] = rng.random((5, 3))
        covs[rows[3:]] = rng.random((2, 3, 3))
        k = ids.shape[0]
        ids = np.r_[ids, np.arange(k, k + 7)]
        masses, means = np.r_[masses, rng.random(7)], np.r_[means, rng.random((7, 3))]
        covs = np.r_[covs, rng.random((7, 3, 3))]
        digest.update(rows, old, ids, masses, means, covs)
        expected = state_digest(ids, masses, means, covs, step, 2 * step, 0.25 * step)
        assert digest.value(step, 2 * step, 0.25 * step) == expected


# ----------------------------------------------------- the map: indexed == unindexed
def _maps(**kwargs):
    from sklearn_ihgmm.maps import GaussianMixtureMap

    indexed, reference = GaussianMixtureMap(**kwargs), GaussianMixtureMap(**kwargs)
    reference._use_index = False  # the brute force over every pair, as before the index
    return indexed, reference


def assert_same_map(a, b):
    """Bit for bit: arrays, ids, versions, counters and digests."""
    for name in ("masses_", "means_", "covariances_"):
        got, ref = getattr(a, name), getattr(b, name)
        assert got.dtype == ref.dtype and got.shape == ref.shape
        np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(a._ids, b._ids)
    np.testing.assert_array_equal(a._changed, b._changed)
    assert (a.version_, a.n_frames_, a.n_merged_) == (b.version_, b.n_frames_, b.n_merged_)
    assert a._digests[a.version_] == b._digests[b.version_]


def random_frames(rng, n_frames=8, k=40):
    """Frames that see a room again and again: copies of a base set moved a little,
    and new components beside them."""
    base_means, base_covs = random_gaussians(rng, 120, spread=2.0, scale=-3.0)
    frames = []
    for _ in range(n_frames):
        pick = rng.choice(120, k, replace=False)
        means = base_means[pick] + rng.normal(0, 0.01, (k, 3))
        covs = base_covs[pick] * rng.uniform(0.8, 1.25, (k, 1, 1))
        fresh_means, fresh_covs = random_gaussians(rng, 8, spread=3.0, scale=-3.0)
        frames.append(
            (
                rng.uniform(5, 50, k + 8),
                np.vstack([means, fresh_means]),
                np.concatenate([covs, fresh_covs]),
            )
        )
    return frames


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(merge="nearest"),
        dict(merge="nearest", merge_threshold=0.0),
        dict(merge="criterion"),
        dict(merge="criterion", merge_threshold=0.99),
        dict(merge="criterion", absorb=None),
        dict(merge="criterion", absorb=5.0),
    ],
)
def test_indexed_add_is_the_unindexed_add(rng, kwargs):
    import copy
    import pickle

    frames = random_frames(rng)
    indexed, reference = _maps(**kwargs)
    for step, (masses, means, covs) in enumerate(frames):
        indexed.add_components(masses, means, covs)
        reference.add_components(masses, means, covs)
        assert_same_map(indexed, reference)
        if step == 2:  # a pickled map carries on as the original would
            indexed = pickle.loads(pickle.dumps(indexed))
        if step == 4:
            indexed = copy.deepcopy(indexed)
        if step == 5:  # receivers of the whole map as one delta carry on alike
            receiver, reference_receiver = _maps(**kwargs)
            receiver.apply_delta(indexed.delta(0))
            reference_receiver.apply_delta(reference.delta(0))
            indexed, reference = receiver, reference_receiver
    assert indexed.n_merged_ > 0 or kwargs.get("merge_threshold") == 0.0


def test_indexed_add_after_deltas_with_merges(rng):
    frames = random_frames(rng, n_frames=6)
    sender, reference = _maps()
    receiver, _ = _maps()
    version = 0
    for masses, means, covs in frames:
        sender.add_components(masses, means, covs)
        reference.add_components(masses, means, covs)
        receiver.apply_delta(sender.delta(version))
        version = sender.version_
        assert_same_map(receiver, reference)
    masses, means, covs = random_frames(rng, n_frames=1)[0]
    receiver.add_components(masses, means, covs)
    reference.add_components(masses, means, covs)
    assert_same_map(receiver, reference)


def test_the_digest_of_every_add_is_the_full_hash(rng):
    from sklearn_ihgmm.maps._delta import state_digest

    gmap, _ = _maps()
    for masses, means, covs in random_frames(rng, n_frames=5):
        gmap.add_components(masses, means, covs)
        assert gmap._digests[gmap.version_] == state_digest(
            gmap._ids,
            gmap.masses_,
            gmap.means_,
            gmap.covariances_,
            gmap.n_frames_,
            gmap.n_merged_,
            gmap._frame_mass_total,
        )


def test_public_arrays_are_the_maps_rows_not_copies(rng):
    """No copy of the map per call: masses_, means_ and covariances_ are views of
    the filled rows (that a later merge changes, and a growth leaves behind)."""
    gmap, _ = _maps()
    masses, means, covs = random_frames(rng, n_frames=1)[0]
    gmap.add_components(masses, means, covs)
    for name in ("masses_", "means_", "covariances_"):
        first, again = getattr(gmap, name), getattr(gmap, name)
        assert np.shares_memory(first, again)
        assert first.shape[0] == gmap.n_components_


@pytest.mark.slow
def test_indexed_add_is_the_unindexed_add_on_tum_frames():
    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.depth import DepthMapTransformer
    from sklearn_ihgmm.io import read_tum_folder

    from .conftest import shared_data_dir

    data = shared_data_dir()
    if data is None or not (data / "tum_fr1_xyz").is_dir():
        pytest.skip("shared TUM frames not found (set IHGMM_DATA)")
    with pytest.warns(UserWarning, match="missing"):
        frames = read_tum_folder(data / "tum_fr1_xyz")[:10]
    cam = Intrinsics.preset("tum_fr1")
    posed = [
        IHGaussianMixture()
        .fit(DepthMapTransformer.from_intrinsics(cam).fit_transform(f.depth))
        .apply_pose(f.pose)
        for f in frames
    ]
    for merge in ("criterion", "nearest"):
        indexed, reference = _maps(merge=merge)
        for model in posed:
            indexed.add(model)
            reference.add(model)
        assert_same_map(indexed, reference)
        assert indexed.n_merged_ > 0
