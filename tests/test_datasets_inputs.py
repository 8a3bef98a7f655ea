"""Random and hostile arguments to the synthetic datasets: rendering, noise, camera
paths, sequences and scenes.

Each case either returns a valid result (finite float64 arrays of the documented shapes,
checked against independent numpy references) or raises the documented error type
with a message that names the problem; the targeted regression tests pin the leaks
these property tests found (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_datasets_inputs.py``.
"""

import numbers

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

from sklearn_ihgmm import datasets  # noqa: E402

from .depth_strategies import (  # noqa: E402
    EXAMPLES,
    FEW,
    SETTINGS,
    camera_problem,
    check_message,
    is_rotation,
    param,
    pose_problem,
    poses,
    real,
    special_floats,
)


@pytest.fixture(scope="module")
def wall():
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.box(extents=(4.0, 4.0, 0.1))
    mesh.apply_translation((0.0, 0.0, 2.05))
    return mesh


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(
    st.one_of(st.floats(5.0, 100.0), param),
    st.floats(5.0, 100.0),
    st.one_of(st.floats(0.0, 20.0), param),
    st.floats(0.0, 20.0),
    st.one_of(st.integers(1, 20), st.sampled_from([0, -3, 2.0, 2.5, np.nan, "8", None])),
    st.integers(1, 20),
    st.one_of(st.sampled_from([1000.0, 5000.0]), param),
    st.sampled_from([10.0, None, 1.0, np.nan, -1.0]),
    st.sampled_from([None, "kinect", "x"]),
    poses(),
)
def test_render_depth_image_gives_uint16_depth_or_a_clear_error(
    wall, fx, fy, cx, cy, width, height, scale, max_depth, noise, pose
):
    pose = np.eye(4) if pose is None else pose
    try:
        depth = datasets.render_depth_image(
            wall,
            pose,
            fx=fx,
            fy=fy,
            cx=cx,
            cy=cy,
            width=width,
            height=height,
            depth_scale=scale,
            max_depth=max_depth,
            noise=noise,
            seed=0,
        )
    except ValueError as exc:
        check_message(
            exc,
            "pose",
            "fx",
            "fy",
            "cx",
            "cy",
            "width",
            "height",
            "depth_scale",
            "max_depth",
            "noise",
        )
        assert (
            not real(fx)
            or fx < 1e-3
            or not real(cx)
            or not real(scale)
            or not scale > 0
            or noise not in (None, "kinect")
            or max_depth is not None
            and not real(max_depth)
            or pose_problem(pose)
            or not is_rotation(np.asarray(pose, float)[:3, :3])
            or not (
                isinstance(width, numbers.Real)
                and real(width)
                and width > 0
                and float(width).is_integer()
            )
        ), exc
        return
    assert camera_problem(fx, fy, cx, cy, scale) is None and noise in (None, "kinect")
    assert depth.dtype == np.uint16 and depth.shape == (height, int(width))
    R = np.asarray(pose, dtype=float)[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-6)  # only rigid poses render
    if (
        noise is None
        and np.allclose(pose, np.eye(4))
        and max_depth in (10.0, None)
        and (float(scale) * 2.0 < 65535)
    ):
        # the wall's front face is at z = 2 m wherever the ray clearly hits it
        v, u = np.mgrid[0:height, 0 : int(width)]
        front = (np.abs((u - float(cx)) / float(fx)) < 0.9) & (np.abs((v - float(cy)) / fy) < 0.9)
        assert np.all(depth[front] == np.rint(2.0 * float(scale)))


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(
    st.one_of(st.floats(-10, 10), special_floats, arrays(np.float64, 3, elements=st.floats(0, 5)))
)
def test_kinect_sigma_is_the_published_formula(z):
    with np.errstate(over="ignore"):  # (1.7e308 - 0.4)**2 is inf, as numpy computes it
        sigma = datasets.kinect_sigma(z)
    z = np.asarray(z, dtype=float)
    with np.errstate(all="ignore"):
        expected = 0.0012 + 0.0019 * (z - 0.4) ** 2
    np.testing.assert_array_equal(sigma, expected)  # NaN and inf propagate, like a ufunc
    finite = np.isfinite(z) & (np.abs(z) < 1e150)
    assert np.all(np.asarray(sigma)[finite] > 0)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(
    st.one_of(st.integers(0, 5), st.sampled_from([-1, 2.0, True, None])),
    st.one_of(
        st.none(),
        st.sampled_from(
            [
                [[0, 0, 0], [6, 5, 3]],
                [[0, 0, 0], [np.nan, 5, 3]],
                [[0, 0, 0], [1e6, 1e6, 10]],
                np.zeros(3),
                [[0, 0, 0], [-1, 5, 3]],
            ]
        ),
    ),
    st.one_of(st.floats(1.0, 60.0), special_floats),
    st.one_of(st.none(), st.floats(0.1, 3.0), special_floats),
    st.one_of(st.floats(0.0, 2.0), special_floats),
    st.one_of(st.floats(-60, 60), special_floats),
    st.one_of(st.integers(0, 2**32), st.sampled_from([-1, None, 1.5])),
)
def test_camera_path_gives_finite_rigid_poses_or_a_clear_error(
    n, bounds, fps, height, speed, pitch, seed
):
    try:
        poses_ = datasets.camera_path(
            n, bounds=bounds, fps=fps, height=height, speed=speed, pitch=pitch, seed=seed
        )
    except (TypeError, ValueError) as exc:
        check_message(
            exc,
            "n_frames",
            "bounds",
            "fps",
            "height",
            "speed",
            "pitch",
            "seed",
            "integer",
            "SeedSequence",
        )
        return
    assert poses_.shape == (n, 4, 4) and np.all(np.isfinite(poses_))
    for T in poses_:
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


@settings(max_examples=FEW, **SETTINGS)
@given(
    st.one_of(st.integers(0, 2), st.sampled_from([-1, 1.0, None])),
    st.one_of(st.integers(1, 12), st.sampled_from([0, -4, 2.5, np.nan])),
    st.integers(1, 12),
    st.sampled_from([None, "kinect", "gauss"]),
    st.one_of(st.integers(0, 50), st.sampled_from([-1, 1.5, None, "0"])),
    st.one_of(st.sampled_from([1000.0, 5000.0]), special_floats),
    st.sampled_from([30.0, 0.0, np.nan, -5.0]),
)
def test_make_depth_sequence_gives_the_documented_bunch_or_a_clear_error(
    n, width, height, noise, seed, scale, fps
):
    try:
        data = datasets.make_depth_sequence(
            n, width=width, height=height, noise=noise, seed=seed, depth_scale=scale, fps=fps
        )
    except ValueError as exc:
        check_message(exc, "n_frames", "width", "height", "noise", "seed", "depth_scale", "fps")
        return
    assert data.depth.dtype == np.uint16 and data.depth.shape == (n, height, int(width))
    assert data.poses.shape == (n, 4, 4) and np.all(np.isfinite(data.poses))
    assert np.all(np.isfinite(data.timestamps)) and data.timestamps.shape == (n,)
    assert all(np.isfinite(data[k]) for k in ("fx", "fy", "cx", "cy", "depth_scale"))


@settings(max_examples=FEW, **SETTINGS)
@given(
    st.one_of(st.integers(0, 50), st.sampled_from([-1, 2.0, True])),
    st.one_of(st.integers(0, 20), st.sampled_from([-1, 1.5, None])),
    st.one_of(st.integers(2, 6), st.sampled_from([1, 0, 4.0, True])),
    st.booleans(),
)
def test_scene_points_and_dense_cloud_are_finite_or_refused(n, seed, resolution, return_pose):
    try:
        P = datasets.make_scene_points(n, seed=seed)
    except ValueError as exc:
        check_message(exc, "n_points", "seed")
    else:
        assert P.shape == (n, 3) and P.dtype == np.float64 and np.all(np.isfinite(P))
    try:
        out = datasets.make_dense_cloud(seed=seed, resolution=resolution, return_pose=return_pose)
    except ValueError as exc:
        check_message(exc, "resolution", "seed")
        return
    P, pose = out if return_pose else (out, None)
    assert P.ndim == 2 and P.shape[1] == 3 and np.all(np.isfinite(P))
    assert pose is None or (pose.shape == (4, 4) and np.all(np.isfinite(pose)))


@settings(max_examples=FEW, **SETTINGS)
@given(
    st.one_of(st.integers(0, 2**32), st.sampled_from([None, -1])),
    st.sampled_from(
        [
            (6.0, 5.0, 3.0),
            (3.0, 3.0, 2.5),
            (0.1, 0.1, 0.1),
            (np.nan, 5, 3),
            (6.0, 5.0),
            (-1.0, 5.0, 3.0),
        ]
    ),
    st.integers(0, 3),
    st.one_of(st.integers(0, 2), st.sampled_from([-1, 1.5])),
    st.booleans(),
)
def test_make_indoor_scene_is_a_finite_mesh_or_a_clear_error(seed, room, boxes, spheres, ceiling):
    try:
        mesh = datasets.make_indoor_scene(
            seed=seed,
            room_size=room,
            n_boxes=boxes,
            n_spheres=spheres,
            n_trees=1,
            n_cylinders=1,
            ceiling=ceiling,
        )
    except (TypeError, ValueError) as exc:
        check_message(exc, "room_size", "n_spheres", "integer", "place", "seed")
        return
    assert np.all(np.isfinite(mesh.vertices)) and len(mesh.faces) > 0
    assert mesh.faces.min() >= 0 and mesh.faces.max() < len(mesh.vertices)


def test_render_refuses_non_finite_parameters_and_non_rigid_poses(wall):
    cam = dict(fx=50.0, fy=50.0, cx=31.5, cy=23.5, width=64, height=48)
    for kwargs, match in [
        (dict(cx=np.nan), r"cx must be finite, got nan"),
        (dict(fx=np.inf), r"fx must be finite, got inf"),
        (dict(width=2.5), r"width must be a positive integer \(pixels\), got 2.5"),
        (dict(height=np.nan), r"height must be a positive integer"),
        (dict(depth_scale=np.inf), r"depth_scale must be finite"),
        (dict(max_depth=np.nan), r"max_depth must be finite"),
    ]:
        with pytest.raises(ValueError, match=match):
            datasets.render_depth_image(wall, np.eye(4), **(cam | kwargs))
    for pose, match in [
        (np.full((4, 4), np.nan), r"pose must hold finite values"),
        (np.diag([2.0, 2.0, 2.0, 1.0]), r"pose is not rigid"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), r"pose is a reflection"),
        (np.ones((4, 4)), r"last row \[0, 0, 0, 1\]"),
    ]:
        with pytest.raises(ValueError, match=match):
            datasets.render_depth_image(wall, pose, **cam)
    bad = wall.copy()
    vertices = bad.vertices.copy()
    vertices[0, 0] = np.nan
    bad.vertices = vertices
    with pytest.raises(ValueError, match=r"mesh vertices must be finite"):
        datasets.render_depth_image(bad, np.eye(4), **cam)
    with pytest.raises(TypeError, match=r"mesh must be a trimesh.Trimesh"):
        datasets.render_depth_image(np.zeros((3, 3)), np.eye(4), **cam)


def test_dataset_arguments_are_validated_before_use():
    with pytest.raises(ValueError, match=r"bounds must be finite"):
        datasets.camera_path(2, bounds=[[0, 0, 0], [np.nan, 1, 1]])
    for name in ("speed", "pitch", "height"):
        with pytest.raises(ValueError, match=rf"{name} must be finite, got nan"):
            datasets.camera_path(2, **{name: np.nan})
    with pytest.raises(ValueError, match=r"width must be a positive integer"):
        datasets.make_depth_sequence(0, width=-5, height=4)  # was numpy's "negative dimensions"
    with pytest.raises(ValueError, match=r"seed must be a non-negative integer"):
        datasets.make_depth_sequence(1, width=4, height=4, seed=1.5)  # was a TypeError deep down
    with pytest.raises(ValueError, match=r"noise must be None or 'kinect'"):
        datasets.make_depth_sequence(0, width=4, height=4, noise="gauss")
    with pytest.raises(ValueError, match=r"seed must be a non-negative integer"):
        datasets.make_scene_points(5, seed=-1)
