"""Occupancy queries against brute-force references (every component, every sample)."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.maps.free_space import free_space_gaussians
from sklearn_ihgmm.maps.occupancy import GaussianOccupancy


def _random_map(rng, n=60, low=0.1):
    means = rng.uniform(-2, 2, (n, 3))
    A = rng.normal(size=(n, 3, 3)) * 0.15
    covs = A @ A.transpose(0, 2, 1) + low**2 * np.eye(3)
    masses = rng.uniform(1, 50, n)
    free = rng.uniform(size=n) < 0.5
    return masses, means, covs, free


def _brute_occupancy(masses, means, covs, free, X, prior, reach):
    num = np.full(len(X), 0.5 * prior)
    den = np.full(len(X), prior)
    for m, mu, c, f in zip(masses, means, covs, free):
        d = X - mu
        maha = np.einsum("ij,jk,ik->i", d, np.linalg.inv(c), d)
        w = m * multivariate_normal(mu, c).pdf(X) * (maha <= reach**2)
        den += w
        num += w * (not f)
    return num / den


def test_occupancy_matches_the_formula_over_every_component(rng):
    masses, means, covs, free = _random_map(rng)
    occ = GaussianOccupancy(masses, means, covs, free, prior=0.3, reach=2.5)
    X = rng.uniform(-3, 3, (5000, 3))
    ref = _brute_occupancy(masses, means, covs, free, X, 0.3, 2.5)
    np.testing.assert_allclose(occ.occupancy(X), ref, rtol=1e-12, atol=1e-14)
    assert np.any(ref == 0.5) and np.all(occ.occupancy(X)[ref == 0.5] == 0.5)


def test_thin_surfaces_are_taken_min_thickness_thick_and_free_space_as_given(rng):
    from scipy.spatial.transform import Rotation

    n, t = 40, 0.02
    R = Rotation.random(n, random_state=1).as_matrix()
    sd = rng.uniform(0.05, 0.3, (n, 3))
    sd[:, 0] = rng.choice([1e-4, 5e-3, 0.05], n)  # a few thinner than t, some not
    covs = np.einsum("kij,kj,klj->kil", R, sd**2, R)
    means = rng.uniform(-1, 1, (n, 3))
    masses = rng.uniform(1, 50, n)
    free = rng.uniform(size=n) < 0.4
    # the reference: occupied ones rebuilt from their axes, each at least t
    thick = np.einsum("kij,kj,klj->kil", R, np.maximum(sd, t) ** 2, R)
    ref_covs = np.where(free[:, None, None], covs, thick)
    X = rng.uniform(-1.5, 1.5, (4000, 3))
    occ = GaussianOccupancy(masses, means, covs, free, min_thickness=t)
    ref = _brute_occupancy(masses, means, ref_covs, free, X, 1.0, 3.0)
    np.testing.assert_allclose(occ.occupancy(X), ref, rtol=1e-9, atol=1e-12)
    as_given = GaussianOccupancy(masses, means, covs, free, min_thickness=0)
    ref0 = _brute_occupancy(masses, means, covs, free, X, 1.0, 3.0)
    np.testing.assert_allclose(as_given.occupancy(X), ref0, rtol=1e-9, atol=1e-12)


def test_a_wall_a_millimetre_thin_still_holds_the_next_view_a_centimetre_off():
    # a 2 m wall at z = 2 m (400 points) fitted 1 mm thin, free space in front to 1.97 m
    wall = np.diag([0.5**2, 0.5**2, 0.001**2])
    slab = np.diag([0.5**2, 0.5**2, (1.9 / np.sqrt(12)) ** 2])
    args = ([400.0, 2.5e3 * 1.9], [[0, 0, 2.0], [0, 0, 1.02]], [wall, slab], [False, True])
    seen_again = [[0.0, 0.0, 1.99]]  # the wall in the next frame, 1 cm nearer
    assert GaussianOccupancy(*args).classify(seen_again)[0] == 1
    assert GaussianOccupancy(*args, min_thickness=0).classify(seen_again)[0] == 0


def test_classify_uses_the_thresholds(rng):
    masses, means, covs, free = _random_map(rng)
    occ = GaussianOccupancy(masses, means, covs, free)
    X = rng.uniform(-3, 3, (2000, 3))
    p = occ.occupancy(X)
    labels = occ.classify(X, free_below=0.3, occupied_above=0.6)
    np.testing.assert_array_equal(labels, np.where(p < 0.3, 0, np.where(p > 0.6, 1, -1)))


def test_an_empty_map_knows_nothing():
    occ = GaussianOccupancy(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0))
    assert np.all(occ.occupancy(np.ones((3, 3))) == 0.5)
    assert np.all(np.isinf(occ.raycast(np.zeros((2, 3)), np.ones((2, 3)), 5.0)))


def _samples(starts, directions, lengths, step):
    """Every ``step`` along each segment and its end: the points the march visits."""
    out = []
    for s, d, L in zip(starts, directions, lengths):
        t = np.minimum(np.arange(int(np.ceil(L / step)) + 1) * step, L)
        out.append((t, s + t[:, None] * d))
    return out


def test_raycast_matches_brute_force_sampling(rng):
    masses, means, covs, free = _random_map(rng, low=0.15)
    occ = GaussianOccupancy(masses, means, covs, free)
    origins = rng.uniform(-2, 2, (300, 3))
    dirs = rng.normal(size=(300, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    step = 0.02
    hits = occ.raycast(origins, dirs * 3.0, 4.0, step=step)  # directions need not be unit
    n_hit = n_inside = 0
    for (t, pts), hit in zip(_samples(origins, dirs, np.full(300, 4.0), step), hits):
        p = occ.occupancy(pts)
        first = np.flatnonzero(p > 0.8)
        if first.size == 0:
            assert np.isinf(hit)
            continue
        k = first[0]
        n_hit += 1
        if k == 0:  # starts inside an obstacle
            n_inside += 1
            assert hit == 0.0
            continue
        assert t[k - 1] <= hit <= t[k]  # refined between the last free and first hit sample
        x = pts[0] + hit * (pts[-1] - pts[0]) / t[-1]
        assert occ.occupancy(x[None])[0] > 0.8  # on the occupied side of the boundary
    assert n_hit > 30 and n_inside > 0


def test_segment_is_free_matches_brute_force_sampling(rng):
    masses, means, covs, free = _random_map(rng, low=0.15)
    occ = GaussianOccupancy(masses, means, covs, free)
    starts = rng.uniform(-2, 2, (400, 3))
    ends = starts + rng.normal(size=(400, 3)) * 0.5
    ends[:20] = starts[:20]  # zero-length segments: the start point alone
    delta = ends - starts
    lengths = np.linalg.norm(delta, axis=1)
    dirs = delta / np.where(lengths > 0, lengths, 1)[:, None]
    for unknown_is_free in (False, True):
        got = occ.segment_is_free(starts, ends, unknown_is_free=unknown_is_free)
        ref = []
        for _, pts in _samples(starts, dirs, lengths, 0.02):
            p = occ.occupancy(pts)
            ref.append(np.all(p <= 0.8) if unknown_is_free else np.all(p < 0.2))
        np.testing.assert_array_equal(got, ref)
        assert 0 < np.sum(got) < len(got)
    p0 = occ.occupancy(starts[:20])
    np.testing.assert_array_equal(occ.segment_is_free(starts[:20], ends[:20]), p0 < 0.2)


def test_flat_wall_free_in_front_occupied_on_it_unknown_behind_and_outside():
    from sklearn_ihgmm.fusion import GaussianMixtureMap

    cam = Intrinsics(fx=120.0, fy=120.0, cx=79.5, cy=59.5, depth_scale=1000.0)
    depth = np.full((120, 160), 2000, dtype=np.uint16)  # a wall 2 m away
    gmap = GaussianMixtureMap(intrinsics=cam).add(depth)
    fm, fmu, fc = free_space_gaussians(depth, cam, margin=0.05)
    occ = GaussianOccupancy(
        np.r_[gmap.masses_, fm],
        np.r_[gmap.means_, fmu],
        np.r_[gmap.covariances_, fc],
        np.r_[np.zeros(gmap.n_components_, bool), np.ones(len(fm), bool)],
    )
    grid = np.linspace(-0.5, 0.5, 5)
    xy = np.array([[x, y] for x in grid for y in grid])
    front = np.c_[xy * 1.0 / 2.0, np.full(len(xy), 1.0)]
    on = np.c_[xy, np.full(len(xy), 2.0)]
    behind = np.c_[xy * 2, np.full(len(xy), 4.5)]
    outside = np.array([[3.0, 0.0, 1.0], [0.0, -3.0, 1.0], [0.0, 0.0, -1.0]])
    assert np.all(occ.classify(front) == 0)
    assert np.all(occ.classify(on) == 1)
    assert np.all(occ.occupancy(behind) == 0.5)
    assert np.all(occ.occupancy(outside) == 0.5)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda o: o.occupancy(np.ones((3, 2))), "3 columns"),
        (lambda o: o.occupancy([[0, 0, np.nan]]), "finite"),
        (lambda o: o.occupancy(np.ones(3)), "2-D array"),
        (lambda o: o.classify(np.ones((1, 3)), 0.9, 0.1), "free_below <= occupied_above"),
        (lambda o: o.classify(np.ones((1, 3)), -0.1, 0.8), "free_below <= occupied_above"),
        (lambda o: o.raycast(np.zeros((1, 3)), np.zeros((1, 3)), 1.0), "zero direction"),
        (lambda o: o.raycast(np.zeros((2, 3)), np.ones((1, 3)), 1.0), "shape of origins"),
        (lambda o: o.raycast(np.zeros((1, 3)), np.ones((1, 3)), -1.0), "non-negative"),
        (lambda o: o.raycast(np.zeros((2, 3)), np.ones((2, 3)), [1.0, 2, 3]), "max_range"),
        (lambda o: o.raycast(np.zeros((1, 3)), np.ones((1, 3)), 1.0, step=0), "step"),
        (lambda o: o.segment_is_free(np.zeros((1, 3)), np.zeros((2, 3))), "same shape"),
        (lambda o: o.segment_is_free(np.zeros((1, 3)), [[np.inf, 0, 0]]), "finite"),
    ],
)
def test_bad_queries_are_refused_and_change_nothing(rng, call, match):
    masses, means, covs, free = _random_map(rng)
    occ = GaussianOccupancy(masses, means, covs, free)
    X = rng.uniform(-3, 3, (100, 3))
    before = occ.occupancy(X)
    with pytest.raises(ValueError, match=match):
        call(occ)
    np.testing.assert_array_equal(occ.occupancy(X), before)


def test_bad_components_are_refused():
    with pytest.raises(ValueError, match="positive definite"):
        GaussianOccupancy([1.0], [[0, 0, 0]], [np.zeros((3, 3))], [False])
    with pytest.raises(ValueError, match="masses must be finite and positive"):
        GaussianOccupancy([-1.0], [[0, 0, 0]], [np.eye(3)], [False])
    with pytest.raises(ValueError, match="prior"):
        GaussianOccupancy([1.0], [[0, 0, 0]], [np.eye(3)], [False], prior=0.0)
    with pytest.raises(ValueError, match="min_thickness"):
        GaussianOccupancy([1.0], [[0, 0, 0]], [np.eye(3)], [False], min_thickness=-0.01)


def test_to_octomap_keeps_free_and_occupied_and_leaves_unknown_out(tmp_path, rng):
    octomap = pytest.importorskip("octomap")
    masses, means, covs, free = _random_map(rng, n=20, low=0.15)
    occ = GaussianOccupancy(masses, means, covs, free)
    path = tmp_path / "map.bt"
    occ.to_octomap(path, resolution=0.1)
    tree = octomap.OcTree(str(path).encode())
    X = rng.uniform(-3, 3, (3000, 3))
    labels = occ.classify(np.floor(X / 0.1) * 0.1 + 0.05)  # at the voxel centres
    for x, label in zip(X, labels):
        node = tree.search(x)
        try:
            p = node.getOccupancy()
        except Exception:  # no node: unknown
            assert label == -1
            continue
        assert label == (1 if p > 0.5 else 0)


def test_pickling_round_trip_answers_the_same(rng):
    import pickle

    masses, means, covs, free = _random_map(rng)
    occ = GaussianOccupancy(masses, means, covs, free, prior=0.5)
    copy = pickle.loads(pickle.dumps(occ))
    X = rng.uniform(-3, 3, (500, 3))
    np.testing.assert_array_equal(copy.occupancy(X), occ.occupancy(X))


def test_occupancy_slice_is_classify_on_the_cell_centres(rng):
    from sklearn_ihgmm.plotting import occupancy_slice, plot_occupancy_slice

    masses, means, covs, free = _random_map(rng, n=30)
    occ = GaussianOccupancy(masses, means, covs, free)
    labels = occupancy_slice(occ, 0.3, (-2.0, -1.0), (2.0, 1.5), resolution=0.1)
    assert labels.shape == (25, 40)
    i, j = 7, 31
    centre = [[-2.0 + (j + 0.5) * 0.1, -1.0 + (i + 0.5) * 0.1, 0.3]]
    assert labels[i, j] == occ.classify(centre)[0]
    assert set(np.unique(labels)) == {-1, 0, 1}
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    fig = plot_occupancy_slice(occ, 0.3, (-2.0, -1.0), (2.0, 1.5), resolution=0.1)
    image = fig.axes[0].images[0].get_array()
    np.testing.assert_array_equal(image, labels + 1)
    import matplotlib.pyplot as plt

    plt.close(fig)


def _large_map(rng, n=1500):
    """Thin surface-like and large free-space-like components over 20 m x 20 m x 4 m,
    turned at random: a grid of many cells, each listing many components."""
    means = rng.uniform([-10, -10, -2], [10, 10, 2], (n, 3))
    scales = rng.uniform(0.02, 0.5, (n, 3))
    scales[: n // 2, 0] = 0.005  # half of them flat
    Q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    covs = np.einsum("kij,kj,klj->kil", Q, scales**2, Q)
    masses = rng.uniform(1, 500, n)
    free = rng.uniform(size=n) < 0.4
    return masses, means, covs, free


def _brute_terms(masses, means, covs, X):
    """(weights, Mahalanobis distances^2) of every component at every point, (n, m)."""
    d = X[None, :, :] - means[:, None, :]
    maha = np.einsum("kni,kij,knj->kn", d, np.linalg.inv(covs), d)
    norm = masses / np.sqrt((2 * np.pi) ** 3 * np.linalg.det(covs))
    return norm[:, None] * np.exp(-0.5 * maha), maha


def _brute_p(w, occupied, reached, prior=1.0):
    w = w * reached
    return (0.5 * prior + occupied @ w) / (prior + w.sum(axis=0))


def test_occupancy_of_many_components_matches_brute_force_to_the_reach(rng):
    """Points at random, just inside, just outside and exactly on components' reach
    (the ellipsoid and its box), and far away: the kernel's p against numpy over every
    component, 0.5 exactly wherever none reaches."""
    masses, means, covs, free = _large_map(rng)
    occ = GaussianOccupancy(masses, means, covs, free, min_thickness=0)
    occupied = (~free).astype(float)
    chol = np.linalg.cholesky(covs)
    picked = rng.choice(len(means), 200, replace=False)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    on = means[picked] + 3.0 * np.einsum("kij,kj->ki", chol[picked], u)  # m = 9
    inside = means[picked] + 3.0 * (1 - 1e-7) * np.einsum("kij,kj->ki", chol[picked], u)
    outside = means[picked] + 3.0 * (1 + 1e-7) * np.einsum("kij,kj->ki", chol[picked], u)
    axis = rng.integers(0, 3, 200)
    face = means[picked].copy()  # on the 3-sigma box, in the middle of a face
    face[np.arange(200), axis] += 3.0 * np.sqrt(covs[picked, axis, axis])
    corner = means[picked] + 3.0 * np.sqrt(np.diagonal(covs[picked], axis1=1, axis2=2))
    scattered = rng.uniform([-11, -11, -3], [11, 11, 3], (3000, 3))
    far = rng.uniform(-1, 1, (50, 3)) * 1e3 + 100.0

    X = np.vstack([scattered, inside, outside, on, face, corner, far])
    p = occ.occupancy(X)
    w, maha = _brute_terms(masses, means, covs, X)
    reached = maha <= 9.0
    ref = _brute_p(w, occupied, reached)
    edge = np.zeros(len(X), bool)  # points on the reach of their component
    first = 3000 + 2 * 200
    edge[first : first + 600] = True
    np.testing.assert_allclose(p[~edge], ref[~edge], rtol=1e-11, atol=1e-14)
    # on the boundary the component counts or not, as rounding has it; every other
    # component as the brute force says
    k = np.tile(picked, 3)
    rows = np.arange(first, first + 600)
    with_k, without_k = reached[:, rows].copy(), reached[:, rows].copy()
    with_k[k, np.arange(600)] = True
    without_k[k, np.arange(600)] = False
    ref_in = _brute_p(w[:, rows], occupied, with_k)
    ref_out = _brute_p(w[:, rows], occupied, without_k)
    gap = np.minimum(np.abs(p[rows] - ref_in), np.abs(p[rows] - ref_out))
    assert np.all(gap <= 1e-11 * np.maximum(np.abs(ref_in), 1e-3)), gap.max()
    # inside counts, outside does not (the reach test, not the grid, decides)
    assert np.all(reached[picked, np.arange(3000, 3200)])
    assert not np.any(reached[picked, np.arange(3200, 3400)])
    nothing = ~np.any(reached, axis=0) & ~edge
    assert np.sum(nothing[:3000]) > 100 and np.all(nothing[-50:])
    assert np.all(p[nothing] == 0.5)  # exactly
    assert np.all((p >= 0) & (p <= 1))


def test_occupancy_does_not_depend_on_the_order_or_the_batch(rng):
    """Points sorted by cell, in their own order, one by one or in runs of a cell:
    the same p, bit for bit."""
    masses, means, covs, free = _large_map(rng, n=400)
    occ = GaussianOccupancy(masses, means, covs, free, min_thickness=0)
    X = rng.uniform([-11, -11, -3], [11, 11, 3], (2000, 3))
    p = occ.occupancy(X)
    perm = rng.permutation(len(X))
    np.testing.assert_array_equal(occ.occupancy(X[perm]), p[perm])
    np.testing.assert_array_equal(
        np.concatenate([occ.occupancy(x) for x in X[:300, None]]), p[:300]
    )
    runs = np.repeat(X[:100], 8, axis=0)  # runs of one cell: evaluated in their order
    np.testing.assert_array_equal(occ.occupancy(runs), np.repeat(p[:100], 8))


def test_rays_through_many_cells_match_brute_force_sampling(rng):
    """raycast and segment_is_free over a grid of many cells, rays along the axes
    too and from outside the grid, against occupancy sampled along the same rays."""
    masses, means, covs, free = _large_map(rng, n=800)
    occ = GaussianOccupancy(masses, means, covs, free, min_thickness=0)
    n = 300
    origins = rng.uniform([-12, -12, -3], [12, 12, 3], (n, 3))
    dirs = rng.normal(size=(n, 3))
    dirs[:60] = np.eye(3)[rng.integers(0, 3, 60)] * rng.choice([-1, 1], (60, 1))
    dirs[60:90, 2] = 0.0  # level rays
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    step = 0.05
    hits = occ.raycast(origins, dirs, 6.0, step=step)
    n_hit = 0
    for (t, pts), hit in zip(_samples(origins, dirs, np.full(n, 6.0), step), hits):
        first = np.flatnonzero(occ.occupancy(pts) > 0.8)
        if first.size == 0:
            assert np.isinf(hit)
            continue
        n_hit += 1
        k = first[0]
        assert (hit == 0.0) if k == 0 else (t[k - 1] <= hit <= t[k])
    assert 30 < n_hit < n
    ends = origins + rng.uniform(0.0, 1.5, (n, 1)) * dirs
    lengths = np.linalg.norm(ends - origins, axis=1)
    dirs = (ends - origins) / lengths[:, None]  # as segment_is_free computes them
    for unknown_is_free in (False, True):
        got = occ.segment_is_free(origins, ends, step=step, unknown_is_free=unknown_is_free)
        for (_, pts), is_free in zip(_samples(origins, dirs, lengths, step), got):
            p = occ.occupancy(pts)
            assert is_free == (np.all(p <= 0.8) if unknown_is_free else np.all(p < 0.2))
        assert 0 < np.sum(got) < n
