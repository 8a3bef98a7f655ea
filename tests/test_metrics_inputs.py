"""Random and hostile input to the voxel metrics, the scorers and ``FrameGridSearch``.

Every case either returns a valid result (finite, weights summing to one,
positive-definite covariances, documented shapes) or raises the documented error
with a message naming the problem -- never a raw numba, IndexError,
ZeroDivisionError or LinAlgError, and never NaN reaching the user (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_metrics_inputs.py``.
"""

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import assume, given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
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

from .model_strategies import (  # noqa: E402
    BAD_GRIDS,
    DOCUMENTED,
    SETTINGS,
    _with,
    clouds,
    fit_quietly,
    from_params,
    mixtures,
    small_cloud,
)


@SETTINGS
@given(
    clouds(d=3, min_n=1, max_n=10), mixtures(), st.sampled_from([1e-3, 0.05, 0.1, 1.0, 1e3, 1e300])
)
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


@SETTINGS
@given(
    st.sampled_from(BAD_GRIDS + [0.1]),
    st.sampled_from(["ok", "2d", "empty", "1d", "nan", "list"]),
    st.sampled_from(["ok", "unfitted", "diag", "nan_cov", "indefinite", "1d_means", "2d_model"]),
)
def test_voxel_metrics_refuse_bad_input_with_a_message(grid, x_kind, model_kind):
    from sklearn.mixture import GaussianMixture

    X = np.random.default_rng(0).normal(size=(20, 3))
    X = {
        "ok": X,
        "2d": X[:, :2],
        "empty": X[:0],
        "1d": X[0],
        "nan": np.where(X > 1, np.nan, X),
        "list": X.tolist(),
    }[x_kind]
    gmm = from_params([0.5, 0.5], [[0, 0, 0], [1, 1, 1]], [np.eye(3)] * 2)
    model = {
        "ok": gmm,
        "unfitted": IHGaussianMixture(),
        "diag": GaussianMixture(2, covariance_type="diag").fit(
            np.random.default_rng(0).normal(size=(20, 3))
        ),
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


@pytest.mark.parametrize(
    "X, match",
    [
        (np.zeros((0, 3)), "non-empty"),  # was ZeroDivisionError
        (np.zeros(3), "non-empty"),  # was 'not enough values to unpack'
        (np.zeros((4, 2)), r"shape \(n_components, 2\)"),
    ],
)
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

    search = FrameGridSearch(
        IHGaussianMixture(), {"lambda_c": [50.0, 500.0]}, scoring=half_nan
    ).fit(frames)
    assert search.best_params_ == {"lambda_c": 50.0} and search.best_score_ == 0.5
    with pytest.raises(ValueError, match="scoring returned NaN for every setting"):
        FrameGridSearch(
            IHGaussianMixture(), {"lambda_c": [50.0]}, scoring=lambda est, frame: np.nan
        ).fit(frames)
    with pytest.raises(ValueError, match="frames is empty"):
        FrameGridSearch(IHGaussianMixture(), {"lambda_c": [50.0]}).fit([])
