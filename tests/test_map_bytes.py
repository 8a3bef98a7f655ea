"""A map's own record (``GaussianMixtureMap.to_bytes`` / ``from_bytes``) with free space.

Records without free space keep their bytes (golden files written before free space);
a map with free space comes back with its kinds, masses, means and covariances, and its
occupancy answers within the bound its precision allows (checked with scipy's
densities, not with the map's own kernels).
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from sklearn_ihgmm import IHGaussianMixture, _wire
from sklearn_ihgmm._quantized import check_block
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.maps import GaussianMixtureMap
from sklearn_ihgmm.maps._map import FREE as FREE_KIND

DATA = Path(__file__).parent / "data"
FREE = {"margin": 0.05, "tile": 40}


def _golden_map():
    """The map of tests/data/map_without_free_space_*.ihgm (written before free space)."""
    covs = np.array([np.diag([0.04, 0.01, 1e-4]), np.diag([0.02, 0.03, 2e-4]), np.eye(3) * 0.01])
    means = [[0, 0, 2.0], [1.0, 0.5, 2.2], [-1, 1, 1.5]]
    return GaussianMixtureMap().add_components([30.0, 50.0, 20.0], means, covs)


@pytest.fixture(scope="module")
def room_map():
    """Three frames of the synthetic room, fused with their free space."""
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(3, width=160, height=120, seed=4)
    cam = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    gmap = GaussianMixtureMap(intrinsics=cam)
    for depth, pose in zip(seq.depth, seq.poses):
        gmap.add(depth, pose=pose, free_space=FREE)
    assert gmap.n_free_components_ > 5 and gmap.n_components_ > 5
    return gmap, seq


@pytest.mark.parametrize("precision", ["float32", "quantized"])
def test_records_without_free_space_keep_their_bytes(precision):
    golden = (DATA / f"map_without_free_space_{precision}.ihgm").read_bytes()
    gmap = _golden_map()
    assert gmap.to_bytes(precision) == golden
    # the mixture path of the record, as every version wrote it
    assert golden == _wire.to_bytes(gmap.weights_, gmap.means_, gmap.covariances_, precision)
    assert golden[8 if precision == "quantized" else 7] == 0  # no flag, no free space
    w, m, c = _wire.from_bytes(golden)
    atol = 1e-6 if precision == "float32" else 1e-3
    np.testing.assert_allclose(m, gmap.means_, atol=atol)
    np.testing.assert_allclose(w, gmap.weights_, atol=atol)
    # read as a map: the same components, all occupied, their weights as masses
    copy = GaussianMixtureMap.from_bytes(golden)
    assert copy.n_free_components_ == 0 and copy.n_components_ == 3
    np.testing.assert_array_equal(copy.means_, m)
    np.testing.assert_array_equal(copy.covariances_, c)
    np.testing.assert_allclose(copy.masses_, w, rtol=1e-6)


def _as_queried(covs, free, thickness=0.02):
    """The covariances the occupancy queries use: occupied ones at least ``thickness``
    thick (eigenvalues floored at its square, by numpy's eigh)."""
    out = covs.copy()
    lam, vec = np.linalg.eigh(covs[~free])
    out[~free] = np.einsum("kij,kj,klj->kil", vec, np.maximum(lam, thickness**2), vec)
    return out


def _reaching(means, covs, X, reach):
    """Squared Mahalanobis distances (n_points, K) and scipy's densities."""
    d2 = np.stack([np.einsum("ni,ij,nj->n", X - m, np.linalg.inv(c), X - m)
                   for m, c in zip(means, covs)], axis=1)  # fmt: skip
    dens = np.stack(
        [multivariate_normal(m, c).pdf(X) for m, c in zip(means, covs)], axis=1
    ).reshape(X.shape[0], -1)
    return d2, dens


@pytest.mark.parametrize(
    "precision, largest_error", [("float64", 1e-12), ("float32", 5e-4), ("quantized", 0.15)]
)
def test_a_map_with_free_space_round_trips(room_map, precision, largest_error):
    gmap, seq = room_map
    blob = gmap.to_bytes(precision)
    header = _wire.read_header(blob)
    assert header.version == 2 and blob[8] & 0x80  # flag bit 7: the free-space block
    assert header.n_components == gmap.n_components_ + gmap.n_free_components_
    if precision == "float32":
        assert (
            len(blob)
            == gmap.nbytes_
            == 24 + (header.n_components + 7) // 8 + 40 * (header.n_components)
        )
    copy = GaussianMixtureMap.from_bytes(blob)
    np.testing.assert_array_equal(copy._kinds, gmap._kinds)
    assert copy.n_free_components_ == gmap.n_free_components_
    masses, means, covs = gmap._masses, gmap._means, gmap._covs
    if precision == "quantized":  # the record's grid: half a step of mass and of mean
        block = blob[24 + (header.n_components + 7) // 8 :][:52]
        _, step, _, _, mass_step = check_block(block)
        assert np.all(np.abs(copy._masses - masses) <= mass_step / 2 * (1 + 1e-6))
        assert np.all(np.abs(copy._means - means) <= step / 2 * (1 + 1e-6) + 1e-12)
        rel_cov = 2e-3  # 11-bit log-variances, 14-bit quaternions
    else:
        eps = {"float64": 1e-15, "float32": 6e-8}[precision]
        np.testing.assert_allclose(copy._masses, masses, rtol=eps)
        np.testing.assert_allclose(copy._means, means, rtol=0, atol=eps * np.abs(means).max())
        rel_cov = 10 * eps
    scale = np.abs(covs).max(axis=(1, 2))[:, None, None]
    assert np.all(np.abs(copy._covs - covs) <= rel_cov * scale)

    # occupancy: where the same components reach a point (Mahalanobis <= 3, GMMap's
    # reach), p = (prior/2 + sum W g o) / (prior + sum W g) moves by at most
    # 2 e / (1 - e) when every term W g moves by a relative e at most
    rng = np.random.default_rng(0)
    lo, hi = (gmap._means.min(0) - 0.5, gmap._means.max(0) + 0.5)
    X = rng.uniform(lo, hi, (1500, 3))
    free = gmap._kinds == FREE_KIND
    d2, dens = _reaching(means, _as_queried(covs, free), X, 3.0)
    d2c, densc = _reaching(copy._means, _as_queried(copy._covs, free), X, 3.0)
    same = np.all((d2 <= 9.0) == (d2c <= 9.0), axis=1)
    assert same.mean() > 0.95
    reached = (d2 <= 9.0) & same[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(copy._masses * densc - masses * dens) / (masses * dens)
    e = np.where(reached, rel, 0.0).max(axis=1)
    assert e.max() < largest_error
    p, q = gmap.occupancy(X[same]), copy.occupancy(X[same])
    assert np.all(np.abs(q - p) <= 2 * e[same] / (1 - e[same]) + 1e-12)
    assert np.any(p < 0.2) and np.any(p > 0.8) and np.any(p == 0.5)  # all three kinds


def test_mixture_readers_take_the_surfaces(room_map):
    gmap, _ = room_map
    blob = gmap.to_bytes()
    w, m, c, header = _wire.from_bytes(blob, return_header=True)
    np.testing.assert_array_equal(header.free, gmap._kinds == 1)
    np.testing.assert_allclose(m, gmap.means_, rtol=0, atol=1e-6)
    np.testing.assert_allclose(w, gmap.weights_, rtol=1e-6)  # weights="mass"
    model = IHGaussianMixture.from_bytes(blob)
    assert model.n_components_ == gmap.n_components_
    # the map read back: its mixture is the same surfaces
    copy = GaussianMixtureMap.from_bytes(blob)
    np.testing.assert_array_equal(copy.means_, m)
    np.testing.assert_allclose(copy.weights_, w, rtol=1e-12)


def test_refusals_name_the_fix(room_map):
    gmap, _ = room_map

    def record(masses, free):
        k = len(masses)
        body = _wire.encode_components(masses, np.c_[np.zeros((k, 2)), np.arange(k)],
                                       np.tile(np.eye(3) * 0.01, (k, 1, 1)))  # fmt: skip
        return _wire.pack_record("mixture", body, precision="float32", n_features=3,
                                 n_components=k, free=free)  # fmt: skip

    big = GaussianMixtureMap.from_bytes(record([7e4, 1e5], [False, True]))
    with pytest.raises(ValueError, match="exceeds float16's range.*'float32' or 'quantized'"):
        big.to_bytes("float16")
    assert len(big.to_bytes("quantized")) == 24 + 1 + 52 + 2 * 16
    free_only = record([1.0], [True])
    with pytest.raises(ValueError, match="free space only .* GaussianMixtureMap.from_bytes"):
        _wire.from_bytes(free_only)
    assert GaussianMixtureMap.from_bytes(free_only).n_free_components_ == 1
    with pytest.raises(ValueError, match="not a mixture record"):
        GaussianMixtureMap.from_bytes(gmap.delta(0))
    with pytest.raises(ValueError, match="CRC-32 mismatch"):
        blob = bytearray(gmap.to_bytes())
        blob[-1] ^= 1
        GaussianMixtureMap.from_bytes(bytes(blob))
