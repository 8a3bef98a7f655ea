"""A procedural floor of a building and a camera tour through all of it (used by
:mod:`.datasets`).

Floor plan
----------
World frame as for one room (:mod:`._scene`): metres, **z up**, floor ``z = 0``. A
corridor of width ``C`` runs along x, ``y in [D, D + C]``; ``ceil(n / 2)`` rooms of
size ``(Lx, D, Lz)`` stand side by side south of it (``y in [0, D]``), the other
``floor(n / 2)`` north of it (``y in [D + C, 2 D + C]``), each with one door in the middle
of its corridor wall. Walls are single quads (both sides visible), with a lintel over
each door. Each room is furnished like :func:`~._scene.make_indoor_scene`'s, clear of
the camera's track in it and of its way to the door.

The tour
--------
A closed loop at walking speed: east along the corridor's centre line; at each door,
through it to the room's elliptical track (that of :func:`~._scene.camera_path`), once
round the room looking out at its walls, and back to the corridor; at the east end,
back west to the start. Looking along the way in the corridor and the doors, out at the
walls in the rooms, panning +-35 deg, the turns smoothed over half a metre.
"""

from __future__ import annotations

import numpy as np

from ._scene import (
    _assemble,
    _camera_track,
    _furniture,
    _quad,
    hand_held_poses,
)

__all__ = ["building_path", "make_building", "tour_length"]

#: Furniture of each room: boxes, cylinders, spheres, trees (make_indoor_scene's).
_COUNTS = (6, 3, 3, 2)
_STEP = 0.01  # metres between the samples of the tour's centre line
_TURN = 0.5  # metres of the tour over which the direction of view is smoothed
_DOOR_HEIGHT = 2.1  # metres (at most 0.8 of the storey)


def _wall(x0, y0, x1, y1, z0, z1):
    return ("wall", *_quad([[x0, y0, z0], [x1, y1, z0], [x1, y1, z1], [x0, y0, z1]]))


def _wall_with_doors(y, x0, x1, doors, door_width, door_height, lz):
    """Quads of the wall ``y`` from ``x0`` to ``x1`` with doors centred at ``doors``."""
    parts, x = [], x0
    for xd in doors:
        a, b = xd - 0.5 * door_width, xd + 0.5 * door_width
        parts.append(_wall(x, y, a, y, 0.0, lz))
        parts.append(_wall(a, y, b, y, door_height, lz))  # the lintel
        x = b
    parts.append(_wall(x, y, x1, y, 0.0, lz))
    return parts


def _plan(n_rooms, room_size, corridor_width):
    """Rooms as ``(bounds (2, 3), door (x, y), side)`` (side -1 south, +1 north) and the
    corridor's bounds."""
    lx, ly, lz = room_size
    n_south = (n_rooms + 1) // 2
    rooms = []
    for i in range(n_rooms):
        column, side = i // 2, (-1 if i % 2 == 0 else 1)
        y0 = 0.0 if side < 0 else ly + corridor_width
        lo = np.array([column * lx, y0, 0.0])
        door = (lo[0] + 0.5 * lx, ly if side < 0 else ly + corridor_width)
        rooms.append((np.stack([lo, lo + (lx, ly, lz)]), door, side))
    corridor = np.array([[0.0, ly, 0.0], [n_south * lx, ly + corridor_width, lz]])
    return rooms, corridor


def _shell(rooms, corridor, room_size, door_width, ceiling):
    lx, ly, lz = room_size
    door_height = min(_DOOR_HEIGHT, 0.8 * lz)
    length = corridor[1, 0]
    y_south, y_north = corridor[0, 1], corridor[1, 1]
    south = [r for r in rooms if r[2] < 0]
    north = [r for r in rooms if r[2] > 0]
    north_end = len(north) * lx
    parts = []
    for bounds, _, _ in rooms + [(corridor, None, 0)]:
        (x0, y0, _), (x1, y1, _) = bounds
        parts.append(("floor", *_quad([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]])))
        if ceiling:
            parts.append(
                ("ceiling", *_quad([[x0, y0, lz], [x0, y1, lz], [x1, y1, lz], [x1, y0, lz]]))
            )
    parts.append(_wall(0.0, 0.0, length, 0.0, 0.0, lz))  # the outer south wall
    parts += _wall_with_doors(
        y_south, 0.0, length, [d[0] for _, d, _ in south], door_width, door_height, lz
    )
    parts += _wall_with_doors(
        y_north, 0.0, length, [d[0] for _, d, _ in north], door_width, door_height, lz
    )
    y_top = y_north + (ly if north else 0.0)
    if north:
        parts.append(_wall(0.0, y_top, north_end, y_top, 0.0, lz))  # the outer north wall
    parts.append(_wall(0.0, 0.0, 0.0, y_top, 0.0, lz))  # west
    parts.append(_wall(length, 0.0, length, y_north if north_end < length else y_top, 0.0, lz))
    for i in range(1, len(south)):  # between rooms
        parts.append(_wall(i * lx, 0.0, i * lx, y_south, 0.0, lz))
    for i in range(1, len(north) + (north_end < length)):
        parts.append(_wall(i * lx, y_north, i * lx, y_top, 0.0, lz))
    return parts


def _room_track(bounds, side):
    """The room's elliptical track (centre, semi-axes) and where the door way meets it."""
    centre, (a, b) = _camera_track(bounds)
    entry = np.array([centre[0], centre[1] - side * b])  # the side nearest the door
    return centre, (a, b), entry


def _door_way(bounds, door, side, corridor, n=60):
    """Points (n, 2) of the way from the corridor's centre line to the room's track."""
    _, _, entry = _room_track(bounds, side)
    y_mid = 0.5 * (corridor[0, 1] + corridor[1, 1])
    return np.stack([np.full(n, door[0]), np.linspace(y_mid, entry[1], n)], axis=-1)


def make_building(n_rooms, room_size, corridor_width, door_width, seed, ceiling):
    """The floor's mesh (see the module docstring; arguments checked by the caller)."""
    rooms, corridor = _plan(n_rooms, room_size, corridor_width)
    parts = _shell(rooms, corridor, room_size, door_width, ceiling)
    rng = np.random.default_rng(seed)
    for bounds, door, side in rooms:
        lo = bounds[0]
        local = bounds - lo
        centre, (a, b), _ = _room_track(local, side)
        phi = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
        track = centre + np.stack([a * np.cos(phi), b * np.sin(phi)], axis=-1)
        way = _door_way(bounds, door, side, corridor) - lo[:2]
        way = way[(way[:, 1] >= 0.0) & (way[:, 1] <= local[1, 1])]  # its part in the room
        for kind, v, f in _furniture(local[1], rng, np.vstack([track, way]), _COUNTS):
            parts.append((kind, v + lo, f))
    mesh = _assemble(parts)
    mesh.metadata.update(
        {
            "rooms": [b.copy() for b, _, _ in rooms],
            "doors": [(float(x), float(y)) for _, (x, y), _ in rooms],
            "corridor": corridor,
            "door_width": float(door_width),
            "room_size": tuple(float(s) for s in room_size),
            "seed": seed if isinstance(seed, (int, np.integer)) else None,
        }
    )
    return mesh


def _segment(p, q):
    n = max(int(np.ceil(np.hypot(*(q - p)) / _STEP)), 1)
    s = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
    points = p + s * (q - p)
    heading = np.full(n, np.arctan2(q[1] - p[1], q[0] - p[0]))
    return points, heading


def _loop(centre, a, b, phi0, direction):
    """Once round the ellipse from ``phi0``, looking out (along its outward normal)."""
    perimeter = np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan
    n = max(int(np.ceil(perimeter / _STEP)), 8)
    phi = phi0 + direction * np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    points = centre + np.stack([a * np.cos(phi), b * np.sin(phi)], axis=-1)
    normal = np.arctan2(np.sin(phi) * max(a, 1e-6), np.cos(phi) * max(b, 1e-6))
    return points, normal


def _centre_line(mesh, rng):
    """The closed tour's samples (M, 2), about ``_STEP`` apart, and the yaw at each."""
    meta = mesh.metadata
    corridor = np.asarray(meta["corridor"])
    y_mid = 0.5 * (corridor[0, 1] + corridor[1, 1])
    half = 0.5 * (corridor[1, 1] - corridor[0, 1])
    west = np.array([corridor[0, 0] + half, y_mid])
    east = np.array([corridor[1, 0] - half, y_mid])
    pieces, here = [], west
    for bounds, (xd, _) in zip(meta["rooms"], meta["doors"]):
        side = -1 if bounds[0, 1] < corridor[0, 1] else 1
        centre, (a, b), entry = _room_track(np.asarray(bounds), side)
        at_door = np.array([xd, y_mid])
        pieces += [_segment(here, at_door), _segment(at_door, entry)]
        direction = 1.0 if rng.random() < 0.5 else -1.0
        pieces.append(_loop(centre, a, b, -side * 0.5 * np.pi, direction))
        pieces.append(_segment(entry, at_door))
        here = at_door
    pieces += [_segment(here, east), _segment(east, west)]
    points = np.vstack([p for p, _ in pieces])
    yaw = np.unwrap(np.concatenate([h for _, h in pieces]))
    # smooth the turns: a moving average of the unwrapped yaw over _TURN metres (cyclic)
    w = max(int(_TURN / _STEP), 1)
    padded = np.concatenate([yaw[-w:] - (yaw[-1] - yaw[0]), yaw, yaw[:w] + (yaw[-1] - yaw[0])])
    kernel = np.ones(2 * w + 1) / (2 * w + 1)
    return points, np.convolve(padded, kernel, mode="valid")


def tour_length(mesh):
    """Length (metres) of one lap of the tour of ``mesh`` (a building)."""
    points, _ = _centre_line(mesh, np.random.default_rng(0))
    return float(np.sum(np.hypot(*np.diff(np.vstack([points, points[:1]]), axis=0).T)))


def building_path(mesh, n_frames, seed, fps, speed, pitch, height):
    """Poses (n_frames, 4, 4) of the tour (arguments checked by the caller)."""
    rng = np.random.default_rng(seed)
    points, yaw_line = _centre_line(mesh, rng)
    closed = np.vstack([points, points[:1]])
    s_line = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    length = s_line[-1]
    phases = rng.uniform(0.0, 2.0 * np.pi, size=4)
    t = np.arange(n_frames, dtype=np.float64) / float(fps)
    s = np.mod(speed * t, length)
    x = np.interp(s, s_line, closed[:, 0])
    y = np.interp(s, s_line, closed[:, 1])
    turn = yaw_line[-1] - yaw_line[0]  # the yaw's winding over one lap
    heading = np.interp(s, s_line, np.append(yaw_line, yaw_line[0] + turn))
    z = height + 0.1 * np.sin(0.5 * t + phases[1])
    return hand_held_poses(t, heading, x, y, z, pitch, phases[[0, 2, 3]])
