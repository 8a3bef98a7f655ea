"""Hypothesis strategies and validity checks for the model-side input tests."""

import math
import os
import struct
import warnings
import zlib

import numpy as np
import pytest
from hypothesis import assume, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sklearn_ihgmm import AIC, BIC, Criterion, EvaluationIndex, IHGaussianMixture, _wire

EXAMPLES = int(os.environ.get("IHGMM_SOAK_EXAMPLES", "25"))

# every health check on (a run with none suppressed passes; the timing ones too)
SETTINGS = settings(max_examples=EXAMPLES, deadline=None)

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


WEIRD = [
    0,
    1,
    -1,
    0.0,
    -0.0,
    1.5,
    -1e-300,
    1e-300,
    1e300,
    np.nan,
    np.inf,
    -np.inf,
    2**63,
    2**70,
    -(2**70),
    True,
    False,
    "1",
    "",
    None,
    [1],
    (),
    object(),
    np.float32(2.5),
    np.int64(7),
    np.int8(-3),
    1 + 2j,
]


@st.composite
def extreme_valid_params(draw):
    """Every parameter drawn inside its bounds, extremes included."""
    pos = st.sampled_from([1e-300, 1e-12, 1e-6, 0.1, 1.0, 1e6, 1e300])
    nonneg = st.sampled_from([0.0, 1e-300, 1.0, 150.0, 1e300])
    max_iter = draw(st.sampled_from([1, 2, 100, 2**64]))
    return dict(
        criterion=draw(st.sampled_from(["E", "aic", "bic"])),
        lambda_h=draw(nonneg),
        lambda_c=draw(nonneg),
        lambda_r=draw(nonneg),
        grid_size=draw(pos),
        split_threshold=draw(st.sampled_from([0, 1, 5, 200, 2**40, 2**64])),
        min_samples_leaf=draw(st.sampled_from([1, 2, 4, 100, 2**64])),
        segment_distance=draw(st.sampled_from([None, 1e-300, 0.3, 1e300])),
        reg_covar=draw(st.sampled_from([1e-300, 1e-12, 1e-6, 1.0, 1e6, 1e100])),
        max_iter=max_iter,
        # tol=0 with an unbounded max_iter may legitimately iterate for ever
        tol=draw(st.sampled_from([0.0, 1e-300, 1e-3, 1e300] if max_iter <= 100 else [1e-3, 1e300])),
        init=draw(st.sampled_from(["pca", "k-means++"])),
        random_state=draw(st.sampled_from([None, 0, 2**32 - 1])),
    )


# 24 nearly equal 5-D points (hypothesis, in CI): with reg_covar=1e-300 the diagonal
# raise of a degenerate covariance made EM's bound alternate between two values 0.9
# apart, so with an unbounded max_iter and tol=1e-3 the fit never returned
_CYCLING_ENTRIES = [
    (0, 0, 3.3946336871584594e-10),
    (1, 3, 1.6715559678132404e-140),
    (2, 1, 9.999999999999999e-10),
    (2, 2, 8.571378352137043e-10),
    (8, 1, -6.638610709286047e-10),
    (9, 3, -7.932021251957378e-11),
    (10, 1, 1.4284805476421325e-10),
    (11, 0, 5.588612774036927e-10),
    (11, 4, 9.290118604383336e-11),
    (15, 1, -4.0692823347369156e-10),
    (16, 3, 7.072105119292776e-10),
    (17, 4, -3.9260999107435827e-10),
    (20, 1, 5.014736973813272e-11),
    (20, 2, -9.059000478644479e-10),
    (21, 2, 1.9082149292705878e-19),
    (22, 1, 5.860021274110273e-10),
]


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
                _ = candidate.voxel_counts
        return e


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


@st.composite
def rigid_poses(draw, translation=1e3):
    from scipy.spatial.transform import Rotation

    q = draw(arrays(np.float64, 4, elements=st.floats(-1, 1)))
    assume(np.linalg.norm(q) > 1e-3)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_quat(q).as_matrix()
    pose[:3, 3] = draw(arrays(np.float64, 3, elements=st.floats(-translation, translation)))
    return pose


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
    return _wire.to_bytes(
        w / w.sum(), rng.normal(size=(k, d)), covs, precision=draw(st.sampled_from(PRECISIONS))
    )


def small_cloud(X):
    return np.ptp(X, axis=0).max() < 1e3


BAD_GRIDS = [0.0, -0.1, np.nan, np.inf, "0.1", None, True]


class _Bare:
    pass


def _with(gmm, **attrs):
    bare = _Bare()
    for name in ("weights_", "means_", "covariances_"):
        setattr(bare, name, getattr(gmm, name))
    for name, value in attrs.items():
        setattr(bare, name, value)
    return bare
