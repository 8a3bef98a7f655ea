"""User criteria with extreme, NaN, non-numeric or raising scores, and the built-in
criteria on real candidates.

Every case either returns a valid result (finite, weights summing to one,
positive-definite covariances, documented shapes) or raises the documented error
with a message naming the problem -- never a raw numba, IndexError,
ZeroDivisionError or LinAlgError, and never NaN reaching the user (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_criteria.py``.
"""

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import assume, given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402

from .model_strategies import (  # noqa: E402
    SETTINGS,
    Builtins,
    Constant,
    Raising,
    assert_inference_is_valid,
    assert_valid_model,
    clouds,
    fit_quietly,
)


@SETTINGS
@given(
    clouds(min_n=2, max_n=30),
    st.sampled_from(
        [1.0, -1.0, 0.0, np.inf, -np.inf, 1e308, np.float32(3.0), np.int64(2), np.array(1.5)]
    ),
    st.booleans(),
)
def test_user_criteria_with_extreme_real_scores_give_valid_fits(X, value, split_only):
    gmm = fit_quietly(X, criterion=Constant(value, split_only), segment_distance=None)
    assert_valid_model(gmm, X.shape[1])
    assert_inference_is_valid(gmm, X)


@SETTINGS
@given(clouds(min_n=8, max_n=30), st.sampled_from([np.nan, np.float32("nan")]))
def test_user_criterion_returning_nan_is_a_clear_value_error(X, value):
    try:
        gmm = fit_quietly(X, criterion=Constant(value), segment_distance=None, min_samples_leaf=1)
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
@given(
    clouds(min_n=2, max_n=40),
    st.sampled_from([0.0, 1.0, 1e300]),
    st.sampled_from([0.0, 150.0, 1e300]),
    st.sampled_from([0.0, 100.0, 1e300]),
)
def test_builtin_criteria_scores_on_real_candidates(X, lh, lc, lr):
    assume(np.ptp(X, axis=0).max() < 1e4)  # R enumerates cells of 0.1: keep grids bounded
    gmm = fit_quietly(X, criterion=Builtins(lh, lc, lr))
    assert_valid_model(gmm, X.shape[1])
