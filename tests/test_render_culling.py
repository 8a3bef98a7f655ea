"""render_depth on an indexed map: only what meets the view is drawn, the image unchanged."""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklearn_ihgmm._kernels.render import meets_frustum
from sklearn_ihgmm.fusion import GaussianMixtureMap
from sklearn_ihgmm.render import _FRUSTUM_SLACK, _frustum, _visible_components, render_depth

CAM = dict(fx=30.0, fy=28.0, cx=20.5, cy=14.0, width=40, height=30)
CAMERA = (CAM["fx"], CAM["fy"], CAM["cx"], CAM["cy"], CAM["width"], CAM["height"])


class IndexedMixture:
    """A map's stand-in: its arrays and a brute-force ``components_in_box``."""

    def __init__(self, weights, means, covariances):
        self.weights_, self.means_, self.covariances_ = weights, means, covariances
        self.queries = 0

    def components_in_box(self, lower, upper):
        self.queries += 1
        sd = np.sqrt(np.diagonal(self.covariances_, axis1=1, axis2=2))
        lo, hi = self.means_ - 3.0 * sd, self.means_ + 3.0 * sd
        return np.flatnonzero(np.all((hi >= lower) & (lo <= upper), axis=1)).astype(np.int64)


def _pose(seed, position):
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    pose[:3, 3] = position
    return pose


def _covariances(rng, k, sizes):
    R = Rotation.random(k, random_state=int(rng.integers(1 << 31))).as_matrix()
    s = rng.uniform(*sizes, (k, 3)) ** 2 * rng.choice([1.0, 0.01], (k, 3))  # flat ones too
    return np.einsum("kij,kj,klj->kil", R, s, R)


def _scattered(rng, k, centre, half=6.0):
    means = centre + rng.uniform(-half, half, (k, 3))
    covs = _covariances(rng, k, (0.02, 0.6))
    covs[:5] *= 400.0  # a few huge ones: around the camera, across the near plane
    weights = rng.uniform(0.1, 1.0, k)
    return weights, means, covs


def _on_the_frustum(rng, pose, near, far, k_per_plane=40):
    """Components centred on each of the six planes of the view, or just off them."""
    corners, normals, offsets = _frustum(pose, CAMERA, near, far)
    means, covs = [], []
    for n, d in zip(normals, offsets):
        # points of the plane inside the view's box: project random box points onto it
        p = rng.uniform(corners.min(axis=0), corners.max(axis=0), (k_per_plane, 3))
        n_unit = n / np.linalg.norm(n)
        p -= ((p @ n - d) / np.linalg.norm(n))[:, None] * n_unit
        c = _covariances(rng, k_per_plane, (0.01, 0.3))
        sd = np.sqrt(np.einsum("i,kij,j->k", n_unit, c, n_unit))
        # centred on the plane, or 3 sd (the ellipsoid's reach) off it, to 1e-3 sd, each way
        off = rng.choice([0.0, 3.0 * (1 - 1e-3), 3.0 * (1 + 1e-3), -3.0 * (1 - 1e-3)], k_per_plane)
        means.append(p - (off * sd)[:, None] * n_unit)
        covs.append(c)
    means, covs = np.vstack(means), np.concatenate(covs)
    return rng.uniform(0.1, 1.0, means.shape[0]), means, covs


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_culled_image_is_identical(seed):
    rng = np.random.default_rng(seed)
    pose = _pose(seed, rng.uniform(-1, 1, 3))
    near, far = 0.05 * (seed + 1), 4.0
    parts = [_scattered(rng, 600, pose[:3, 3]), _on_the_frustum(rng, pose, near, far)]
    w, m, c = (np.concatenate(a) for a in zip(*parts))
    indexed = IndexedMixture(w, m, c)
    plain = SimpleNamespace(weights_=w, means_=m, covariances_=c)
    drawn = _visible_components(indexed, pose, CAMERA, near, far, 3.0)[0].shape[0]
    assert 0 < drawn < 0.6 * w.shape[0]  # culling does cut
    filled = 0
    for method in ("mode", "first", "entry"):
        for n_sigma in (3.0, 2.0):
            kw = dict(pose=pose, method=method, n_sigma=n_sigma, near=near, far=far, **CAM)
            culled = render_depth(indexed, **kw)
            np.testing.assert_array_equal(culled, render_depth(plain, **kw))
            filled += np.count_nonzero(culled)
    assert indexed.queries == 6 + 1
    assert filled > 0


def test_straddling_components_are_drawn_as_without_culling():
    rng = np.random.default_rng(7)
    pose = _pose(7, [0.3, -0.2, 1.0])
    near, far = 0.5, 3.0
    w, m, c = _on_the_frustum(rng, pose, near, far, k_per_plane=150)
    kw = dict(pose=pose, near=near, far=far, **CAM)
    culled = render_depth(IndexedMixture(w, m, c), **kw)
    np.testing.assert_array_equal(
        culled, render_depth(SimpleNamespace(weights_=w, means_=m, covariances_=c), **kw)
    )
    assert np.count_nonzero(culled) > 0.3 * culled.size
    # each plane's components alone (across it, or just beyond): the same image
    for plane in range(6):
        part = slice(150 * plane, 150 * (plane + 1))
        alone = IndexedMixture(w[part], m[part], c[part])
        plain = SimpleNamespace(weights_=w[part], means_=m[part], covariances_=c[part])
        np.testing.assert_array_equal(render_depth(alone, **kw), render_depth(plain, **kw))


def test_frustum_test_keeps_every_component_a_point_of_which_is_in_view():
    """Monte Carlo: points drawn in each ellipsoid; one in the view means it is kept."""
    rng = np.random.default_rng(3)
    pose = _pose(3, [0.0, 0.0, 0.0])
    near, far = 0.2, 3.0
    w, m, c = (
        np.concatenate(a)
        for a in zip(_scattered(rng, 300, 0.0, half=4.0), _on_the_frustum(rng, pose, near, far))
    )
    _, normals, offsets = _frustum(pose, CAMERA, near, far)
    kept = set(meets_frustum(m, c, normals, offsets, 3.0, _FRUSTUM_SLACK).tolist())
    L = np.linalg.cholesky(c)
    u = rng.normal(size=(2000, 3))
    u *= (rng.uniform(size=2000) ** (1 / 3) / np.linalg.norm(u, axis=1))[:, None]
    u[:500] /= np.linalg.norm(u[:500], axis=1)[:, None]  # and on the surface
    R, t = pose[:3, :3], pose[:3, 3]
    fx, fy, cx, cy, width, height = CAMERA
    seen = 0
    for k in range(m.shape[0]):
        p = (m[k] + 3.0 * u @ L[k].T - t) @ R  # camera frame
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uu, vv = cx + fx * p[:, 0] / z, cy + fy * p[:, 1] / z
        inside = (z >= near) & (z <= far) & (uu >= 0) & (uu <= width - 1) & (vv >= 0)
        inside &= vv <= height - 1
        if inside.any():
            seen += 1
            assert k in kept
    assert 0 < seen <= len(kept) < m.shape[0]


def test_far_limit():
    rng = np.random.default_rng(5)
    pose = _pose(5, [0.0, 0.0, 0.0])
    w, m, c = _scattered(rng, 400, 0.0)
    plain = SimpleNamespace(weights_=w, means_=m, covariances_=c)
    d = render_depth(plain, pose=pose, far=2.5, **CAM)
    assert d.max() <= 2.5 and np.count_nonzero(d) > 0
    assert (render_depth(plain, pose=pose, **CAM) > 2.5).any()
    np.testing.assert_array_equal(
        render_depth(plain, pose=pose, **CAM), render_depth(plain, pose=pose, far=1e9, **CAM)
    )
    with pytest.raises(ValueError, match="far must be greater than near"):
        render_depth(plain, pose=pose, near=1.0, far=0.5, **CAM)
    with pytest.raises(ValueError, match="far must be finite"):
        render_depth(plain, pose=pose, far=np.inf, **CAM)
    with pytest.raises(ValueError, match="far must be a real number"):
        render_depth(plain, pose=pose, far="10", **CAM)


def test_nothing_in_view_and_no_pose():
    rng = np.random.default_rng(9)
    w, m, c = _scattered(rng, 200, np.array([50.0, 0.0, 0.0]), half=2.0)  # all behind x = 48
    indexed = IndexedMixture(w, m, c)
    pose = _pose(0, [0.0, 0.0, 0.0])
    pose[:3, :3] = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]  # looking along -x
    assert not render_depth(indexed, pose=pose, far=10.0, **CAM).any()
    plain = SimpleNamespace(weights_=w, means_=m - [50.0, 0.0, -3.0], covariances_=c)
    indexed = IndexedMixture(plain.weights_, plain.means_, c)
    np.testing.assert_array_equal(
        render_depth(indexed, far=6.0, **CAM), render_depth(plain, far=6.0, **CAM)
    )


@pytest.mark.skipif(
    not hasattr(GaussianMixtureMap, "components_in_box"), reason="the map has no index yet"
)
def test_map_renders_as_its_model():
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.datasets import building_path, make_building, make_depth_sequence

    floor = make_building(1, seed=0)
    poses = building_path(floor, 40, fps=2.0)
    data = make_depth_sequence(40, width=80, height=60, scene=floor, poses=poses, seed=0)
    intr = Intrinsics(data.fx, data.fy, data.cx, data.cy, data.depth_scale)
    gmap = GaussianMixtureMap(intrinsics=intr)
    for depth, pose in zip(data.depth, data.poses):
        gmap.add(depth, pose)
    cam = dict(fx=data.fx, fy=data.fy, cx=data.cx, cy=data.cy, width=80, height=60)
    for pose in poses[::7]:
        np.testing.assert_array_equal(
            render_depth(gmap, pose=pose, far=4.0, **cam),
            render_depth(gmap.model_, pose=pose, far=4.0, **cam),
        )


@pytest.mark.parametrize("weights", ["mass", "surface"])
def test_a_map_gives_the_weights_of_the_drawn_components_only(weights):
    """The drawn components' weights from a map: those of normalising all of weights_
    two or three times (the stand-in's, which reads weights_), bit for bit, without
    reading weights_ (once the view's sums are kept for the map's version)."""
    rng = np.random.default_rng(7)
    pose = _pose(3, rng.uniform(-1, 1, 3))
    w, m, c = _scattered(rng, 800, pose[:3, 3])
    gmap = GaussianMixtureMap(weights=weights).add_components(w * 100.0, m, c)
    stand_in = IndexedMixture(gmap.weights_, gmap.means_, gmap.covariances_)
    for p in (pose, None):
        got = _visible_components(gmap, p, CAMERA, 0.1, 4.0, 3.0)
        ref = _visible_components(stand_in, p, CAMERA, 0.1, 4.0, 3.0)
        for a, b in zip(got, ref):
            np.testing.assert_array_equal(a, b)
    calls = []
    original = GaussianMixtureMap._weights
    try:
        GaussianMixtureMap._weights = lambda self: calls.append(1) or original(self)
        _visible_components(gmap, pose, CAMERA, 0.1, 4.0, 3.0)
        assert calls == []  # the same version: nothing of the map's size read again
        gmap.add_components(w[:5] * 100.0, m[:5] + 50.0, c[:5])  # a new version
        again = _visible_components(gmap, pose, CAMERA, 0.1, 4.0, 3.0)
        assert calls == [1]
    finally:
        GaussianMixtureMap._weights = original
    stand_in = IndexedMixture(gmap.weights_, gmap.means_, gmap.covariances_)
    np.testing.assert_array_equal(
        again[0], _visible_components(stand_in, pose, CAMERA, 0.1, 4.0, 3.0)[0]
    )
