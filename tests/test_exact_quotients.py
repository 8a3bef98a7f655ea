"""The voxel kernels' division-free quotients equal numpy's division exactly.

References: Python's exact rational arithmetic (``fractions``) for the fused
multiply-add, numpy's ``/`` and ``floor`` for the quotients and voxel indices.
"""

from fractions import Fraction

import numpy as np
import pytest
from numba import njit

from sklearn_ihgmm._kernels.checks import column_bounds, indexable, max_abs_if_finite
from sklearn_ihgmm._kernels.fma import fma
from sklearn_ihgmm._kernels.voxel import _fma_quotient, uint16_reciprocal
from sklearn_ihgmm.depth import DepthMapTransformer, depth_to_points, voxel_filter

from .conftest import voxel_reference


@njit
def _fma_each(a, b, c):
    out = np.empty_like(a)
    for i in range(a.shape[0]):
        out[i] = fma(a[i], b[i], c[i])
    return out


@njit
def _quotient_each(x, size, inv):
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = _fma_quotient(x[i], size, inv)
    return out


def test_fma_rounds_once(rng):
    a, b, c = rng.standard_normal((3, 3000)) * 10.0 ** rng.integers(-40, 40, size=(3, 3000))
    exact = [float(Fraction(x) * Fraction(y) + Fraction(z)) for x, y, z in zip(a, b, c)]
    np.testing.assert_array_equal(_fma_each(a, b, c), exact)
    # (1 + e)(1 - e) - 1 = -e**2 exactly; a multiply, then an add, gives 0
    e = 2.0**-30
    one = np.ones(1)
    assert _fma_each(one + e, one - e, -one)[0] == -(e * e)


@pytest.mark.parametrize(
    "scale", [1000.0, 5000.0, 5000.5, 1.0, 3.0, 7.0, 1e-3, 4096.0, 65535.0, 0.1, 1e-300, 1e300]
)
def test_uint16_depths_divide_exactly(scale):
    inv = uint16_reciprocal(scale)
    assert inv == 1.0 / scale  # the check passed: the kernels take the fast quotient
    d = np.arange(65536.0)
    np.testing.assert_array_equal(_quotient_each(d, scale, inv), d / scale)


def test_uint16_reciprocal_refuses_a_reciprocal_that_overflows():
    assert uint16_reciprocal(5e-324) == 0.0  # 1 / 5e-324 is inf: the kernels divide


@pytest.mark.parametrize("size", [0.1, 0.05, 0.03, 0.2, 1.0 / 3.0, 1.0, 1e-3, 2.0**-900])
def test_quotients_near_voxel_faces_are_correctly_rounded(rng, size):
    k = rng.integers(-(2**20), 2**20, size=20000).astype(float)
    x = k * size
    for _ in range(3):  # a few ulps on either side of each face
        step = rng.choice([-np.inf, np.inf], size=x.shape)
        x = np.where(rng.random(x.shape) < 0.5, np.nextafter(x, step), x)
    x = np.concatenate(
        [
            x,
            rng.uniform(-1, 1, 20000) * 2.0**20 * size,
            rng.standard_normal(2000) * 10.0 ** rng.integers(-300, 0, 2000),
        ]
    )
    q = _quotient_each(x, size, 1.0 / size)
    np.testing.assert_array_equal(np.floor(q), np.floor(x / size))
    normal = np.abs(x) > 1e-290 * max(size, 1.0)  # (tiny x: q may be off by an ulp, never
    np.testing.assert_array_equal(q[normal], (x / size)[normal])  # its floor)


@pytest.mark.parametrize("size", [0.1, 0.03, 0.25, 1.0, 2.0, 1e-3])
def test_voxel_filter_on_faces_matches_numpy_floor_division(rng, size):
    # below 1 m the voxel index is the refined quotient, above by the face test
    k = rng.integers(-300, 300, size=(6000, 3)).astype(float)
    points = k * size
    for _ in range(2):
        points = np.where(
            rng.random(points.shape) < 0.5,
            np.nextafter(points, rng.choice([-np.inf, np.inf], points.shape)),
            points,
        )
    expected = voxel_reference(points, size)
    got = voxel_filter(points, size)
    assert got.shape == expected.shape  # the same voxels: no point in a neighbour
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-300)


@pytest.mark.parametrize("scale", [5000.0, 1000.0])
@pytest.mark.parametrize("with_pose", [False, True])
def test_uint16_image_fused_path_equals_the_two_step_path(rng, scale, with_pose):
    # depths on voxel faces (multiples of 0.1 m) and random ones, in sensor units
    faces = (rng.integers(3, 60, size=(96, 128)) * 0.1 * scale).astype(np.uint16)
    depth = np.where(
        rng.random(faces.shape) < 0.5, faces, rng.integers(0, 65536, size=faces.shape)
    ).astype(np.uint16)
    depth[rng.random(depth.shape) < 0.2] = 0
    pose = None
    if with_pose:
        pose = np.eye(4)
        pose[:3, 3] = [0.3, -1.2, 2.0]
    cam = dict(fx=100.0, fy=100.0, cx=64.0, cy=48.0, depth_scale=scale)
    fused = DepthMapTransformer(**cam, pose=pose).fit_transform(depth)
    two_step = voxel_filter(depth_to_points(depth.astype(float), **cam, pose=pose), 0.1)
    np.testing.assert_array_equal(fused, two_step)


def test_max_abs_if_finite_matches_numpy(rng):
    X = rng.standard_normal((500, 3)) * 1e3
    for A in (X, X.astype(np.float32), X[::3, ::2], np.zeros((1, 1))):
        assert max_abs_if_finite(A) == np.max(np.abs(A))
    for bad in (np.nan, np.inf, -np.inf):
        Y = X.copy()
        Y[rng.integers(500), rng.integers(3)] = bad
        assert np.isnan(max_abs_if_finite(Y))


def test_column_bounds_match_numpy(rng):
    X = rng.standard_normal((500, 3)) * 1e3
    for A in (X, X[::-7], X[:1], rng.integers(-9, 9, (40, 2)).astype(float)):
        lo, hi = column_bounds(np.ascontiguousarray(A))
        np.testing.assert_array_equal(lo, A.min(axis=0))
        np.testing.assert_array_equal(hi, A.max(axis=0))


@pytest.mark.parametrize("size", [0.1, 1e-300])
def test_indexable_matches_numpy(size):
    cases = [
        np.zeros((0, 3)),
        np.ones((2, 3)),
        np.array([[1e307, 0.0, 0.0]]),
        np.array([[np.nan, 0.0, 0.0]]),
        np.array([[0.0, -np.inf, 0.0]]),
    ]
    for means in cases:
        with np.errstate(over="ignore", invalid="ignore"):
            expected = bool(np.all(np.isfinite(means / size)))
        assert indexable(means, size) == expected


@pytest.mark.parametrize("dtype", [np.uint16, np.float64])
def test_holes_inside_voxel_runs_change_no_bit(rng, dtype):
    # runs of one voxel broken by holes (0, NaN, out of range) give, to the bit and the
    # sign of zero, the means of the valid pixels' points alone (the two-step path)
    depth = np.full((40, 64), 2000.0)
    depth[:20] = 0.0
    depth[:, ::3] = 0.0
    depth[rng.random(depth.shape) < 0.3] = 0.0
    if dtype == np.float64:
        depth[rng.random(depth.shape) < 0.1] = np.nan
    depth[25, 7] = 9000.0  # beyond max_depth
    depth = depth.astype(dtype)
    # y flipped with -0.0 entries: row cy (ray y 0) gives points with y = -0.0
    pose = np.array([[1, 0, 0, 0], [-0.0, -1, -0.0, -0.0], [0, 0, 1, 0], [0, 0, 0, 1]])
    cam = dict(fx=50.0, fy=50.0, cx=32.0, cy=20.0, depth_scale=1000.0, max_depth=5.0)
    for p in (None, pose):
        fused = DepthMapTransformer(**cam, pose=p).fit_transform(depth)
        points = depth_to_points(depth, **cam, pose=p)
        two_step = voxel_filter(points, 0.1)
        assert fused.shape == two_step.shape == voxel_reference(points, 0.1).shape
        np.testing.assert_array_equal(fused.view(np.int64), two_step.view(np.int64))
        np.testing.assert_allclose(fused, voxel_reference(points, 0.1), rtol=0, atol=1e-12)
