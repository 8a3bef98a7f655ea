"""Random and hostile input to the depth side: back-projection, the transformer, the
voxel filter and the Euclidean segments.

Each case either returns a valid result (finite float64 arrays of the documented shapes,
checked against independent numpy references) or raises the documented error type
with a message that names the problem; the targeted regression tests pin the leaks
these property tests found (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_depth_inputs.py``.
"""

import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402
from sklearn.pipeline import make_pipeline  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm.camera import PRESETS, Intrinsics  # noqa: E402
from sklearn_ihgmm.depth import (  # noqa: E402
    DepthMapTransformer,
    depth_to_points,
    euclidean_segments,
    voxel_filter,
)

from .depth_strategies import (  # noqa: E402
    _TILTED,
    EXAMPLES,
    FEW,
    SETTINGS,
    assert_close_points,
    camera_problem,
    check_message,
    clouds,
    components,
    depth_images,
    depth_problem,
    param,
    pose_magnitude,
    pose_problem,
    poses,
    reference_points,
    reference_voxels,
    segments_bounds,
    size_values,
    special_floats,
)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(
    depth_images(),
    param,
    param,
    param,
    param,
    st.one_of(st.sampled_from([1.0, 1000.0, 5000.0]), param),
    st.one_of(st.just(0.0), st.floats(0, 10), special_floats),
    st.one_of(st.none(), st.floats(0.1, 20), special_floats),
    poses(),
)
def test_depth_to_points_returns_the_pinhole_points_or_a_clear_error(
    depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose
):
    problem = (
        depth_problem(depth)
        or camera_problem(fx, fy, cx, cy, scale, min_depth, max_depth)
        or pose_problem(pose)
    )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no RuntimeWarning or ComplexWarning either
            out = depth_to_points(
                depth, fx, fy, cx, cy, scale, min_depth=min_depth, max_depth=max_depth, pose=pose
            )
    except ValueError as exc:
        if problem is None:  # only an overflow of float64 may still refuse valid input
            check_message(exc, "float64")
        else:
            check_message(
                exc,
                "depth",
                "fx",
                "fy",
                "cx",
                "cy",
                "pose",
                "min_depth",
                "max_depth",
                "colour",
                "shape",
                "dtype",
                "empty",
            )
        return
    assert problem is None, f"accepted bad input ({problem})"
    assert out.dtype == np.float64 and out.ndim == 2 and out.shape[1] == 3
    assert out.flags.c_contiguous and np.all(np.isfinite(out))
    ref = reference_points(depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose)
    assert_close_points(
        out, ref, pose_magnitude(depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose)
    )


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(
    depth_images(),
    depth_images(),
    st.one_of(st.floats(1.0, 600.0), param),
    st.floats(1.0, 600.0),
    st.floats(-50, 50),
    st.one_of(st.floats(-50, 50), param),
    st.sampled_from([1.0, 1000.0, 5000.0, 1e-300, 1e300]),
    st.one_of(st.none(), st.sampled_from([0.05, 0.1, 1.0, 1e-12, 1e12]), param),
    poses(),
)
def test_transformer_fit_transform_match_the_two_step_references(
    depth, other, fx, fy, cx, cy, scale, voxel_size, pose
):
    tr = DepthMapTransformer(fx, fy, cx, cy, scale, voxel_size=voxel_size, pose=pose)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            out = tr.fit_transform(depth)
    except ValueError as exc:  # InvalidParameterError is a ValueError
        check_message(
            exc,
            "parameter",
            "depth",
            "pose",
            "valid pixel",
            "colour",
            "shape",
            "dtype",
            "empty",
            "float64",
            "sample",
            "feature",
            "complex",
            "X ",
            "must be",
        )
        return
    assert camera_problem(fx, fy, cx, cy, scale) is None and pose_problem(pose) is None
    for image in (depth, other):
        try:
            out = tr.transform(image)
            if np.asarray(image).dtype == object:  # scikit-learn converted it to float
                image = np.asarray(image).astype(np.float64)
        except ValueError as exc:
            check_message(
                exc,
                "features",
                "depth",
                "colour",
                "shape",
                "dtype",
                "empty",
                "float64",
                "sample",
                "complex",
                "X ",
            )
            continue
        assert out.dtype == np.float64 and out.ndim == 2 and out.shape[1] == 3
        assert np.all(np.isfinite(out))
        points = reference_points(image, fx, fy, cx, cy, scale, pose=pose)
        if voxel_size is None:
            assert_close_points(
                out, points, pose_magnitude(image, fx, fy, cx, cy, scale, 0.0, None, pose)
            )
        else:
            # the fused pass equals the public two-step path, exactly
            two_step = voxel_filter(
                depth_to_points(image, fx, fy, cx, cy, scale, pose=pose), voxel_size
            )
            np.testing.assert_array_equal(out, two_step)
            if pose is None:  # the reference points are the kernel's to the last bit
                ref = reference_voxels(depth_to_points(image, fx, fy, cx, cy, scale), voxel_size)
                assert_close_points(out, ref)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(
    arrays(
        st.sampled_from([np.uint16, np.int32, np.float32, np.float64]),
        st.tuples(st.integers(1, 30), st.integers(1, 30)),
    ),
    st.sampled_from([1, 2, 3, 5, 2**70]),
    st.sampled_from([None, _TILTED]),
    st.sampled_from([None, 0.1, 1e-3]),
)
def test_pixel_stride_equals_the_two_step_path_on_the_pixels_read(depth, stride, pose, voxel_size):
    read = np.zeros_like(depth)  # the pixels read, in their place: the reference
    read[::stride, ::stride] = depth[::stride, ::stride]
    cam = dict(fx=40.0, fy=41.0, cx=14.5, cy=15.2, depth_scale=1000.0, pose=pose)
    tr = DepthMapTransformer(**cam, voxel_size=voxel_size, pixel_stride=stride)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            out = tr.fit_transform(depth)
    except ValueError as exc:
        check_message(exc, "valid pixel", "float64")
        try:
            assert len(depth_to_points(read, **cam)) == 0  # the reference has no point
        except ValueError:
            pass  # or fails as well
        return
    points = depth_to_points(read, **cam)
    expected = points if voxel_size is None else voxel_filter(points, voxel_size)
    np.testing.assert_array_equal(out, expected)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(
    st.one_of(
        st.sampled_from(sorted(PRESETS)),
        st.sampled_from([s.upper() for s in PRESETS]),
        st.text(max_size=8),
        st.sampled_from([None, 3, (1.0, 2.0), b"kinect"]),
    ),
    st.dictionaries(
        st.sampled_from(["min_depth", "max_depth", "voxel_size", "pose", "fx", "bogus"]),
        st.sampled_from([0.0, 0.5, None, -1.0]),
        max_size=2,
    ),
)
def test_from_intrinsics_accepts_presets_and_refuses_the_rest(name, kwargs):
    try:
        tr = DepthMapTransformer.from_intrinsics(name, **kwargs)
    except (TypeError, ValueError) as exc:
        check_message(exc, "intrinsics", "preset", "argument", "multiple values")
        return
    cam = Intrinsics.preset(name)
    assert (tr.fx, tr.fy, tr.cx, tr.cy, tr.depth_scale) == (
        cam.fx,
        cam.fy,
        cam.cx,
        cam.cy,
        cam.depth_scale,
    )


@settings(max_examples=FEW, **SETTINGS)
@given(
    st.integers(1, 30),
    st.integers(1, 30),
    st.floats(0.0, 0.95),
    st.integers(0, 2**32 - 1),
    st.sampled_from([np.uint16, np.float32, np.int64]),
    st.sampled_from([None, 0.3]),
)
def test_pipeline_with_the_mixture_fits_a_finite_model_or_says_why_not(
    h, w, invalid, seed, dtype, segments
):
    rng = np.random.default_rng(seed)
    depth = (rng.uniform(0.5, 4.0, size=(h, w)) * 1000).astype(dtype)
    depth[rng.random((h, w)) < invalid] = 0
    pipe = make_pipeline(
        DepthMapTransformer(w / 2 + 1, w / 2 + 1, w / 2, h / 2, 1000.0, voxel_size=0.05),
        IHGaussianMixture(segment_distance=segments),
    )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ConvergenceWarning is allowed
            pipe.fit(depth)
    except ValueError as exc:
        check_message(exc, "valid pixel", "sample")
        return
    gmm = pipe[-1]
    points = pipe[0].transform(depth)
    for values in (gmm.weights_, gmm.means_, gmm.covariances_, gmm.score_samples(points)):
        assert np.all(np.isfinite(values))
    assert gmm.weights_.sum() == pytest.approx(1.0)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(clouds(), size_values)
def test_voxel_filter_gives_the_cell_means_or_a_clear_error(X, size):
    arr = np.asarray(X, dtype=np.float64) if np.size(X) else np.asarray(X).reshape(-1, 3)
    try:
        out = voxel_filter(X, size)
    except ValueError as exc:
        check_message(exc, "voxel_size", "points")
        bad_size = (
            not isinstance(size, (int, float))
            or isinstance(size, bool)
            or not (0 < size < np.inf)
            or size == 10**400
        )
        with np.errstate(all="ignore"):
            overflow = arr.size and not bad_size and not np.isfinite(np.max(np.abs(arr)) / size)
        assert bad_size or not np.all(np.isfinite(arr)) or overflow
        return
    assert out.dtype == np.float64 and out.ndim == 2 and out.shape[1] == 3
    assert np.all(np.isfinite(out))
    # row by row: np.unique sorts the reference cells lexicographically, as documented
    assert_close_points(out, reference_voxels(arr, float(size)))


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(st.integers(1, 6).flatmap(lambda d: clouds(n_features=d)), size_values)
def test_euclidean_segments_are_the_components_or_a_clear_error(X, distance):
    arr = np.asarray(X)
    try:
        labels = euclidean_segments(X, distance)
    except ValueError as exc:
        check_message(exc, "distance", "X ", "X must")
        bad = (
            not isinstance(distance, (int, float))
            or isinstance(distance, bool)
            or not (0 < distance < np.inf)
            or distance == 10**400
        )
        arr = arr.astype(np.float64) if arr.dtype.kind in "iuf" else arr
        with np.errstate(all="ignore"):
            overflow = (
                not bad
                and arr.size
                and np.isfinite(arr).all()
                and not np.isfinite(np.max(np.abs(arr)) / distance)
            )
        assert bad or arr.ndim != 2 or arr.size == 0 or not np.isfinite(arr).all() or overflow
        return
    n = arr.shape[0] if arr.ndim == 2 else 0
    assert labels.dtype == np.int64 and labels.shape == (n,)
    if n == 0:
        return
    # numbered 0..S-1 by each segment's lowest point index
    _, first = np.unique(labels, return_index=True)
    assert labels[0] == 0 and np.array_equal(np.unique(labels), np.arange(first.size))
    assert np.all(np.diff(first) > 0)
    sure, maybe = segments_bounds(arr.astype(np.float64), float(distance))
    same = labels[:, None] == labels[None, :]
    assert np.all(same[sure]), "points closer than the distance in different segments"
    maybe_comp = components(maybe)
    assert np.all(~same | (maybe_comp[:, None] == maybe_comp[None, :])), "over-merged"


# The leaks the property tests above found, one targeted test each.


def test_focal_length_near_zero_is_a_clear_error_not_inf_points():
    depth = np.ones((3, 4))
    for kwargs in (dict(fx=5e-324), dict(fy=1e-320), dict(cx=1e308, fx=1e-10)):
        cam = dict(fx=1.0, fy=1.0, cx=0.0, cy=0.0) | kwargs
        with pytest.raises(ValueError, match=r"pixel rays too large for float64.*intrinsics"):
            depth_to_points(depth, **cam, depth_scale=1.0)
        with pytest.raises(ValueError, match=r"pixel rays too large for float64"):
            DepthMapTransformer(**cam, depth_scale=1.0).fit(depth)
    with pytest.raises(ValueError, match=r"pixel rays too large.*pose entries up to 1e\+300"):
        depth_to_points(depth, 1.0, 1.0, 0.0, 0.0, pose=np.diag([1e300, 1e300, 1e300, 1.0]))


def test_back_projection_overflow_is_a_clear_error():
    depth = np.full((2, 3), 1.7e308)
    with pytest.raises(ValueError, match=r"overflows float64.*depth_scale"):
        depth_to_points(depth, 0.5, 0.5, 0.0, 0.0, depth_scale=1.0)
    tr = DepthMapTransformer(0.5, 0.5, 0.0, 0.0, depth_scale=1.0, voxel_size=None).fit(depth)
    with pytest.raises(ValueError, match=r"overflows float64"):
        tr.transform(depth)
    tr = DepthMapTransformer(0.5, 0.5, 0.0, 0.0, depth_scale=1.0, voxel_size=1e300).fit(depth)
    with pytest.raises(ValueError, match=r"overflows float64"):
        tr.transform(depth)


def test_integers_beyond_float64_are_value_errors_not_overflow_errors():
    with pytest.raises(ValueError, match=r"fx \(focal length in pixels\) must be finite"):
        depth_to_points(np.ones((2, 2)), 10**400, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"distance must be finite"):
        euclidean_segments(np.zeros((2, 3)), 10**400)
    with pytest.raises(ValueError, match=r"Intrinsics.fx must be finite"):
        Intrinsics(10**400, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"min_depth \(metres\) must be finite"):
        DepthMapTransformer(1.0, 1.0, 0.0, 0.0, min_depth=10**400).fit(np.ones((2, 2)))


def test_unreadable_poses_name_the_pose():
    for pose in ([[1, 2], [3]], "identity", np.eye(4, dtype=complex)):
        with pytest.raises(ValueError, match=r"pose must be a 4x4 camera-to-world matrix of real"):
            depth_to_points(np.ones((2, 2)), 1.0, 1.0, 0.0, 0.0, pose=pose)


def test_voxel_sums_near_the_float64_limit_stay_finite():
    points = np.array([[1.7e308, 0.0, 0.0], [1.7e308, 1.0, 0.0], [-1.7e308, 0.0, -1.0]])
    out = voxel_filter(points, 1e300)
    np.testing.assert_array_equal(out, [[-1.7e308, 0.0, -1.0], [1.7e308, 0.5, 0.0]])
    # two pixels in one voxel whose z sum overflows: the fused pass falls back, finite
    depth = np.full((1, 2), 1.7e308)
    cam = dict(fx=1e10, fy=1.0, cx=-1.0, cy=0.0, depth_scale=1.0)
    out = DepthMapTransformer(**cam, voxel_size=1e300).fit_transform(depth)
    np.testing.assert_allclose(out, [[1.5e-10 * 1.7e308, 0.0, 1.7e308]], rtol=1e-15)
    np.testing.assert_array_equal(out, voxel_filter(depth_to_points(depth, **cam), 1e300))


def test_voxel_sums_that_overflow_keep_every_point_in_its_own_voxel():
    # found by the soak: an exact power-of-two rescaling of the sums flushed -2.2e-322
    # to -0.0, moving it from voxel -1 to voxel 0
    X = np.array([[1.7e308, 0.0, 0.0], [-2.2e-322, 0.0, 0.0], [0.0, 0.0, 0.0], [1.7e308, 0.0, 0.0]])
    np.testing.assert_array_equal(
        voxel_filter(X, 1.0), [[-2.2e-322, 0.0, 0.0], [0.0, 0.0, 0.0], [1.7e308, 0.0, 0.0]]
    )


def test_voxel_indices_that_overflow_are_a_clear_error():
    with pytest.raises(ValueError, match=r"voxel_size=1e-300 is too small .* overflow float64"):
        voxel_filter([[1e10, 0.0, 0.0], [2e10, 0.0, 0.0]], 1e-300)
    with pytest.raises(ValueError, match=r"voxel_size=5e-324 is too small"):
        voxel_filter([[1e-3, 0.0, 0.0]], 5e-324)


def test_segments_at_tiny_and_huge_distances_follow_the_definition():
    # distance**2 underflowed to 0: duplicates (distance 0 < distance) were not linked
    X = np.array([[1e-200, 0, 0], [1e-200, 0, 0], [3e-200, 0, 0], [1e-198, 0, 0]])
    np.testing.assert_array_equal(euclidean_segments(X, 1e-199), [0, 0, 0, 1])
    np.testing.assert_array_equal(euclidean_segments(X[:, :2], 1e-199), [0, 0, 0, 1])
    # distance**2 overflowed to inf: the k-d tree raised "floating point overflow"
    X = np.array([[1e200, 0.0], [1e200 + 1e185, 0.0], [-1e200, 0.0]])
    np.testing.assert_array_equal(euclidean_segments(X, 1e190), [0, 0, 1])
    X = np.array([[1.7e308, 0, 0], [-1.7e308, 0, 0], [1.7e308, 0, 0], [1.7e308, 0.2, 0]])
    np.testing.assert_array_equal(euclidean_segments(X, 0.3), [0, 1, 0, 0])
    np.testing.assert_array_equal(euclidean_segments(np.c_[X, X], 0.3), [0, 1, 0, 0])
    with pytest.raises(ValueError, match=r"distance=5e-324 is too small for coordinates up to 1"):
        euclidean_segments([[1.0, 0, 0], [1.0, 0, 0]], 5e-324)
