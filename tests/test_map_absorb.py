"""The absorption test of GaussianMixtureMap(merge="criterion"): a new component that
the map already covers is absorbed, against mixture moments computed here."""

import numpy as np
import pytest

from sklearn_ihgmm.maps import GaussianMixtureMap


def mixture_moments(masses, means, covs):
    """Total mass, mean and covariance of the mass-weighted mixture (numpy, by hand)."""
    w = masses / masses.sum()
    mu = w @ means
    dev = means - mu
    cov = (w[:, None, None] * (covs + dev[:, :, None] * dev[:, None, :])).sum(axis=0)
    return masses.sum(), mu, cov


def fuse(map_parts, new_part, **kwargs):
    kwargs.setdefault("absorb", 3.0)  # the radius these tests are about (off by default)
    gmap = GaussianMixtureMap(**kwargs).add_components(*map_parts)
    version = gmap.version_
    return gmap.add_components(*new_part), version


def slab(x, sd):
    return [x, 0.0, 2.0], np.diag(np.square(sd))


# a fat component seen in many frames (as the map grows one from far views), and a
# thin small one inside it, 1.5 sigma off its centre, that the criterion keeps apart
FAT = [np.array([3000.0]), *[np.array([a]) for a in slab(0.0, (0.2, 0.2, 0.05))]]
THIN = [np.array([5.0]), *[np.array([a]) for a in slab(0.3, (0.05, 0.03, 0.001))]]


def test_a_thin_component_inside_a_fat_one_is_absorbed():
    kept, _ = fuse(FAT, THIN, absorb=None)
    assert kept.n_components_ == 2  # neither the pair test nor the context test merges
    gmap, _ = fuse(FAT, THIN)
    assert gmap.n_components_ == 1 and gmap.n_merged_ == 1
    M, mu, cov = mixture_moments(kept.masses_, kept.means_, kept.covariances_)
    assert gmap.masses_[0] == M == 3005.0
    np.testing.assert_allclose(gmap.means_[0], mu, rtol=0, atol=1e-12)
    np.testing.assert_allclose(gmap.covariances_[0], cov, rtol=0, atol=1e-12)


def two_tiles():
    """Two map components side by side on a wall, and a new one across their seam."""
    means = np.array([[-0.4, 0.0, 2.0], [0.4, 0.0, 2.0]])
    covs = np.array([np.diag(np.square((0.2, 0.2, 0.05)))] * 2)
    new = [
        np.array([11.0]),
        np.array([[0.0, 0.05, 2.0]]),
        np.diag(np.square((0.15, 0.03, 0.001)))[None],
    ]
    return [np.array([3000.0, 2500.0]), means, covs], new


def test_a_component_across_two_is_shared_between_them(monkeypatch):
    from sklearn_ihgmm.maps import _merge

    # the context test with the tiles' whole masses keeps the new component apart
    # (with each tile weighed at most CONTEXT_EVIDENCE times the new mass, it merges
    # it into one tile): the absorption test alone decides here
    monkeypatch.setattr(_merge, "CONTEXT_EVIDENCE", np.inf)
    tiles, new = two_tiles()
    kept, _ = fuse(tiles, new, absorb=None)
    assert kept.n_components_ == 3
    gmap, version = fuse(tiles, new)
    assert gmap.n_components_ == 2 and gmap.n_merged_ == 1
    gained = gmap.masses_ - tiles[0]
    assert np.all(gained > 0) and gained.sum() == pytest.approx(11.0, abs=1e-12)
    # the map as a whole holds exactly what appending the component gives
    for got, ref in zip(
        mixture_moments(gmap.masses_, gmap.means_, gmap.covariances_),
        mixture_moments(kept.masses_, kept.means_, kept.covariances_),
    ):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    # both rows are changed in this version: a delta carries both
    receiver = GaussianMixtureMap().add_components(*tiles)
    receiver.apply_delta(gmap.delta(version))
    for name in ("masses_", "means_", "covariances_"):
        np.testing.assert_array_equal(getattr(receiver, name), getattr(gmap, name))
    assert np.all(gmap._changed == gmap.version_)


def test_a_component_reaching_beyond_the_map_is_appended():
    # the thin component moved 0.35 m further along the wall: its proxies reach 3.8
    # sigma out of the fat component's centre, so it adds surface and is kept
    moved = [THIN[0], THIN[1] + [0.35, 0.0, 0.0], THIN[2]]
    gmap, _ = fuse(FAT, moved)
    assert gmap.n_components_ == 2
    wider, _ = fuse(FAT, moved, absorb=5.0)  # a larger radius takes it in
    assert wider.n_components_ == 1


def test_free_space_is_not_absorbed_into_surfaces():
    gmap = GaussianMixtureMap().add_components(*FAT)
    gmap._add_components(
        *THIN, gmap._bhattacharyya_threshold(), kinds=np.array([1], dtype=np.uint8)
    )
    assert gmap.n_components_ == 1 and gmap.n_free_components_ == 1
    assert gmap.masses_[0] == 3000.0


@pytest.mark.parametrize("absorb", [0, -1.0, "3", np.inf])
def test_absorb_is_checked(absorb):
    with pytest.raises(ValueError, match="'absorb' parameter"):
        GaussianMixtureMap(absorb=absorb).add_components(*FAT)


@pytest.mark.parametrize("d", [2, 4, 5])
def test_the_criterion_merges_in_any_dimension(d):
    """The pair and context tests score d + 1 proxy points at the least (d of them
    span no d-dimensional covariance): a small Gaussian inside a large one merges into
    it with the moments of both, a far one stays apart, in 2, 4 and 5 dimensions."""
    cov = 0.01 * np.eye(d)
    gmap = GaussianMixtureMap(absorb=None).add_components([1000.0], np.zeros((1, d)), cov[None])
    gmap.add_components([3.0], np.full((1, d), 0.01), 0.5 * cov[None])
    gmap.add_components([50.0], np.full((1, d), 5.0), cov[None])
    assert gmap.n_components_ == 2
    M, mu, c = mixture_moments(
        np.array([1000.0, 3.0]),
        np.array([np.zeros(d), np.full(d, 0.01)]),
        np.array([cov, 0.5 * cov]),
    )
    np.testing.assert_allclose(gmap.masses_, [M, 50.0])
    np.testing.assert_allclose(gmap.means_[0], mu, rtol=0, atol=1e-15)
    np.testing.assert_allclose(gmap.covariances_[0], c, rtol=1e-12, atol=1e-18)


def own_distances(X, mean, cov):
    """Squared Mahalanobis distances of points X to a map component (numpy, by hand)."""
    dev = X - mean
    return np.einsum("ij,jk,ik->i", dev, np.linalg.inv(cov), dev)


def proxies(mass, mean, cov):
    from sklearn_ihgmm.maps._patterns import unit_pattern

    n = min(128, max(4, int(mass + 0.5)))
    return mean + unit_pattern(n) @ np.linalg.cholesky(cov).T


# a wall seen in many frames, 1 cm thick
WALL = [np.array([3000.0]), np.zeros((1, 3)), np.diag(np.square((0.3, 0.3, 0.01)))[None]]


@pytest.mark.parametrize(
    "moved",
    [
        [0.95, 0.05, 0.0],  # along the wall beyond its 3-sigma edge: new surface
        [0.1, 0.05, 0.06],  # 6 sigma off the wall: a distinct parallel surface
    ],
)
def test_new_surface_beside_a_thin_one_stays_apart(moved):
    new = [np.array([5.0]), np.array([moved]), np.diag(np.square((0.05, 0.03, 0.001)))[None]]
    X = proxies(new[0][0], new[1][0], new[2][0])
    assert np.sqrt(own_distances(X, WALL[1][0], WALL[2][0]).max()) > 3.0
    gmap, _ = fuse(WALL, new)
    assert gmap.n_components_ == 2
    assert gmap.masses_[0] == WALL[0][0]


def test_absorption_against_brute_force_over_proxies():
    """Random map components and new ones: a new component is absorbed exactly when
    all its proxies lie within the radius of some candidate (each in its own metric),
    each share goes to the nearest candidate, and the map keeps the moments of
    appending the absorbed components."""
    from sklearn_ihgmm.maps._merge import absorb_covered

    rng = np.random.default_rng(0)

    def random_covs(k, scale):
        A = rng.normal(size=(k, 3, 3)) * scale
        return np.einsum("kij,klj->kil", A, A) + 1e-4 * np.eye(3)

    n_map, n_new, radius = 12, 40, 2.5
    map_m = rng.uniform(50, 500, n_map)
    map_mu = rng.uniform(-0.3, 0.3, (n_map, 3))
    map_c = random_covs(n_map, 0.15)
    m = rng.uniform(3, 30, n_new)
    mu = rng.uniform(-0.3, 0.3, (n_new, 3))
    c = random_covs(n_new, 0.03)
    cand_new = np.repeat(np.arange(n_new), 3)
    cand_map = np.concatenate([rng.choice(n_map, 3, replace=False) for _ in range(n_new)])
    state = (map_m.copy(), map_mu.copy(), map_c.copy())
    target = np.full(n_new, -1, dtype=np.int64)
    absorb_covered(state, m, mu, c, (cand_new, cand_map), target, radius)

    ref_m, ref_mu, ref_c = map_m.copy(), map_mu.copy(), map_c.copy()
    absorbed = np.zeros(n_new, dtype=bool)
    for j in range(n_new):
        cands = cand_map[cand_new == j]
        X = proxies(m[j], mu[j], c[j])
        d2 = np.array([own_distances(X, ref_mu[t], ref_c[t]) for t in cands])
        if d2.min(axis=0).max() > radius**2:
            continue
        absorbed[j] = True
        owner = d2.argmin(axis=0)
        for pos, t in enumerate(cands):
            share = X[owner == pos]
            if share.shape[0] == 0:
                continue
            share_c = np.cov(share.T, bias=True) if share.shape[0] > 1 else np.zeros((3, 3))
            ref_m[t], ref_mu[t], ref_c[t] = mixture_moments(
                np.array([ref_m[t], m[j] * share.shape[0] / X.shape[0]]),
                np.array([ref_mu[t], share.mean(axis=0)]),
                np.array([ref_c[t], share_c]),
            )
    assert 0 < absorbed.sum() < n_new  # both outcomes are exercised
    np.testing.assert_array_equal(target >= 0, absorbed)
    np.testing.assert_allclose(state[0], ref_m, rtol=1e-12)
    np.testing.assert_allclose(state[1], ref_mu, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state[2], ref_c, rtol=0, atol=1e-12)
    # the map as a whole holds what appending the absorbed components would give
    everything = mixture_moments(
        np.r_[map_m, m[absorbed]], np.r_[map_mu, mu[absorbed]], np.r_[map_c, c[absorbed]]
    )
    for got, ref in zip(mixture_moments(*state), everything):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
