"""The synthetic building (datasets.make_building) and its camera tour (building_path)."""

import numpy as np
import pytest

from sklearn_ihgmm import datasets as D


@pytest.fixture(scope="module")
def floor():
    return D.make_building(3, seed=1)


def _crossings(p, q, tris):
    """Whether each segment p -> q (N, 3) crosses any triangle (T, 3, 3): Moller-Trumbore."""
    d = q - p
    e1, e2 = tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    h = np.cross(d[:, None], e2[None])  # (N, T, 3)
    a = np.einsum("ntk,tk->nt", h, e1)
    ok = np.abs(a) > 1e-12
    f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
    s = p[:, None] - tris[None, :, 0]
    u = f * np.einsum("ntk,ntk->nt", s, h)
    qv = np.cross(s, e1[None])
    v = f * np.einsum("nk,ntk->nt", d, qv)
    t = f * np.einsum("tk,ntk->nt", e2, qv)
    return (ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)).any(axis=1)


def test_floor_plan(floor):
    meta = floor.metadata
    assert floor.bounds.tolist() == [[0.0, 0.0, 0.0], [12.0, 12.0, 3.0]]
    assert len(meta["rooms"]) == 3 and len(meta["doors"]) == 3
    np.testing.assert_array_equal(meta["corridor"], [[0.0, 5.0, 0.0], [12.0, 7.0, 3.0]])
    # each door is in the wall between its room and the corridor, in the middle
    for bounds, (x, y) in zip(meta["rooms"], meta["doors"]):
        assert x == 0.5 * (bounds[0, 0] + bounds[1, 0])
        assert y in (bounds[0, 1], bounds[1, 1]) and y in (5.0, 7.0)
    kinds = {kind for kind, _, _ in meta["parts"]}
    assert kinds == {"floor", "wall", "ceiling", "box", "cylinder", "sphere", "trunk", "crown"}
    # furniture in every room, inside it
    tris = floor.vertices[floor.faces]
    for bounds in meta["rooms"]:
        centre = tris.mean(axis=1)
        inside = np.all((centre >= bounds[0]) & (centre <= bounds[1]), axis=1)
        furniture = [a for kind, a, b in meta["parts"] if kind == "box" and inside[a:b].all()]
        assert len(furniture) == 6


def test_seeded_and_deterministic(floor):
    again = D.make_building(3, seed=1)
    np.testing.assert_array_equal(floor.vertices, again.vertices)
    np.testing.assert_array_equal(floor.faces, again.faces)
    other = D.make_building(3, seed=2)
    assert other.vertices.shape != floor.vertices.shape or not np.array_equal(
        other.vertices, floor.vertices
    )
    a = D.building_path(floor, 200, seed=3)
    np.testing.assert_array_equal(a, D.building_path(floor, 200, seed=3))
    np.testing.assert_array_equal(a[:50], D.building_path(floor, 50, seed=3))


def test_tour_visits_every_room_and_never_crosses_a_wall(floor):
    poses = D.building_path(floor, fps=4.0, speed=0.25)  # one lap, a pose every 6 cm
    R = poses[:, :3, :3]
    np.testing.assert_allclose(
        R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    xyz = poses[:, :3, 3]
    steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    assert steps.max() < 0.1  # no jumps
    tris, parts = floor.vertices[floor.faces], floor.metadata["parts"]
    solid = tris[
        np.concatenate([np.arange(a, b) for k, a, b in parts if k not in ("floor", "ceiling")])
    ]
    # the checker: through the south wall; through the first door, below its lintel
    p = np.array([[3.0, 2.5, 1.4], [3.0, 4.0, 1.4]])
    q = np.array([[3.0, -1.0, 1.4], [3.0, 6.0, 1.4]])
    assert _crossings(p, q, solid).tolist() == [True, False]
    closed = np.vstack([xyz, xyz[:1]])  # the lap closes: back to its start
    assert not _crossings(closed[:-1], closed[1:], solid).any()
    for bounds in floor.metadata["rooms"]:
        inside = np.all(
            (xyz[:, :2] > bounds[0, :2] + 1.0) & (xyz[:, :2] < bounds[1, :2] - 1.0), axis=1
        )
        assert inside.mean() > 0.1
    # nothing in sight nearer than 0.3 m, and walls all round (no view into the void)
    for pose in poses[::8]:
        z = D.render_depth_image(
            floor, pose, fx=40.0, fy=40.0, cx=39.5, cy=29.5, width=80, height=60, max_depth=None
        )
        assert z.min() > 300  # mm; 0 would be a pixel that sees nothing


def test_second_lap_repeats_the_first(floor):
    lap = D.building_path(floor, fps=10.0, speed=0.5)
    two = D.building_path(floor, 2 * lap.shape[0], fps=10.0, speed=0.5)
    # the same places on the floor (the height's phase differs), to a step of 0.05 m
    d = np.linalg.norm(two[lap.shape[0] :, :2, 3] - lap[:, :2, 3], axis=1)
    assert d.max() < 0.06


def test_depth_sequence_through_the_building(floor):
    poses = D.building_path(floor, 3)
    data = D.make_depth_sequence(3, width=80, height=60, scene=floor, poses=poses, noise=None)
    np.testing.assert_array_equal(data.poses, poses)
    z = D.render_depth_image(floor, poses[2], width=80, height=60, **_intrinsics(data))
    np.testing.assert_array_equal(data.depth[2], z)
    with pytest.raises(ValueError, match=r"poses must have shape \(n_frames, 4, 4\) = \(4, 4, 4\)"):
        D.make_depth_sequence(4, scene=floor, poses=poses)


def _intrinsics(data):
    return {k: data[k] for k in ("fx", "fy", "cx", "cy")}


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_rooms": 0}, "n_rooms must be a positive integer"),
        ({"n_rooms": 2.5}, "n_rooms must be a positive integer"),
        ({"n_rooms": True}, "n_rooms must be a positive integer"),
        ({"room_size": (6.0, 5.0)}, "room_size must be 3 finite numbers"),
        ({"room_size": (6.0, np.nan, 3.0)}, "room_size must be 3 finite numbers"),
        ({"room_size": (1.5, 5.0, 3.0)}, r"room_size must be at least \(2.0, 3.0, 2.2\)"),
        ({"room_size": (6.0, 5.0, 2.0)}, "room_size must be at least"),
        ({"corridor_width": 0.5}, "corridor_width must be at least 1.2 m"),
        ({"corridor_width": np.inf}, "corridor_width must be finite"),
        ({"door_width": 0.3}, "door_width must be at least 0.8 m"),
        ({"door_width": 5.5}, r"Lx at least door_width \+ 1 m"),
        ({"seed": -1}, "seed must be a non-negative integer"),
        ({"ceiling": "yes"}, "ceiling must be True or False"),
    ],
)
def test_make_building_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        D.make_building(**kwargs)


def test_building_path_bad_parameters(floor):
    with pytest.raises(ValueError, match="building must be a mesh made by make_building"):
        D.building_path(D.make_indoor_scene(seed=0), 3)
    with pytest.raises(ValueError, match="n_frames must be a non-negative integer or None"):
        D.building_path(floor, -1)
    with pytest.raises(ValueError, match="speed must be positive"):
        D.building_path(floor, 3, speed=0.0)
    with pytest.raises(ValueError, match="fps must be positive"):
        D.building_path(floor, 3, fps=-1.0)
    with pytest.raises(ValueError, match="height must be between 0.1 m and"):
        D.building_path(floor, 3, height=5.0)
    assert D.building_path(floor, 0).shape == (0, 4, 4)
