"""Hardening (issue #7): random, and bad, input to every public function of the depth side.

Each case either returns a valid result (finite float64 arrays of the documented
shapes, checked against independent numpy references) or raises the documented
error type with a message that names the problem. The targeted regression tests
at the end pin the leaks these property tests found.

A bounded number of examples runs in the suite; for a soak, set
``IHGMM_SOAK_EXAMPLES`` (e.g. 20000) and run
``python -m pytest tests/test_hardening_depth.py``.
"""

import numbers
import os
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402
from PIL import Image  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402
from sklearn.pipeline import make_pipeline  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm import datasets  # noqa: E402
from sklearn_ihgmm import io as ihio  # noqa: E402
from sklearn_ihgmm.camera import PRESETS, Intrinsics  # noqa: E402
from sklearn_ihgmm.depth import (  # noqa: E402
    DepthMapTransformer,
    depth_to_points,
    euclidean_segments,
    voxel_filter,
)
from sklearn_ihgmm.io import quaternion_to_matrix, read_depth_png, read_tum_folder  # noqa: E402

EXAMPLES = int(os.environ.get("IHGMM_SOAK_EXAMPLES", "40"))
FEW = max(5, EXAMPLES // 4)  # for the slow cases (files, GMM fits, rendering)
# derandomised unless soaking: tests/conftest.py
SETTINGS = dict(deadline=None, suppress_health_check=list(HealthCheck))

INT_DTYPES = [np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64]
FLOAT_DTYPES = [np.float16, np.float32, np.float64]
LEAKS = (IndexError, ZeroDivisionError, KeyError, AttributeError, OverflowError,
         FloatingPointError, UnboundLocalError, SystemError)


def check_message(exc, *words):
    """The message is a sentence that names the problem (one of ``words``)."""
    msg = str(exc)
    assert len(msg) > 15, msg
    assert not type(exc).__name__.startswith("Typing"), msg  # a numba TypingError
    assert any(w.lower() in msg.lower() for w in words), msg


# --------------------------------------------------------------------------- strategies

finite_big = st.floats(-1e308, 1e308, allow_nan=False, allow_infinity=False)
special_floats = st.sampled_from(
    [0.0, -0.0, 5e-324, -5e-324, 2.2e-308, 1e-300, 1e-30, 1.0, 1e30, 1e300, 1.7e308,
     -1.0, -1e30, np.nan, np.inf, -np.inf]
)
# a camera parameter: in range, at and beyond the bounds, or not a number at all
param = st.one_of(
    st.floats(0.01, 2000.0),
    st.floats(0.01, 2000.0),
    special_floats,
    st.integers(-5, 5000),
    st.sampled_from([10**400, -(10**400), True, None, "525", np.float32(500.0),
                     np.int64(300), [500.0], complex(1, 1)]),
)


@st.composite
def depth_images(draw, max_side=24):
    """Depth images of every dtype and layout, with invalid and extreme values."""
    dtype = draw(st.sampled_from(INT_DTYPES + FLOAT_DTYPES + [np.float64] * 3
                                 + [bool, object, np.complex128]))
    h = draw(st.sampled_from([0, 1, 1, 2, 3]) | st.integers(1, max_side))
    w = draw(st.sampled_from([0, 1, 1, 2, 3]) | st.integers(1, max_side))
    fill = draw(st.sampled_from(["random", "zeros", "single", "extreme", "constant"]))
    if dtype in (bool, object, np.complex128):
        img = np.asarray(draw(arrays(np.float64, (h, w), elements=st.floats(0, 9000))))
        img = img.astype(dtype)
    else:
        dt = np.dtype(dtype)
        if dt.kind == "f":
            finfo = np.finfo(dt)
            elements = st.one_of(
                st.floats(0, 20000, width=dt.itemsize * 8),
                st.sampled_from([0.0, -1.0, np.nan, np.inf, -np.inf, float(finfo.max),
                                 float(finfo.tiny), float(finfo.smallest_subnormal),
                                 1e30 if dt.itemsize > 2 else 6e4]),
            )
        else:
            info = np.iinfo(dt)
            elements = st.one_of(
                st.integers(0, min(20000, int(info.max))),
                st.sampled_from([0, int(info.max), int(info.min), 1]),
            )
        img = draw(arrays(dt, (h, w), elements=elements))
        if fill == "zeros":
            img[...] = 0
        elif fill == "single" and img.size:
            img[...] = 0
            img[draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))] = draw(elements)
        elif fill == "constant":
            img[...] = draw(elements)
    layout = draw(st.sampled_from(["c", "fortran", "steps", "transpose", "readonly", "list"]))
    if layout == "fortran":
        img = np.asfortranarray(img)
    elif layout == "steps":
        big = np.repeat(np.repeat(img, 2, axis=0), 3, axis=1)
        img = big[::2, ::3]
    elif layout == "transpose":
        img = np.ascontiguousarray(img.T).T
    elif layout == "readonly":
        img = img.copy()
        img.setflags(write=False)
    elif layout == "list" and dtype is not object:
        return img.tolist()
    return img


@st.composite
def poses(draw):
    kind = draw(st.sampled_from(["none", "none", "rigid", "rigid", "affine", "nan", "shape",
                                 "lastrow", "huge", "list", "text"]))
    if kind == "none":
        return None
    seed = draw(st.integers(0, 2**32 - 1))
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    pose[:3, 3] = draw(arrays(np.float64, 3, elements=st.floats(-1e3, 1e3)))
    if kind == "affine":
        pose[:3, :3] *= draw(st.floats(-3, 3))
    elif kind == "nan":
        pose[draw(st.integers(0, 3)), draw(st.integers(0, 3))] = draw(
            st.sampled_from([np.nan, np.inf, -np.inf]))
    elif kind == "shape":
        return draw(st.sampled_from([np.eye(3), np.eye(4)[:3], np.eye(5), np.ones(16), 1.0]))
    elif kind == "lastrow":
        pose[3] = [0.0, 0.0, 1.0, 1.0]
    elif kind == "huge":
        pose[:3, :3] *= 1e300
    elif kind == "list":
        return pose.tolist()
    elif kind == "text":
        return "identity"
    return pose


def as_array(depth):
    return np.asarray(depth)


def depth_problem(depth):
    """Why ``depth`` is not one depth image, or None (an independent re-statement)."""
    arr = np.asarray(depth)
    if arr.ndim != 2:
        return "shape"
    if arr.dtype.kind not in "iuf":
        return "dtype"
    if arr.size == 0:
        return "empty"
    return None


def real(v):
    """A finite real number (not a bool), as the docstrings define the parameters."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        return False
    try:
        return bool(np.isfinite(float(v)))
    except OverflowError:
        return False


def camera_problem(fx, fy, cx, cy, scale, min_depth=0.0, max_depth=None):

    for v in (fx, fy, cx, cy, scale, min_depth):
        if not real(v):
            return "value"
    if not (fx > 0 and fy > 0 and scale > 0 and min_depth >= 0):
        return "range"
    if max_depth is not None and max_depth != np.inf:
        if not real(max_depth) or not max_depth > 0 or max_depth <= min_depth:
            return "range"
    return None


def pose_problem(pose):
    if pose is None:
        return None
    try:
        arr = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError):
        return "type"
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        return "shape"
    if not np.allclose(arr[3], [0, 0, 0, 1]):
        return "lastrow"
    return None


def reference_points(depth, fx, fy, cx, cy, scale, min_depth=0.0, max_depth=None, pose=None,
                     magnitude=False):
    """Vectorised pinhole back-projection of the valid pixels, straight from the formula."""
    values = np.asarray(depth).astype(np.float64)
    max_depth = np.inf if max_depth is None else float(max_depth)
    with np.errstate(all="ignore"):
        z = values / float(scale)
        valid = (values > 0) & np.isfinite(z) & (z > float(min_depth)) & (z <= max_depth)
        v, u = np.nonzero(valid)
        z = z[v, u]
        rays = np.stack([(u - float(cx)) / float(fx), (v - float(cy)) / float(fy),
                         np.ones(u.shape)], axis=1)
        if pose is None:
            points = rays * z[:, None]
        else:  # z (R ray) + t, as R (z ray) + t would overflow where R shrinks the point
            pose = np.asarray(pose, dtype=np.float64)
            rays = np.abs(rays) if magnitude else rays
            R = np.abs(pose[:3, :3]) if magnitude else pose[:3, :3]
            t = np.abs(pose[:3, 3]) if magnitude else pose[:3, 3]
            points = z[:, None] * (rays @ R.T) + t
    return points.reshape(-1, 3)


def reference_voxels(points, size):
    """np.floor + np.unique; means as sums of p / count, which cannot overflow."""
    if len(points) == 0:
        return np.empty((0, 3))
    with np.errstate(all="ignore"):
        cells = np.floor(points / size) + 0.0
    _, inv = np.unique(cells, axis=0, return_inverse=True)
    inv = inv.ravel()
    counts = np.bincount(inv)
    return np.stack([np.bincount(inv, points[:, j] / counts[inv]) for j in range(3)], axis=1)


def assert_close_points(out, ref, magnitude=None):
    """Equal up to 1e-9 of the magnitude of the terms (per column by default)."""
    assert out.shape == ref.shape
    if ref.size:
        if magnitude is None:
            magnitude = np.max(np.abs(ref), axis=0, keepdims=True)
        assert np.all(np.abs(out - ref) <= 1e-9 * magnitude + 1e-300), (out, ref)


def pose_magnitude(depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose):
    """Size of the terms of R p + t, for a tolerance that survives cancellation."""
    if pose is None:
        return None
    return reference_points(depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose,
                            magnitude=True)


# --------------------------------------------------------------------------- depth_to_points


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(depth_images(), param, param, param, param,
       st.one_of(st.sampled_from([1.0, 1000.0, 5000.0]), param),
       st.one_of(st.just(0.0), st.floats(0, 10), special_floats),
       st.one_of(st.none(), st.floats(0.1, 20), special_floats),
       poses())
def test_depth_to_points_returns_the_pinhole_points_or_a_clear_error(
    depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose
):
    problem = (depth_problem(depth) or camera_problem(fx, fy, cx, cy, scale, min_depth, max_depth)
               or pose_problem(pose))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no RuntimeWarning or ComplexWarning either
            out = depth_to_points(depth, fx, fy, cx, cy, scale, min_depth=min_depth,
                                  max_depth=max_depth, pose=pose)
    except ValueError as exc:
        if problem is None:  # only an overflow of float64 may still refuse valid input
            check_message(exc, "float64")
        else:
            check_message(exc, "depth", "fx", "fy", "cx", "cy", "pose", "min_depth",
                          "max_depth", "colour", "shape", "dtype", "empty")
        return
    assert problem is None, f"accepted bad input ({problem})"
    assert out.dtype == np.float64 and out.ndim == 2 and out.shape[1] == 3
    assert out.flags.c_contiguous and np.all(np.isfinite(out))
    ref = reference_points(depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose)
    assert_close_points(out, ref, pose_magnitude(depth, fx, fy, cx, cy, scale, min_depth,
                                                 max_depth, pose))


# --------------------------------------------------------------------------- transformer


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(depth_images(), depth_images(),
       st.one_of(st.floats(1.0, 600.0), param), st.floats(1.0, 600.0),
       st.floats(-50, 50), st.one_of(st.floats(-50, 50), param),
       st.sampled_from([1.0, 1000.0, 5000.0, 1e-300, 1e300]),
       st.one_of(st.none(), st.sampled_from([0.05, 0.1, 1.0, 1e-12, 1e12]), param),
       poses())
def test_transformer_fit_transform_match_the_two_step_references(
    depth, other, fx, fy, cx, cy, scale, voxel_size, pose
):
    tr = DepthMapTransformer(fx, fy, cx, cy, scale, voxel_size=voxel_size, pose=pose)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            out = tr.fit_transform(depth)
    except ValueError as exc:  # InvalidParameterError is a ValueError
        check_message(exc, "parameter", "depth", "pose", "valid pixel", "colour", "shape",
                      "dtype", "empty", "float64", "sample", "feature", "complex", "X ",
                      "must be")
        return
    assert camera_problem(fx, fy, cx, cy, scale) is None and pose_problem(pose) is None
    for image in (depth, other):
        try:
            out = tr.transform(image)
            if np.asarray(image).dtype == object:  # scikit-learn converted it to float
                image = np.asarray(image).astype(np.float64)
        except ValueError as exc:
            check_message(exc, "features", "depth", "colour", "shape", "dtype", "empty",
                          "float64", "sample", "complex", "X ")
            continue
        assert out.dtype == np.float64 and out.ndim == 2 and out.shape[1] == 3
        assert np.all(np.isfinite(out))
        points = reference_points(image, fx, fy, cx, cy, scale, pose=pose)
        if voxel_size is None:
            assert_close_points(out, points, pose_magnitude(image, fx, fy, cx, cy, scale, 0.0,
                                                            None, pose))
        else:
            # the fused pass equals the public two-step path, exactly
            two_step = voxel_filter(depth_to_points(image, fx, fy, cx, cy, scale, pose=pose),
                                    voxel_size)
            np.testing.assert_array_equal(out, two_step)
            if pose is None:  # the reference points are the kernel's to the last bit
                ref = reference_voxels(depth_to_points(image, fx, fy, cx, cy, scale),
                                       voxel_size)
                assert_close_points(out, ref)


_TILTED = np.eye(4)
_TILTED[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_matrix()
_TILTED[:3, 3] = [1.5, -2.0, 0.25]


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(arrays(st.sampled_from([np.uint16, np.int32, np.float32, np.float64]),
              st.tuples(st.integers(1, 30), st.integers(1, 30))),
       st.sampled_from([1, 2, 3, 5, 2**70]), st.sampled_from([None, _TILTED]),
       st.sampled_from([None, 0.1, 1e-3]))
def test_pixel_stride_equals_the_two_step_path_on_the_pixels_read(depth, stride, pose,
                                                                 voxel_size):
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
@given(st.one_of(st.sampled_from(sorted(PRESETS)), st.sampled_from([s.upper() for s in PRESETS]),
                 st.text(max_size=8), st.sampled_from([None, 3, (1.0, 2.0), b"kinect"])),
       st.dictionaries(st.sampled_from(["min_depth", "max_depth", "voxel_size", "pose",
                                        "fx", "bogus"]), st.sampled_from([0.0, 0.5, None, -1.0]),
                       max_size=2))
def test_from_intrinsics_accepts_presets_and_refuses_the_rest(name, kwargs):
    try:
        tr = DepthMapTransformer.from_intrinsics(name, **kwargs)
    except (TypeError, ValueError) as exc:
        check_message(exc, "intrinsics", "preset", "argument", "multiple values")
        return
    cam = Intrinsics.preset(name)
    assert (tr.fx, tr.fy, tr.cx, tr.cy, tr.depth_scale) == (cam.fx, cam.fy, cam.cx, cam.cy,
                                                            cam.depth_scale)


@settings(max_examples=FEW, **SETTINGS)
@given(st.integers(1, 30), st.integers(1, 30), st.floats(0.0, 0.95), st.integers(0, 2**32 - 1),
       st.sampled_from([np.uint16, np.float32, np.int64]), st.sampled_from([None, 0.3]))
def test_pipeline_with_the_mixture_fits_a_finite_model_or_says_why_not(
    h, w, invalid, seed, dtype, segments
):
    rng = np.random.default_rng(seed)
    depth = (rng.uniform(0.5, 4.0, size=(h, w)) * 1000).astype(dtype)
    depth[rng.random((h, w)) < invalid] = 0
    pipe = make_pipeline(DepthMapTransformer(w / 2 + 1, w / 2 + 1, w / 2, h / 2, 1000.0,
                                             voxel_size=0.05),
                         IHGaussianMixture(segment_distance=segments))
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


# --------------------------------------------------------------------------- point clouds


@st.composite
def clouds(draw, n_features=3, max_n=12):
    n = draw(st.integers(0, max_n))
    kind = draw(st.sampled_from(["raw", "duplicates", "collinear", "mixed", "extreme", "ints",
                                 "nan"]))
    scale = draw(st.sampled_from([1e-9, 1e-3, 1.0, 1e3, 1e6]))
    X = draw(arrays(np.float64, (n, n_features), elements=st.floats(-1, 1))) * scale
    if kind == "duplicates" and n:
        X = np.repeat(X[: max(1, n // 3)], 3, axis=0)[:n]
    elif kind == "collinear":
        X = np.outer(X[:, 0], np.arange(1.0, n_features + 1))
    elif kind == "mixed" and n:
        X = X * np.asarray(draw(arrays(np.float64, n, elements=st.sampled_from(
            [1e-9, 1.0, 1e6, 1e12]))))[:, None]
    elif kind == "extreme" and n:
        X.flat[draw(st.integers(0, X.size - 1))] = draw(st.sampled_from(
            [1.7e308, -1.7e308, 1e300, 5e-324, 1e-310]))
    elif kind == "ints":
        X = np.round(X * 10).astype(draw(st.sampled_from(INT_DTYPES)))
    elif kind == "nan" and n:
        X.flat[draw(st.integers(0, X.size - 1))] = draw(st.sampled_from([np.nan, np.inf]))
    X = X + draw(st.sampled_from([0.0, 0.0, 1e4, -1e6]))  if X.dtype.kind == "f" else X
    layout = draw(st.sampled_from(["c", "fortran", "steps", "readonly", "list"]))
    if layout == "fortran":
        X = np.asfortranarray(X)
    elif layout == "steps":
        X = np.repeat(X, 2, axis=0)[::2]
    elif layout == "readonly":
        X = X.copy()
        X.setflags(write=False)
    elif layout == "list":
        return X.tolist() if n else X
    return X


size_values = st.one_of(st.floats(1e-3, 10.0), st.sampled_from([1e-9, 1e6, 1e150, 1e-150]),
                        special_floats, st.sampled_from([1, 3, None, "0.1", 10**400]))


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(clouds(), size_values)
def test_voxel_filter_gives_the_cell_means_or_a_clear_error(X, size):
    arr = np.asarray(X, dtype=np.float64) if np.size(X) else np.asarray(X).reshape(-1, 3)
    try:
        out = voxel_filter(X, size)
    except ValueError as exc:
        check_message(exc, "voxel_size", "points")
        bad_size = not isinstance(size, (int, float)) or isinstance(size, bool) or not (
            0 < size < np.inf) or size == 10**400
        with np.errstate(all="ignore"):
            overflow = arr.size and not bad_size and not np.isfinite(np.max(np.abs(arr)) / size)
        assert bad_size or not np.all(np.isfinite(arr)) or overflow
        return
    assert out.dtype == np.float64 and out.ndim == 2 and out.shape[1] == 3
    assert np.all(np.isfinite(out))
    # row by row: np.unique sorts the reference cells lexicographically, as documented
    assert_close_points(out, reference_voxels(arr, float(size)))


def segments_bounds(X, distance):
    """(surely linked, possibly linked) matrices; a tie band of 1e-9 absorbs rounding."""
    with np.errstate(all="ignore"):
        diff = X[:, None, :] - X[None, :, :]  # inf when huge: never close
        r2 = np.sum((diff / distance) ** 2, axis=-1)
    return r2 < 1 - 1e-9, r2 < 1 + 1e-9


def components(adjacency):
    from scipy.sparse.csgraph import connected_components

    return connected_components(adjacency, directed=False)[1]


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(st.integers(1, 6).flatmap(lambda d: clouds(n_features=d)), size_values)
def test_euclidean_segments_are_the_components_or_a_clear_error(X, distance):
    arr = np.asarray(X)
    try:
        labels = euclidean_segments(X, distance)
    except ValueError as exc:
        check_message(exc, "distance", "X ", "X must")
        bad = not isinstance(distance, (int, float)) or isinstance(distance, bool) or not (
            0 < distance < np.inf) or distance == 10**400
        arr = arr.astype(np.float64) if arr.dtype.kind in "iuf" else arr
        with np.errstate(all="ignore"):
            overflow = (not bad and arr.size and np.isfinite(arr).all()
                        and not np.isfinite(np.max(np.abs(arr)) / distance))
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


# --------------------------------------------------------------------------- camera


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(param, param, param, param, param)
def test_intrinsics_store_finite_floats_or_raise_type_and_value_errors(fx, fy, cx, cy, scale):
    args = (fx, fy, cx, cy, scale)
    expected = None  # the first bad argument decides, in the order of the fields
    for i, a in enumerate(args):
        if isinstance(a, (bool, np.bool_)) or not isinstance(a, numbers.Real):
            expected = TypeError
        elif not real(a) or (i in (0, 1, 4) and not a > 0):
            expected = ValueError
        if expected:
            break
    try:
        cam = Intrinsics(*args)
    except TypeError as exc:
        assert expected is TypeError
        check_message(exc, "must be a real number")
        return
    except ValueError as exc:
        assert expected is ValueError
        check_message(exc, "must be finite", "must be positive")
        return
    assert expected is None
    stored = (cam.fx, cam.fy, cam.cx, cam.cy, cam.depth_scale)
    assert all(type(v) is float and np.isfinite(v) for v in stored)
    assert stored == tuple(float(a) for a in args)
    assert cam.fx > 0 and cam.fy > 0 and cam.depth_scale > 0
    assert Intrinsics.coerce(cam) is cam


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(st.one_of(st.sampled_from(sorted(PRESETS)), st.text(max_size=10),
                 st.sampled_from([" Tum_FR1 ", "KINECT", None, 1, 2.5, b"redwood", ("kinect",)])))
def test_presets_and_coerce(name):
    key = str(name).strip().lower()
    try:
        cam = Intrinsics.coerce(name)
    except TypeError as exc:
        assert not isinstance(name, str)
        check_message(exc, "Intrinsics or a preset name")
        return
    except ValueError as exc:
        assert isinstance(name, str) and key not in PRESETS
        check_message(exc, "Unknown camera preset")
        assert all(k in str(exc) for k in PRESETS)  # lists the known names
        return
    assert cam is PRESETS[key]
    assert Intrinsics.preset(name) is cam


# --------------------------------------------------------------------------- io: quaternions

vector_entries = st.one_of(st.floats(-10, 10), special_floats)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(st.one_of(arrays(np.float64, 3, elements=vector_entries),
                 st.sampled_from([np.zeros(2), np.zeros(4), 1.0, "xyz", [1, 2, [3]], None])),
       st.one_of(arrays(np.float64, 4, elements=vector_entries),
                 arrays(np.float64, 4, elements=st.floats(-1e-3, 1e-3)).map(lambda q: q * 1e-310),
                 st.sampled_from([np.zeros(3), np.zeros((2, 4)), 1.0, "abcd", None])))
def test_quaternion_to_matrix_is_a_rigid_transform_or_a_clear_error(t, q):
    try:
        m = quaternion_to_matrix(t, q)
    except ValueError as exc:
        check_message(exc, "translation", "quaternion")
        return
    assert m.shape == (4, 4) and m.dtype == np.float64 and np.all(np.isfinite(m))
    R = m[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_array_equal(m[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(m[:3, 3], np.asarray(t, dtype=float))
    qf = np.asarray(q, dtype=float)
    expected = Rotation.from_quat(qf / np.max(np.abs(qf))).as_matrix()
    np.testing.assert_allclose(R, expected, atol=1e-12)


# --------------------------------------------------------------------------- io: PNGs


def png_bytes(array, mode=None):
    import io

    buf = io.BytesIO()
    (Image.fromarray(array) if mode is None else Image.fromarray(array).convert(mode)).save(
        buf, format="PNG")
    return buf.getvalue()


@st.composite
def png_files(draw):
    """(bytes, original 16-bit array or None): real PNGs, cut at random, or noise."""
    kind = draw(st.sampled_from(["16", "16", "8", "rgb", "rgba", "noise", "empty", "signature"]))
    if kind == "noise":
        return draw(st.binary(max_size=300)), None
    if kind == "empty":
        return b"", None
    if kind == "signature":
        return b"\x89PNG\r\n\x1a\n" + draw(st.binary(max_size=200)), None
    h, w = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    values = np.random.default_rng(seed).integers(0, 65536, size=(h, w))
    if kind == "16":
        array = values.astype(np.uint16)
        data = png_bytes(array)
    elif kind == "8":
        array, data = None, png_bytes((values % 256).astype(np.uint8))
    else:
        array = None
        data = png_bytes((values % 256).astype(np.uint8), "RGB" if kind == "rgb" else "RGBA")
    cut = draw(st.one_of(st.just(len(data)), st.integers(0, len(data))))
    return data[:cut], (array if cut == len(data) else ("cut", array))


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(png_files())
def test_read_depth_png_returns_the_stored_values_or_a_clear_error(tmp_path_factory, case):
    data, original = case
    path = tmp_path_factory.mktemp("png") / "d.png"
    path.write_bytes(data)
    try:
        out = read_depth_png(path)
    except ValueError as exc:
        assert not isinstance(original, np.ndarray)
        assert str(path) in str(exc)
        check_message(exc, "16-bit", "damaged", "not an image")
        return
    if original is None:  # noise that Pillow reads as some 16-bit image: still valid output
        assert out.dtype == np.uint16 and out.ndim == 2
        return
    if isinstance(original, tuple):  # cut after the pixel data (e.g. IEND): all values there
        original = original[1]
    assert out.dtype == np.uint16 and out.dtype.isnative and out.ndim == 2
    np.testing.assert_array_equal(out, original)


# --------------------------------------------------------------------------- io: TUM folders

LINE_KINDS = ["ok", "ok", "ok", "comment", "blank", "absent", "no_name", "bad_ts", "nan_ts",
              "garbage"]
GT_KINDS = ["none", "ok", "ok", "short", "nan", "zero_q", "text", "empty", "binary"]


@st.composite
def tum_folders(draw):
    lines = draw(st.lists(st.sampled_from(LINE_KINDS), max_size=6))
    listing = draw(st.sampled_from(["listing", "listing", "names", "binary"]))
    images = draw(st.lists(st.sampled_from(["16", "16", "16", "8", "cut"]), min_size=len(lines),
                           max_size=len(lines)))
    gt = draw(st.sampled_from(GT_KINDS))
    max_frames = draw(st.sampled_from([None, None, 1, 2, 0, -1, 1.5, True]))
    vanish = draw(st.booleans())
    return lines, listing, images, gt, max_frames, vanish


def _write_folder(root, lines, listing, images, gt):
    """Write the folder; the expected (timestamp, array, image kind) of the usable lines."""
    (root / "depth").mkdir(parents=True)
    text = ["# depth maps"]
    expected, bad_line = [], None
    rng = np.random.default_rng(len(lines))
    for i, (kind, image) in enumerate(zip(lines, images)):
        t = f"{1.0 + i * 0.5:.6f}"
        name = f"depth/{t}.png"
        array = rng.integers(0, 65536, size=(3, 4)).astype(np.uint16)
        if kind in ("ok", "absent", "no_name", "bad_ts", "nan_ts", "garbage") and kind != "absent":
            data = png_bytes(array) if image != "8" else png_bytes((array % 256).astype(np.uint8))
            if image == "cut":
                data = data[: len(data) // 2]
            (root / name).write_bytes(data)
        line = {"ok": f"{t} {name}", "comment": "# a comment", "blank": "   ",
                "absent": f"{t} {name}", "no_name": t, "bad_ts": f"t{t} {name}",
                "nan_ts": f"nan {name}", "garbage": "\x07 !? "}[kind]
        text.append(line)
        if kind in ("no_name", "bad_ts", "nan_ts", "garbage") and bad_line is None:
            bad_line = len(text)
        if kind == "ok":
            expected.append((float(t), array, image))
    if listing == "listing":
        (root / "depth.txt").write_text("\n".join(text) + "\n")
    elif listing == "binary":
        (root / "depth.txt").write_bytes(b"\xff\xfe\x00bad")
    gt_text = {
        "ok": "# gt\n1.0 1 2 3 0 0 0 1\n2.0 1 2 3 0.1 0.2 0.3 0.9\n",
        "short": "1.0 2.0 3.0\n", "nan": "1.0 nan 0 0 0 0 0 1\n",
        "zero_q": "1.0 0 0 0 0 0 0 0\n", "text": "one two three four five six seven eight\n",
        "empty": "# nothing\n", "binary": None,
    }.get(gt)
    if gt == "binary":
        (root / "groundtruth.txt").write_bytes(b"\xff\xfe\x00\x01")
    elif gt_text is not None:
        (root / "groundtruth.txt").write_text(gt_text)
    return expected, bad_line


def tum_outcome(lines, listing, images, gt, max_frames, vanish):
    """What read_tum_folder must do, from the folder's spec: (error type, words) or None."""
    if not (isinstance(max_frames, int) and not isinstance(max_frames, bool) and max_frames >= 1
            or max_frames is None):
        return ValueError, "max_frames"
    if listing == "binary":
        return ValueError, "depth.txt: not a UTF-8"
    written = [(k, im) for k, im in zip(lines, images)
               if k not in ("absent", "comment", "blank")]
    if listing == "listing":
        text_lines = ["# depth maps"] + list(lines)
        for number, kind in enumerate(text_lines[1:], start=2):
            if kind in ("no_name", "bad_ts", "nan_ts", "garbage"):
                return ValueError, f"depth.txt:{number}:"
        entries = [k for k in lines if k in ("ok", "absent")]
        if not entries:
            return FileNotFoundError, "No depth frames"
        usable = [im for k, im in zip(lines, images) if k == "ok"]
        if not usable:
            return FileNotFoundError, "None of the"
    else:
        usable = [im for _, im in written]
        if not usable:
            return FileNotFoundError, "No depth frames"
    usable = usable[:max_frames]
    if gt not in ("none", "ok"):
        return ValueError, "groundtruth.txt"
    if vanish:
        return FileNotFoundError, "vanished"
    if any(im != "16" for im in usable):
        return ValueError, ".png"
    return None


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(tum_folders())
def test_read_tum_folder_reads_the_listed_frames_or_a_clear_error(tmp_path_factory, case):
    lines, listing, images, gt, max_frames, vanish = case
    root = tmp_path_factory.mktemp("tum")
    expected, _ = _write_folder(root, lines, listing, images, gt)
    outcome = tum_outcome(*case)
    original_open = ihio.Image.open

    def vanishing_open(path, *args, **kwargs):  # the file disappears just before opening
        os.remove(path)
        return original_open(path, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # listed-but-absent images
        if vanish:
            mp.setattr(ihio.Image, "open", vanishing_open)
        try:
            frames = read_tum_folder(root, max_frames=max_frames)
        except (FileNotFoundError, ValueError) as exc:
            assert outcome is not None, f"refused a good folder: {exc}"
            assert type(exc) is outcome[0], exc
            check_message(exc, outcome[1])
            return
    assert outcome is None, f"read a bad folder, expected {outcome}"
    if listing == "listing":
        want = expected[:max_frames]
        assert [f.timestamp for f in frames] == [t for t, _, _ in want]
        for frame, (_, array, _) in zip(frames, want):
            np.testing.assert_array_equal(frame.depth, array)
    for frame in frames:
        assert frame.depth.dtype == np.uint16 and np.isfinite(frame.timestamp)
        assert (frame.pose is None) == (gt == "none")
        if frame.pose is not None:
            R = frame.pose[:3, :3]
            assert np.all(np.isfinite(frame.pose))
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)


# --------------------------------------------------------------------------- datasets


@pytest.fixture(scope="module")
def wall():
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.box(extents=(4.0, 4.0, 0.1))
    mesh.apply_translation((0.0, 0.0, 2.05))
    return mesh


def is_rotation(R):
    with np.errstate(all="ignore"):  # huge entries: R^T R overflows, and is no rotation
        return bool(np.allclose(R.T @ R, np.eye(3)))


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(st.one_of(st.floats(5.0, 100.0), param), st.floats(5.0, 100.0),
       st.one_of(st.floats(0.0, 20.0), param), st.floats(0.0, 20.0),
       st.one_of(st.integers(1, 20), st.sampled_from([0, -3, 2.0, 2.5, np.nan, "8", None])),
       st.integers(1, 20), st.one_of(st.sampled_from([1000.0, 5000.0]), param),
       st.sampled_from([10.0, None, 1.0, np.nan, -1.0]), st.sampled_from([None, "kinect", "x"]),
       poses())
def test_render_depth_image_gives_uint16_depth_or_a_clear_error(
    wall, fx, fy, cx, cy, width, height, scale, max_depth, noise, pose
):
    pose = np.eye(4) if pose is None else pose
    try:
        depth = datasets.render_depth_image(
            wall, pose, fx=fx, fy=fy, cx=cx, cy=cy, width=width, height=height,
            depth_scale=scale, max_depth=max_depth, noise=noise, seed=0)
    except ValueError as exc:
        check_message(exc, "pose", "fx", "fy", "cx", "cy", "width", "height", "depth_scale",
                      "max_depth", "noise")
        assert (not real(fx) or fx < 1e-3 or not real(cx) or not real(scale) or not scale > 0
                or noise not in (None, "kinect") or max_depth is not None and not real(max_depth)
                or pose_problem(pose) or not is_rotation(np.asarray(pose, float)[:3, :3])
                or not (isinstance(width, numbers.Real) and real(width) and width > 0
                        and float(width).is_integer())), exc
        return
    assert camera_problem(fx, fy, cx, cy, scale) is None and noise in (None, "kinect")
    assert depth.dtype == np.uint16 and depth.shape == (height, int(width))
    R = np.asarray(pose, dtype=float)[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-6)  # only rigid poses render
    if noise is None and np.allclose(pose, np.eye(4)) and max_depth in (10.0, None) and (
            float(scale) * 2.0 < 65535):
        # the wall's front face is at z = 2 m wherever the ray clearly hits it
        v, u = np.mgrid[0:height, 0:int(width)]
        front = (np.abs((u - float(cx)) / float(fx)) < 0.9) & (np.abs((v - float(cy)) / fy) < 0.9)
        assert np.all(depth[front] == np.rint(2.0 * float(scale)))


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(st.one_of(st.floats(-10, 10), special_floats, arrays(np.float64, 3, elements=st.floats(0, 5))))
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
@given(st.one_of(st.integers(0, 5), st.sampled_from([-1, 2.0, True, None])),
       st.one_of(st.none(), st.sampled_from([[[0, 0, 0], [6, 5, 3]], [[0, 0, 0], [np.nan, 5, 3]],
                                             [[0, 0, 0], [1e6, 1e6, 10]], np.zeros(3),
                                             [[0, 0, 0], [-1, 5, 3]]])),
       st.one_of(st.floats(1.0, 60.0), special_floats),
       st.one_of(st.none(), st.floats(0.1, 3.0), special_floats),
       st.one_of(st.floats(0.0, 2.0), special_floats),
       st.one_of(st.floats(-60, 60), special_floats),
       st.one_of(st.integers(0, 2**32), st.sampled_from([-1, None, 1.5])))
def test_camera_path_gives_finite_rigid_poses_or_a_clear_error(
    n, bounds, fps, height, speed, pitch, seed
):
    try:
        poses_ = datasets.camera_path(n, bounds=bounds, fps=fps, height=height, speed=speed,
                                      pitch=pitch, seed=seed)
    except (TypeError, ValueError) as exc:
        check_message(exc, "n_frames", "bounds", "fps", "height", "speed", "pitch", "seed",
                      "integer", "SeedSequence")
        return
    assert poses_.shape == (n, 4, 4) and np.all(np.isfinite(poses_))
    for T in poses_:
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


@settings(max_examples=FEW, **SETTINGS)
@given(st.one_of(st.integers(0, 2), st.sampled_from([-1, 1.0, None])),
       st.one_of(st.integers(1, 12), st.sampled_from([0, -4, 2.5, np.nan])), st.integers(1, 12),
       st.sampled_from([None, "kinect", "gauss"]),
       st.one_of(st.integers(0, 50), st.sampled_from([-1, 1.5, None, "0"])),
       st.one_of(st.sampled_from([1000.0, 5000.0]), special_floats),
       st.sampled_from([30.0, 0.0, np.nan, -5.0]))
def test_make_depth_sequence_gives_the_documented_bunch_or_a_clear_error(
    n, width, height, noise, seed, scale, fps
):
    try:
        data = datasets.make_depth_sequence(n, width=width, height=height, noise=noise, seed=seed,
                                            depth_scale=scale, fps=fps)
    except ValueError as exc:
        check_message(exc, "n_frames", "width", "height", "noise", "seed", "depth_scale", "fps")
        return
    assert data.depth.dtype == np.uint16 and data.depth.shape == (n, height, int(width))
    assert data.poses.shape == (n, 4, 4) and np.all(np.isfinite(data.poses))
    assert np.all(np.isfinite(data.timestamps)) and data.timestamps.shape == (n,)
    assert all(np.isfinite(data[k]) for k in ("fx", "fy", "cx", "cy", "depth_scale"))


@settings(max_examples=FEW, **SETTINGS)
@given(st.one_of(st.integers(0, 50), st.sampled_from([-1, 2.0, True])),
       st.one_of(st.integers(0, 20), st.sampled_from([-1, 1.5, None])),
       st.one_of(st.integers(2, 6), st.sampled_from([1, 0, 4.0, True])), st.booleans())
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
@given(st.one_of(st.integers(0, 2**32), st.sampled_from([None, -1])),
       st.sampled_from([(6.0, 5.0, 3.0), (3.0, 3.0, 2.5), (0.1, 0.1, 0.1), (np.nan, 5, 3),
                        (6.0, 5.0), (-1.0, 5.0, 3.0)]),
       st.integers(0, 3), st.one_of(st.integers(0, 2), st.sampled_from([-1, 1.5])),
       st.booleans())
def test_make_indoor_scene_is_a_finite_mesh_or_a_clear_error(seed, room, boxes, spheres, ceiling):
    try:
        mesh = datasets.make_indoor_scene(seed=seed, room_size=room, n_boxes=boxes,
                                          n_spheres=spheres, n_trees=1, n_cylinders=1,
                                          ceiling=ceiling)
    except (TypeError, ValueError) as exc:
        check_message(exc, "room_size", "n_spheres", "integer", "place", "seed")
        return
    assert np.all(np.isfinite(mesh.vertices)) and len(mesh.faces) > 0
    assert mesh.faces.min() >= 0 and mesh.faces.max() < len(mesh.vertices)


# --------------------------------------------------------------------------- regressions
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
    X = np.array([[1.7e308, 0.0, 0.0], [-2.2e-322, 0.0, 0.0], [0.0, 0.0, 0.0],
                  [1.7e308, 0.0, 0.0]])
    np.testing.assert_array_equal(voxel_filter(X, 1.0),
                                  [[-2.2e-322, 0.0, 0.0], [0.0, 0.0, 0.0], [1.7e308, 0.0, 0.0]])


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


def test_quaternion_and_translation_are_validated():
    with pytest.raises(ValueError, match=r"q \(quaternion qx, qy, qz, qw\) must be 4 real numbers"):
        quaternion_to_matrix([0, 0, 0], [0, 0, 1])
    with pytest.raises(ValueError, match=r"q \(quaternion.*got shape \(\)"):
        quaternion_to_matrix([0, 0, 0], 1.0)
    with pytest.raises(ValueError, match=r"t \(translation tx, ty, tz\) must be 3 real numbers"):
        quaternion_to_matrix(5.0, [0, 0, 0, 1])  # was broadcast to (5, 5, 5)
    with pytest.raises(ValueError, match=r"t \(translation tx, ty, tz\) must be finite"):
        quaternion_to_matrix([np.inf, 0, 0], [0, 0, 0, 1])  # was an inf pose
    # finite quaternions whose squared norm under- or overflows are fine
    expected = quaternion_to_matrix([0, 0, 0], [1, 1, 0, 0])
    np.testing.assert_array_equal(quaternion_to_matrix([0, 0, 0], [1e200, 1e200, 0, 0]), expected)
    np.testing.assert_allclose(quaternion_to_matrix([0, 0, 0], [5e-324, 0, 0, 0]),
                               quaternion_to_matrix([0, 0, 0], [1, 0, 0, 0]))


def test_truncated_png_is_a_value_error_naming_the_file(tmp_path):
    data = png_bytes(np.arange(600, dtype=np.uint16).reshape(20, 30))
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.png' is a damaged or truncated image file"):
        read_depth_png(tmp_path / "cut.png")
    (tmp_path / "dir.png").mkdir()
    with pytest.raises(FileNotFoundError, match=r"dir\.png' \(it is a directory\)"):
        read_depth_png(tmp_path / "dir.png")


def test_png_that_vanishes_before_opening_is_file_not_found(tmp_path, monkeypatch):
    path = tmp_path / "d.png"
    path.write_bytes(png_bytes(np.ones((2, 2), np.uint16)))
    original = ihio.Image.open

    def vanishing_open(p, *args, **kwargs):
        os.remove(p)
        return original(p, *args, **kwargs)

    monkeypatch.setattr(ihio.Image, "open", vanishing_open)
    with pytest.raises(FileNotFoundError, match=r"No depth image at .*d\.png' \(the file vanished\)"):
        read_depth_png(path)


def test_tum_listing_and_groundtruth_errors_name_file_and_line(tmp_path):
    (tmp_path / "depth").mkdir()
    (tmp_path / "depth" / "1.0.png").write_bytes(png_bytes(np.ones((2, 2), np.uint16)))
    (tmp_path / "depth.txt").write_bytes(b"1.0 depth/1.0.png\n\xff\xfe\n")
    with pytest.raises(ValueError, match=r"depth.txt: not a UTF-8 text file"):
        read_tum_folder(tmp_path)
    (tmp_path / "depth.txt").write_text("# x\nnan depth/1.0.png\n")
    with pytest.raises(ValueError, match=r"depth.txt:2: the timestamp 'nan' is not a finite"):
        read_tum_folder(tmp_path)
    (tmp_path / "depth.txt").write_text("1.0 depth/1.0.png\n")
    (tmp_path / "groundtruth.txt").write_text("1.0 inf 0 0 0 0 0 1\n")
    with pytest.raises(ValueError, match=r"groundtruth.txt: data row 1 holds NaN or inf"):
        read_tum_folder(tmp_path)
    (tmp_path / "groundtruth.txt").write_text("1.0 0 0 0 0 0 0 0\n")
    with pytest.raises(ValueError, match=r"groundtruth.txt: quaternion must be finite and non-zero"):
        read_tum_folder(tmp_path)
    (tmp_path / "groundtruth.txt").write_text("# empty\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "input contained no data" no longer leaks
        with pytest.raises(ValueError, match=r"groundtruth.txt: expected rows of 8 numbers"):
            read_tum_folder(tmp_path)


def test_png_names_that_are_not_finite_timestamps_or_are_directories(tmp_path):
    (tmp_path / "depth").mkdir()
    (tmp_path / "depth" / "1.0.png").write_bytes(png_bytes(np.ones((2, 2), np.uint16)))
    (tmp_path / "depth" / "2.0.png").mkdir()  # not a file: ignored
    assert [f.timestamp for f in read_tum_folder(tmp_path)] == [1.0]
    (tmp_path / "depth" / "nan.png").write_bytes(png_bytes(np.ones((2, 2), np.uint16)))
    with pytest.raises(ValueError, match=r"nan\.png: the file name is not a timestamp"):
        read_tum_folder(tmp_path)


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
    for pose, match in [(np.full((4, 4), np.nan), r"pose must hold finite values"),
                        (np.diag([2.0, 2.0, 2.0, 1.0]), r"pose is not rigid"),
                        (np.diag([1.0, 1.0, -1.0, 1.0]), r"pose is a reflection"),
                        (np.ones((4, 4)), r"last row \[0, 0, 0, 1\]")]:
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
