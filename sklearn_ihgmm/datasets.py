"""Synthetic depth data: procedural rooms, camera paths and rendered depth maps.

Everything here is generated locally and deterministically from a seed: the
package never downloads data.

Conventions
-----------
* **World frame**: right-handed, metres, **z up**. The room made by
  :func:`make_indoor_scene` is the box ``[0, Lx] x [0, Ly] x [0, Lz]`` with the
  floor at ``z = 0``.
* **Camera frame**: pinhole, x right, y down, z forward (optical axis). A
  pose is the 4x4 camera-to-world transform ``T = [[R, t], [0, 1]]``.
* **Depth images**: ``uint16`` of shape ``(height, width)`` holding
  ``round(z * depth_scale)``, where ``z`` is the depth *along the optical
  axis* (not the ray length), and 0 where there is no measurement. Pixel
  ``(u, v)`` (column, row; the centre of the pixel is at integer coordinates)
  with depth ``z`` back-projects to the camera point
  ``((u - cx) z / fx, (v - cy) z / fy, z)`` and to the world point
  ``R @ p_cam + t``.

Rendering uses a small z-buffer rasteriser compiled with numba
(``backend="raster"``, the default, about 10 ms per 640x480 frame,
no optional dependency); ``backend="trimesh"`` casts one ray per pixel with
``mesh.ray`` instead (fast only with the optional ``embreex`` package;
trimesh's pure-python fallback needs ``rtree`` and takes tens of seconds
per frame). They agree to ~1e-5 m (embree works in float32; the rasteriser
and an exact float64 ray caster agree to ~1e-12 m) except on a handful of
silhouette pixels.
"""

from __future__ import annotations

import numbers

import numpy as np
from sklearn.utils import Bunch

from . import _building, _scene
from ._checks import check_real, check_rigid_pose
from ._kernels.raster import raster_mesh
from ._scene import make_indoor_scene

__all__ = [
    "building_path",
    "camera_path",
    "kinect_sigma",
    "make_building",
    "make_dense_cloud",
    "make_depth_sequence",
    "make_indoor_scene",
    "make_scene_points",
    "render_depth_image",
]

#: Kinect v1 baseline (m) used for disparity quantisation.
KINECT_BASELINE = 0.075
#: Kinect v1 disparity resolution (pixels).
KINECT_DISPARITY_STEP = 1.0 / 8.0
#: Default intrinsics for 640x480 (TUM RGB-D / ROS default Kinect calibration).
DEFAULT_INTRINSICS = {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5}

_NEAR = 0.01  # near clipping plane of the rasteriser, metres
_MIN_FOCAL = 1e-3  # pixels; below, triangles fall under the rasteriser's 1e-12 px^2 area cut


def kinect_sigma(z):
    """Axial noise standard deviation of a Kinect v1 at depth ``z`` (metres).

    Nguyen, Izadi & Lovell (2012): ``sigma_z = 0.0012 + 0.0019 (z - 0.4)^2``.

    Examples
    --------
    >>> from sklearn_ihgmm.datasets import kinect_sigma
    >>> round(float(kinect_sigma(2.0)), 5)
    0.00606
    """
    z = np.asarray(z, dtype=np.float64)
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


def _child_rng(seed, key):
    """A generator derived from ``seed`` for the independent stream ``key``."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None:
        return np.random.default_rng()
    if isinstance(seed, np.random.SeedSequence):
        spawn_key = (*seed.spawn_key, key)
        return np.random.default_rng(np.random.SeedSequence(seed.entropy, spawn_key=spawn_key))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(key,)))


def _rigid_pose(pose):
    """A rigid 4x4 camera-to-world pose (see ``_checks.check_rigid_pose``): the renderer
    inverts it as ``R^T``."""
    R, t = check_rigid_pose(pose)
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = t
    return out


def _check_size(value, name):
    """A positive image side as int: integers, or floats holding an integer."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))
    if isinstance(value, numbers.Real) and not ok and not isinstance(value, (bool, np.bool_)):
        ok = np.isfinite(float(value)) and float(value).is_integer()
    if not ok or value <= 0:
        raise ValueError(f"{name} must be a positive integer (pixels), got {value!r:.60}")
    return int(value)


def _check_mesh(mesh):
    """(vertices float64, faces int64) of a mesh, finite and with valid face indices."""
    try:
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces)
    except AttributeError:
        raise TypeError(
            f"mesh must be a trimesh.Trimesh (with vertices and faces), got {type(mesh).__name__}"
        ) from None
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(
            f"mesh must have vertices (n, 3) and faces (m, 3), got {vertices.shape} and "
            f"{faces.shape}"
        )
    if faces.size and (
        faces.dtype.kind not in "iu" or faces.min() < 0 or faces.max() >= len(vertices)
    ):
        raise ValueError("mesh faces must be integer indices into its vertices")
    if not np.all(np.isfinite(vertices)):
        raise ValueError("mesh vertices must be finite; the mesh contains NaN or inf")
    return vertices, faces.astype(np.int64)


def _check_seed(seed):
    if seed is None or isinstance(seed, (np.random.Generator, np.random.SeedSequence)):
        return seed
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(
            "seed must be a non-negative integer, a numpy.random.Generator or None, "
            f"got {seed!r:.60}"
        )
    return int(seed)


def camera_path(
    n_frames,
    *,
    room_size=(6.0, 5.0, 3.0),
    bounds=None,
    seed=0,
    fps=30.0,
    height=None,
    speed=0.25,
    pitch=-20.0,
):
    # validation only; the trajectory is _scene.camera_path (docstring below)
    if (
        isinstance(n_frames, (bool, np.bool_))
        or not isinstance(n_frames, numbers.Integral)
        or n_frames < 0
    ):
        raise ValueError(f"n_frames must be a non-negative integer, got {n_frames!r}")
    if bounds is not None:
        try:
            b = np.asarray(bounds, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bounds must be a (2, 3) array of numbers ({exc})") from None
        if not np.all(np.isfinite(b)):
            raise ValueError(f"bounds must be finite, got {b.tolist()!r}")
    fps = check_real(fps, "fps", positive=True)
    height = check_real(height, "height", allow_none=True)
    speed = check_real(speed, "speed")
    pitch = check_real(pitch, "pitch")
    with np.errstate(over="ignore", invalid="ignore"):  # checked just below
        poses = _scene.camera_path(
            n_frames,
            room_size=room_size,
            bounds=bounds,
            seed=seed,
            fps=fps,
            height=height,
            speed=speed,
            pitch=pitch,
        )
    if not np.all(np.isfinite(poses)):  # e.g. speed=1e308 or fps=1e-320: angles overflow
        raise ValueError(
            f"camera_path overflows float64 for speed={speed!r}, fps={fps!r}, height={height!r}, "
            f"pitch={pitch!r} and room bounds {_scene._room_bounds(room_size, bounds).tolist()}; "
            "use values of a hand-held camera (speed ~0.25 m/s, fps ~30 Hz)."
        )
    return poses


camera_path.__doc__ = _scene.camera_path.__doc__


def _check_length(value, name, minimum):
    """A finite length in metres of at least ``minimum``."""
    value = check_real(value, name)
    if value < minimum:
        raise ValueError(f"{name} must be at least {minimum:g} m, got {value!r}.")
    return value


def make_building(
    n_rooms=4,
    *,
    room_size=(6.0, 5.0, 3.0),
    corridor_width=2.0,
    door_width=1.0,
    seed=0,
    ceiling=True,
):
    """Build a synthetic floor of a building: furnished rooms along a corridor.

    A corridor runs along x; ``ceil(n_rooms / 2)`` rooms stand side by side south
    of it, the others north of it, each joined to it by a door (2.1 m high, at most
    0.8 of the storey) in the middle of its wall. Every room is furnished as
    :func:`make_indoor_scene`'s (6 boxes, 3 cylinders, 3 spheres, 2 trees, drawn
    per room from ``seed``), clear of the walls and of the way
    :func:`building_path` takes through it. Walls are single surfaces (seen from
    both sides), as in :func:`make_indoor_scene`.

    Parameters
    ----------
    n_rooms : int, default=4
        Number of rooms (at least 1).
    room_size : tuple of 3 float, default=(6.0, 5.0, 3.0)
        Extents ``(Lx, Ly, Lz)`` of each room in metres: ``Lx`` along the corridor,
        ``Ly`` away from it, ``Lz`` the storey's height; at least (2, 3, 2.2) m
        and ``Lx`` at least ``door_width + 1`` m.
    corridor_width : float, default=2.0
        Width of the corridor in metres (at least 1.2).
    door_width : float, default=1.0
        Width of each door in metres (at least 0.8).
    seed : int, default=0
        Seed of the furniture.
    ceiling : bool, default=True
        Whether to close the floor with a ceiling.

    Returns
    -------
    mesh : trimesh.Trimesh
        One mesh, world frame z up, floor ``z = 0``: the corridor is
        ``[0, ceil(n_rooms / 2) Lx] x [Ly, Ly + corridor_width]``, south room ``i``
        ``[i Lx, (i + 1) Lx] x [0, Ly]``, north room ``i`` the same x range at
        ``[Ly + corridor_width, 2 Ly + corridor_width]``. ``mesh.metadata`` holds
        ``"rooms"`` (a (2, 3) bounds array per room, in the order the tour visits
        them), ``"doors"`` (the ``(x, y)`` centre of each room's door), ``"corridor"``
        (its bounds), ``"door_width"``, ``"room_size"``, ``"seed"`` and ``"parts"``
        (as for :func:`make_indoor_scene`).

    Raises
    ------
    ValueError
        If a parameter is out of range (the message names it), or the furniture
        does not fit in a room.

    See Also
    --------
    building_path : the camera's tour through all of it.
    make_indoor_scene : one room.

    Examples
    --------
    >>> from sklearn_ihgmm.datasets import make_building
    >>> mesh = make_building(3, seed=0)
    >>> mesh.bounds.round(3).tolist()
    [[0.0, 0.0, 0.0], [12.0, 12.0, 3.0]]
    >>> len(mesh.metadata["rooms"]), mesh.metadata["doors"][:2]
    (3, [(3.0, 5.0), (3.0, 7.0)])
    """
    if (
        isinstance(n_rooms, (bool, np.bool_))
        or not isinstance(n_rooms, numbers.Integral)
        or n_rooms < 1
    ):
        raise ValueError(f"n_rooms must be a positive integer, got {n_rooms!r:.60}.")
    try:
        size = np.array(room_size, dtype=np.float64)
    except (TypeError, ValueError):
        size = np.full(1, np.nan)
    if size.shape != (3,) or not np.all(np.isfinite(size)):
        raise ValueError(f"room_size must be 3 finite numbers (metres), got {room_size!r:.80}.")
    door_width = _check_length(door_width, "door_width", 0.8)
    corridor_width = _check_length(corridor_width, "corridor_width", 1.2)
    least = np.array([max(2.0, door_width + 1.0), 3.0, 2.2])
    if np.any(size < least):
        raise ValueError(
            f"room_size must be at least {tuple(least.tolist())} m (Lx at least door_width "
            f"+ 1 m, so that a door fits; Ly 3 m for the camera's track), got {room_size!r}."
        )
    if not isinstance(ceiling, (bool, np.bool_)):
        raise ValueError(f"ceiling must be True or False, got {ceiling!r:.60}.")
    seed = _check_seed(seed)
    return _building.make_building(
        int(n_rooms), tuple(size.tolist()), corridor_width, door_width, seed, bool(ceiling)
    )


def building_path(
    building, n_frames=None, *, seed=0, fps=30.0, speed=0.25, pitch=-20.0, height=None
):
    """Camera tour through every room of a :func:`make_building` floor.

    A closed loop at ``speed`` m/s: east along the corridor's centre line; at each
    door through it to the room's elliptical track (that of :func:`camera_path`),
    once round the room looking out at its walls and furniture, and back out; from
    the east end back west to the start, where the next lap begins. The camera looks
    along its way in the corridor and the doors, panning +-35 deg, pitched
    ``pitch`` (+-5) deg and rolling a few degrees; turns are smoothed over 0.5 m. It
    never passes through a wall or a piece of furniture (furniture keeps 0.7 m from
    its way). Frame ``i`` is the pose at time ``i / fps``, so a shorter tour is a
    prefix of a longer one.

    Parameters
    ----------
    building : trimesh.Trimesh
        A floor made by :func:`make_building`.
    n_frames : int or None, default=None
        Number of poses; None gives one lap.
    seed : int, default=0
        Seed of the direction of each room's lap and of the phases of the motion.
    fps : float, default=30.0
        Frame rate, in Hz.
    speed : float, default=0.25
        Walking speed in m/s (positive).
    pitch : float, default=-20.0
        Mean elevation of the optical axis, in degrees (negative = down).
    height : float, default=None
        Mean camera height above the floor, in metres; default
        ``min(1.4, 0.47 * Lz)``.

    Returns
    -------
    poses : ndarray of shape (n_frames, 4, 4), dtype float64
        Camera-to-world rigid transforms (camera x right, y down, z forward; world z
        up), as for :func:`camera_path`.

    Examples
    --------
    >>> from sklearn_ihgmm.datasets import building_path, make_building
    >>> mesh = make_building(2, seed=0)
    >>> lap = building_path(mesh, speed=0.5, fps=10.0)
    >>> lap.shape  # 31.8 m at 0.5 m/s, 10 poses a second
    (636, 4, 4)
    >>> lap[0, :3, 3].round(2).tolist()  # the corridor's west end, 1.4 +- 0.1 m up
    [1.0, 6.0, 1.41]
    """
    meta = getattr(building, "metadata", None)
    if not isinstance(meta, dict) or not {"rooms", "doors", "corridor"} <= set(meta):
        raise ValueError(
            "building must be a mesh made by make_building (its metadata names the rooms, "
            f"doors and corridor); got {type(building).__name__}."
        )
    fps = check_real(fps, "fps", positive=True)
    speed = check_real(speed, "speed", positive=True)
    pitch = check_real(pitch, "pitch")
    lz = float(np.asarray(meta["corridor"])[1, 2])
    height = check_real(height, "height", allow_none=True)
    if height is None:
        height = min(1.4, 0.47 * lz)
    if not 0.1 <= height <= lz - 0.1:
        raise ValueError(
            f"height must be between 0.1 m and Lz - 0.1 = {lz - 0.1:g} m, got {height!r}."
        )
    seed = _check_seed(seed)
    if n_frames is None:
        n_frames = int(np.ceil(_building.tour_length(building) / speed * fps))
    elif (
        isinstance(n_frames, (bool, np.bool_))
        or not isinstance(n_frames, numbers.Integral)
        or n_frames < 0
    ):
        raise ValueError(f"n_frames must be a non-negative integer or None, got {n_frames!r:.60}.")
    with np.errstate(over="ignore", invalid="ignore"):  # checked just below
        poses = _building.building_path(building, int(n_frames), seed, fps, speed, pitch, height)
    if not np.all(np.isfinite(poses)):
        raise ValueError(
            f"building_path overflows float64 for speed={speed!r}, fps={fps!r}; use values of "
            "a walking camera (speed ~0.25-1 m/s, fps ~10-30 Hz)."
        )
    return poses


def _pixel_rays(pose, fx, fy, cx, cy, width, height):
    """World-frame ray origins/directions (direction has unit camera-z)."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d_cam = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
    directions = d_cam @ pose[:3, :3].T
    origins = np.broadcast_to(pose[:3, 3], directions.shape)
    return np.ascontiguousarray(origins), directions


def _render_float(mesh, pose, *, fx, fy, cx, cy, width, height, backend="raster"):
    """Exact depth along the optical axis (0 = no hit) and hit face index (-1)."""
    pose = _rigid_pose(pose)
    width, height = _check_size(width, "width"), _check_size(height, "height")
    fx, fy = check_real(fx, "fx", positive=True), check_real(fy, "fy", positive=True)
    if min(fx, fy) < _MIN_FOCAL:
        raise ValueError(
            f"fx and fy must be at least {_MIN_FOCAL:g} pixels (focal lengths in pixels, e.g. 525 "
            f"for a 640x480 Kinect), got fx={fx!r}, fy={fy!r}: below that every triangle "
            "projects to a speck the rasteriser cannot resolve"
        )
    cx, cy = check_real(cx, "cx"), check_real(cy, "cy")
    if backend not in ("raster", "trimesh"):
        raise ValueError(f"backend must be 'raster' or 'trimesh', got {backend!r}")
    vertices, faces = _check_mesh(mesh)
    R, t = pose[:3, :3], pose[:3, 3]
    if backend == "raster":
        v_cam = (vertices - t) @ R  # R^T (p - t), row-wise
        tris = np.ascontiguousarray(v_cam[faces])
        zbuf = np.full((height, width), np.inf)
        fbuf = np.full((height, width), -1, dtype=np.int64)
        raster_mesh(tris, fx, fy, cx, cy, _NEAR, zbuf, fbuf)
        zbuf[fbuf < 0] = 0.0
        return zbuf, fbuf
    if backend == "trimesh":
        origins, directions = _pixel_rays(pose, fx, fy, cx, cy, width, height)
        try:
            index_tri, index_ray, locations = mesh.ray.intersects_id(
                origins, directions, multiple_hits=False, return_locations=True
            )
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                "backend='trimesh' needs embreex (fast) or rtree (slow) installed; "
                "use backend='raster' instead"
            ) from exc
        z = np.zeros(width * height)
        f = np.full(width * height, -1, dtype=np.int64)
        depth = (np.asarray(locations) - t) @ R[:, 2]
        keep = depth >= _NEAR
        z[index_ray[keep]] = depth[keep]
        f[index_ray[keep]] = index_tri[keep]
        return z.reshape(height, width), f.reshape(height, width)
    raise ValueError(f"backend must be 'raster' or 'trimesh', got {backend!r}")


def _kinect_noise(z, fx, rng):
    """Kinect v1 axial noise + 1/8 pixel disparity quantisation on depth ``z`` (m)."""
    noisy = z + kinect_sigma(z) * rng.standard_normal(z.shape)
    bf = KINECT_BASELINE * fx
    with np.errstate(divide="ignore", invalid="ignore"):
        disparity = np.where(noisy > 0, bf / noisy, 0.0)
        disparity = np.round(disparity / KINECT_DISPARITY_STEP) * KINECT_DISPARITY_STEP
        out = np.where(disparity > 0, bf / disparity, 0.0)
    out[z <= 0] = 0.0
    return out


def render_depth_image(
    mesh,
    pose,
    *,
    fx,
    fy,
    cx,
    cy,
    width,
    height,
    depth_scale=1000.0,
    max_depth=10.0,
    noise=None,
    seed=None,
    backend="raster",
    disparity_focal=None,
):
    """Render the depth image of a mesh seen by a pinhole camera.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Scene (world frame). Only ``vertices`` and ``faces`` are used by the
        default backend; both sides of every triangle are visible.
    pose : array-like of shape (4, 4)
        Camera-to-world transform; camera frame x right, y down, z forward.
    fx, fy, cx, cy : float
        Pinhole intrinsics in pixels (pixel centres at integer coordinates);
        finite, with ``fx, fy >= 1e-3``.
    width, height : int
        Image size.
    depth_scale : float, default=1000.0
        Stored value per metre (1000 = millimetres; TUM RGB-D uses 5000).
    max_depth : float or None, default=10.0
        Measurements beyond this depth (metres) are invalid (0). Values that
        do not fit in ``uint16`` are always invalid.
    noise : {None, "kinect"}, default=None
        ``None`` renders exact depths. ``"kinect"`` mimics a Kinect v1: first
        Gaussian axial noise of standard deviation
        ``0.0012 + 0.0019 (z - 0.4)^2`` m (Nguyen et al., 2012, see
        :func:`kinect_sigma`), then quantisation of the disparity
        ``b f / z`` (baseline ``b = 0.075`` m, ``f = disparity_focal``) to
        1/8 pixel. Measurements beyond ``max_depth`` after the noise are
        invalid.
    seed : int, numpy.random.Generator or None, default=None
        Seed of the noise (ignored when ``noise=None``).
    backend : {"raster", "trimesh"}, default="raster"
        ``"raster"``: numba z-buffer rasteriser with perspective-correct depth
        (no optional dependency, milliseconds per frame). ``"trimesh"``: one
        ray per pixel through ``mesh.ray`` (needs ``embreex`` or ``rtree``).
    disparity_focal : float, default=None
        Focal length (pixels) of the disparity quantisation, default ``fx``.
        Pass the sensor's native focal length (525 for a Kinect v1) when
        rendering a down-scaled image, so the quantisation stays that of the
        real sensor in metres.

    Returns
    -------
    depth : ndarray of shape (height, width), dtype uint16
        ``round(z * depth_scale)`` with ``z`` the depth along the optical
        axis; 0 where the pixel's ray hits nothing (or is out of range).

    Raises
    ------
    ValueError
        If a camera parameter is not finite (or not positive where it must
        be), ``width`` or ``height`` is not a positive integer, the pose is
        not a finite rigid 4x4 transform (rotation within 1e-3, then made exact,
        as for :meth:`~sklearn_ihgmm.IHGaussianMixture.apply_pose`), the mesh has
        NaN/inf vertices or bad faces, or ``noise``/``backend`` is unknown.
    TypeError
        If ``mesh`` has no ``vertices`` and ``faces``.

    See Also
    --------
    sklearn_ihgmm.render_depth : the expected depth image of a fitted Gaussian
        *mixture* (float metres), the receiving side's view of a map.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from sklearn_ihgmm.datasets import render_depth_image
    >>> wall = trimesh.creation.box(extents=(4.0, 4.0, 0.1))
    >>> _ = wall.apply_translation((0.0, 0.0, 2.05))  # front face at z = 2 m
    >>> depth = render_depth_image(wall, np.eye(4), fx=50.0, fy=50.0, cx=31.5,
    ...                            cy=23.5, width=64, height=48)
    >>> depth.shape, depth.dtype, int(depth[24, 32])
    ((48, 64), dtype('uint16'), 2000)
    """
    if noise not in (None, "kinect"):
        raise ValueError(f"noise must be None or 'kinect', got {noise!r}")
    depth_scale = check_real(depth_scale, "depth_scale", positive=True)
    max_depth = check_real(max_depth, "max_depth", allow_none=True)
    disparity_focal = check_real(disparity_focal, "disparity_focal", positive=True, allow_none=True)
    z, _ = _render_float(
        mesh, pose, fx=fx, fy=fy, cx=cx, cy=cy, width=width, height=height, backend=backend
    )
    if noise == "kinect":
        focal = float(fx if disparity_focal is None else disparity_focal)
        z = _kinect_noise(z, focal, np.random.default_rng(seed))
    scaled = np.rint(z * float(depth_scale))
    invalid = (z <= 0) | (scaled > np.iinfo(np.uint16).max) | ~np.isfinite(scaled)
    if max_depth is not None:
        invalid |= z > max_depth
    scaled[invalid] = 0
    return scaled.astype(np.uint16)


def _default_intrinsics(width, height):
    sx, sy = width / 640.0, height / 480.0
    return {
        "fx": DEFAULT_INTRINSICS["fx"] * sx,
        "fy": DEFAULT_INTRINSICS["fy"] * sy,
        "cx": (width - 1) / 2.0,
        "cy": (height - 1) / 2.0,
    }


def make_depth_sequence(
    n_frames=5,
    *,
    width=640,
    height=480,
    noise="kinect",
    seed=0,
    scene=None,
    fps=30.0,
    depth_scale=1000.0,
    poses=None,
):
    """Render a synthetic Kinect-like depth sequence of an indoor room.

    The scene is ``make_indoor_scene(seed=seed)`` (unless ``scene`` is given)
    and the poses are ``camera_path(n_frames, bounds=scene.bounds, seed=seed)``;
    frame ``i``'s noise comes from its own stream, so a shorter sequence is a
    prefix of a longer one with the same seed, and the same arguments always
    give bit-identical output.

    Parameters
    ----------
    n_frames : int, default=5
        Number of frames.
    width, height : int, default=640, 480
        Image size. The intrinsics are the TUM RGB-D / Kinect defaults
        ``fx = fy = 525`` for 640x480, scaled with the image size, and the
        principal point is the image centre ``((width - 1) / 2, (height - 1) / 2)``.
    noise : {"kinect", None}, default="kinect"
        Depth noise model, see :func:`render_depth_image`; the disparity is
        quantised at the Kinect's native focal length (525 pixels) whatever
        the image size, so the noise in metres does not depend on it.
    seed : int, default=0
        Seed of the scene, the trajectory and the noise.
    scene : trimesh.Trimesh, default=None
        Scene to render instead of ``make_indoor_scene(seed=seed)``; the camera
        moves around the centre of its bounding box (which must be free).
    fps : float, default=30.0
        Frame rate of the timestamps and trajectory.
    depth_scale : float, default=1000.0
        Stored value per metre.
    poses : array-like of shape (n_frames, 4, 4), default=None
        Camera-to-world poses to render instead of the room's :func:`camera_path`,
        for example ``building_path(scene, n_frames)`` through a
        :func:`make_building` floor.

    Returns
    -------
    data : sklearn.utils.Bunch
        With keys ``depth`` (n_frames, height, width) uint16 (0 = invalid),
        ``poses`` (n_frames, 4, 4) float64 camera-to-world, ``timestamps``
        (n_frames,) seconds, ``fx``, ``fy``, ``cx``, ``cy``, ``depth_scale``,
        ``width``, ``height``, ``noise``, ``mesh`` and ``DESCR``.

    Notes
    -----
    With the defaults the camera sees the walls and the objects along them
    from 0.6-4 m (mostly 1-2.5 m), and the 0.1 m voxel filter of a frame
    (cells ``floor(p / 0.1)`` of the camera-frame points) keeps roughly
    500-1,300 points (median ~900 over seeds and times), the order of a real
    TUM Kinect frame (~500). For a much denser cloud see
    :func:`make_dense_cloud`.

    Examples
    --------
    >>> from sklearn_ihgmm.datasets import make_depth_sequence
    >>> data = make_depth_sequence(2, width=160, height=120, seed=0)
    >>> data.depth.shape, data.depth.dtype, data.poses.shape
    ((2, 120, 160), dtype('uint16'), (2, 4, 4))
    >>> data.fx, data.cx, data.timestamps.tolist()
    (131.25, 79.5, [0.0, 0.03333333333333333])

    Through a floor of rooms:

    >>> from sklearn_ihgmm.datasets import building_path, make_building
    >>> floor = make_building(2, seed=0)
    >>> data = make_depth_sequence(2, width=160, height=120, scene=floor,
    ...                            poses=building_path(floor, 2))
    >>> data.depth.shape, bool((data.depth > 0).mean() > 0.9)
    ((2, 120, 160), True)
    """
    if (
        isinstance(n_frames, (bool, np.bool_))
        or not isinstance(n_frames, numbers.Integral)
        or n_frames < 0
    ):
        raise ValueError(f"n_frames must be a non-negative integer, got {n_frames!r}")
    width, height = _check_size(width, "width"), _check_size(height, "height")
    if noise not in (None, "kinect"):
        raise ValueError(f"noise must be None or 'kinect', got {noise!r}")
    depth_scale = check_real(depth_scale, "depth_scale", positive=True)
    fps = check_real(fps, "fps", positive=True)
    seed = _check_seed(seed)
    if isinstance(seed, np.random.SeedSequence):
        raise ValueError("seed must be an int, a numpy.random.Generator or None here")
    if isinstance(seed, np.random.Generator) or seed is None:
        seed = int(np.random.default_rng(seed).integers(2**63))
    mesh = make_indoor_scene(seed=seed) if scene is None else scene
    if poses is None:
        poses = camera_path(n_frames, bounds=np.asarray(mesh.bounds), seed=seed, fps=fps)
    else:
        try:
            poses = np.array(poses, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"poses must be an (n_frames, 4, 4) array of numbers ({exc})"
            ) from None
        if poses.shape != (n_frames, 4, 4):
            raise ValueError(
                f"poses must have shape (n_frames, 4, 4) = ({n_frames}, 4, 4), got {poses.shape}"
            )
    intr = _default_intrinsics(int(width), int(height))
    depth = np.zeros((n_frames, int(height), int(width)), dtype=np.uint16)
    noise_seeds = np.random.SeedSequence(int(seed), spawn_key=(7,)).spawn(n_frames)
    for i in range(n_frames):
        depth[i] = render_depth_image(
            mesh,
            poses[i],
            width=width,
            height=height,
            depth_scale=depth_scale,
            noise=noise,
            seed=np.random.default_rng(noise_seeds[i]),
            disparity_focal=DEFAULT_INTRINSICS["fx"],
            **intr,
        )
    descr = (
        f"Synthetic depth sequence: {n_frames} frames {width}x{height} of a procedural "
        f"room (seed={seed}), noise={noise!r}, {fps:g} Hz, depth in 1/{depth_scale:g} m, "
        "0 = invalid. Poses are camera-to-world (camera x right, y down, z forward; "
        "world z up)."
    )
    return Bunch(
        depth=depth,
        poses=poses,
        timestamps=np.arange(n_frames, dtype=np.float64) / float(fps),
        depth_scale=float(depth_scale),
        width=int(width),
        height=int(height),
        noise=noise,
        mesh=mesh,
        DESCR=descr,
        **intr,
    )


def make_scene_points(n_points=100_000, *, seed=0, scene=None):
    """Sample points uniformly (by area) on the surfaces of a scene.

    Parameters
    ----------
    n_points : int, default=100_000
        Number of points.
    seed : int or None, default=0
        Seed of the scene (``make_indoor_scene(seed=seed)`` when ``scene`` is
        None) and of the sampling.
    scene : trimesh.Trimesh, default=None
        Mesh to sample instead of the default room.

    Returns
    -------
    points : ndarray of shape (n_points, 3), dtype float64
        Points in the world frame (z up), noise-free.

    Examples
    --------
    >>> from sklearn_ihgmm.datasets import make_scene_points
    >>> P = make_scene_points(1000, seed=0)
    >>> P.shape, bool(P[:, 2].min() >= 0.0)
    ((1000, 3), True)
    """
    if (
        isinstance(n_points, (bool, np.bool_))
        or not isinstance(n_points, numbers.Integral)
        or n_points < 0
    ):
        raise ValueError(f"n_points must be a non-negative integer, got {n_points!r}")
    seed = _check_seed(seed)
    mesh = make_indoor_scene(seed=seed) if scene is None else scene
    rng = _child_rng(seed, 3)
    tris = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)]
    areas = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    cdf = np.cumsum(areas)
    faces = np.searchsorted(cdf, rng.random(n_points) * cdf[-1], side="right")
    faces = np.minimum(faces, len(areas) - 1)
    r1, r2 = rng.random(n_points), rng.random(n_points)
    s = np.sqrt(r1)
    a, b, c = 1.0 - s, s * (1.0 - r2), s * r2
    t = tris[faces]
    return a[:, None] * t[:, 0] + b[:, None] * t[:, 1] + c[:, None] * t[:, 2]


def _cube_rotations():
    """Camera-to-scanner rotations of the 6 faces of a cube map (+x, -x, +y, -y, +z, -z)."""
    faces = [
        ((1, 0, 0), (0, 0, -1)),
        ((-1, 0, 0), (0, 0, -1)),
        ((0, 1, 0), (0, 0, -1)),
        ((0, -1, 0), (0, 0, -1)),
        ((0, 0, 1), (1, 0, 0)),
        ((0, 0, -1), (1, 0, 0)),
    ]
    out = []
    for forward, down in faces:
        forward, down = np.asarray(forward, float), np.asarray(down, float)
        out.append(np.stack([np.cross(down, forward), down, forward], axis=1))
    return out


def make_dense_cloud(*, seed=0, scene=None, resolution=256, return_pose=False):
    """A dense 360-degree point cloud "frame" of the room, seen from one spot.

    Renders a noise-free cube map (six 90-degree pinhole views of
    ``resolution x resolution`` pixels) from the first position of
    :func:`camera_path` and back-projects every pixel: the result is what an
    ideal panoramic depth scanner standing there would capture, occlusions
    included (about 393,000 points at the default resolution, one per pixel
    that hits the scene).

    With the defaults, its 0.1 m voxel filter (one mean point per occupied
    cell ``floor(p / 0.1)``) keeps **about 13,000 points** (12,000-12,600
    for seeds 0-5; 12,527 for seed 0), against 500-1,300 for one frame of
    :func:`make_depth_sequence`.

    Parameters
    ----------
    seed : int, default=0
        Seed of the scene (``make_indoor_scene(seed=seed)``) and of the
        scanner position (``camera_path(1, seed=seed)``).
    scene : trimesh.Trimesh, default=None
        Mesh to use instead of the default room; the scanner stands at the
        first pose of ``camera_path(1, bounds=scene.bounds, seed=seed)``.
    resolution : int, default=256
        Side of each of the six cube-map images. 256 (~2 cm between points at
        3 m) occupies practically every 0.1 m cell the visible surfaces cross;
        the voxel count grows by under 1% at 384.
    return_pose : bool, default=False
        Also return the 4x4 scanner-to-world pose.

    Returns
    -------
    points : ndarray of shape (n_points, 3), dtype float64
        Points in the scanner frame: origin at the scanner, axes parallel to
        the world axes (x, y along the walls, **z up**), in metres. The scanner
        position is off the 0.1 m grid, so no wall lies on a voxel boundary.
    pose : ndarray of shape (4, 4)
        Only if ``return_pose``: world point = ``pose[:3, :3] @ p + pose[:3, 3]``
        (a pure translation).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.datasets import make_dense_cloud
    >>> P = make_dense_cloud(seed=0)
    >>> P.shape
    (393216, 3)
    >>> n_voxels = len(np.unique(np.floor(P / 0.1), axis=0))  # 12527
    >>> bool(12_000 < n_voxels < 14_000)
    True
    """
    if (
        isinstance(resolution, (bool, np.bool_))
        or not isinstance(resolution, numbers.Integral)
        or resolution < 2
    ):
        raise ValueError(f"resolution must be an integer >= 2, got {resolution!r}")
    seed = _check_seed(seed)
    mesh = make_indoor_scene(seed=seed) if scene is None else scene
    position = camera_path(1, bounds=np.asarray(mesh.bounds), seed=seed)[0, :3, 3]
    f = resolution / 2.0
    c = (resolution - 1) / 2.0
    clouds = []
    for R in _cube_rotations():
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = position
        z, _ = _render_float(mesh, T, fx=f, fy=f, cx=c, cy=c, width=resolution, height=resolution)
        v, u = np.nonzero(z)
        zz = z[v, u]
        p_cam = np.stack([(u - c) * zz / f, (v - c) * zz / f, zz], axis=-1)
        clouds.append(p_cam @ R.T)
    points = np.concatenate(clouds)
    if return_pose:
        pose = np.eye(4)
        pose[:3, 3] = position
        return points, pose
    return points
