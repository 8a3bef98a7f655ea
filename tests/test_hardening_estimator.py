"""Hardening (#7): property-based tests over the model side of the public API.

Every case either returns a valid result (finite, weights summing to one,
positive-definite covariances, documented shapes) or raises the documented
error with a message naming the problem -- never a raw numba, IndexError,
ZeroDivisionError or LinAlgError, and never NaN reaching the user.

A bounded number of examples runs in the suite; for a soak set
``IHGMM_SOAK_EXAMPLES`` (e.g. 20000):
``IHGMM_SOAK_EXAMPLES=20000 python -m pytest tests/test_hardening_estimator.py``.
"""

import math
import os
import struct
import warnings
import zlib

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402
from sklearn.exceptions import ConvergenceWarning  # noqa: E402
from sklearn.utils._param_validation import InvalidParameterError  # noqa: E402

from sklearn_ihgmm import AIC, BIC, Criterion, EvaluationIndex, IHGaussianMixture  # noqa: E402
from sklearn_ihgmm import _wire  # noqa: E402
from sklearn_ihgmm.fusion import GaussianMixtureMap, gaussian_distance, merge_moments  # noqa: E402
from sklearn_ihgmm.mesh import to_trimesh  # noqa: E402
from sklearn_ihgmm.metrics import (  # noqa: E402
    compression_rate,
    coverage_rate,
    reconstruction_accuracy,
    voxel_counts,
)
from sklearn_ihgmm.model_selection import (  # noqa: E402
    FrameGridSearch,
    coverage_scorer,
    reconstruction_scorer,
)
from sklearn_ihgmm.render import render_depth  # noqa: E402

EXAMPLES = int(os.environ.get("IHGMM_SOAK_EXAMPLES", "25"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None,
                    suppress_health_check=list(HealthCheck))

# errors a caller may see from a bad input: the documented ones
DOCUMENTED = (ValueError, TypeError)


def quiet():
    ctx = warnings.catch_warnings()
    ctx.__enter__()
    warnings.simplefilter("ignore")  # ConvergenceWarning and numeric warnings are allowed
    return ctx


def assert_valid_mixture(weights, means, covs, d=None):
    weights, means, covs = np.asarray(weights), np.asarray(means), np.asarray(covs)
    k = weights.shape[0]
    d = means.shape[1] if d is None else d
    assert k >= 1 and means.shape == (k, d) and covs.shape == (k, d, d)
    for values in (weights, means, covs):
        assert np.all(np.isfinite(values))
    assert np.all(weights >= 0) and weights.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(covs, np.swapaxes(covs, 1, 2), rtol=1e-12, atol=0)
    np.linalg.cholesky(covs)  # positive definite, or LinAlgError fails the test


def assert_valid_model(gmm, d=None):
    assert_valid_mixture(gmm.weights_, gmm.means_, gmm.covariances_, d)
    k, d = gmm.means_.shape
    assert gmm.n_components_ == k and gmm.n_features_in_ == d
    for values in (gmm.precisions_cholesky_, gmm.precisions_):
        assert values.shape == (k, d, d) and np.all(np.isfinite(values))


def assert_inference_is_valid(gmm, X):
    n = X.shape[0]
    k = gmm.n_components_
    log_p = gmm.score_samples(X)
    assert log_p.shape == (n,) and not np.any(np.isnan(log_p))
    resp = gmm.predict_proba(X)
    assert resp.shape == (n, k) and np.all(np.isfinite(resp))
    np.testing.assert_allclose(resp.sum(axis=1), 1.0, rtol=1e-9)
    labels = gmm.predict(X)
    assert labels.shape == (n,) and labels.min() >= 0 and labels.max() < k
    if np.all(np.isfinite(log_p)):
        assert math.isfinite(gmm.score(X))
        assert math.isfinite(gmm.aic(X)) and math.isfinite(gmm.bic(X))


# ------------------------------------------------------------------ clouds
SCALES = [1e-9, 1e-3, 1.0, 1e3, 1e6]


@st.composite
def clouds(draw, d=None, min_n=1, max_n=10):
    """1 to 10 points (sometimes more) in 1-5 dimensions, degenerate on purpose."""
    d = draw(st.integers(1, 5)) if d is None else d
    n = draw(st.integers(min_n, max_n))
    X = draw(arrays(np.float64, (n, d), elements=st.floats(-1, 1, allow_nan=False)))
    kind = draw(st.sampled_from(["raw", "duplicates", "collinear", "coplanar", "integer"]))
    if kind == "duplicates":
        X = np.repeat(X[: max(1, n // 3)], 3, axis=0)[:n]
    elif kind == "collinear":
        X = np.outer(X[:, 0], np.arange(1.0, d + 1.0))
    elif kind == "coplanar" and d > 1:
        X[:, -1] = 0.0
    elif kind == "integer":
        X = np.round(X * 3)
    if draw(st.booleans()):  # mixed magnitudes per axis
        X = X * np.array([draw(st.sampled_from(SCALES)) for _ in range(d)])
    else:
        X = X * draw(st.sampled_from(SCALES))
    return X + draw(st.sampled_from([0.0, 1.0, 1e4, -1e6]))


def fit_quietly(X, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return IHGaussianMixture(**params).fit(X)


def test_tiny_spreads_give_a_valid_model():
    """3-D nodes with spreads of 1e-54..1e-300: p**3 of the closed-form eigenvalue
    underflowed to 0 (ZeroDivisionError) until the matrix was scaled first."""
    for v in (6.89183491e-55, 1e-60, 1e-80, 1e-100, 1e-200, 1e-300):
        X = np.zeros((8, 3))
        X[0, 0] = v
        for criterion in ("E", "aic", Constant(0.0)):
            gmm = IHGaussianMixture(criterion, segment_distance=None).fit(X)
            assert_valid_model(gmm)


@SETTINGS
@given(clouds(), st.sampled_from(["E", "aic", "bic"]), st.sampled_from([None, 0.3]),
       st.sampled_from(["pca", "k-means++"]), st.integers(1, 6))
def test_every_inference_method_on_tiny_degenerate_clouds(X, criterion, segments, init, leaf):
    params = dict(criterion=criterion, segment_distance=segments, init=init,
                  min_samples_leaf=leaf, random_state=0)
    if X.shape[0] < 2:
        with pytest.raises(ValueError, match="minimum of 2 is required"):
            IHGaussianMixture(**params).fit(X)
        return
    gmm = fit_quietly(X, **params)
    assert_valid_model(gmm, X.shape[1])
    assert gmm.leaf_sizes_.sum() == X.shape[0]
    assert gmm.n_segments_ >= 1 and gmm.n_components_ >= gmm.n_segments_
    assert_inference_is_valid(gmm, X)
    np.testing.assert_array_equal(fit_quietly(X, **params).predict(X), gmm.predict(X))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        labels = IHGaussianMixture(**params).fit_predict(X)
    assert labels.shape == (X.shape[0],)
    S, y = gmm.sample(7)
    assert S.shape == (7, X.shape[1]) and y.shape == (7,) and np.all(np.isfinite(S))
    assert set(y) <= set(range(gmm.n_components_))
    gm = gmm.to_gaussian_mixture()
    ours, theirs = gmm.score_samples(X), gm.score_samples(X)
    np.testing.assert_allclose(theirs, ours, rtol=1e-6, atol=1e-6 * (1 + np.abs(ours).max()))


@SETTINGS
@given(clouds(min_n=1, max_n=12), st.sampled_from([np.nan, np.inf, -np.inf]),
       st.data())
def test_non_finite_points_raise_a_clear_value_error(X, bad, data):
    i = data.draw(st.integers(0, X.shape[0] - 1))
    j = data.draw(st.integers(0, X.shape[1] - 1))
    Xbad = X.copy()
    Xbad[i, j] = bad
    match = "NaN|infinity"
    with pytest.raises(ValueError, match=match):
        IHGaussianMixture().fit(Xbad)
    gmm = fit_quietly(np.vstack([X, X + 1.0]))
    for method in ("score_samples", "score", "predict", "predict_proba", "aic", "bic"):
        with pytest.raises(ValueError, match=match):
            getattr(gmm, method)(Xbad)


@SETTINGS
@given(st.integers(1, 5), st.floats(1e150, 1e300).map(lambda v: v * 1.0001),
       st.booleans())
def test_coordinates_too_large_to_square_are_refused(d, big, negative):
    X = np.random.default_rng(0).normal(size=(12, d))
    X[3, d - 1] = -big if negative else big
    with pytest.raises(ValueError, match="overflow float64. Rescale X"):
        IHGaussianMixture().fit(X)


def test_largest_accepted_coordinates_fit_finitely():
    X = np.random.default_rng(0).normal(size=(40, 3)) * 3e149
    gmm = fit_quietly(X)
    assert_valid_model(gmm)
    assert not np.any(np.isnan(gmm.score_samples(X)))


# -------------------------------------------------------------- parameters
WEIRD = [0, 1, -1, 0.0, -0.0, 1.5, -1e-300, 1e-300, 1e300, np.nan, np.inf, -np.inf, 2**63,
         2**70, -(2**70), True, False, "1", "", None, [1], (), object(), np.float32(2.5),
         np.int64(7), np.int8(-3), 1 + 2j]


@SETTINGS
@given(st.sampled_from(sorted(IHGaussianMixture._parameter_constraints)),
       st.sampled_from(WEIRD), clouds(d=3, min_n=2, max_n=30))
def test_every_parameter_at_and_beyond_its_bounds(name, value, X):
    est = IHGaussianMixture(**{name: value})
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est.fit(X)
    except InvalidParameterError as exc:
        assert f"'{name}' parameter of IHGaussianMixture must be" in str(exc)
        return
    assert_valid_model(est, 3)
    assert_inference_is_valid(est, X)


@st.composite
def extreme_valid_params(draw):
    """Every parameter drawn inside its bounds, extremes included."""
    pos = st.sampled_from([1e-300, 1e-12, 1e-6, 0.1, 1.0, 1e6, 1e300])
    nonneg = st.sampled_from([0.0, 1e-300, 1.0, 150.0, 1e300])
    max_iter = draw(st.sampled_from([1, 2, 100, 2**64]))
    return dict(
        criterion=draw(st.sampled_from(["E", "aic", "bic"])),
        lambda_h=draw(nonneg), lambda_c=draw(nonneg), lambda_r=draw(nonneg),
        grid_size=draw(pos),
        split_threshold=draw(st.sampled_from([0, 1, 5, 200, 2**40, 2**64])),
        min_samples_leaf=draw(st.sampled_from([1, 2, 4, 100, 2**64])),
        segment_distance=draw(st.sampled_from([None, 1e-300, 0.3, 1e300])),
        reg_covar=draw(st.sampled_from([1e-300, 1e-12, 1e-6, 1.0, 1e6, 1e100])),
        max_iter=max_iter,
        # tol=0 with an unbounded max_iter may legitimately iterate for ever
        tol=draw(st.sampled_from([0.0, 1e-300, 1e-3, 1e300] if max_iter <= 100
                                 else [1e-3, 1e300])),
        init=draw(st.sampled_from(["pca", "k-means++"])),
        random_state=draw(st.sampled_from([None, 0, 2**32 - 1])),
    )


@SETTINGS
@given(extreme_valid_params(), clouds(min_n=2, max_n=25))
def test_extreme_valid_parameter_combinations_give_valid_fits(params, X):
    gmm = fit_quietly(X, **params)
    assert_valid_model(gmm, X.shape[1])
    assert_inference_is_valid(gmm, X)


@pytest.mark.parametrize("params", [
    dict(grid_size=1e-300),  # the volume estimate's g**3 underflowed: ZeroDivisionError
    dict(reg_covar=1e-300),  # singleton leaves' covariance singular to rounding: the same
    dict(grid_size=1e-300, reg_covar=1e-300, lambda_h=0.0, lambda_c=0.0, lambda_r=1e-300),
])
def test_tiny_grid_or_regularisation_give_a_valid_fit(params):
    X = np.array([[0.0, 1e-9, 1e-9], [1e-9, 1e-9, 1e-9]])
    gmm = fit_quietly(X, split_threshold=0, min_samples_leaf=1, segment_distance=None,
                      max_iter=1, tol=0.0, **params)
    assert_valid_model(gmm)
    assert 0.0 <= reconstruction_accuracy(X, gmm, grid_size=params.get("grid_size", 0.1)) <= 1


# 24 nearly equal 5-D points (hypothesis, in CI): with reg_covar=1e-300 the diagonal
# raise of a degenerate covariance made EM's bound alternate between two values 0.9
# apart, so with an unbounded max_iter and tol=1e-3 the fit never returned
_CYCLING_ENTRIES = [
    (0, 0, 3.3946336871584594e-10), (1, 3, 1.6715559678132404e-140),
    (2, 1, 9.999999999999999e-10), (2, 2, 8.571378352137043e-10),
    (8, 1, -6.638610709286047e-10), (9, 3, -7.932021251957378e-11),
    (10, 1, 1.4284805476421325e-10), (11, 0, 5.588612774036927e-10),
    (11, 4, 9.290118604383336e-11), (15, 1, -4.0692823347369156e-10),
    (16, 3, 7.072105119292776e-10), (17, 4, -3.9260999107435827e-10),
    (20, 1, 5.014736973813272e-11), (20, 2, -9.059000478644479e-10),
    (21, 2, 1.9082149292705878e-19), (22, 1, 5.860021274110273e-10),
]


def test_em_whose_bound_cycles_stops_at_the_repeat():
    X = np.zeros((24, 5))
    for i, j, v in _CYCLING_ENTRIES:
        X[i, j] = v
    # a bounded max_iter, so that a regression fails instead of hanging the suite
    with pytest.warns(ConvergenceWarning, match="EM's likelihood overflowed or cycled"):
        gmm = IHGaussianMixture("bic", lambda_h=1e300, lambda_c=1.0, lambda_r=1e-300,
                                min_samples_leaf=1, segment_distance=1e300,
                                reg_covar=1e-300, max_iter=10**6, tol=1e-3).fit(X)
    assert gmm.n_iter_ < 1000  # was 10**6 iterations in one EM run: the cycle
    assert_valid_model(gmm, 5)
    assert not gmm.converged_


def test_em_run_ends_on_convergence_a_cycle_or_overflow():
    from sklearn_ihgmm._kernels.em import _run_ends

    nan = np.nan
    assert _run_ends(1.0, 1.0 - 1e-4, nan, nan, nan, 1e-3) == (True, True)  # < tol
    assert _run_ends(1.0, 1.0 - 1e-2, nan, nan, nan, 1e-3) == (False, False)  # rising
    assert _run_ends(1.0, 1.0 + 1e-2, 0.5, nan, nan, 1e-3) == (False, False)  # fell: goes on
    assert _run_ends(1.0, -np.inf, nan, nan, nan, 1e-3) == (False, False)  # the first one
    for back in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)):  # periods 2, 3, 4
        assert _run_ends(1.0, 2.0, *back, 1e-3) == (True, False)
    for bad in (np.inf, -np.inf, np.nan):
        assert _run_ends(bad, 1.0, nan, nan, nan, 1e-3) == (True, False)
    assert _run_ends(2.0, 2.0, nan, nan, nan, 0.0) == (True, True)  # tol=0: a fixed point


@pytest.mark.parametrize("name", ["max_iter", "split_threshold", "min_samples_leaf"])
def test_integer_parameters_beyond_int64_mean_unbounded(name):
    X = np.random.default_rng(0).normal(size=(30, 3))
    gmm = fit_quietly(X, **{name: 2**70})  # was OverflowError: int too big to convert
    assert_valid_model(gmm)


def test_sample_count_beyond_int64_is_a_value_error():
    gmm = fit_quietly(np.random.default_rng(0).normal(size=(30, 3)))
    with pytest.raises(ValueError, match="At most .* samples can be drawn"):
        gmm.sample(2**63)
    with pytest.raises(ValueError, match="requires at least one sample"):
        gmm.sample(0)


# ---------------------------------------------------------------- criteria
class Constant(Criterion):
    """A user criterion returning a fixed value for split (and its negative)."""

    needs_voxels = False

    def __init__(self, value=0.0, split_only=True):
        self.value = value
        self.split_only = split_only

    def score(self, candidate):
        if candidate.n_components == 1 and self.split_only:
            return 0.0
        return self.value


class Raising(Criterion):
    needs_voxels = False

    def score(self, candidate):
        raise RuntimeError("user criterion failed on purpose")


class Builtins(Criterion):
    """Scores with every built-in criterion and checks them; keeps the E decision."""

    def __init__(self, lambda_h=1.0, lambda_c=150.0, lambda_r=100.0):
        self.lambda_h, self.lambda_c, self.lambda_r = lambda_h, lambda_c, lambda_r

    def score(self, candidate):
        e = EvaluationIndex(self.lambda_h, self.lambda_c, self.lambda_r).score(candidate)
        for value in (AIC().score(candidate), BIC().score(candidate)):
            assert not math.isnan(value)
        assert not math.isnan(e)
        assert np.all(np.isfinite(candidate.weights)) and np.all(np.isfinite(candidate.means))
        if candidate.n_features == 3:
            assert 0.0 <= candidate.reconstruction_accuracy <= 1.0
            assert 0.0 <= candidate.coverage_rate <= 1.0
        else:
            with pytest.raises(ValueError, match="voxel measure in 3-D"):
                candidate.voxel_counts
        return e


@SETTINGS
@given(clouds(min_n=2, max_n=30),
       st.sampled_from([1.0, -1.0, 0.0, np.inf, -np.inf, 1e308, np.float32(3.0),
                        np.int64(2), np.array(1.5)]),
       st.booleans())
def test_user_criteria_with_extreme_real_scores_give_valid_fits(X, value, split_only):
    gmm = fit_quietly(X, criterion=Constant(value, split_only), segment_distance=None)
    assert_valid_model(gmm, X.shape[1])
    assert_inference_is_valid(gmm, X)


@SETTINGS
@given(clouds(min_n=8, max_n=30), st.sampled_from([np.nan, np.float32("nan")]))
def test_user_criterion_returning_nan_is_a_clear_value_error(X, value):
    try:
        gmm = fit_quietly(X, criterion=Constant(value), segment_distance=None,
                          min_samples_leaf=1)
    except ValueError as exc:
        assert "Constant.score(candidate) returned NaN" in str(exc)
    else:  # no split was ever tried (all points identical)
        assert gmm.n_components_ == 1 and gmm.n_splits_rejected_ == 0


@pytest.mark.parametrize("value", [None, "1.0", [1.0], np.array([1.0, 2.0]), 1j, True])
def test_user_criterion_returning_a_non_number_is_a_type_error(value):
    X = np.random.default_rng(0).normal(size=(40, 3))
    with pytest.raises(TypeError, match=r"Constant.score\(candidate\) must return a real"):
        IHGaussianMixture(Constant(value), segment_distance=None).fit(X)


def test_user_criterion_exceptions_propagate_unchanged():
    X = np.random.default_rng(0).normal(size=(40, 3))
    with pytest.raises(RuntimeError, match="failed on purpose"):
        IHGaussianMixture(Raising(), segment_distance=None).fit(X)


@SETTINGS
@given(clouds(min_n=2, max_n=40),
       st.sampled_from([0.0, 1.0, 1e300]), st.sampled_from([0.0, 150.0, 1e300]),
       st.sampled_from([0.0, 100.0, 1e300]))
def test_builtin_criteria_scores_on_real_candidates(X, lh, lc, lr):
    assume(np.ptp(X, axis=0).max() < 1e4)  # R enumerates cells of 0.1: keep grids bounded
    gmm = fit_quietly(X, criterion=Builtins(lh, lc, lr))
    assert_valid_model(gmm, X.shape[1])


# ----------------------------------------------------------------- mixtures
@st.composite
def mixtures(draw, d=3, max_k=4, z=None):
    """Random valid mixtures: weights with zeros, ill-conditioned covariances."""
    k = draw(st.integers(1, max_k))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    w = rng.random(k) * (rng.random(k) > 0.2)
    if w.sum() == 0:
        w[0] = 1.0
    w = w / w.sum()
    scale = draw(st.sampled_from([1e-4, 1e-2, 1.0, 100.0]))
    means = rng.normal(size=(k, d)) * draw(st.sampled_from([0.0, 0.1, 1.0, 1e3]))
    if z is not None:
        means[:, 2] += z
    covs = np.empty((k, d, d))
    for j in range(k):
        q, _ = np.linalg.qr(rng.normal(size=(d, d)))
        lam = scale * 10.0 ** rng.uniform(-draw(st.sampled_from([0, 3, 6])), 0, d)
        covs[j] = (q * lam) @ q.T
        covs[j] = 0.5 * (covs[j] + covs[j].T)
    return w, means, covs


def from_params(w, m, c, **params):
    return IHGaussianMixture.from_params(w, m, c, **params)


@SETTINGS
@given(mixtures(), st.data())
def test_from_params_models_support_every_inference_method(mix, data):
    gmm = from_params(*mix, random_state=0)
    assert_valid_model(gmm, 3)
    X = gmm.means_ + data.draw(arrays(np.float64, gmm.means_.shape,
                                      elements=st.floats(-1, 1)))
    assert_inference_is_valid(gmm, X)
    S, y = gmm.sample(5)
    assert np.all(np.isfinite(S)) and S.shape == (5, 3)
    assert np.all(gmm.weights_[y] > 0)  # never a sample of a zero-weight component


@SETTINGS
@given(mixtures(), st.sampled_from(sorted(IHGaussianMixture._parameter_constraints)),
       st.sampled_from(WEIRD))
def test_from_params_checks_constructor_parameters(mix, name, value):
    try:
        gmm = from_params(*mix, **{name: value})
    except InvalidParameterError as exc:
        assert f"'{name}' parameter of IHGaussianMixture must be" in str(exc)
    else:
        assert_valid_model(gmm, 3)


def test_from_params_and_from_bytes_refuse_invalid_constructor_parameters():
    blob = from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)]).to_bytes()
    with pytest.raises(InvalidParameterError, match="'grid_size' parameter"):
        IHGaussianMixture.from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)], grid_size=-1)
    with pytest.raises(InvalidParameterError, match="'random_state' parameter"):
        IHGaussianMixture.from_bytes(blob, random_state=-5)


@st.composite
def rigid_poses(draw, translation=1e3):
    from scipy.spatial.transform import Rotation

    q = draw(arrays(np.float64, 4, elements=st.floats(-1, 1)))
    assume(np.linalg.norm(q) > 1e-3)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_quat(q).as_matrix()
    pose[:3, 3] = draw(arrays(np.float64, 3, elements=st.floats(-translation, translation)))
    return pose


@SETTINGS
@given(mixtures(), rigid_poses())
def test_apply_pose_keeps_the_density_of_moved_points(mix, pose):
    gmm = from_params(*mix)
    moved = gmm.apply_pose(pose)
    assert_valid_model(moved, 3)
    X = gmm.means_
    Y = X @ pose[:3, :3].T + pose[:3, 3]
    a, b = gmm.score_samples(X), moved.score_samples(Y)
    np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-5 * (1 + np.abs(a).max()))


@SETTINGS
@given(mixtures(), st.sampled_from([np.eye(3), np.eye(4) * 2, np.full((4, 4), np.nan),
                                    np.diag([1.0, 1.0, -1.0, 1.0]), "pose", None,
                                    np.eye(5), [[1, 0], [0, 1]]]))
def test_apply_pose_refuses_non_rigid_poses(mix, pose):
    with pytest.raises(ValueError, match="pose"):
        from_params(*mix).apply_pose(pose)


# ------------------------------------------------------------------- wire
PRECISIONS = ["float16", "float32", "float64"]


def recrc(data):
    data = bytearray(data)
    crc = zlib.crc32(bytes(data[16:]), zlib.crc32(bytes(data[:12]))) & 0xFFFFFFFF
    data[12:16] = struct.pack("<I", crc)
    return bytes(data)


def decodes_or_value_error(data):
    """True if ``data`` decodes to a valid estimator, False for the documented ValueError."""
    try:
        w, m, c = _wire.from_bytes(data)
    except ValueError as exc:
        assert str(exc)  # a message saying what is wrong
        with pytest.raises(ValueError):
            IHGaussianMixture.from_bytes(data)
        return False
    assert_valid_mixture(w, m, c)
    gmm = IHGaussianMixture.from_bytes(data)
    assert_valid_model(gmm)
    assert not np.any(np.isnan(gmm.score_samples(gmm.means_)))
    resp = gmm.predict_proba(gmm.means_)
    assert np.all(np.isfinite(resp))
    return True


@st.composite
def valid_blobs(draw):
    d = draw(st.integers(1, 5))
    k = draw(st.integers(1, 4))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    w = rng.random(k) + 0.01
    covs = np.stack([np.eye(d) * 0.01 + 0.001 * np.outer(v, v) for v in rng.normal(size=(k, d))])
    return _wire.to_bytes(w / w.sum(), rng.normal(size=(k, d)), covs,
                          precision=draw(st.sampled_from(PRECISIONS)))


@SETTINGS
@given(st.binary(max_size=200))
def test_random_bytes_decode_or_raise_value_error(data):
    decodes_or_value_error(data)
    decodes_or_value_error(b"IHGM\x01" + data)
    decodes_or_value_error(recrc(b"IHGM\x01\x02\x03\x00\x01\x00\x00\x00" + bytes(4)
                                 + data[:40].ljust(40, b"\0")))


@SETTINGS
@given(valid_blobs(), st.data())
def test_mutated_blobs_decode_or_raise_value_error(blob, data):
    assert decodes_or_value_error(blob)
    mutated = bytearray(blob)
    kind = data.draw(st.sampled_from(["flip", "byte", "truncate", "extend", "header", "value"]))
    if kind == "flip":
        for _ in range(data.draw(st.integers(1, 4))):
            i = data.draw(st.integers(0, len(mutated) * 8 - 1))
            mutated[i // 8] ^= 1 << (i % 8)
    elif kind == "byte":
        mutated[data.draw(st.integers(0, len(mutated) - 1))] = data.draw(st.integers(0, 255))
    elif kind == "truncate":
        mutated = mutated[: data.draw(st.integers(0, len(mutated) - 1))]
    elif kind == "extend":
        mutated += data.draw(st.binary(min_size=1, max_size=40))
    elif kind == "header":  # any header field, then the payload resized to match
        field = data.draw(st.sampled_from([4, 5, 6, 7, 8]))
        if field == 8:
            mutated[8:12] = struct.pack("<I", data.draw(st.integers(0, 2**32 - 1)))
        else:
            mutated[field] = data.draw(st.integers(0, 255))
        if data.draw(st.booleans()):
            code, d, k = mutated[5], mutated[6], struct.unpack("<I", mutated[8:12])[0]
            if code in (1, 2, 3) and d and 0 < k < 64:
                size = {1: 2, 2: 4, 3: 8}[code] * k * (1 + d + d * (d + 1) // 2)
                body = bytes(mutated[16:])
                mutated = mutated[:16] + (body * (size // max(len(body), 1) + 1))[:size]
    elif kind == "value":  # one stored value set to something special
        code, d = blob[5], blob[6]
        dtype = _wire._DTYPES[code]
        values = np.frombuffer(bytes(mutated[16:]), dtype=dtype).copy()
        special = data.draw(st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -0.0, -1.0, 1e-45,
                                             5e-324, 6e4, 1e38, 1e300, -1e300]))
        with np.errstate(all="ignore"):
            values[data.draw(st.integers(0, values.size - 1))] = special
        mutated = mutated[:16] + values.tobytes()
    if data.draw(st.booleans()) and len(mutated) >= 16:
        mutated = recrc(mutated)  # get past the CRC to the checks of the body
    decodes_or_value_error(bytes(mutated))


@SETTINGS
@given(st.sampled_from([1, 2, 3]), st.integers(1, 6), st.integers(1, 3), st.data())
def test_crafted_bodies_with_valid_crc_decode_or_raise_value_error(code, d, k, data):
    size = k * (1 + d + d * (d + 1) // 2) * {1: 2, 2: 4, 3: 8}[code]
    body = data.draw(st.binary(min_size=size, max_size=size))
    head = struct.pack("<4sBBBBI", b"IHGM", 1, code, d, 0, k)
    decodes_or_value_error(recrc(head + bytes(4) + body))


@SETTINGS
@given(mixtures(d=3), st.sampled_from(PRECISIONS + ["float8", "", None, ["float32"], 32]))
def test_to_bytes_round_trips_or_raises_value_error(mix, precision):
    gmm = from_params(*mix)
    try:
        blob = gmm.to_bytes(precision)
    except ValueError as exc:
        assert ("precision must be one of" in str(exc) or "exceeds the range" in str(exc)
                or "too ill-conditioned" in str(exc))
        return
    assert len(blob) == _wire.nbytes(gmm.n_components_, 3, precision)
    assert decodes_or_value_error(blob)


def test_precision_of_the_wrong_type_is_a_value_error():
    gmm = from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)])
    with pytest.raises(ValueError, match="precision must be one of"):
        gmm.to_bytes(["float32"])  # was TypeError: unhashable type: 'list'


# ---------------------------------------------------------------- metrics
def small_cloud(X):
    return np.ptp(X, axis=0).max() < 1e3


@SETTINGS
@given(clouds(d=3, min_n=1, max_n=10), mixtures(),
       st.sampled_from([1e-3, 0.05, 0.1, 1.0, 1e3, 1e300]))
def test_voxel_metrics_are_in_range(X, mix, grid):
    assume(small_cloud(X) and np.abs(X).max() < 1e5 and np.abs(mix[1]).max() < 1e3)
    gmm = from_params(*mix)
    counts = voxel_counts(X, gmm, grid)
    assert counts.overlap >= 0 and counts.point_only >= 0 and counts.model_only >= 0
    assert counts.overlap + counts.point_only >= 1
    r = reconstruction_accuracy(X, gmm, grid)
    c = coverage_rate(X, gmm, grid)
    assert 0.0 <= r <= 1.0 and 0.0 <= c <= 1.0
    assert r == counts.reconstruction_accuracy and c == counts.coverage_rate
    rate = compression_rate(X, gmm)
    assert rate == pytest.approx(gmm.n_components_ * 10 / (3 * X.shape[0]))


BAD_GRIDS = [0.0, -0.1, np.nan, np.inf, "0.1", None, True]


@SETTINGS
@given(st.sampled_from(BAD_GRIDS + [0.1]),
       st.sampled_from(["ok", "2d", "empty", "1d", "nan", "list"]),
       st.sampled_from(["ok", "unfitted", "diag", "nan_cov", "indefinite", "1d_means",
                        "2d_model"]))
def test_voxel_metrics_refuse_bad_input_with_a_message(grid, x_kind, model_kind):
    from sklearn.mixture import GaussianMixture

    X = np.random.default_rng(0).normal(size=(20, 3))
    X = {"ok": X, "2d": X[:, :2], "empty": X[:0], "1d": X[0], "nan": np.where(X > 1, np.nan, X),
         "list": X.tolist()}[x_kind]
    gmm = from_params([0.5, 0.5], [[0, 0, 0], [1, 1, 1]], [np.eye(3)] * 2)
    model = {
        "ok": gmm, "unfitted": IHGaussianMixture(),
        "diag": GaussianMixture(2, covariance_type="diag").fit(np.random.default_rng(0)
                                                                 .normal(size=(20, 3))),
        "nan_cov": _with(gmm, covariances_=np.full((2, 3, 3), np.nan)),
        "indefinite": _with(gmm, covariances_=np.stack([np.diag([1.0, -1.0, 1.0])] * 2)),
        "1d_means": _with(gmm, means_=np.zeros(3)),
        "2d_model": from_params([1.0], [[0.0, 0.0]], [np.eye(2)]),
    }[model_kind]
    ok = grid == 0.1 and x_kind in ("ok", "list") and model_kind == "ok"
    for f in (voxel_counts, reconstruction_accuracy, coverage_rate):
        if ok:
            f(X, model, grid)
            continue
        with pytest.raises(DOCUMENTED) as exc:
            f(X, model, grid)
        assert str(exc.value)


class _Bare:
    pass


def _with(gmm, **attrs):
    bare = _Bare()
    for name in ("weights_", "means_", "covariances_"):
        setattr(bare, name, getattr(gmm, name))
    for name, value in attrs.items():
        setattr(bare, name, value)
    return bare


@pytest.mark.parametrize("X, match", [
    (np.zeros((0, 3)), "non-empty"),  # was ZeroDivisionError
    (np.zeros(3), "non-empty"),  # was 'not enough values to unpack'
    (np.zeros((4, 2)), r"shape \(n_components, 2\)"),
])
def test_compression_rate_refuses_bad_shapes(X, match):
    gmm = from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)])
    with pytest.raises(ValueError, match=match):
        compression_rate(X, gmm)
    with pytest.raises(TypeError, match="fitted mixture with means_"):
        compression_rate(np.zeros((4, 3)), object())


def test_metrics_refuse_invalid_models_with_a_message():
    gmm = from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)])
    X = np.zeros((4, 3))
    with pytest.raises(ValueError, match="model.means_ must have shape"):
        reconstruction_accuracy(X, _with(gmm, means_=np.zeros(3)))  # was IndexError
    with pytest.raises(ValueError, match="not a valid Gaussian mixture: covariances must be"):
        coverage_rate(X, _with(gmm, covariances_=np.full((1, 3, 3), np.nan)))
    with pytest.raises(ValueError, match="grid_size must be a positive number"):
        voxel_counts(X, gmm, "0.1")  # was a numpy ufunc TypeError


@SETTINGS
@given(clouds(d=3, min_n=2, max_n=30))
def test_scorers_on_fitted_models(X):
    assume(small_cloud(X))
    gmm = fit_quietly(X)
    assert 0.0 <= reconstruction_scorer(gmm, X) <= 1.0
    assert 0.0 <= coverage_scorer(gmm, X) <= 1.0


def test_scorers_refuse_other_dimensions():
    X = np.random.default_rng(0).normal(size=(30, 2))
    gmm = fit_quietly(X)
    for scorer in (reconstruction_scorer, coverage_scorer):
        with pytest.raises(ValueError, match="voxel measures in 3-D"):
            scorer(gmm, X)


def test_frame_grid_search_with_nan_scores():
    rng = np.random.default_rng(0)
    frames = [rng.normal(0, 0.1, (60, 3)) for _ in range(2)]

    def half_nan(est, frame):
        return np.nan if est.lambda_c > 100 else 0.5

    search = FrameGridSearch(IHGaussianMixture(), {"lambda_c": [50.0, 500.0]},
                             scoring=half_nan).fit(frames)
    assert search.best_params_ == {"lambda_c": 50.0} and search.best_score_ == 0.5
    with pytest.raises(ValueError, match="scoring returned NaN for every setting"):
        FrameGridSearch(IHGaussianMixture(), {"lambda_c": [50.0]},
                        scoring=lambda est, frame: np.nan).fit(frames)
    with pytest.raises(ValueError, match="frames is empty"):
        FrameGridSearch(IHGaussianMixture(), {"lambda_c": [50.0]}).fit([])


# ----------------------------------------------------------------- fusion
@SETTINGS
@given(st.lists(st.tuples(mixtures(), st.one_of(st.none(), rigid_poses(10.0)),
                          st.one_of(st.none(), st.sampled_from([1e-6, 1.0, 1e6]))),
                min_size=1, max_size=4),
       st.sampled_from([None, 0.0, 0.5, 0.9, 0.999999]),
       st.sampled_from(["hellinger", "bhattacharyya"]))
def test_map_of_random_frames_stays_a_valid_mixture(frames, threshold, distance):
    if distance == "bhattacharyya" and threshold is not None:
        threshold = threshold * 10
    gmap = GaussianMixtureMap(threshold, distance)
    total = 0
    for mix, pose, n_points in frames:
        gmap.add(from_params(*mix), pose=pose, n_points=n_points)
        total += len(mix[0])
    assert 1 <= gmap.n_components_ <= total and gmap.n_frames_ == len(frames)
    assert np.all(gmap.masses_ > 0) and np.all(np.isfinite(gmap.masses_))
    assert_valid_mixture(gmap.weights_, gmap.means_, gmap.covariances_)
    assert_valid_model(gmap.model_, 3)
    assert not np.any(np.isnan(gmap.model_.score_samples(gmap.means_)))
    try:
        blob = gmap.to_bytes()
    except ValueError as exc:
        assert "ill-conditioned" in str(exc) or "exceeds the range" in str(exc)
    else:
        assert len(blob) == gmap.nbytes_ and decodes_or_value_error(blob)


@SETTINGS
@given(st.sampled_from([-0.1, 1.0, 1.5, np.nan, np.inf, "0.5", True, [0.5]]),
       st.sampled_from(["hellinger", "bhattacharyya", "euclid", None]),
       st.sampled_from([None, 0, -1.0, np.nan, np.inf, "3", True]))
def test_map_refuses_bad_thresholds_distances_and_masses(threshold, distance, n_points):
    gmap = GaussianMixtureMap(threshold, distance)
    model = from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)])
    try:
        gmap.add(model, n_points=n_points)
    except ValueError as exc:
        assert any(word in str(exc) for word in ("merge_threshold", "distance", "n_points",
                                                 "masses"))
    else:
        assert_valid_mixture(gmap.weights_, gmap.means_, gmap.covariances_)


@pytest.mark.parametrize("args, match", [
    (([0.0, 0.0], [1.0, 1.0], [[1.0, 0.0]]), "masses must be"),
    (([1.0], [[0.0, 0.0]], [[[1.0, 2.0], [2.0, 1.0]]]), "not positive definite"),
    (([np.nan], [[0.0]], [[[1.0]]]), "masses must be"),
    (([1e308, 1e308], [[0.0], [1.0]], [[[1.0]], [[1.0]]]), "masses overflow"),
])
def test_merge_moments_refuses_invalid_input(args, match):
    with pytest.raises(ValueError, match=match):
        merge_moments(*args)  # was NaN (zero masses) or a silent indefinite covariance


def test_gaussian_distance_refuses_invalid_input():
    I3 = np.eye(3)
    with pytest.raises(ValueError, match="not positive definite"):
        gaussian_distance([0, 0, 0], np.zeros((3, 3)), [0, 0, 0], I3)  # was LinAlgError
    with pytest.raises(ValueError, match="same shape"):
        gaussian_distance([0, 0, 0], I3, [[0, 0, 0]] * 2, [I3] * 2)
    with pytest.raises(ValueError, match="finite"):
        gaussian_distance([np.nan, 0, 0], I3, [0, 0, 0], I3)


@SETTINGS
@given(mixtures(max_k=3), mixtures(max_k=3), st.sampled_from(["hellinger", "bhattacharyya"]))
def test_gaussian_distance_is_finite_and_in_range(a, b, distance):
    k = min(len(a[0]), len(b[0]))
    dist = gaussian_distance(a[1][:k], a[2][:k], b[1][:k], b[2][:k], distance)
    assert dist.shape == (k,) and np.all(np.isfinite(dist)) and np.all(dist >= 0)
    if distance == "hellinger":
        assert np.all(dist <= 1.0)


# ----------------------------------------------------------------- render
@SETTINGS
@given(mixtures(z=2.0), st.integers(1, 12), st.integers(1, 12),
       st.sampled_from([1e-3, 1.0, 20.0, 1e6]), st.sampled_from([-5.0, 0.0, 6.0]),
       st.sampled_from(["mode", "first", "entry"]), st.sampled_from([0.5, 1.0, 3.0, 30.0]),
       st.sampled_from([0.0, 1e-3, 1.0]), st.one_of(st.none(), rigid_poses(2.0)))
def test_render_depth_is_finite_and_non_negative(mix, width, height, f, c, method, n_sigma,
                                                 near, pose):
    gmm = from_params(*mix)
    depth = render_depth(gmm, f, f, c, c, width, height, pose, n_sigma=n_sigma,
                         method=method, near=near)
    assert depth.shape == (height, width) and depth.dtype == np.float64
    assert np.all(np.isfinite(depth)) and np.all(depth >= 0)
    assert np.all((depth == 0) | (depth > near))


@SETTINGS
@given(st.sampled_from(["fx", "width", "height", "n_sigma", "near", "method", "cx"]),
       st.sampled_from([0, -1, np.nan, np.inf, 1.5, "3", None, True, 2**70, -np.inf]))
def test_render_depth_refuses_bad_arguments_with_a_message(name, value):
    gmm = from_params([1.0], [[0.0, 0.0, 2.0]], [np.eye(3) * 0.01])
    kwargs = dict(fx=10.0, fy=10.0, cx=2.0, cy=2.0, width=4, height=4, n_sigma=3.0,
                  near=1e-3, method="mode")
    kwargs[name] = value
    try:
        depth = render_depth(gmm, **kwargs)
    except ValueError as exc:
        assert name in str(exc) or "too large to render" in str(exc)
    else:
        assert np.all(np.isfinite(depth)) and np.all(depth >= 0)


def test_render_depth_refuses_huge_image_sizes_with_a_message():
    gmm = from_params([1.0], [[0.0, 0.0, 2.0]], [np.eye(3) * 0.01])
    with pytest.raises(ValueError, match="width must be a positive integer"):
        render_depth(gmm, 10.0, 10.0, 2.0, 2.0, width=np.inf, height=4)  # was OverflowError
    with pytest.raises(ValueError, match="too large to render"):
        render_depth(gmm, 10.0, 10.0, 2.0, 2.0, width=2**70, height=4)


# ------------------------------------------------------------------- mesh
@SETTINGS
@given(mixtures(), st.sampled_from([1e-3, 1.0, 3.0, 1e3]), st.sampled_from(["weight",
                                                                          "component"]),
       st.integers(0, 2))
def test_to_trimesh_gives_finite_ellipsoids(mix, n_sigma, color_by, subdivisions):
    gmm = from_params(*mix)
    mesh = to_trimesh(gmm, n_sigma=n_sigma, color_by=color_by, subdivisions=subdivisions)
    nv = {0: 12, 1: 42, 2: 162}[subdivisions]
    assert mesh.vertices.shape == (gmm.n_components_ * nv, 3)
    assert np.all(np.isfinite(mesh.vertices))
    assert mesh.visual.vertex_colors.shape == (gmm.n_components_ * nv, 4)


@SETTINGS
@given(st.sampled_from(["n_sigma", "color_by", "subdivisions"]),
       st.sampled_from([0, -1, np.nan, np.inf, 1e308, "3", None, True, 6, 2.5, "weight"]))
def test_to_trimesh_refuses_bad_arguments_with_a_message(name, value):
    gmm = from_params([1.0], [[0.0, 0.0, 2.0]], [np.eye(3) * 100.0])
    try:
        mesh = to_trimesh(gmm, **{name: value})
    except ValueError as exc:
        assert name in str(exc)
    else:
        assert np.all(np.isfinite(mesh.vertices))


def test_to_trimesh_refuses_overflowing_ellipsoids():
    gmm = from_params([1.0], [[0.0, 0.0, 2.0]], [np.eye(3) * 100.0])
    with pytest.raises(ValueError, match="ellipsoids overflow float64"):
        to_trimesh(gmm, n_sigma=1e308)  # was a mesh of inf vertices
