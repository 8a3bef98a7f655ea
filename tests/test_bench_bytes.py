"""The measures of benchmarks/bench_bytes.py and the docs tables made from its JSON."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.depth import depth_to_points

ROOT = Path(__file__).resolve().parents[1]


def _load(path, name):
    sys.path.insert(0, str(path.parent))  # the script imports _common beside it
    try:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(path.parent))
    return module


@pytest.fixture(scope="module")
def bench():
    return _load(ROOT / "benchmarks" / "bench_bytes.py", "bench_bytes")


@pytest.fixture(scope="module")
def table():
    return _load(ROOT / "docs" / "_ext" / "bytes_table.py", "bytes_table")


def test_zbuffer_of_an_image_s_own_points_gives_the_image_back(bench, rng):
    cam = Intrinsics(50.0, 52.0, 31.5, 23.0, 1000)
    depth = rng.integers(500, 4000, (48, 64)).astype(np.uint16)
    depth[rng.random(depth.shape) < 0.2] = 0
    points = depth_to_points(depth, cam.fx, cam.fy, cam.cx, cam.cy, cam.depth_scale)
    np.testing.assert_allclose(bench.zbuffer(points, cam, 64, 48), depth / 1000.0, atol=1e-12)


def test_zbuffer_nearest_point_wins_and_splat_covers_the_voxel(bench):
    cam = Intrinsics(100.0, 100.0, 10.0, 10.0, 1000)
    pts = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 1.0]])  # both on the principal point
    one = bench.zbuffer(pts, cam, 21, 21)
    assert one[10, 10] == 1.0 and np.count_nonzero(one) == 1
    # a 0.1 m voxel at 2 m is 100 * 0.1 / 2 = 5 pixels wide: a 5x5 square
    splat = bench.zbuffer(pts[:1], cam, 21, 21, splat=0.1)
    assert np.count_nonzero(splat) == 25


def test_depth_error_against_numpy(bench, rng):
    ref = rng.uniform(0.5, 4, (30, 40))
    ref[:5] = 0
    rendered = ref + rng.normal(0, 0.01, ref.shape)
    rendered[5:10] = 0  # 5 of the 25 valid rows missed
    e = bench.depth_error(rendered, ref)
    diff = np.abs(rendered[10:] - ref[10:])
    assert e["mae"] == pytest.approx(diff.mean())
    assert e["rmse"] == pytest.approx(np.sqrt((diff**2).mean()))
    assert e["median"] == pytest.approx(np.median(diff))
    assert e["missed"] == pytest.approx(0.2)


def test_docs_tables_from_json_and_a_note_without(table, tmp_path):
    assert "No byte benchmark results" in "\n".join(table.render(tmp_path / "absent.json"))
    results = {
        "machine": {"cpu": "test CPU", "cores": 2},
        "settings": {"command": "python benchmarks/bench_bytes.py"},
        "datasets": {
            "toy": {
                "title": "toy",
                "n_frames": 1,
                "components_mean": 3,
                "options": {
                    "GMM quantized": {
                        "group": "GMM",
                        "bytes_mean": 124.0,
                        "share_of_raw": 0.001,
                        "mae": 0.0123,
                        "rmse": 0.05,
                        "median": 0.004,
                        "missed": 0.0,
                        "R": 0.95,
                    }
                },
                "quantized_vs_float64": {"dR_max_abs": 0.0011},
            }
        },
        "stream": {"hz": 30, "kbit_s": {"GMM quantized": 29.76}},
    }
    path = tmp_path / "bytes.json"
    path.write_text(json.dumps(results))
    text = "\n".join(table.render(path))
    assert "list-table" in text and "test CPU" in text and "0.0123" in text
    assert "29.8" in text and "0.0011" in text and "--" in text
