"""GridSearchCV on the points of one frame: the naive call (unshuffled folds, slabs of the
room) gets a pointer to the recipe; the recipe's shuffled folds get none."""

import warnings

import numpy as np
import pytest
from sklearn.model_selection import GridSearchCV, KFold

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.io import read_depth_png

from .conftest import shared_data_dir

DATA = shared_data_dir()
GRID = {"lambda_c": [50.0, 150.0, 500.0], "lambda_r": [100.0]}


@pytest.fixture(scope="module")
def points():
    if DATA is None:
        from sklearn_ihgmm.datasets import make_depth_sequence

        seq = make_depth_sequence(1, seed=0)
        return DepthMapTransformer(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale).fit_transform(
            seq.depth[0]
        )
    png = sorted((DATA / "tum_fr1_xyz" / "depth").glob("*.png"))[0]
    return DepthMapTransformer.from_intrinsics("tum_fr1").fit_transform(read_depth_png(png))


def test_naive_call_points_at_the_recipe(points):
    with pytest.warns(
        UserWarning,
        match=r"Shuffle the folds: GridSearchCV\(\.\.\., "
        r"cv=KFold\(3, shuffle=True, random_state=0\)\)",
    ):
        GridSearchCV(IHGaussianMixture(), GRID, cv=3).fit(points)


def test_shuffled_folds_choose_sensibly_and_do_not_warn(points):
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        search = GridSearchCV(
            IHGaussianMixture(), GRID, cv=KFold(3, shuffle=True, random_state=0)
        ).fit(points)
    assert search.best_params_["lambda_c"] in GRID["lambda_c"]
    assert np.all(np.isfinite(search.cv_results_["mean_test_score"]))


def test_score_of_the_fitted_points_or_a_random_half_never_warns(points):
    model = IHGaussianMixture().fit(points)
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        model.score(points)
        model.score(points[rng.permutation(len(points))[: len(points) // 2]])
    with pytest.warns(UserWarning, match="outside the bounding box of the points fitted"):
        model.score(points + 100.0)
