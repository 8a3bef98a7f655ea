"""Tests of sklearn_ihgmm.datasets (synthetic rooms, camera paths, depth rendering)."""

import itertools

import numpy as np
import pytest
import trimesh

from sklearn_ihgmm import datasets as D
from sklearn_ihgmm._scene import _CLEARANCE, _track_points

from .conftest import voxel_reference

W, H = 80, 60
INTR = {"fx": 66.0, "fy": 66.0, "cx": 39.5, "cy": 29.5}  # ~62 deg horizontal FOV, like a Kinect
KINECT = {"fx": 525.0, "fy": 525.0, "cx": 39.5, "cy": 29.5}  # Kinect focal length (for its noise)


def depth_to_points_reference(depth, fx, fy, cx, cy, depth_scale=1000.0, pose=None):
    """Back-project the valid pixels of ``depth`` (camera frame, or world with ``pose``)."""
    depth = np.asarray(depth)
    v, u = np.nonzero(depth)
    z = depth[v, u].astype(np.float64) / depth_scale
    points = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=-1)
    if pose is not None:
        pose = np.asarray(pose, dtype=np.float64)
        points = points @ pose[:3, :3].T + pose[:3, 3]
    return points


@pytest.fixture(scope="module")
def scene():
    return D.make_indoor_scene(seed=0)


@pytest.fixture(scope="module")
def poses():
    return D.camera_path(900, seed=0)[::100]


def _has_ray_backend():
    if trimesh.ray.has_embree:
        return True
    try:
        import rtree  # noqa: F401
    except ImportError:
        return False
    return True


# --------------------------------------------------------------------------- #
# Reference geometry, independent of the package's renderer
# --------------------------------------------------------------------------- #
def _reference_ray_cast(mesh, pose, *, fx, fy, cx, cy, width, height, chunk=256):
    """Brute-force Moller-Trumbore: depth along the optical axis, 0 = miss."""
    tris = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    a, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    d_cam = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], -1).reshape(-1, 3)
    dirs = d_cam @ pose[:3, :3].T  # camera z component is 1, so t == depth
    tvec = pose[:3, 3] - a  # (m, 3): every ray starts at the camera centre
    qvec = np.cross(tvec, e1)
    out = np.zeros(len(dirs))
    for s in range(0, len(dirs), chunk):
        d = dirs[s : s + chunk, None, :]
        pvec = np.cross(d, e2)
        det = np.sum(e1 * pvec, -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            bu = np.sum(tvec * pvec, -1) * inv
            bv = np.sum(d * qvec, -1) * inv
            t = np.sum(e2 * qvec, -1) * inv
        hit = (np.abs(det) > 1e-12) & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > 1e-6)
        t = np.where(hit, t, np.inf).min(axis=1)
        out[s : s + chunk] = np.where(np.isfinite(t), t, 0.0)
    return out.reshape(height, width)


def _distance_to_mesh(points, mesh, chunk=64):
    """Exact unsigned distance from each point to the nearest triangle."""
    tris = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    keep = norm > 1e-14
    a, b, c, n = a[keep], b[keep], c[keep], n[keep] / norm[keep, None]

    def seg(p, s0, s1):
        e = s1 - s0
        t = np.clip(np.sum((p - s0) * e, -1) / np.sum(e * e, -1), 0.0, 1.0)
        return np.linalg.norm(p - (s0 + t[..., None] * e), axis=-1)

    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        p = points[s : s + chunk, None, :]
        h = np.sum((p - a) * n, -1)
        q = p - h[..., None] * n
        inside = (
            (np.sum(np.cross(b - a, q - a) * n, -1) >= 0)
            & (np.sum(np.cross(c - b, q - b) * n, -1) >= 0)
            & (np.sum(np.cross(a - c, q - c) * n, -1) >= 0)
        )
        edges = np.minimum(np.minimum(seg(p, a, b), seg(p, b, c)), seg(p, c, a))
        out[s : s + chunk] = np.where(inside, np.abs(h), edges).min(axis=1)
    return out


def _wall(depth, half=50.0):
    """A fronto-parallel square at camera depth ``depth`` (identity pose)."""
    v = [[-half, -half, depth], [half, -half, depth], [half, half, depth], [-half, half, depth]]
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


def _n_voxels(points, size=0.1):
    return len(np.unique(np.floor(points / size), axis=0))


# --------------------------------------------------------------------------- #
# Scene
# --------------------------------------------------------------------------- #
def test_scene_is_deterministic():
    a, b = D.make_indoor_scene(seed=3), D.make_indoor_scene(seed=3)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    c = D.make_indoor_scene(seed=4)
    assert a.vertices.shape != c.vertices.shape or not np.array_equal(a.vertices, c.vertices)


def test_scene_structure(scene):
    assert isinstance(scene, trimesh.Trimesh)
    np.testing.assert_allclose(scene.bounds, [[0, 0, 0], [6, 5, 3]], atol=1e-12)
    assert 500 < len(scene.faces) < 5000
    parts = scene.metadata["parts"]
    assert parts[0][1] == 0 and parts[-1][2] == len(scene.faces)
    assert all(p[2] == q[1] for p, q in itertools.pairwise(parts))
    kinds = [k for k, _, _ in parts]
    assert kinds.count("wall") == 4 and kinds.count("box") == 6 and kinds.count("cylinder") == 3
    assert kinds.count("sphere") == 3 and kinds.count("trunk") == kinds.count("crown") == 2
    # objects stand on the floor, inside the room and clear of the camera track
    track = _track_points(scene.bounds)
    for kind, f0, f1 in parts:
        if kind in ("floor", "wall", "ceiling"):
            continue
        v = scene.vertices[np.unique(scene.faces[f0:f1])]
        assert v[:, 2].min() >= -1e-9 and v[:, 2].max() <= 3.0
        assert v[:, :2].min() > 0 and np.all(v[:, :2].max(0) < [6, 5])
        d = np.hypot(*(v[:, None, :2] - track[None]).T).min()
        assert d > _CLEARANCE


def test_scene_options():
    empty = D.make_indoor_scene(n_boxes=0, n_cylinders=0, n_spheres=0, n_trees=0, ceiling=False)
    assert len(empty.faces) == 10  # floor + 4 walls
    big = D.make_indoor_scene(room_size=(8.0, 7.0, 2.5), n_boxes=10, seed=1)
    np.testing.assert_allclose(big.bounds[1], [8.0, 7.0, 2.5])
    with pytest.raises(ValueError, match="could not place"):
        D.make_indoor_scene(room_size=(2.0, 2.0, 2.0), n_boxes=20)
    with pytest.raises(ValueError):
        D.make_indoor_scene(room_size=(6.0, -1.0, 3.0))
    with pytest.raises(TypeError):
        D.make_indoor_scene(n_boxes=2.5)


# --------------------------------------------------------------------------- #
# Camera path
# --------------------------------------------------------------------------- #
def test_camera_path_rigid_and_smooth():
    P = D.camera_path(300, seed=2)
    assert P.shape == (300, 4, 4) and P.dtype == np.float64
    R = P[:, :3, :3]
    np.testing.assert_allclose(
        R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_array_equal(P[:, 3], np.broadcast_to([0, 0, 0, 1.0], (300, 4)))
    # inside the room, at hand height, looking down a little (optical axis = 3rd column)
    t = P[:, :3, 3]
    assert np.all(t > [1.0, 1.0, 1.0]) and np.all(t < [5.0, 4.0, 1.6])
    assert np.all(R[:, 2, 2] < 0)
    # x axis horizontal-ish (small roll), y axis pointing down
    assert np.all(np.abs(R[:, 2, 0]) < 0.1) and np.all(R[:, 2, 1] < -0.8)
    # smooth at 30 Hz: < 2 cm and < 2 degrees between frames
    assert np.linalg.norm(np.diff(t, axis=0), axis=1).max() < 0.02
    rel = R[:-1].transpose(0, 2, 1) @ R[1:]
    angle = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert np.rad2deg(angle).max() < 2.0


def test_camera_path_determinism_and_prefix():
    a = D.camera_path(50, seed=1)
    np.testing.assert_array_equal(a, D.camera_path(50, seed=1))
    np.testing.assert_array_equal(a[:20], D.camera_path(20, seed=1))
    assert not np.allclose(a, D.camera_path(50, seed=2))
    b = D.camera_path(5, bounds=[[1.0, 2.0, 0.5], [7.0, 7.0, 3.5]], seed=1)
    np.testing.assert_allclose(b[:, :3, 3], a[:5, :3, 3] + [1.0, 2.0, 0.5])
    assert D.camera_path(0).shape == (0, 4, 4)
    with pytest.raises(ValueError):
        D.camera_path(-1)


# --------------------------------------------------------------------------- #
# Rendering
# --------------------------------------------------------------------------- #
def test_render_shape_dtype_and_axial_depth():
    depth = D.render_depth_image(_wall(2.5), np.eye(4), **INTR, width=W, height=H)
    assert depth.shape == (H, W) and depth.dtype == np.uint16
    # depth along the optical axis, not the ray length: constant on a fronto-parallel wall
    np.testing.assert_array_equal(depth, 2500)
    scaled = D.render_depth_image(
        _wall(2.5), np.eye(4), **INTR, width=W, height=H, depth_scale=5000.0
    )
    np.testing.assert_array_equal(scaled, 12500)


def test_render_misses_are_zero():
    # a wall covering only the right half of the view (x > 0), and nothing else
    half = trimesh.Trimesh([[0, -5, 2], [5, -5, 2], [5, 5, 2], [0, 5, 2]], [[0, 1, 2], [0, 2, 3]])
    depth = D.render_depth_image(half, np.eye(4), **INTR, width=W, height=H)
    cols = np.arange(W)
    assert np.all(depth[:, cols > INTR["cx"]] == 2000)
    assert np.all(depth[:, cols < INTR["cx"]] == 0)
    # beyond max_depth or beyond the uint16 range -> 0
    assert not D.render_depth_image(_wall(12.0), np.eye(4), **INTR, width=W, height=H).any()
    assert D.render_depth_image(
        _wall(12.0), np.eye(4), **INTR, width=W, height=H, max_depth=None
    ).all()
    far = D.render_depth_image(
        _wall(70.0, 500.0), np.eye(4), **INTR, width=W, height=H, max_depth=None
    )
    assert not far.any()
    # everything behind the camera is invisible
    assert not D.render_depth_image(_wall(-2.0), np.eye(4), **INTR, width=W, height=H).any()


def test_render_near_plane_clipping_floor():
    # camera 1.5 m above an infinite floor, looking horizontally: the floor quad
    # extends behind the camera, and row v sees it at depth h fy / (v - cy)
    h = 1.5
    L = 1000.0
    floor = trimesh.Trimesh(
        [[-L, -L, 0], [L, -L, 0], [L, L, 0], [-L, L, 0]], [[0, 1, 2], [0, 2, 3]]
    )
    pose = np.eye(4)
    # camera looking along +x: columns right = -y, down = -z, forward = +x
    pose[:3, :3] = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]]).T
    pose[:3, 3] = [0, 0, h]
    z, _ = D._render_float(floor, pose, **INTR, width=W, height=H)
    rows = np.arange(H)
    below = rows > INTR["cy"]
    expected = h * INTR["fy"] / (rows[below] - INTR["cy"])
    np.testing.assert_allclose(
        z[below], np.broadcast_to(expected[:, None], (below.sum(), W)), rtol=1e-9
    )
    assert not z[~below].any()


def _disagreement(z, ref, atol):
    """Fraction of pixels where two depth maps differ (hit vs miss, or by > atol)."""
    both = (z > 0) & (ref > 0)
    close = np.zeros(z.shape, bool)
    close[both] = np.abs(z[both] - ref[both]) <= atol
    return np.mean(~(close | ((z == 0) & (ref == 0))))


def test_render_matches_reference_ray_casting(scene, poses):
    # silhouette pixels may round either way; everything else agrees to 1e-6 m
    fractions = []
    for pose in poses[:3]:
        z, face = D._render_float(scene, pose, **INTR, width=W, height=H)
        ref = _reference_ray_cast(scene, pose, **INTR, width=W, height=H)
        assert np.all((face >= 0) == (z > 0))
        assert (z > 0).mean() > 0.99
        fractions.append(_disagreement(z, ref, atol=1e-6))
    assert max(fractions) <= 0.002


@pytest.mark.skipif(not _has_ray_backend(), reason="trimesh ray casting needs embreex or rtree")
def test_render_matches_trimesh_backend(scene, poses):
    pose = poses[1]
    ours = D._render_float(scene, pose, **INTR, width=W, height=H)[0]
    theirs = D._render_float(scene, pose, **INTR, width=W, height=H, backend="trimesh")[0]
    assert _disagreement(ours, theirs, atol=1e-4) <= 0.002  # embree works in float32
    a = D.render_depth_image(scene, pose, **INTR, width=W, height=H)
    b = D.render_depth_image(scene, pose, **INTR, width=W, height=H, backend="trimesh")
    assert np.mean(a != b) < 0.01


def test_backprojection_lands_on_mesh(scene, poses):
    rng = np.random.default_rng(0)
    intr = D._default_intrinsics(320, 240)
    for pose in poses[2:4]:
        depth = D.render_depth_image(scene, pose, **intr, width=320, height=240)
        assert depth.all()  # a closed room: every ray hits something
        pts = depth_to_points_reference(
            depth, intr["fx"], intr["fy"], intr["cx"], intr["cy"], 1000.0, pose
        )
        sub = pts[rng.choice(len(pts), 300, replace=False)]
        assert _distance_to_mesh(sub, scene).max() < 1e-3
        if _has_ray_backend():
            _, dist, _ = trimesh.proximity.closest_point(scene, sub)
            assert dist.max() < 1e-3


def test_render_errors(scene):
    with pytest.raises(ValueError, match="noise"):
        D.render_depth_image(scene, np.eye(4), **INTR, width=W, height=H, noise="gaussian")
    with pytest.raises(ValueError, match="backend"):
        D.render_depth_image(scene, np.eye(4), **INTR, width=W, height=H, backend="opengl")
    with pytest.raises(ValueError, match="pose"):
        D.render_depth_image(scene, np.eye(3), **INTR, width=W, height=H)


# --------------------------------------------------------------------------- #
# Kinect noise
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("depth", [2.0, 3.5])
def test_kinect_noise_statistics(depth):
    fx = 525.0
    img = D.render_depth_image(
        _wall(depth),
        np.eye(4),
        fx=fx,
        fy=fx,
        cx=319.5,
        cy=239.5,
        width=320,
        height=240,
        noise="kinect",
        seed=0,
    )
    assert img.all()
    z = img.astype(float) / 1000.0
    sigma = 0.0012 + 0.0019 * (depth - 0.4) ** 2
    np.testing.assert_allclose(D.kinect_sigma(depth), sigma)
    step = depth**2 / (0.075 * fx) * (1 / 8)  # depth step of 1/8 pixel disparity
    expected = np.sqrt(sigma**2 + step**2 / 12)  # Gaussian noise + quantisation
    assert abs(z.std() / expected - 1) < 0.08
    assert abs(z.mean() - depth) < 0.2 * expected
    # the values lie on the disparity lattice b f / (k / 8) (up to mm rounding)
    bf = 0.075 * fx
    k = np.round(bf / z * 8)
    np.testing.assert_array_equal(np.rint(bf / (k / 8) * 1000), img)
    levels = np.unique(img)
    assert len(levels) < 0.25 * img.size


def test_kinect_noise_disparity_focal():
    # a down-scaled image keeps the native sensor's quantisation in metres
    kw = {
        "fx": 131.25,
        "fy": 131.25,
        "cx": 39.5,
        "cy": 29.5,
        "width": W,
        "height": H,
        "noise": "kinect",
        "seed": 0,
    }
    native = D.render_depth_image(_wall(3.0), np.eye(4), disparity_focal=525.0, **kw) / 1000.0
    coarse = D.render_depth_image(_wall(3.0), np.eye(4), **kw) / 1000.0
    step = 9.0 / (0.075 * 525.0) / 8
    assert np.abs(np.diff(np.unique(native)) / step).min() > 0.9  # levels 1/8 px apart at f = 525
    assert np.diff(np.unique(coarse)).min() > 3.5 * step  # 4x coarser at f = fx = 131.25


def test_kinect_noise_grows_with_depth():
    stds = []
    for depth in (1.5, 3.0, 4.5):
        img = D.render_depth_image(
            _wall(depth), np.eye(4), **KINECT, width=W, height=H, noise="kinect", seed=1
        )
        stds.append(img.std() / 1000.0)
    assert stds[0] < stds[1] < stds[2]
    assert stds[2] > 4 * stds[0]


def test_kinect_noise_is_seeded(scene, poses):
    kw = dict(**KINECT, width=W, height=H, noise="kinect")
    a = D.render_depth_image(scene, poses[0], seed=5, **kw)
    np.testing.assert_array_equal(a, D.render_depth_image(scene, poses[0], seed=5, **kw))
    assert np.mean(a != D.render_depth_image(scene, poses[0], seed=6, **kw)) > 0.2
    exact = D.render_depth_image(scene, poses[0], **KINECT, width=W, height=H)
    assert np.array_equal(a > 0, exact > 0)
    rel = np.abs(a.astype(float) - exact) / exact
    assert rel.max() < 0.1


# --------------------------------------------------------------------------- #
# Sequences and clouds
# --------------------------------------------------------------------------- #
def test_depth_sequence_defaults():
    data = D.make_depth_sequence()
    assert data.depth.shape == (5, 480, 640) and data.depth.dtype == np.uint16
    assert data.poses.shape == (5, 4, 4) and data.poses.dtype == np.float64
    np.testing.assert_allclose(data.timestamps, np.arange(5) / 30.0)
    camera = (data.fx, data.fy, data.cx, data.cy, data.depth_scale)
    assert camera == (525.0, 525.0, 319.5, 239.5, 1000.0)
    assert isinstance(data.mesh, trimesh.Trimesh) and isinstance(data.DESCR, str)
    np.testing.assert_array_equal(data.mesh.vertices, D.make_indoor_scene(seed=0).vertices)
    np.testing.assert_array_equal(data.poses, D.camera_path(5, seed=0))
    for i, frame in enumerate(data.depth):
        assert (frame > 0).mean() > 0.95
        assert 500 <= frame[frame > 0].min() and frame.max() < 6000
        pts = depth_to_points_reference(frame, data.fx, data.fy, data.cx, data.cy, data.depth_scale)
        if i % 2:
            continue
        # a TUM-like number of occupied 0.1 m cells (a real Kinect frame: ~500)
        filtered = voxel_reference(pts, 0.1)
        assert 300 <= len(filtered) <= 1500
        if i == 0:
            assert len(filtered) == _n_voxels(pts)


def test_depth_sequence_determinism():
    kw = {"width": 64, "height": 48}
    a = D.make_depth_sequence(4, seed=3, **kw)
    b = D.make_depth_sequence(4, seed=3, **kw)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.poses, b.poses)
    c = D.make_depth_sequence(4, seed=4, **kw)
    assert not np.array_equal(a.depth, c.depth)
    prefix = D.make_depth_sequence(2, seed=3, **kw)
    np.testing.assert_array_equal(prefix.depth, a.depth[:2])
    exact = D.make_depth_sequence(2, seed=3, noise=None, **kw)
    assert not np.array_equal(exact.depth, a.depth[:2])
    assert exact.fx == 525.0 * 64 / 640 and exact.cy == 23.5


def test_depth_sequence_custom_scene():
    mesh = D.make_indoor_scene(seed=1, room_size=(5.0, 5.0, 2.6), n_boxes=3)
    data = D.make_depth_sequence(2, width=64, height=48, scene=mesh, noise=None)
    assert data.mesh is mesh and data.depth.all()
    np.testing.assert_array_equal(data.poses, D.camera_path(2, bounds=mesh.bounds, seed=0))


def test_scene_points(scene):
    P = D.make_scene_points(5000, seed=0)
    assert P.shape == (5000, 3) and P.dtype == np.float64
    np.testing.assert_array_equal(P, D.make_scene_points(5000, seed=0))
    assert not np.array_equal(P, D.make_scene_points(5000, seed=1))
    assert np.all(P >= -1e-12) and np.all(P <= [6, 5, 3] + np.array(1e-12))
    assert _distance_to_mesh(P[:300], scene).max() < 1e-9
    # uniform by area: the floor (30 m^2) gets its share of the points
    floor = np.mean(np.abs(P[:, 2]) < 1e-12)
    assert abs(floor - 30.0 / scene.area) < 0.03


def test_dense_cloud_voxel_count(scene):
    P, pose = D.make_dense_cloud(seed=0, return_pose=True)
    assert P.ndim == 2 and P.shape[1] == 3 and len(P) > 300_000
    n = _n_voxels(P)
    assert 12_000 <= n <= 14_000  # "about 13,000"
    np.testing.assert_array_equal(pose[:3, :3], np.eye(3))
    world = P + pose[:3, 3]
    sub = world[np.random.default_rng(0).choice(len(world), 200, replace=False)]
    assert _distance_to_mesh(sub, scene).max() < 1e-6
    np.testing.assert_array_equal(P, D.make_dense_cloud(seed=0))
