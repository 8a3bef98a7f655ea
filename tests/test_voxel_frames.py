"""The fused voxel kernel gives the numpy reference's voxels on every shared frame."""

import json

import numpy as np
import pytest

from sklearn_ihgmm import DepthMapTransformer
from sklearn_ihgmm.depth import depth_to_points
from sklearn_ihgmm.io import read_depth_png

from .conftest import shared_data_dir

DATA = shared_data_dir()
INDEX = DATA / "datasets.json" if DATA is not None else None
pytestmark = pytest.mark.skipif(
    INDEX is None or not INDEX.is_file(), reason="shared frames not found (set IHGMM_DATA)"
)


def voxel_reference(points, size):
    """numpy: the mean point of each occupied cell ``floor(p / size)``, sorted by cell
    (x, then y, then z); the cells packed into one int64 for a fast np.unique."""
    cells = np.floor(points / size).astype(np.int64) + (1 << 20)
    assert cells.min() >= 0 and cells.max() < (1 << 21)
    packed = (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]
    _, inv, counts = np.unique(packed, return_inverse=True, return_counts=True)
    return np.stack([np.bincount(inv, points[:, j]) / counts for j in range(3)], axis=1)


def shared_sets():
    if INDEX is None or not INDEX.is_file():
        return []
    return list(json.loads(INDEX.read_text()).items())


@pytest.mark.parametrize("key, meta", shared_sets(), ids=lambda v: v if isinstance(v, str) else "")
def test_every_frame_has_the_numpy_reference_voxels(key, meta):
    paths = sorted((DATA / meta.get("dir", key)).glob(meta["depth_glob"]))
    assert paths
    camera = dict(
        fx=meta["fx"],
        fy=meta["fy"],
        cx=meta["cx"],
        cy=meta["cy"],
        depth_scale=meta["depth_units_per_metre"],
    )
    transformer = None
    for path in paths:
        depth = read_depth_png(path)
        transformer = transformer or DepthMapTransformer(**camera).fit(depth)
        ours = transformer.transform(depth)
        points = depth_to_points(depth, **camera)
        reference = voxel_reference(points, 0.1)
        # as many voxels, in the same (voxel index) order, with the same means up to
        # the rounding of another summation order: the same voxels
        assert ours.shape == reference.shape, path.name
        np.testing.assert_allclose(ours, reference, rtol=0, atol=1e-12, err_msg=path.name)
