"""Resource limits (docs/limits.rst): big inputs fit in bounded time and memory; huge
extents give a valid result or a clear error, never a MemoryError or a crash."""

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.depth import voxel_filter

from .conftest import voxel_reference

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_limits.py"

# Measured by benchmarks/bench_limits.py on the reference machine (2-core Xeon, see
# docs/limits.rst): (seconds, peak MB). The bounds are 4x the time and 2x the memory.
MEASURED = {
    ("image", "box", 3840, 2160): (0.11, 150.0),
    ("cloud", "1e6", "raw"): (2.1, 145.0),
    ("cloud", "1e6", "voxel"): (0.10, 25.0),
}


def valid_mixture(model):
    assert model.n_components_ >= 1
    for a in (model.weights_, model.means_, model.covariances_):
        assert np.all(np.isfinite(a))
    assert np.isclose(model.weights_.sum(), 1.0)
    return model


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/clear_refs"), reason="Linux /proc only")
@pytest.mark.parametrize("case", list(MEASURED), ids=lambda c: "-".join(map(str, c)))
def test_big_inputs_fit_within_bounds(case):
    out = subprocess.run(
        [sys.executable, str(BENCH), "--case", *map(str, case)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    seconds, peak_mb = MEASURED[case]
    assert result["components"] >= 10
    assert result["seconds"] <= 4 * seconds, result
    assert result["peak_bytes"] / 1e6 <= 2 * peak_mb, result


# ----------------------------------------------------------------- huge extents
@pytest.fixture(scope="module")
def blob():
    return np.random.default_rng(7).normal(0.0, 1.0, (1500, 3))


@pytest.mark.parametrize("extent", [1e6, 1e9])
def test_clouds_spanning_huge_extents_fit(blob, extent):
    P = np.concatenate([blob, blob + extent])
    # voxel indices beyond +-2**20 (105 km at 0.1 m) take the sort path: same voxels
    means = voxel_filter(P, 0.1)
    np.testing.assert_allclose(means, voxel_reference(P, 0.1), rtol=1e-12, atol=1e-6)
    for segment_distance in (0.3, None):
        model = valid_mixture(IHGaussianMixture(segment_distance=segment_distance).fit(P))
        near = np.abs(model.means_[:, 0]) < 10
        assert near.any() and not near.all()  # components at both blobs
        assert np.isclose(model.weights_[near].sum(), 0.5)


def test_sparse_cloud_in_a_huge_cube_is_a_valid_result():
    U = np.random.default_rng(0).uniform(0.0, 1e6, (20_000, 3))
    assert len(voxel_filter(U, 0.1)) == len(U)
    valid_mixture(IHGaussianMixture(segment_distance=None).fit(U))
    model = valid_mixture(IHGaussianMixture().fit(U))
    assert model.n_segments_ == len(U)  # 1e6 m apart on average: every point alone


def test_coordinates_beyond_float64_headroom_are_a_clear_error(blob):
    with pytest.raises(ValueError, match=r"(?i)magnitude|overflow"):
        IHGaussianMixture().fit(np.concatenate([blob, blob + 1e300]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and not an overflow warning on the way
        with pytest.raises(ValueError, match="voxel_size"):
            voxel_filter(blob * 1e10, 1e-300)


def test_absurd_depth_scale_gives_a_clear_error():
    depth = np.full((48, 64), 65535, np.uint16)
    points = DepthMapTransformer(52.5, 52.5, 31.5, 23.5, depth_scale=1e-300).fit_transform(depth)
    assert np.all(np.isfinite(points))  # 6.5e304 m away, but finite
    with pytest.raises(ValueError, match=r"(?i)magnitude|overflow"):
        IHGaussianMixture().fit(points)
