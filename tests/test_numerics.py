"""The hand-written elementary functions of the EM kernel against numpy.

``exp_neg_abs`` (Cody-Waite reduction + degree-13 polynomial) claims 1 ulp over its
whole domain, ``log1p_sum`` (one ``log`` per 512 factors) the error bound in its
docstring. The references are numpy's ``exp``/``log1p`` and, where the platform has
an 80-bit or wider ``long double``, ``exp`` in that precision (nearly the exact value).
"""

import math

import numpy as np
import pytest

from sklearn_ihgmm._kernels.gaussian import exp_neg_abs, log1p_sum

EPS = np.finfo(np.float64).eps
EXP_FLOOR = np.exp(-708.0)  # the documented floor of exp_neg_abs
WIDE = np.finfo(np.longdouble).nmant >= 63  # x86 extended or quad precision


def exp_neg_abs_of(x):
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x)
    bits = np.empty(x.shape[0], dtype=np.int64)
    exp_neg_abs(x, out, bits, bits.view(np.float64))
    return out


def ulps(got, ref):
    """|got - ref| in units of the float64 spacing at ``ref``."""
    ref64 = np.asarray(ref, dtype=np.float64)
    diff = np.abs(np.asarray(got, dtype=ref.dtype) - ref)
    return (diff / np.spacing(ref64).astype(ref.dtype)).astype(np.float64)


def domain_sweep():
    dense = np.linspace(0.0, 708.0, 2_000_001)  # step 3.5e-4, every reduction interval
    small = np.geomspace(1e-320, 1.0, 200_001)  # r tiny and k = 0: the polynomial's head
    random = np.random.default_rng(7).uniform(0.0, 708.0, 1_000_000)
    # either side of each reduction boundary x = (k + 1/2) ln 2, where k changes
    halves = (np.arange(1022) + 0.5) * np.log(2.0)
    edges = np.concatenate([np.nextafter(halves, 0.0), halves, np.nextafter(halves, 1e3)])
    x = np.concatenate([dense, small, random, edges[edges <= 708.0]])
    return np.concatenate([x, -x])  # exp(-|x|): the sign must not matter


def test_exp_neg_abs_within_two_ulp_of_numpy_exp_over_its_domain():
    # 1 ulp of ours (against the exact value: next test) plus np.exp's own error, which
    # is below 1 ulp in numpy 2 (measured: never more than 1 ulp apart) but not in
    # numpy 1.24 (2 ulp apart at some points, where ours is within 1 of the exact value)
    x = domain_sweep()
    got = exp_neg_abs_of(x)
    apart = ulps(got, np.exp(-np.abs(x)))
    assert apart.max() <= 2.0
    assert np.mean(apart > 1.0) < 1e-3


@pytest.mark.skipif(not WIDE, reason="long double is float64 here: no wider reference")
def test_exp_neg_abs_within_one_ulp_of_the_exact_value():
    x = domain_sweep()
    got = exp_neg_abs_of(x)
    exact = np.exp(-np.abs(x).astype(np.longdouble))  # 11 more bits than float64
    err = ulps(got, exact)
    assert err.max() < 1.0  # measured 0.88 on x86-64
    assert np.mean(err > 0.5) < 0.1  # mostly correctly rounded (measured 5 %)


def test_exp_neg_abs_is_even_in_its_argument():
    x = domain_sweep()
    x = x[: x.size // 2]
    np.testing.assert_array_equal(exp_neg_abs_of(x), exp_neg_abs_of(-x))


@pytest.mark.parametrize("x, expected", [
    (0.0, 1.0),
    (-0.0, 1.0),
    (5e-324, 1.0),  # smallest subnormal
    (1e-300, 1.0),
    (1e-17, 1.0),  # below half an ulp of 1
    (1e-16, np.nextafter(1.0, 0.0)),
    (1.0, np.exp(-1.0)),
    (708.0, np.exp(-708.0)),  # the last exact point: the floor itself
])
def test_exp_neg_abs_edge_values(x, expected):
    got = exp_neg_abs_of(np.array([x, -x]))
    assert ulps(got, np.array([expected, expected])).max() <= 1.0


@pytest.mark.parametrize("x", [np.nextafter(708.0, 1e3), 709.0, 745.0, 746.0, 1e300,
                               np.finfo(np.float64).max, np.inf])
def test_exp_neg_abs_floors_at_exp_minus_708(x):
    # documented: arguments past the underflow boundary give exp(-708), not a
    # subnormal or zero (these are weights added to terms of order one)
    got = exp_neg_abs_of(np.array([x, -x]))
    assert ulps(got, np.array([EXP_FLOOR, EXP_FLOOR])).max() <= 1.0
    assert np.all(got > 0.0)


def test_exp_neg_abs_propagates_nan():
    got = exp_neg_abs_of(np.array([1.0, np.nan, -np.nan, 2.0]))
    assert np.isnan(got[1]) and np.isnan(got[2])
    np.testing.assert_array_equal(got[[0, 3]], exp_neg_abs_of(np.array([1.0, 2.0])))


def test_exp_neg_abs_of_nothing():
    assert exp_neg_abs_of(np.empty(0)).shape == (0,)


def log1p_sum_bound(e):
    """The error bound in ``log1p_sum``'s docstring."""
    n_blocks = -(-e.size // 512)
    total = math.fsum(np.log1p(e))
    return e.size * EPS + n_blocks * (np.spacing(512 * np.log(2.0)) + EPS * total)


@pytest.mark.parametrize("n", [0, 1, 2, 511, 512, 513, 1024, 5000, 100_000])
@pytest.mark.parametrize("kind", ["uniform", "ones", "tiny", "mixed"])
def test_log1p_sum_within_its_bound_of_numpy_log1p(n, kind):
    rng = np.random.default_rng(n)
    e = {
        "uniform": lambda: rng.uniform(0.0, 1.0, n),
        "ones": lambda: np.ones(n),  # each block's product is 2**512 at most
        "tiny": lambda: 10.0 ** rng.uniform(-300, -10, n),
        "mixed": lambda: np.where(rng.random(n) < 0.5, 0.0, 10.0 ** rng.uniform(-20, 0, n)),
    }[kind]()
    got = log1p_sum(e)
    ref = math.fsum(np.log1p(e))  # each term within 1 ulp, summed exactly
    assert np.isfinite(got)
    assert abs(got - ref) <= log1p_sum_bound(e) + EPS * ref  # + the reference's own error

