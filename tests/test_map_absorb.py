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
