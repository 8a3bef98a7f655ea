"""Property-based: any cloud the fit accepts gives a valid, finite model.

A bounded number of examples runs in the suite; for a soak, set
``IHGMM_SOAK_EXAMPLES`` (e.g. 20000) and run ``python -m pytest tests/test_properties.py``.
"""

import os
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm.metrics import reconstruction_accuracy  # noqa: E402

EXAMPLES = int(os.environ.get("IHGMM_SOAK_EXAMPLES", "60"))


@st.composite
def clouds(draw):
    """Small 3-D clouds at every scale, with duplicates, lines and planes."""
    n = draw(st.integers(2, 60))
    scale = draw(st.sampled_from([1e-9, 1e-3, 1.0, 1e3, 1e6]))
    X = draw(arrays(np.float64, (n, 3), elements=st.floats(-1, 1, allow_nan=False)))
    kind = draw(st.sampled_from(["raw", "duplicates", "line", "plane"]))
    if kind == "duplicates":
        X = np.repeat(X[: max(1, n // 5)], 5, axis=0)[:n]
    elif kind == "line":
        X = np.outer(X[:, 0], [1.0, 2.0, 3.0])
    elif kind == "plane":
        X[:, 2] = 0.0
    return X * scale + draw(st.sampled_from([0.0, 1e4, -1e6]))


# no health check suppressed: the clouds are small and drawn without filtering
@settings(max_examples=EXAMPLES, deadline=None)  # no deadline: the first fit compiles
@given(clouds(), st.sampled_from(["E", "aic", "bic"]), st.sampled_from([None, 0.3]))
def test_fit_always_gives_a_finite_positive_definite_mixture(X, criterion, segments):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning is allowed
        gmm = IHGaussianMixture(criterion, segment_distance=segments).fit(X)
    for values in (
        gmm.weights_,
        gmm.means_,
        gmm.covariances_,
        gmm.precisions_cholesky_,
        gmm.score_samples(X),
        gmm.predict_proba(X),
    ):
        assert np.all(np.isfinite(values))
    assert gmm.weights_.sum() == pytest.approx(1.0)
    for cov in gmm.covariances_:
        assert np.linalg.eigvalsh(cov).min() > 0
    if np.ptp(X, axis=0).max() < 1e4:  # R enumerates cells of 0.1: keep grids bounded
        assert 0.0 <= reconstruction_accuracy(X, gmm) <= 1.0
