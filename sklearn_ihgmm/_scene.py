"""Procedural indoor scenes and camera trajectories (used by :mod:`.datasets`).

World frame
-----------
Right-handed, metres, **z up**. The room is the axis-aligned box
``[0, Lx] x [0, Ly] x [0, Lz]``: the floor is the plane ``z = 0``, the walls are
``x = 0``, ``x = Lx``, ``y = 0``, ``y = Ly`` and the ceiling is ``z = Lz``.

Camera frame
------------
Pinhole convention: x right, y down, z forward (the optical axis). A pose is
the 4x4 camera-to-world matrix ``T`` with ``p_world = R @ p_cam + t``.

The camera trajectory of :func:`camera_path` walks around the room along an
ellipse :func:`_camera_track` inset about 1.75 m from the walls (less in small
rooms), looking outward at the walls and at the objects standing along them,
from 1-2 m away like a hand-held Kinect. :func:`make_indoor_scene` keeps the
footprints of all objects at least :data:`_CLEARANCE` metres (plus the
trajectory's wobble) away from that ellipse, so the camera never enters an
object and sees nothing closer than ~0.6 m (a Kinect measures from ~0.5 m).
"""

from __future__ import annotations

import numpy as np
import trimesh

__all__ = ["camera_path", "make_indoor_scene"]

_CLEARANCE = 0.6  # metres between the camera zone and the nearest object footprint
_WALL_MARGIN = 0.05  # metres between object footprints and the walls
_GAP = 0.1  # metres between two object footprints
_WOBBLE = 0.1  # metres the camera strays from its elliptical track


def _room_bounds(room_size=None, bounds=None):
    """Return the (2, 3) room bounds from ``room_size`` or explicit ``bounds``."""
    if bounds is not None:
        b = np.asarray(bounds, dtype=np.float64)
        if b.shape != (2, 3) or np.any(b[1] <= b[0]):
            raise ValueError(f"bounds must be a (2, 3) array with max > min, got {b!r}")
        return b
    size = np.asarray(room_size, dtype=np.float64)
    if size.shape != (3,) or np.any(~np.isfinite(size)) or np.any(size <= 0):
        raise ValueError(f"room_size must be 3 positive numbers, got {room_size!r}")
    return np.stack([np.zeros(3), size])


def _camera_track(bounds):
    """Centre ``(x, y)`` and semi-axes ``(a, b)`` of the camera's elliptical track."""
    lo, hi = bounds[0, :2], bounds[1, :2]
    extent = hi - lo
    inset = min(1.75, 0.35 * float(extent.min()))
    return 0.5 * (lo + hi), 0.5 * extent - inset


def _track_points(bounds, n=720):
    centre, (a, b) = _camera_track(bounds)
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return centre + np.stack([a * np.cos(phi), b * np.sin(phi)], axis=-1)


def _quad(corners):
    """Two triangles for the planar quad ``corners`` (4, 3), in order around it."""
    return np.asarray(corners, dtype=np.float64), np.array([[0, 1, 2], [0, 2, 3]])


def _room_shell(size, ceiling):
    lx, ly, lz = size
    quads = [
        ("floor", [[0, 0, 0], [lx, 0, 0], [lx, ly, 0], [0, ly, 0]]),
        ("wall", [[0, 0, 0], [0, ly, 0], [0, ly, lz], [0, 0, lz]]),
        ("wall", [[lx, 0, 0], [lx, 0, lz], [lx, ly, lz], [lx, ly, 0]]),
        ("wall", [[0, 0, 0], [0, 0, lz], [lx, 0, lz], [lx, 0, 0]]),
        ("wall", [[0, ly, 0], [lx, ly, 0], [lx, ly, lz], [0, ly, lz]]),
    ]
    if ceiling:
        quads.append(("ceiling", [[0, 0, lz], [0, ly, lz], [lx, ly, lz], [lx, 0, lz]]))
    return [(kind, *_quad(c)) for kind, c in quads]


def _translation(x, y, z, yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = (x, y, z)
    return T


def _check_count(name, value):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be a non-negative integer, got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)


class _Placer:
    """Rejection sampler of non-overlapping circular footprints on the floor."""

    def __init__(self, size, rng, track, keep_out, max_tries=3000):
        self.size = size
        self.rng = rng
        self.track = track  # (M, 2) points of the camera track
        self.keep_out = keep_out
        self.max_tries = max_tries
        self.placed = []  # (x, y, r)

    def place(self, radius, what):
        """Centre ``(x, y)`` and a shrink factor (<= 1) applied to ``radius``.

        The object is shrunk by 15% after every 200 failed tries, so a
        crowded room gets smaller objects rather than an error.
        """
        scale = 1.0
        for attempt in range(self.max_tries):
            if attempt and attempt % 200 == 0:
                scale *= 0.85
            r = radius * scale
            lo = _WALL_MARGIN + r
            hi = self.size[:2] - lo
            if np.any(hi <= lo):
                continue
            xy = self.rng.uniform(lo, hi)
            if np.min(np.hypot(*(self.track - xy).T)) < self.keep_out + r:
                continue
            if any(np.hypot(xy[0] - x, xy[1] - y) < rr + r + _GAP for x, y, rr in self.placed):
                continue
            self.placed.append((xy[0], xy[1], r))
            return xy, scale
        raise ValueError(
            f"could not place a {what} without overlap after {self.max_tries} tries: "
            "use fewer objects or a larger room_size"
        )


def _furniture(size, rng, track, counts):
    """Parts ``(kind, vertices, faces)`` of the furniture of a room ``[0, size]``.

    Boxes, cylinders, spheres and trees (``counts`` of each) stand on the floor clear of
    the walls, of each other and of the camera's ``track`` (M, 2) points.
    """
    n_boxes, n_cylinders, n_spheres, n_trees = counts
    lz = float(size[2])
    top = lz - 0.1  # objects stay below the ceiling
    placer = _Placer(size, rng, track, _CLEARANCE + _WOBBLE)

    parts = []

    def add(kind, mesh):
        parts.append((kind, np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)))

    box_tops = []  # (x, y, z_top, free radius)
    for _ in range(n_boxes):
        ex = rng.uniform(0.3, 1.2, size=2)
        ez = min(rng.uniform(0.3, 1.5), top)
        yaw = rng.uniform(0.0, 0.5 * np.pi)
        (x, y), k = placer.place(0.5 * float(np.hypot(*ex)), "box")
        ex = ex * k
        add(
            "box",
            trimesh.creation.box(
                extents=(ex[0], ex[1], ez), transform=_translation(x, y, 0.5 * ez, yaw)
            ),
        )
        box_tops.append((x, y, ez, 0.5 * float(ex.min())))

    for _ in range(n_cylinders):
        r = rng.uniform(0.15, 0.4)
        h = min(rng.uniform(0.4, 1.8), top)
        (x, y), k = placer.place(r, "cylinder")
        r *= k
        add(
            "cylinder",
            trimesh.creation.cylinder(
                radius=r, height=h, sections=24, transform=_translation(x, y, 0.5 * h)
            ),
        )

    for _ in range(n_spheres):
        r = rng.uniform(0.15, 0.4)
        on_box = rng.random() < 0.5
        candidates = [
            i for i, (_, _, zt, fr) in enumerate(box_tops) if fr >= r and zt + 2 * r <= top
        ]
        if on_box and candidates:
            x, y, zt, _ = box_tops.pop(candidates[int(rng.integers(len(candidates)))])
            z = zt + r
        else:
            (x, y), k = placer.place(r, "sphere")
            r *= k
            z = r
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=r)
        sphere.apply_translation((x, y, z))
        add("sphere", sphere)

    for _ in range(n_trees):
        trunk_r = rng.uniform(0.04, 0.08)
        trunk_h = rng.uniform(0.5, 1.2)
        crown_r = rng.uniform(0.3, 0.5)
        cone = rng.random() < 0.5
        crown_h = rng.uniform(0.6, 1.2) if cone else 2.0 * crown_r
        scale = min(1.0, top / (trunk_h + crown_h))  # fit under the ceiling
        trunk_h, crown_h, crown_r = trunk_h * scale, crown_h * scale, crown_r * scale
        (x, y), k = placer.place(crown_r, "tree")
        crown_r, trunk_r = crown_r * k, trunk_r * k
        add(
            "trunk",
            trimesh.creation.cylinder(
                radius=trunk_r,
                height=trunk_h,
                sections=16,
                transform=_translation(x, y, 0.5 * trunk_h),
            ),
        )
        if cone:
            crown = trimesh.creation.cone(
                radius=crown_r, height=crown_h, sections=24, transform=_translation(x, y, trunk_h)
            )
        else:
            crown = trimesh.creation.icosphere(subdivisions=2, radius=crown_r)
            crown.apply_translation((x, y, trunk_h + 0.9 * crown_r))
        add("crown", crown)
    return parts


def _assemble(parts):
    """One mesh of the parts ``(kind, vertices, faces)``; ``metadata["parts"]`` lists
    ``(kind, first_face, stop_face)`` of each."""
    vertices, faces, meta_parts = [], [], []
    n_vertices = n_faces = 0
    for kind, v, f in parts:
        vertices.append(v)
        faces.append(f + n_vertices)
        meta_parts.append((kind, n_faces, n_faces + len(f)))
        n_vertices += len(v)
        n_faces += len(f)
    mesh = trimesh.Trimesh(
        vertices=np.concatenate(vertices), faces=np.concatenate(faces), process=False
    )
    mesh.metadata["parts"] = meta_parts
    return mesh


def make_indoor_scene(
    *,
    seed=0,
    room_size=(6.0, 5.0, 3.0),
    n_boxes=6,
    n_cylinders=3,
    n_spheres=3,
    n_trees=2,
    ceiling=True,
):
    """Build a synthetic indoor room as a single triangle mesh.

    The room is a floor, four walls and (optionally) a ceiling, furnished with
    boxes, cylinders, spheres and "trees" (a thin trunk cylinder carrying a
    cone or sphere crown). All objects stand on the floor (a sphere may rest on
    top of a box), do not overlap, keep clear of the walls and of the
    elliptical track that :func:`camera_path` walks along (so most of them
    stand along the walls, where the camera looks). Placement is
    deterministic given ``seed``; an object that does not fit at its drawn
    size is shrunk.

    Parameters
    ----------
    seed : int, numpy.random.Generator or None, default=0
        Seed of the placement (passed to :func:`numpy.random.default_rng`).
    room_size : tuple of 3 float, default=(6.0, 5.0, 3.0)
        Room extents ``(Lx, Ly, Lz)`` in metres.
    n_boxes, n_cylinders, n_spheres, n_trees : int
        Number of objects of each kind (defaults 6, 3, 3 and 2).
    ceiling : bool, default=True
        Whether to close the room with a ceiling at ``z = Lz``.

    Returns
    -------
    mesh : trimesh.Trimesh
        One mesh (about 2,000 triangles with the defaults). The world frame is
        right-handed, in metres, with **z up**; the room is the box
        ``[0, Lx] x [0, Ly] x [0, Lz]`` (floor ``z = 0``). ``mesh.metadata``
        holds ``"room_size"``, ``"seed"`` and ``"parts"``, a list of
        ``(kind, first_face, stop_face)`` tuples, one per part, where kind is
        one of ``"floor"``, ``"wall"``, ``"ceiling"``, ``"box"``,
        ``"cylinder"``, ``"sphere"``, ``"trunk"``, ``"crown"``.

    Raises
    ------
    ValueError
        If the objects do not fit in the room even after shrinking them
        (objects that do not fit at their drawn size are shrunk).

    See Also
    --------
    camera_path : Camera trajectory inside such a room.

    Examples
    --------
    >>> from sklearn_ihgmm.datasets import make_indoor_scene
    >>> mesh = make_indoor_scene(seed=0)
    >>> mesh.bounds.round(3).tolist()
    [[0.0, 0.0, 0.0], [6.0, 5.0, 3.0]]
    >>> sorted({kind for kind, _, _ in mesh.metadata["parts"]})
    ['box', 'ceiling', 'crown', 'cylinder', 'floor', 'sphere', 'trunk', 'wall']
    """
    bounds = _room_bounds(room_size)
    size = bounds[1]
    counts = [
        _check_count(name, value)
        for name, value in [
            ("n_boxes", n_boxes),
            ("n_cylinders", n_cylinders),
            ("n_spheres", n_spheres),
            ("n_trees", n_trees),
        ]
    ]
    rng = np.random.default_rng(seed)
    parts = list(_room_shell(size, ceiling))
    parts += _furniture(size, rng, _track_points(bounds), counts)

    mesh = _assemble(parts)
    mesh.metadata.update(
        {
            "room_size": tuple(float(s) for s in size),
            "seed": seed if isinstance(seed, (int, np.integer)) else None,
        }
    )
    return mesh


def _look_rotation(yaw, pitch, roll):
    """Camera-to-world rotation (x right, y down, z forward) in a z-up world."""
    cp = np.cos(pitch)
    forward = np.stack([np.cos(yaw) * cp, np.sin(yaw) * cp, np.sin(pitch)], axis=-1)
    right = np.stack([np.sin(yaw), -np.cos(yaw), np.zeros_like(yaw)], axis=-1)  # forward x up
    down = np.cross(forward, right)
    # roll about the optical axis
    cr, sr = np.cos(roll)[..., None], np.sin(roll)[..., None]
    right, down = cr * right + sr * down, -sr * right + cr * down
    return np.stack([right, down, forward], axis=-1)  # columns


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
    """Smooth hand-held-like camera trajectory inside a room.

    The camera walks around the room along an ellipse inset about 1.75 m
    from the walls (``0.35 * min(Lx, Ly)`` in small rooms; the zone
    :func:`make_indoor_scene` keeps free), at ``speed`` m/s, in a random
    direction, wobbling by up to 0.1 m. It looks outward at the nearest wall
    and the objects in front of it (1-2 m away), panning +-35 deg around the
    outward normal, pitched ``pitch`` (+-5) deg and rolling a few degrees.
    Frame ``i`` is the pose at time ``i / fps``, so a shorter sequence is a
    prefix of a longer one with the same seed.

    Parameters
    ----------
    n_frames : int
        Number of poses.
    room_size : tuple of 3 float, default=(6.0, 5.0, 3.0)
        Room extents, the room being ``[0, Lx] x [0, Ly] x [0, Lz]``.
    bounds : array-like of shape (2, 3), default=None
        Explicit room bounds ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``
        (for example ``mesh.bounds``); overrides ``room_size``.
    seed : int, numpy.random.Generator or None, default=0
        Seed of the start point, direction and phases of the motion.
    fps : float, default=30.0
        Frame rate, in Hz.
    height : float, default=None
        Mean camera height above the floor, in metres; default
        ``min(1.4, 0.47 * Lz)``.
    speed : float, default=0.25
        Walking speed along the track, in m/s.
    pitch : float, default=-20.0
        Mean elevation of the optical axis, in degrees (negative = down).

    Returns
    -------
    poses : ndarray of shape (n_frames, 4, 4), dtype float64
        Camera-to-world rigid transforms. The camera frame is the pinhole one:
        x right, y down, z forward (optical axis); the world is z up.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.datasets import camera_path
    >>> poses = camera_path(3, seed=0)
    >>> poses.shape
    (3, 4, 4)
    >>> R = poses[0, :3, :3]
    >>> bool(np.allclose(R.T @ R, np.eye(3))), round(float(np.linalg.det(R)), 6)
    (True, 1.0)
    >>> bool(poses[0, 2, 2] < 0)  # the optical axis points down
    True
    """
    # the arguments are checked by datasets.camera_path, the public entry (this docstring)
    b = _room_bounds(room_size, bounds)
    extent = b[1] - b[0]
    centre, (ea, eb) = _camera_track(b)
    if height is None:
        height = min(1.4, 0.47 * float(extent[2]))
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=7)
    phi0 = rng.uniform(0.0, 2.0 * np.pi)
    direction = 1.0 if rng.random() < 0.5 else -1.0

    t = np.arange(n_frames, dtype=np.float64) / float(fps)
    mean_radius = max(0.5 * (ea + eb), 0.25)
    phi = phi0 + direction * (speed / mean_radius) * t
    wobble = _WOBBLE * np.stack([np.sin(0.9 * t + phases[0]), np.sin(0.7 * t + phases[1])], axis=-1)
    wobble /= np.sqrt(2.0)
    x = centre[0] + ea * np.cos(phi) + wobble[:, 0]
    y = centre[1] + eb * np.sin(phi) + wobble[:, 1]
    z = b[0, 2] + height + 0.1 * np.sin(0.5 * t + phases[2])
    # outward normal of the ellipse (towards the nearest wall), then pan
    normal = np.arctan2(np.sin(phi) * max(ea, 1e-6), np.cos(phi) * max(eb, 1e-6))
    return hand_held_poses(t, normal, x, y, z, pitch, phases[3:6])


def hand_held_poses(t, heading, x, y, z, pitch, phases):
    """Poses at times ``t`` and positions ``x, y, z``, looking along ``heading``
    (radians) panned +-35 deg, pitched ``pitch`` (+-5) deg and rolled +-3 deg, the three
    motions at their own frequencies and ``phases``."""
    yaw = heading + np.deg2rad(35.0) * np.sin(0.45 * t + phases[0])
    pitch = np.deg2rad(float(pitch)) + np.deg2rad(5.0) * np.sin(0.37 * t + phases[1])
    roll = np.deg2rad(3.0) * np.sin(0.53 * t + phases[2])
    poses = np.zeros((t.shape[0], 4, 4))
    poses[:, :3, :3] = _look_rotation(yaw, pitch, roll)
    poses[:, :3, 3] = np.stack([x, y, z], axis=-1)
    poses[:, 3, 3] = 1.0
    return poses
