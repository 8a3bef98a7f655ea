"""Fusing per-frame mixtures into a global map."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sklearn.exceptions import NotFittedError

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._mixture import fitted_from_params, transform_params
from sklearn_ihgmm._wire import from_bytes
from sklearn_ihgmm.fusion import GaussianMixtureMap, gaussian_distance, merge_moments

from .conftest import shared_data_dir

DATA = shared_data_dir()


def wall_points(rng, origin, n=800, size=(1.5, 1.0), noise=0.003):
    uv = rng.uniform(0, 1, (n, 2)) * size
    return np.c_[uv, rng.normal(0, noise, n)] + origin


def random_components(rng, k, spread=3.0):
    means = rng.uniform(-spread, spread, (k, 3))
    covs = []
    for _ in range(k):
        R = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
        covs.append(R @ np.diag(rng.uniform(0.02, 0.3, 3) ** 2) @ R.T)
    return rng.uniform(10, 100, k), means, np.array(covs)


# ---------------------------------------------------------------- merging
def test_merge_preserves_the_pair_mean_and_covariance(rng):
    _, mu, cov = random_components(rng, 2)
    m = np.array([30.0, 70.0])
    M, mean, C = merge_moments(m, mu, cov)
    # reference from raw second moments E[x x^T] = sum w (Sigma + mu mu^T)
    w = m / m.sum()
    ref_mean = w @ mu
    second = sum(wi * (ci + np.outer(mi, mi)) for wi, mi, ci in zip(w, mu, cov))
    assert M == 100.0
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-12)
    np.testing.assert_allclose(C, second - np.outer(ref_mean, ref_mean), atol=1e-12)
    # and from samples of the mixture
    n = np.array([60_000, 140_000])
    S = np.vstack([rng.multivariate_normal(mi, ci, ni) for mi, ci, ni in zip(mu, cov, n)])
    np.testing.assert_allclose(S.mean(axis=0), mean, atol=0.03)
    np.testing.assert_allclose(np.cov(S.T), C, atol=0.05)


def test_distances_against_numerical_bhattacharyya_coefficient():
    m1, m2 = np.array([0.0, 0.0]), np.array([0.4, -0.2])
    c1 = np.array([[0.2, 0.05], [0.05, 0.1]])
    c2 = np.array([[0.1, -0.02], [-0.02, 0.3]])
    g = np.linspace(-4, 4, 801)
    X, Y = np.meshgrid(g, g)
    P = np.c_[X.ravel(), Y.ravel()]

    def pdf(m, c):
        d = P - m
        q = np.einsum("ni,ij,nj->n", d, np.linalg.inv(c), d)
        return np.exp(-0.5 * q) / (2 * np.pi * np.sqrt(np.linalg.det(c)))

    bc = np.sum(np.sqrt(pdf(m1, c1) * pdf(m2, c2))) * (g[1] - g[0]) ** 2
    db = gaussian_distance(m1, c1, m2, c2, "bhattacharyya")
    assert db == pytest.approx(-np.log(bc), rel=1e-4)
    assert gaussian_distance(m1, c1, m2, c2) == pytest.approx(np.sqrt(1 - bc), rel=1e-4)
    assert gaussian_distance(m1, c1, m1, c1) == 0.0
    with pytest.raises(ValueError, match="distance must be one of"):
        gaussian_distance(m1, c1, m2, c2, "kl")


# ------------------------------------------------------------------- the map
@pytest.mark.parametrize("merge", ["criterion", "nearest"])
def test_same_frame_twice_keeps_components_and_weights(rng, merge):
    X = np.vstack([wall_points(rng, (0, 0, 2)), wall_points(rng, (2, 0, 2.5))])
    frame = IHGaussianMixture().fit(X)
    gmap = GaussianMixtureMap(merge=merge).add(frame)
    gmap.add(frame)
    assert gmap.n_frames_ == 2
    assert gmap.n_components_ == frame.n_components_
    np.testing.assert_allclose(gmap.weights_, frame.weights_, rtol=1e-12)
    np.testing.assert_allclose(gmap.means_, frame.means_, atol=1e-12)
    np.testing.assert_allclose(gmap.covariances_, frame.covariances_, atol=1e-12)
    np.testing.assert_allclose(gmap.masses_, 2 * frame.leaf_sizes_)
    assert gmap.n_merged_ == frame.n_components_


def test_disjoint_frames_keep_all_components(rng):
    a = IHGaussianMixture().fit(wall_points(rng, (0, 0, 2)))
    b = IHGaussianMixture().fit(wall_points(rng, (5, 5, 2)))
    gmap = GaussianMixtureMap().add(a).add(b)
    assert gmap.n_components_ == a.n_components_ + b.n_components_
    assert gmap.n_merged_ == 0
    n = a.leaf_sizes_.sum() + b.leaf_sizes_.sum()
    np.testing.assert_allclose(gmap.weights_, np.r_[a.leaf_sizes_, b.leaf_sizes_] / n)


def test_overlapping_frames_merge_mass_weighted(rng):
    a = fitted_from_params(IHGaussianMixture, [1.0], [[0, 0, 2.0]], [np.diag([0.1, 0.1, 1e-4])])
    b = fitted_from_params(IHGaussianMixture, [1.0], [[0, 0, 2.002]], [np.diag([0.1, 0.1, 1e-4])])
    gmap = GaussianMixtureMap(merge="nearest").add(a, n_points=100).add(b, n_points=300)
    assert gmap.n_components_ == 1
    M, mean, cov = merge_moments(
        [100, 300], [a.means_[0], b.means_[0]], [a.covariances_[0], b.covariances_[0]]
    )
    np.testing.assert_allclose(gmap.means_[0], mean)
    np.testing.assert_allclose(gmap.covariances_[0], cov)
    assert gmap.masses_[0] == M == 400
    # a stricter threshold keeps them apart
    strict = GaussianMixtureMap(merge_threshold=0.01, merge="nearest").add(a).add(b)
    assert strict.n_components_ == 2


def brute_force_targets(map_means, map_covs, means, covs, threshold):
    """Nearest map component within the Bhattacharyya threshold, by full search."""
    target = []
    for m, c in zip(means, covs):
        d = np.array(
            [
                gaussian_distance(m, c, mm, mc, "bhattacharyya")
                for mm, mc in zip(map_means, map_covs)
            ]
        )
        j = int(np.argmin(d))
        target.append(j if d[j] <= threshold else -1)
    return np.array(target)


@pytest.mark.parametrize("threshold", [0.2, 1.0, 5.0])
def test_kdtree_candidates_miss_no_pair(rng, threshold):
    m1, mu1, c1 = random_components(rng, 60)
    m2, mu2, c2 = random_components(rng, 40)
    gmap = GaussianMixtureMap(threshold, distance="bhattacharyya", merge="nearest")
    gmap.add_components(m1, mu1, c1).add_components(m2, mu2, c2)
    target = brute_force_targets(mu1, c1, mu2, c2, threshold)
    assert gmap.n_components_ == 60 + np.sum(target < 0)
    ref_masses = m1.copy()
    for j, t in enumerate(target):
        if t >= 0:
            ref_masses[t] += m2[j]
    np.testing.assert_allclose(gmap.masses_[:60], ref_masses)
    np.testing.assert_allclose(gmap.masses_[60:], m2[target < 0])


def test_pose_is_applied_to_models(rng):
    X = wall_points(rng, (0, 0, 2))
    frame = IHGaussianMixture().fit(X)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    pose[:3, 3] = [1.0, 2.0, 0.5]
    gmap = GaussianMixtureMap().add(frame, pose=pose)
    _, m, c = transform_params(frame.weights_, frame.means_, frame.covariances_, pose)
    np.testing.assert_allclose(gmap.means_, m)
    np.testing.assert_allclose(gmap.covariances_, c)


def test_depth_images_are_fitted_in_the_world_frame():
    depth = np.full((48, 64), 2000, dtype=np.uint16)
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, 1.0]
    gmap = GaussianMixtureMap(intrinsics="kinect").add(depth, pose=pose)
    np.testing.assert_allclose(gmap.means_[:, 2], 3.0, atol=1e-6)
    with pytest.raises(ValueError, match="needs camera intrinsics"):
        GaussianMixtureMap().add(depth)
    other = GaussianMixtureMap().add(depth, intrinsics="kinect")
    assert other.n_components_ >= 1


def test_model_bytes_and_sizes(rng):
    X = np.vstack([wall_points(rng, (0, 0, 2)), wall_points(rng, (3, 0, 2))])
    gmap = GaussianMixtureMap().add(IHGaussianMixture().fit(X))
    model = gmap.model_
    assert isinstance(model, IHGaussianMixture)
    assert model.score_samples(X).shape == (X.shape[0],)
    assert model.sample(10)[0].shape == (10, 3)
    blob = gmap.to_bytes()
    assert len(blob) == gmap.nbytes_ == 16 + 40 * gmap.n_components_
    w, m, c = from_bytes(blob)
    np.testing.assert_allclose(w, gmap.weights_, rtol=1e-6)
    assert gmap.model_ is model  # cached until the next add
    gmap.add(model)
    assert gmap.model_ is not model


def test_models_without_leaf_sizes_count_as_average_frames(rng):
    a = IHGaussianMixture().fit(wall_points(rng, (0, 0, 2), n=500))
    b = fitted_from_params(IHGaussianMixture, [1.0], [[9.0, 9.0, 9.0]], [np.eye(3) * 0.01])
    gmap = GaussianMixtureMap().add(a).add(b)
    assert gmap.masses_[-1] == pytest.approx(500.0)
    first = GaussianMixtureMap().add(b)
    assert first.masses_[0] == 1.0
    both = GaussianMixtureMap().add(gmap)  # another map: its masses
    np.testing.assert_allclose(both.masses_, gmap.masses_)


def test_errors(rng):
    gmap = GaussianMixtureMap()
    with pytest.raises(NotFittedError, match="add"):
        _ = gmap.model_
    assert not hasattr(gmap, "n_components_")
    frame = IHGaussianMixture().fit(wall_points(rng, (0, 0, 2)))
    for bad, match in (
        (1.0, "below 1"),
        (-0.1, "'merge_threshold' parameter .* must be a float in the range \\[0.0, inf\\)"),
        ("x", "'merge_threshold' parameter"),
    ):
        with pytest.raises(ValueError, match=match):
            GaussianMixtureMap(bad).add(frame)
    with pytest.raises(ValueError, match="'distance' parameter .* must be a str among"):
        GaussianMixtureMap(distance="kl").add(frame)
    GaussianMixtureMap(5.0, distance="bhattacharyya").add(frame)  # no upper bound
    with pytest.raises(ValueError, match="n_points must be a positive"):
        GaussianMixtureMap().add(frame, n_points=0)
    with pytest.raises(ValueError, match="masses must be"):
        GaussianMixtureMap().add_components([-1.0], [[0, 0, 0]], [np.eye(3)])
    two_d = fitted_from_params(IHGaussianMixture, [1.0], [[0.0, 0.0]], [np.eye(2)])
    with pytest.raises(ValueError, match="2 features; the map has 3"):
        GaussianMixtureMap().add(frame).add(two_d)


@pytest.mark.skipif(
    DATA is None or not (DATA / "tum_fr1_xyz").is_dir(),
    reason="shared TUM frames not found (set IHGMM_DATA)",
)
def test_tum_sequence_grows_sublinearly():
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.depth import DepthMapTransformer
    from sklearn_ihgmm.io import read_tum_folder

    with pytest.warns(UserWarning, match="missing"):
        frames = read_tum_folder(DATA / "tum_fr1_xyz")
    assert len(frames) == 30
    cam = Intrinsics.preset("tum_fr1")
    gmap = GaussianMixtureMap()
    total, counts = 0, []
    for f in frames:
        points = DepthMapTransformer.from_intrinsics(cam, pose=f.pose).fit_transform(f.depth)
        frame = IHGaussianMixture().fit(points)
        total += frame.n_components_
        counts.append(gmap.add(frame).n_components_)
    assert gmap.n_components_ < 0.6 * total
    assert counts[-1] - counts[19] < counts[9]  # the last 10 frames add less than the first 10


# ------------------------------------------------------- criterion-gated merges
def exact_model(X):
    """One Gaussian with the exact (biased) moments of X, and its point count."""
    model = fitted_from_params(IHGaussianMixture, [1.0], [X.mean(axis=0)], [np.cov(X.T, bias=True)])
    return model, X.shape[0]


def test_criterion_merge_is_the_moments_of_all_points(rng):
    # two frames of one wall, seen half overlapping: the criterion merges them, and the
    # merged Gaussian has exactly the mean and covariance of the two frames' points
    A = wall_points(rng, (0, 0, 2), n=400, size=(1.0, 1.0))
    B = wall_points(rng, (0.5, 0, 2), n=300, size=(1.0, 1.0))
    gmap = GaussianMixtureMap()
    for X in (A, B):
        model, n = exact_model(X)
        gmap.add(model, n_points=n)
    assert gmap.n_components_ == 1 and gmap.n_merged_ == 1
    both = np.vstack([A, B])
    np.testing.assert_allclose(gmap.means_[0], both.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(gmap.covariances_[0], np.cov(both.T, bias=True), atol=1e-12)
    assert gmap.masses_[0] == 700


def test_criterion_keeps_parallel_walls_apart(rng):
    # the same 3 mm thin wall seen again 1.5 cm (5 sigma) further: within the gate
    # (Hellinger 0.98), but E prefers two thin Gaussians to one 8 mm thick one
    walls = [
        exact_model(wall_points(rng, (0, 0, z), n=400, size=(1.0, 1.0)))[0] for z in (2.0, 2.015)
    ]
    assert (
        gaussian_distance(
            walls[0].means_[0],
            walls[0].covariances_[0],
            walls[1].means_[0],
            walls[1].covariances_[0],
        )
        < 0.99
    )
    gmap = GaussianMixtureMap().add(walls[0], n_points=400).add(walls[1], n_points=400)
    assert gmap.n_components_ == 2
    old = GaussianMixtureMap(0.99, merge="nearest").add(walls[0]).add(walls[1])
    assert old.n_components_ == 1


def tiled_wall_map(rng, n=5000, criterion="E"):
    """A 1 m x 1 m, 3 mm thin wall the map has watched long: four 0.5 m tiles of
    ``n`` points each, one exact Gaussian a tile; and the tiles' points."""
    tiles = [
        wall_points(rng, (x, y, 2.0), n=n, size=(0.5, 0.5)) for x in (0, 0.5) for y in (0, 0.5)
    ]
    gmap = GaussianMixtureMap(estimator=IHGaussianMixture(criterion=criterion))
    for X in tiles:
        gmap.add(*exact_model(X)[:1], n_points=X.shape[0])
    assert gmap.n_components_ == 4
    return gmap, tiles


def reobservation(rng, offset=0.0, n=6):
    """A few points of a 10 cm patch at the corner the four tiles share, ``offset``
    off the wall's plane."""
    return wall_points(rng, (0.45, 0.45, 2.0 + offset), n=n, size=(0.1, 0.1))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_reobservation_of_a_long_watched_wall_merges(seed, monkeypatch):
    # six new points of the same wall beside tiles of 5,000 points each: the context
    # test weighs each tile at most 5 times the new mass, and the new points go into
    # one tile with exactly the moments of the tile's and the new points together
    from sklearn_ihgmm.maps import _merge

    rng = np.random.default_rng(seed)
    gmap, tiles = tiled_wall_map(rng)
    new = reobservation(rng)
    gmap.add(exact_model(new)[0], n_points=new.shape[0])
    assert gmap.n_components_ == 4 and gmap.masses_.sum() == 20006
    (t,) = np.nonzero(gmap.masses_ == 5006)[0]
    both = np.vstack([tiles[t], new])
    np.testing.assert_allclose(gmap.means_[t], both.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(gmap.covariances_[t], np.cov(both.T, bias=True), atol=1e-12)
    # counted with the tiles' whole masses, the complexity term vanishes and the
    # re-observation is appended (the rule before the evidence was capped)
    monkeypatch.setattr(_merge, "CONTEXT_EVIDENCE", np.inf)
    gmap, _ = tiled_wall_map(np.random.default_rng(seed))
    assert gmap.add(exact_model(new)[0], n_points=new.shape[0]).n_components_ == 5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_small_patch_of_another_surface_stays_apart(seed):
    # the same patch 1.5 cm (5 sigma) off the long-watched 3 mm wall, as far as the
    # parallel walls above: a parallel surface, within the gate, kept on its own
    rng = np.random.default_rng(seed)
    gmap, _ = tiled_wall_map(rng)
    new = reobservation(rng, offset=0.015)
    assert gmap.add(exact_model(new)[0], n_points=new.shape[0]).n_components_ == 5
    np.testing.assert_allclose(gmap.means_[4], new.mean(axis=0), atol=1e-12)


@pytest.mark.parametrize("name", ["E", "aic", "bic"])
def test_kernel_and_python_paths_agree_on_a_reobservation(name):
    # the built-in criteria run in the numba kernel, a subclass through CandidateModel
    # in Python: the same evidence masses, the same merges, the same map
    from sklearn_ihgmm.criteria import BUILTIN_CRITERIA

    class InPython(BUILTIN_CRITERIA[name]):
        pass

    maps = []
    for criterion in (name, InPython()):
        rng = np.random.default_rng(0)
        gmap, _ = tiled_wall_map(rng, criterion=criterion)
        for offset in (0.0, 0.015):
            new = reobservation(rng, offset)
            gmap.add(exact_model(new)[0], n_points=new.shape[0])
        maps.append(gmap)
    assert maps[0].n_components_ == maps[1].n_components_
    assert maps[0].n_merged_ == maps[1].n_merged_ == (0 if name == "aic" else 1)
    np.testing.assert_array_equal(maps[0].masses_, maps[1].masses_)
    np.testing.assert_allclose(maps[0].means_, maps[1].means_, atol=1e-12)
    np.testing.assert_allclose(maps[0].covariances_, maps[1].covariances_, atol=1e-14)


def test_a_criterion_that_raises_leaves_the_map_unchanged(rng):
    from sklearn_ihgmm.criteria import Criterion

    class Fails(Criterion):
        def score(self, candidate):
            raise RuntimeError("boom")

    frame = IHGaussianMixture().fit(wall_points(rng, (0, 0, 2)))
    gmap = GaussianMixtureMap(estimator=IHGaussianMixture(criterion=Fails())).add(frame)
    before = (gmap.masses_, gmap.means_, gmap.covariances_, gmap.version_)
    with pytest.raises(RuntimeError, match="boom"):
        gmap.add(frame)
    for a, b in zip(before, (gmap.masses_, gmap.means_, gmap.covariances_, gmap.version_)):
        np.testing.assert_array_equal(a, b)


def test_merge_parameter_is_checked(rng):
    frame = IHGaussianMixture().fit(wall_points(rng, (0, 0, 2)))
    with pytest.raises(ValueError, match="'merge' parameter .* must be a str among"):
        GaussianMixtureMap(merge="mean").add(frame)
    with pytest.raises(ValueError, match="'voxel_size' parameter"):
        GaussianMixtureMap(voxel_size=0).partial_fit(frame)


def test_partial_fit_is_add(rng):
    frames = [IHGaussianMixture().fit(wall_points(rng, (0.3 * i, 0, 2))) for i in range(3)]
    a, b = GaussianMixtureMap(), GaussianMixtureMap()
    for f in frames:
        a.add(f)
        assert b.partial_fit(f) is b
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.covariances_, b.covariances_)
    assert a.version_ == b.version_ == 3


@pytest.fixture(scope="module")
def tum_world():
    """The 30 shared TUM frames fitted in the camera frame, posed; the world points."""
    if DATA is None or not (DATA / "tum_fr1_xyz").is_dir():
        pytest.skip("shared TUM frames not found (set IHGMM_DATA)")
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.depth import DepthMapTransformer, voxel_filter
    from sklearn_ihgmm.io import read_tum_folder

    with pytest.warns(UserWarning, match="missing"):
        frames = read_tum_folder(DATA / "tum_fr1_xyz")
    cam = Intrinsics.preset("tum_fr1")
    posed = [
        IHGaussianMixture()
        .fit(DepthMapTransformer.from_intrinsics(cam).fit_transform(f.depth))
        .apply_pose(f.pose)
        for f in frames
    ]
    world = voxel_filter(
        np.vstack(
            [
                DepthMapTransformer.from_intrinsics(
                    cam, voxel_size=None, pose=f.pose
                ).fit_transform(f.depth)
                for f in frames
            ]
        ),
        0.1,
    )
    return posed, world


def tum_map(posed, order=None, **kwargs):
    gmap = GaussianMixtureMap(**kwargs)
    for i in range(len(posed)) if order is None else order:
        gmap.add(posed[i])
    return gmap


@pytest.mark.slow
def test_tum_order_changes_r_by_at_most_001(tum_world):
    from sklearn_ihgmm.metrics import reconstruction_accuracy

    posed, world = tum_world
    r = [
        reconstruction_accuracy(world, tum_map(posed, order).model_)
        for order in (None, np.arange(30)[::-1], np.random.default_rng(1).permutation(30))
    ]
    assert max(r) - min(r) <= 0.01, r


@pytest.mark.slow
def test_tum_criterion_map_beats_the_gmmap_rule(tum_world):
    from sklearn_ihgmm.metrics import reconstruction_accuracy

    posed, world = tum_world
    new, old = tum_map(posed), tum_map(posed, merge="nearest")
    assert (
        reconstruction_accuracy(world, new.model_)
        > reconstruction_accuracy(world, old.model_) + 0.01
    )
    assert new.model_.score(world) > old.model_.score(world)


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="issue 12 target not met: measured R 0.920 and 0.25 nats/point against the "
    "refit's 0.978 and 1.02; a refit on every point the frames' models were fitted on "
    "scores 0.903 and 0.47 (bench_fusion.py reference rows, user guide)",
)
def test_tum_map_is_within_the_targets_of_a_refit(tum_world):
    from sklearn_ihgmm.metrics import reconstruction_accuracy

    posed, world = tum_world
    gmap, refit = tum_map(posed), IHGaussianMixture().fit(world)
    assert gmap.n_components_ <= 1.5 * refit.n_components_
    assert (
        reconstruction_accuracy(world, gmap.model_) >= reconstruction_accuracy(world, refit) - 0.02
    )
    assert gmap.model_.score(world) >= refit.score(world) - 0.15


def test_render_the_map_at_a_frame_pose(rng):
    from sklearn_ihgmm.render import render_depth

    frame = IHGaussianMixture().fit(wall_points(rng, (-0.7, -0.5, 2.0)))
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("y", 20, degrees=True).as_matrix()
    pose[:3, 3] = [0.5, -0.2, 0.3]
    gmap = GaussianMixtureMap().add(frame, pose=pose)
    cam = dict(fx=60.0, fy=60.0, cx=31.5, cy=23.5, width=64, height=48)
    at_pose = render_depth(gmap, **cam, pose=pose)
    own = render_depth(frame, **cam)  # the frame's model in its camera frame
    assert (own > 0).mean() > 0.3
    np.testing.assert_allclose(at_pose, own, atol=1e-9)


def test_the_kernel_and_the_python_criterion_path_agree(rng):
    # a subclass of EvaluationIndex is scored in Python through CandidateModel, the
    # built-in one in the numba kernel: the same merges, the same map
    from sklearn_ihgmm.criteria import EvaluationIndex

    class PythonE(EvaluationIndex):
        pass

    frames = [
        IHGaussianMixture().fit(
            np.vstack(
                [wall_points(rng, (0.3 * i, 0, 2), n=400), wall_points(rng, (0, 0.2 * i, 3), n=400)]
            )
        )
        for i in range(4)
    ]
    maps = [GaussianMixtureMap(estimator=IHGaussianMixture(criterion=c)) for c in ("E", PythonE())]
    for gmap in maps:
        for frame in frames:
            gmap.add(frame)
    assert maps[0].n_merged_ == maps[1].n_merged_ > 0
    assert maps[0].n_components_ == maps[1].n_components_
    np.testing.assert_allclose(maps[0].means_, maps[1].means_, atol=1e-12)
    np.testing.assert_allclose(maps[0].covariances_, maps[1].covariances_, atol=1e-14)
