"""Random and hostile clouds and parameters for ``IHGaussianMixture``, and the EM
run-end rules they exposed.

Every case either returns a valid result (finite, weights summing to one,
positive-definite covariances, documented shapes) or raises the documented error
with a message naming the problem -- never a raw numba, IndexError,
ZeroDivisionError or LinAlgError, and never NaN reaching the user (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_estimator_inputs.py``.
"""

import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from sklearn.exceptions import ConvergenceWarning  # noqa: E402
from sklearn.utils._param_validation import InvalidParameterError  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm.metrics import (  # noqa: E402
    reconstruction_accuracy,
)

from .model_strategies import (  # noqa: E402
    _CYCLING_ENTRIES,
    SETTINGS,
    WEIRD,
    Constant,
    assert_inference_is_valid,
    assert_valid_model,
    clouds,
    extreme_valid_params,
    fit_quietly,
)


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
@given(
    clouds(),
    st.sampled_from(["E", "aic", "bic"]),
    st.sampled_from([None, 0.3]),
    st.sampled_from(["pca", "k-means++"]),
    st.integers(1, 6),
)
def test_every_inference_method_on_tiny_degenerate_clouds(X, criterion, segments, init, leaf):
    params = dict(
        criterion=criterion,
        segment_distance=segments,
        init=init,
        min_samples_leaf=leaf,
        random_state=0,
    )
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
@given(clouds(min_n=1, max_n=12), st.sampled_from([np.nan, np.inf, -np.inf]), st.data())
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
@given(st.integers(1, 5), st.floats(1e150, 1e300).map(lambda v: v * 1.0001), st.booleans())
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


@SETTINGS
@given(
    st.sampled_from(sorted(IHGaussianMixture._parameter_constraints)),
    st.sampled_from(WEIRD),
    clouds(d=3, min_n=2, max_n=30),
)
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


@SETTINGS
@given(extreme_valid_params(), clouds(min_n=2, max_n=25))
def test_extreme_valid_parameter_combinations_give_valid_fits(params, X):
    gmm = fit_quietly(X, **params)
    assert_valid_model(gmm, X.shape[1])
    assert_inference_is_valid(gmm, X)


@pytest.mark.parametrize(
    "params",
    [
        dict(grid_size=1e-300),  # the volume estimate's g**3 underflowed: ZeroDivisionError
        dict(reg_covar=1e-300),  # singleton leaves' covariance singular to rounding: the same
        dict(grid_size=1e-300, reg_covar=1e-300, lambda_h=0.0, lambda_c=0.0, lambda_r=1e-300),
    ],
)
def test_tiny_grid_or_regularisation_give_a_valid_fit(params):
    X = np.array([[0.0, 1e-9, 1e-9], [1e-9, 1e-9, 1e-9]])
    gmm = fit_quietly(
        X,
        split_threshold=0,
        min_samples_leaf=1,
        segment_distance=None,
        max_iter=1,
        tol=0.0,
        **params,
    )
    assert_valid_model(gmm)
    assert 0.0 <= reconstruction_accuracy(X, gmm, grid_size=params.get("grid_size", 0.1)) <= 1


def test_em_whose_bound_cycles_stops_at_the_repeat():
    X = np.zeros((24, 5))
    for i, j, v in _CYCLING_ENTRIES:
        X[i, j] = v
    # a bounded max_iter, so that a regression fails instead of hanging the suite
    with pytest.warns(ConvergenceWarning, match="EM's likelihood overflowed or cycled"):
        gmm = IHGaussianMixture(
            "bic",
            lambda_h=1e300,
            lambda_c=1.0,
            lambda_r=1e-300,
            min_samples_leaf=1,
            segment_distance=1e300,
            reg_covar=1e-300,
            max_iter=10**6,
            tol=1e-3,
        ).fit(X)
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
