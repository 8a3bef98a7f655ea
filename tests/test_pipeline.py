"""Depth images through Pipeline, GridSearchCV and FrameGridSearch."""

import numpy as np
import pytest
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.pipeline import make_pipeline

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.depth import DepthMapTransformer
from sklearn_ihgmm.metrics import compression_rate, reconstruction_accuracy
from sklearn_ihgmm.model_selection import (
    FrameGridSearch,
    coverage_scorer,
    reconstruction_scorer,
)


@pytest.fixture(scope="module")
def sequence():
    return make_depth_sequence(3, seed=1)


def transformer(seq):
    return DepthMapTransformer(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale)


def test_pipeline_fits_a_depth_image_and_predicts(sequence):
    depth = sequence.depth[0]
    pipe = make_pipeline(transformer(sequence), IHGaussianMixture()).fit(depth)
    points = pipe[0].transform(depth)
    direct = IHGaussianMixture().fit(points)
    gmm = pipe[-1]
    np.testing.assert_array_equal(gmm.means_, direct.means_)
    # methods through the pipeline see the filtered points of the image
    np.testing.assert_allclose(pipe.score_samples(depth), direct.score_samples(points))
    assert pipe.score(depth) == pytest.approx(direct.score(points))
    np.testing.assert_array_equal(pipe.predict(depth), direct.predict(points))
    assert pipe.predict_proba(depth).shape == (len(points), gmm.n_components_)
    samples, labels = gmm.sample(100)  # sampling lives on the mixture step
    assert samples.shape == (100, 3)


def test_grid_search_cv_over_lambdas_on_a_point_cloud(sequence):
    points = transformer(sequence).fit_transform(sequence.depth[0])
    grid = {"lambda_c": [50.0, 500.0], "lambda_r": [10.0, 100.0]}
    cv = KFold(3, shuffle=True, random_state=0)
    default = GridSearchCV(IHGaussianMixture(), grid, cv=cv).fit(points)
    assert set(default.best_params_) == {"lambda_c", "lambda_r"}
    assert np.all(np.isfinite(default.cv_results_["mean_test_score"]))
    by_r = GridSearchCV(IHGaussianMixture(), grid, cv=cv, scoring=reconstruction_scorer)
    by_r.fit(points)
    scores = by_r.cv_results_["mean_test_score"]
    assert np.all((scores > 0) & (scores <= 1))
    best = by_r.best_estimator_
    assert by_r.best_score_ == pytest.approx(max(scores))
    assert 0 < reconstruction_accuracy(points, best) <= 1


def test_scorers_on_a_pipeline_use_the_filtered_points(sequence):
    depth = sequence.depth[0]
    pipe = make_pipeline(transformer(sequence), IHGaussianMixture()).fit(depth)
    points = pipe[0].transform(depth)
    assert reconstruction_scorer(pipe, depth) == reconstruction_accuracy(points, pipe[-1])
    assert 0.9 < coverage_scorer(pipe, depth) <= 1.0


def test_frame_grid_search_chooses_one_setting_for_many_frames(sequence):
    pipe = make_pipeline(transformer(sequence), IHGaussianMixture())
    grid = {"ihgaussianmixture__lambda_c": [20.0, 150.0, 1000.0]}
    search = FrameGridSearch(pipe, grid).fit(sequence.depth)
    res = search.cv_results_
    # reference: fit each setting to each frame by hand
    for params, mean_r, mean_rate in zip(res["params"], res["mean_score"], res["mean_compression"]):
        rs, rates = [], []
        for depth in sequence.depth:
            p = make_pipeline(
                transformer(sequence),
                IHGaussianMixture(lambda_c=params["ihgaussianmixture__lambda_c"]),
            )
            p.fit(depth)
            pts = p[0].transform(depth)
            rs.append(reconstruction_accuracy(pts, p[-1]))
            rates.append(compression_rate(pts, p[-1]))
        assert mean_r == pytest.approx(np.mean(rs))
        assert mean_rate == pytest.approx(np.mean(rates))
    assert search.best_index_ == int(np.argmax(res["mean_score"]))
    # fewer components with larger lambda_c, so a budget can exclude the most accurate
    assert np.all(np.diff(res["mean_n_components"]) <= 0)
    budget = res["mean_compression"][1]
    within = FrameGridSearch(pipe, grid, max_compression=budget).fit(sequence.depth)
    assert within.cv_results_["mean_compression"][within.best_index_] <= budget
    eligible = res["mean_compression"] <= budget
    assert within.best_score_ == pytest.approx(res["mean_score"][eligible].max())
    assert within.cv_results_["rank_score"][~eligible].min() > eligible.sum()


def test_frame_grid_search_errors(sequence):
    with pytest.raises(ValueError, match="frames is empty"):
        FrameGridSearch(IHGaussianMixture(), {"lambda_c": [1.0]}).fit([])
    points = transformer(sequence).fit_transform(sequence.depth[0])
    with pytest.raises(ValueError, match="no setting meets max_compression=1e-06"):
        FrameGridSearch(IHGaussianMixture(), {"lambda_c": [150.0]}, max_compression=1e-6).fit(
            [points]
        )
