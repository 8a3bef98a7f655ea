"""The voxel kernel's two index conversions (``_voxel_index``) give the same bits.

The package compiles one of them, chosen by the CPU numba compiles for
(``PACKED_INT64_CONVERSION``: AVX-512DQ or not). The other is compiled here from
the module's own source with that one constant flipped, so both variants are
checked on every machine, against each other, bit for bit (signed zeros
included), on random and real depth images and point clouds.
"""

import importlib.util
import inspect
import json
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from sklearn_ihgmm._kernels import _jit, voxel
from sklearn_ihgmm._kernels.bits import float_bits

from .conftest import shared_data_dir

SELECTION = 'PACKED_INT64_CONVERSION = target_has("avx512dq")'


@pytest.fixture(scope="module")
def other(tmp_path_factory):
    """voxel.py compiled with the other index conversion."""
    source = inspect.getsource(voxel)
    assert source.count(SELECTION) == 1, "the selection line moved: update the test"
    flipped = f"PACKED_INT64_CONVERSION = {not voxel.PACKED_INT64_CONVERSION}"
    path = tmp_path_factory.mktemp("variant") / "voxel_variant.py"
    path.write_text(source.replace(SELECTION, flipped))
    # a submodule of the package, so that its relative imports resolve
    spec = importlib.util.spec_from_file_location("sklearn_ihgmm._kernels.voxel_variant", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.PACKED_INT64_CONVERSION != voxel.PACKED_INT64_CONVERSION
    return module


def assert_same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()


def random_pose(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    pose = np.eye(4)
    pose[:3, :3] = q * np.sign(np.linalg.det(q))
    pose[:3, 3] = rng.normal(size=3) * 3.0
    return pose


def compare_image(other, depth, camera, pose, size, stride):
    use = pose if pose is not None else np.eye(4)
    fx, fy, cx, cy, scale, min_depth, max_depth = camera
    inv = voxel.uint16_reciprocal(scale) if depth.dtype == np.uint16 else 0.0
    args = (depth, fx, fy, cx, cy, scale, min_depth, max_depth, use, pose is not None)
    ours = voxel.depth_voxel_means(*args, size, inv, np.int64(stride))
    theirs = other.depth_voxel_means(*args, size, inv, np.int64(stride))
    assert ours[1] == theirs[1]
    assert_same_bits(ours[0], theirs[0])
    return ours


def test_float_bits_are_numpys_view(rng):
    values = np.concatenate(
        [rng.normal(size=50) * 10.0 ** rng.uniform(-300, 300, size=50), [0.0, -0.0, np.inf]]
    )
    bits = njit(lambda x: float_bits(x))  # an intrinsic: callable from kernels only
    for x in [*values, np.nan]:
        assert bits(x) == np.float64(x).view(np.int64)


@pytest.mark.slow  # compiles the other variant's index conversion
@pytest.mark.parametrize("variant", ["host", "other"])
def test_every_voxel_index_converts_exactly(other, variant):
    # exhaustive: every integral v in (-2**20, 2**20), and -0.0, against numpy's int64
    to_index = (voxel if variant == "host" else other)._voxel_index

    @njit
    def indices(values):
        out = np.empty(values.shape[0], np.int64)
        for i in range(values.shape[0]):
            out[i] = to_index(values[i])
        return out

    v = np.arange(1 - voxel.INDEX_OFFSET, voxel.INDEX_OFFSET, dtype=np.float64)
    np.testing.assert_array_equal(indices(v), v.astype(np.int64) + voxel.INDEX_OFFSET)
    assert indices(np.array([-0.0]))[0] == voxel.INDEX_OFFSET


@pytest.mark.slow  # compiles the kernel's other variant: 10-20 s
@pytest.mark.parametrize("dtype", [np.uint16, np.float64])
def test_random_images_give_the_same_bits(rng, other, dtype):
    # small images of walls and noise: runs, holes, NaN, points on voxel faces
    # (depths that are multiples of the voxel size), negative and far coordinates
    kept = 0
    for t in range(24):
        h, w = (int(v) for v in rng.integers(8, 40, size=2))
        depth = rng.integers(0, 9000, size=(h, w)).astype(np.float64)
        depth[:, : w // 2] = rng.choice([500.0, 1000.0, 2000.0])  # a wall: long runs
        depth[rng.random(depth.shape) < 0.2] = 0.0
        if dtype == np.float64:
            depth[rng.random(depth.shape) < 0.1] = np.nan
        camera = (40.0, 41.0, w / 2, h / 3, 1000.0, 0.0, np.inf if t % 2 else 6.0)
        pose = random_pose(rng) if t % 3 else None
        size = (0.1, 0.05, 0.001, 2.0, 1e-9)[t % 5]  # 2.0: the face test; 1e-9: beyond keys
        out, packed = compare_image(other, depth.astype(dtype), camera, pose, size, 1 + t % 2)
        kept += packed and len(out) > 0
    assert kept >= 15


@pytest.mark.slow
def test_random_clouds_give_the_same_bits(rng, other):
    for t in range(30):
        n = int(rng.integers(1, 3000))
        X = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-2, 2)
        if t % 4 == 1:
            X = np.round(X, 1)  # many points on faces of 0.1 m voxels
        if t % 4 == 2:
            X[:, 0] = -X[:, 0] - 5.0
        size = (0.1, 0.05, 0.3, 2.0, 1e-9)[t % 5]
        assert_same_bits(voxel.voxel_means(X, size), other.voxel_means(X, size))


DATA = shared_data_dir()


@pytest.mark.slow
@pytest.mark.skipif(
    DATA is None or not (DATA / "datasets.json").is_file(), reason="shared frames not found"
)
def test_shared_frames_give_the_same_bits(rng, other):
    from sklearn_ihgmm.io import read_depth_png

    for key, meta in json.loads((DATA / "datasets.json").read_text()).items():
        paths = sorted((DATA / meta.get("dir", key)).glob(meta["depth_glob"]))[:2]
        scale = float(meta["depth_units_per_metre"])
        camera = (meta["fx"], meta["fy"], meta["cx"], meta["cy"], scale, 0.0, np.inf)
        for path in paths:
            image = read_depth_png(path)
            for dtype, pose, size, stride in (
                (np.uint16, None, 0.1, 1),
                (np.uint16, random_pose(rng), 0.05, 2),
                (np.float64, None, 0.001, 1),
                (np.float64, random_pose(rng), 2.0, 1),
            ):
                compare_image(other, image.astype(dtype), camera, pose, size, stride)


def test_the_variant_follows_the_features_numba_compiles_for():
    assert voxel.PACKED_INT64_CONVERSION == _jit.target_has("avx512dq")


def test_target_has_reads_numba_cpu_features(monkeypatch):
    from numba.core import config

    monkeypatch.setattr(config, "CPU_FEATURES", "+avx2,+avx512dq,-avx512f,+fma")
    assert _jit.target_has("avx512dq") and _jit.target_has("fma")
    assert not _jit.target_has("avx512f") and not _jit.target_has("sse4a")
    monkeypatch.setattr(config, "CPU_FEATURES", "")  # NUMBA_CPU_NAME=generic: none
    assert not _jit.target_has("avx2")


def test_target_has_reads_the_host_cpu(monkeypatch):
    from numba.core import config

    monkeypatch.setattr(config, "CPU_FEATURES", None)
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():  # Linux: the kernel's own list of the CPU's flags
        flags = next(line for line in cpuinfo.read_text().splitlines() if line.startswith("flags"))
        for feature in ("avx2", "avx512dq", "fma"):
            assert _jit.target_has(feature) == (feature in flags.split(":", 1)[1].split())
    monkeypatch.setattr(config, "ENABLE_AVX", False)  # NUMBA_ENABLE_AVX=0: numba drops AVX
    assert not _jit.target_has("avx2") and not _jit.target_has("avx512dq")
