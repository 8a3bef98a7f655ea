"""IHGaussianMixture behaviour, scikit-learn conventions, bad and degenerate input."""

import pickle
import warnings

import numpy as np
import pytest
from scipy import stats
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning, NotFittedError

from sklearn_ihgmm import AIC, BIC, Criterion, EvaluationIndex, IHGaussianMixture


def blobs(rng, centres=((0, 0, 0), (1, 0, 0), (0, 1, 0.5)), n=200, scale=0.06):
    return np.vstack([rng.normal(c, scale, (n, 3)) for c in centres])


def wall(rng, n=1500, size=(3.0, 2.0), z=2.05, noise=0.005):
    uv = rng.uniform(0, 1, (n, 2)) * size
    return np.c_[uv, np.full(n, z) + rng.normal(0, noise, n)]


def assert_valid_model(gmm):
    assert gmm.n_components_ >= 1
    for name in ("weights_", "means_", "covariances_", "precisions_", "precisions_cholesky_"):
        assert np.all(np.isfinite(getattr(gmm, name))), name
    np.testing.assert_allclose(gmm.weights_.sum(), 1.0)
    for c in gmm.covariances_:
        np.testing.assert_allclose(c, c.T)
        assert np.linalg.eigvalsh(c).min() > 0
    np.testing.assert_allclose(
        np.einsum("kij,kjl->kil", gmm.covariances_, gmm.precisions_),
        np.broadcast_to(np.eye(gmm.means_.shape[1]), gmm.covariances_.shape),
        atol=1e-6,
    )


# ---------------------------------------------------------------- the method
def test_segments_are_clustered_separately(rng):
    X = blobs(rng)
    gmm = IHGaussianMixture().fit(X)
    assert gmm.n_segments_ == 3
    assert gmm.n_components_ >= 3
    # no component mixes two segments: each blob's points go to its own components
    labels = gmm.predict(X)
    for s in range(3):
        seg_of_component = gmm.leaf_segments_[labels[s * 200 : (s + 1) * 200]]
        assert len(set(seg_of_component)) == 1


def test_leaves_account_for_every_point(rng):
    X = blobs(rng)
    gmm = IHGaussianMixture().fit(X)
    assert gmm.leaf_sizes_.sum() == len(X)
    np.testing.assert_allclose(gmm.weights_, gmm.leaf_sizes_ / len(X))
    assert gmm.n_splits_ == gmm.n_components_ - gmm.n_segments_
    # each segment's leaves are those of a full binary tree (every split makes two
    # children): Kraft's equality, sum of 2**-depth over its leaves is exactly one
    assert gmm.n_splits_ > 0 and gmm.leaf_depths_.max() >= 1
    kraft = np.bincount(gmm.leaf_segments_, weights=2.0**-gmm.leaf_depths_)
    np.testing.assert_array_equal(kraft, np.ones(gmm.n_segments_))


def test_leaf_parameters_are_ml_estimates_of_leaf_points(rng):
    """Each component is the ML Gaussian of the points it holds (hard assignment)."""
    X = wall(rng, n=1000)
    gmm = IHGaussianMixture(segment_distance=None).fit(X)
    assert gmm.n_components_ > 1
    # the leaves partition X, so their ML moments add up to X's (law of total variance)
    total_mean = (gmm.weights_[:, None] * gmm.means_).sum(0)
    np.testing.assert_allclose(total_mean, X.mean(0), atol=1e-12)
    within = (gmm.weights_[:, None, None] * (gmm.covariances_ - 1e-6 * np.eye(3))).sum(0)
    between = sum(
        w * np.outer(m - total_mean, m - total_mean) for w, m in zip(gmm.weights_, gmm.means_)
    )
    np.testing.assert_allclose(within + between, np.cov(X.T, bias=True), atol=1e-12)


def test_min_samples_leaf_is_respected(rng):
    X = blobs(rng)
    for m in (3, 25):
        gmm = IHGaussianMixture(min_samples_leaf=m, lambda_c=0.0).fit(X)
        assert gmm.leaf_sizes_.min() >= m


def test_split_threshold_switches_between_kmeans_and_em(rng):
    X = wall(rng, n=800)
    km_only = IHGaussianMixture(split_threshold=0, segment_distance=None).fit(X)
    assert km_only.n_em_runs_ == 0
    em_always = IHGaussianMixture(split_threshold=10**9, segment_distance=None).fit(X)
    assert em_always.n_em_runs_ >= em_always.n_splits_ + em_always.n_splits_rejected_ > 0


def test_larger_lambda_c_never_gives_more_components(rng):
    X = wall(rng, n=3000)
    counts = [
        IHGaussianMixture(lambda_c=c, segment_distance=None).fit(X).n_components_
        for c in (0.0, 50.0, 150.0, 600.0, 5000.0)
    ]
    assert counts == sorted(counts, reverse=True)
    assert counts[0] > counts[-1]


def test_criteria_map_to_their_classes():
    X = np.random.default_rng(0).normal(size=(100, 3))
    assert isinstance(IHGaussianMixture("aic").fit(X).criterion_, AIC)
    assert isinstance(IHGaussianMixture("bic").fit(X).criterion_, BIC)
    e = IHGaussianMixture("E", lambda_h=2.0, lambda_c=3.0, lambda_r=4.0).fit(X).criterion_
    assert e == EvaluationIndex(2.0, 3.0, 4.0)


def test_aic_bic_scores_follow_the_textbook_formulas(rng):
    X = blobs(rng)
    gmm = IHGaussianMixture().fit(X)
    k, d = gmm.n_components_, 3
    p = k * d + k * d * (d + 1) // 2 + k - 1
    ll = gmm.score_samples(X).sum()
    assert gmm.bic(X) == pytest.approx(-2 * ll + p * np.log(len(X)))
    assert gmm.aic(X) == pytest.approx(-2 * ll + 2 * p)
    gm = gmm.to_gaussian_mixture()
    assert gmm.bic(X) == pytest.approx(gm.bic(X))
    assert gmm.aic(X) == pytest.approx(gm.aic(X))


class KeepSplitting(Criterion):
    """Always prefer the split: components stop only at min_samples_leaf."""

    def score(self, candidate):
        return float(candidate.n_components)


class NeverSplit(Criterion):
    def score(self, candidate):
        return -float(candidate.n_components)


class RecordingCriterion(Criterion):
    def __init__(self, threshold=0.3):
        self.threshold = threshold

    def score(self, candidate):
        # a user's index: mean log-likelihood, a flat cost per component, and R
        return (
            candidate.mean_log_likelihood
            - self.threshold * candidate.n_components
            + candidate.reconstruction_accuracy
        )


def test_custom_criteria(rng):
    X = blobs(rng, centres=((0, 0, 0),), n=300)
    never = IHGaussianMixture(NeverSplit()).fit(X)
    assert never.n_components_ == 1
    always = IHGaussianMixture(KeepSplitting(), min_samples_leaf=20).fit(X)
    assert always.n_components_ > 5 and always.leaf_sizes_.min() >= 20
    custom = IHGaussianMixture(RecordingCriterion(0.3)).fit(X)
    assert_valid_model(custom)
    assert custom.criterion_ == RecordingCriterion(0.3)
    assert custom.criterion_ is not custom.criterion  # the parameter is never fitted


def test_candidate_model_statistics_match_scipy(rng):
    seen = []

    class Spy(Criterion):
        def score(self, candidate):
            seen.append(candidate)
            return -float(candidate.n_components)

    X = rng.normal(size=(120, 3)) * [1.0, 0.3, 0.1]
    IHGaussianMixture(Spy(), segment_distance=None).fit(X)
    whole, split = sorted(seen, key=lambda c: c.n_components)
    assert whole.n_components == 1 and split.n_components == 2
    for c in (whole, split):
        dens = sum(
            w * stats.multivariate_normal(m, s).pdf(c.X)
            for w, m, s in zip(c.weights, c.means, c.covariances)
        )
        assert c.log_likelihood == pytest.approx(np.log(dens).sum(), rel=1e-10)
        assert c.n_parameters == c.n_components * 10 - 1
        for k in range(c.n_components):
            Xk = c.X[c.labels == k]
            np.testing.assert_allclose(c.means[k], Xk.mean(0))
            assert c.weights[k] == len(Xk) / len(c.X)
    from sklearn_ihgmm.metrics import reconstruction_accuracy

    gm = IHGaussianMixture(NeverSplit(), segment_distance=None).fit(X)
    assert whole.reconstruction_accuracy == pytest.approx(reconstruction_accuracy(X, gm))


def test_criterion_base_class_requires_score():
    with pytest.raises(NotImplementedError, match="must implement score"):
        IHGaussianMixture(Criterion(), segment_distance=None).fit(
            np.random.default_rng(0).normal(size=(50, 3))
        )


def test_e_on_other_dimensions_uses_h_and_c_only(rng):
    X = rng.normal(size=(200, 2))
    with_r = IHGaussianMixture(lambda_r=100.0, segment_distance=None).fit(X)
    without_r = IHGaussianMixture(lambda_r=0.0, segment_distance=None).fit(X)
    np.testing.assert_allclose(with_r.means_, without_r.means_)


# ------------------------------------------------------- scikit-learn behaviour
def test_inference_methods_agree_with_sklearn_gaussian_mixture(rng):
    X = blobs(rng)
    gmm = IHGaussianMixture().fit(X)
    gm = gmm.to_gaussian_mixture()
    Y = rng.normal(0.4, 0.5, (50, 3))
    np.testing.assert_allclose(gmm.score_samples(Y), gm.score_samples(Y), rtol=1e-10)
    np.testing.assert_allclose(gmm.predict_proba(Y), gm.predict_proba(Y), atol=1e-12)
    np.testing.assert_array_equal(gmm.predict(Y), gm.predict(Y))
    assert gmm.score(Y) == pytest.approx(gm.score(Y))
    np.testing.assert_array_equal(gmm.fit_predict(X), gmm.predict(X))


def test_sample(rng):
    X = blobs(rng)
    gmm = IHGaussianMixture(random_state=0).fit(X)
    S, y = gmm.sample(5000)
    assert S.shape == (5000, 3) and y.shape == (5000,)
    np.testing.assert_allclose(
        np.bincount(y, minlength=gmm.n_components_) / 5000, gmm.weights_, atol=0.03
    )
    S2, _ = gmm.sample(5000)
    np.testing.assert_array_equal(S, S2)  # random_state fixed: same draws
    with pytest.raises(ValueError, match="at least one sample"):
        gmm.sample(0)


def test_clone_pickle_params(rng):
    X = blobs(rng)
    gmm = IHGaussianMixture("bic", lambda_c=10.0, random_state=3)
    assert clone(gmm).get_params() == gmm.get_params()
    gmm.fit(X)
    again = pickle.loads(pickle.dumps(gmm))
    np.testing.assert_array_equal(again.score_samples(X), gmm.score_samples(X))
    gmm.set_params(criterion=KeepSplitting(), min_samples_leaf=50)
    assert gmm.get_params()["min_samples_leaf"] == 50


def test_dtype_and_memory_order_do_not_change_the_fit(rng):
    X = blobs(rng)
    ref = IHGaussianMixture().fit(X)
    for variant in (np.asfortranarray(X), X.astype(np.float32).astype(np.float64)):
        other = IHGaussianMixture().fit(variant)
        np.testing.assert_allclose(other.means_, ref.means_)
    f32 = IHGaussianMixture().fit(X.astype(np.float32))
    assert f32.means_.dtype == np.float64
    assert f32.n_components_ == ref.n_components_


@pytest.mark.parametrize("init", ["pca", "k-means++"])
def test_fixed_random_state_gives_identical_results(rng, init):
    X = wall(rng)
    a = IHGaussianMixture(init=init, random_state=7).fit(X)
    b = IHGaussianMixture(init=init, random_state=7).fit(X)
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.covariances_, b.covariances_)


def test_kmeanspp_depends_on_random_state(rng):
    X = wall(rng, n=3000)
    fits = {
        IHGaussianMixture(init="k-means++", random_state=s).fit(X).means_.tobytes()
        for s in range(4)
    }
    assert len(fits) > 1


def test_convergence_warning_when_iterations_run_out(rng):
    X = blobs(rng, centres=((0, 0, 0), (0.15, 0, 0)), n=100)
    with pytest.warns(ConvergenceWarning, match="did not converge within max_iter=1"):
        gmm = IHGaussianMixture(max_iter=1, tol=0.0, lambda_c=0.0).fit(X)
    assert not gmm.converged_
    assert_valid_model(gmm)


# -------------------------------------------------------------- bad input
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_input_is_refused(rng, value):
    X = rng.normal(size=(20, 3))
    X[3, 1] = value
    with pytest.raises(ValueError, match="Input X contains (NaN|infinity)"):
        IHGaussianMixture().fit(X)


def test_too_few_samples():
    with pytest.raises(ValueError, match=r"Found array with 1 sample\(s\).*minimum of 2"):
        IHGaussianMixture().fit(np.zeros((1, 3)))


def test_wrong_dimensionality_at_predict(rng):
    gmm = IHGaussianMixture().fit(rng.normal(size=(50, 3)))
    with pytest.raises(
        ValueError, match="X has 2 features, but IHGaussianMixture is expecting 3 features"
    ):
        gmm.predict(np.zeros((4, 2)))


def test_unfitted():
    with pytest.raises(NotFittedError, match="not fitted yet"):
        IHGaussianMixture().predict(np.zeros((2, 3)))


@pytest.mark.parametrize(
    "param, value, match",
    [
        (
            "grid_size",
            0.0,
            "'grid_size' parameter of IHGaussianMixture must be a float in "
            r"the range \(0.0, inf\)",
        ),
        ("grid_size", -0.1, "'grid_size' parameter"),
        (
            "lambda_c",
            -1.0,
            r"'lambda_c' parameter of IHGaussianMixture must be a float in the "
            r"range \[0.0, inf\)",
        ),
        ("lambda_h", -1.0, "'lambda_h' parameter"),
        ("lambda_r", -1.0, "'lambda_r' parameter"),
        ("reg_covar", 0.0, "'reg_covar' parameter"),
        ("segment_distance", 0.0, "'segment_distance' parameter .* or None"),
        ("min_samples_leaf", 0, "'min_samples_leaf' parameter .* int in the range"),
        ("split_threshold", -1, "'split_threshold' parameter"),
        ("max_iter", 0, "'max_iter' parameter"),
        ("tol", -1e-3, "'tol' parameter"),
        (
            "criterion",
            "aicc",
            r"'criterion' parameter .* \{.*'aic'.*\} or an instance of "
            "'sklearn_ihgmm.criteria.Criterion'",
        ),
        ("init", "random", "'init' parameter"),
    ],
)
def test_invalid_parameters(rng, param, value, match):
    with pytest.raises(ValueError, match=match):
        IHGaussianMixture(**{param: value}).fit(rng.normal(size=(20, 3)))


# -------------------------------------------------------- degenerate clouds
DEGENERATE = {
    "identical": lambda r: np.ones((50, 3)),
    "two_points": lambda r: np.array([[0.0, 0, 0], [0.05, 0, 0]]),
    "collinear": lambda r: np.outer(r.uniform(0, 2, 300), [1.0, 0.5, -0.2]),
    "coplanar_floor": lambda r: np.c_[r.uniform(0, 3, (800, 2)), np.zeros(800)],
    "duplicates": lambda r: np.repeat(r.normal(size=(20, 3)) * 0.05, 30, axis=0),
    "tiny_clusters": lambda r: (
        np.repeat(np.arange(12)[:, None] * [1.0, 0, 0], 3, axis=0) + r.normal(0, 1e-3, (36, 3))
    ),
    "far_from_origin": lambda r: wall(r, n=600) + [1e4, -1e4, 1e4],
    "mixed_scales": lambda r: np.vstack([r.normal(0, 1e-4, (100, 3)), r.normal(50, 5.0, (100, 3))]),
}


@pytest.mark.parametrize("case", sorted(DEGENERATE))
@pytest.mark.parametrize("criterion", ["E", "aic", "bic"])
def test_degenerate_clouds_give_finite_models(rng, case, criterion):
    X = DEGENERATE[case](rng)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no NaN/overflow on the way
        gmm = IHGaussianMixture(criterion).fit(X)
        assert_valid_model(gmm)
        for out in (
            gmm.score_samples(X),
            gmm.predict_proba(X),
            [gmm.score(X)],
            [gmm.aic(X), gmm.bic(X)],
            gmm.sample(10)[0],
        ):
            assert np.all(np.isfinite(out))
    np.testing.assert_allclose(gmm.predict_proba(X).sum(1), 1.0)


# ------------------------------------------- the jitted loop equals the Python loop
class PythonE(EvaluationIndex):
    """A subclass is not a built-in: it runs through the Python loop over nodes."""


class PythonAIC(AIC):
    pass


class PythonBIC(BIC):
    pass


@pytest.mark.parametrize(
    "builtin, python",
    [
        ("E", PythonE()),
        ("aic", PythonAIC()),
        ("bic", PythonBIC()),
    ],
)
@pytest.mark.parametrize("init", ["pca", "k-means++"])
@pytest.mark.parametrize("cloud", ["blobs", "wall", "5d"])
def test_jitted_and_python_loops_make_identical_fits(rng, builtin, python, init, cloud):
    X = {
        "blobs": lambda: blobs(rng),
        "wall": lambda: wall(rng, n=2000),
        "5d": lambda: np.vstack([rng.normal(0, 1, (150, 5)), rng.normal(4, 1, (150, 5))]),
    }[cloud]()
    params = dict(init=init, random_state=0, segment_distance=None if cloud == "5d" else 0.3)
    fast = IHGaussianMixture(builtin, **params).fit(X)
    slow = IHGaussianMixture(python, **params).fit(X)
    assert fast.n_components_ > 1
    for name in (
        "means_",
        "covariances_",
        "precisions_cholesky_",
        "weights_",
        "leaf_sizes_",
        "leaf_depths_",
        "leaf_segments_",
    ):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    for name in ("n_iter_", "n_splits_", "n_splits_rejected_", "n_em_runs_", "converged_"):
        assert getattr(fast, name) == getattr(slow, name), name
