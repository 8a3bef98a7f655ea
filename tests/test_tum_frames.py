"""Behaviour on the real TUM fr1/xyz frames (skipped when ../shared/data is absent)."""

import numpy as np
import pytest

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm.metrics import coverage_rate, reconstruction_accuracy

from .conftest import shared_data_dir

DATA = shared_data_dir()
pytestmark = pytest.mark.skipif(
    DATA is None or not (DATA / "tum_fr1_xyz").is_dir(),
    reason="shared TUM frames not found (set IHGMM_DATA)",
)
TUM = dict(fx=517.3, fy=516.5, cx=318.6, cy=255.3, depth_scale=5000.0)


@pytest.fixture(scope="module")
def tum_clouds():
    from sklearn_ihgmm.depth import depth_to_points, voxel_filter
    from sklearn_ihgmm.io import read_depth_png

    paths = sorted((DATA / "tum_fr1_xyz" / "depth").glob("*.png"))
    assert len(paths) == 30
    return [voxel_filter(depth_to_points(read_depth_png(p), **TUM), 0.1) for p in paths]


def gmm_bytes(gmm):
    return gmm.n_components_ * 10 * 4  # weight, mean, 6 covariance entries in float32


def test_defaults_meet_the_accuracy_and_size_targets(tum_clouds):
    R, cov, rate = [], [], []
    for X in tum_clouds:
        gmm = IHGaussianMixture().fit(X)
        R.append(reconstruction_accuracy(X, gmm))
        cov.append(coverage_rate(X, gmm))
        rate.append(gmm_bytes(gmm) / (X.shape[0] * 3 * 4))
    assert np.mean(R) >= 0.92
    assert np.mean(cov) >= 0.95
    assert np.mean(rate) <= 0.25


@pytest.mark.slow
def test_larger_lambda_c_never_gives_more_components(tum_clouds):
    for X in tum_clouds[::3]:
        counts = [
            IHGaussianMixture(lambda_c=c).fit(X).n_components_
            for c in (50.0, 100.0, 150.0, 300.0, 1000.0)
        ]
        assert counts == sorted(counts, reverse=True), counts


def test_bic_gives_fewer_components_than_e(tum_clouds):
    e = [IHGaussianMixture().fit(X).n_components_ for X in tum_clouds]
    bic = [IHGaussianMixture("bic").fit(X).n_components_ for X in tum_clouds]
    assert np.mean(bic) < np.mean(e)
