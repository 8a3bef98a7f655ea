"""The quantised record on the shared real and rendered frames: R and log-likelihood bounds."""

import json

import numpy as np
import pytest

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture, Intrinsics
from sklearn_ihgmm.io import read_depth_png
from sklearn_ihgmm.metrics import reconstruction_accuracy

from .conftest import shared_data_dir

DATA = shared_data_dir()
pytestmark = pytest.mark.skipif(DATA is None, reason="shared frames absent")


def frames():
    meta = json.loads((DATA / "datasets.json").read_text())
    for key, m in meta.items():
        cam = Intrinsics(m["fx"], m["fy"], m["cx"], m["cy"], m["depth_units_per_metre"])
        for path in sorted((DATA / m.get("dir", key) / "depth").glob("*.png")):
            yield key, path, cam


@pytest.mark.slow
def test_quantized_changes_r_and_log_likelihood_within_bounds_on_every_shared_frame():
    """|dR| <= 0.002 and |d mean log-likelihood| <= 0.01 nats/point against float64."""
    worst = {}
    for key, path, cam in frames():
        X = DepthMapTransformer.from_intrinsics(cam).fit_transform(read_depth_png(path))
        gmm = IHGaussianMixture().fit(X)
        blob = gmm.to_bytes("quantized")
        assert len(blob) == 24 + 52 + 16 * gmm.n_components_
        back = IHGaussianMixture.from_bytes(blob)
        d_r = abs(reconstruction_accuracy(X, back) - reconstruction_accuracy(X, gmm))
        d_ll = abs(back.score(X) - gmm.score(X))
        w = worst.setdefault(key, [0.0, 0.0, 0])
        w[0], w[1], w[2] = max(w[0], d_r), max(w[1], d_ll), w[2] + 1
        assert d_r <= 0.002, (path.name, d_r)
        assert d_ll <= 0.01, (path.name, d_ll)
        assert np.all(np.linalg.eigvalsh(back.covariances_)[:, 0] > 0)
    assert {k: v[2] for k, v in worst.items()} == {
        "tum_fr1_xyz": 30,
        "synthetic_iclnuim_livingroom": 5,
        "synthetic_redwood_livingroom1": 5,
    }
