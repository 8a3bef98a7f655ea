import os
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(20240101)


def shared_data_dir():
    """The shared depth frames, or None: ``$IHGMM_DATA`` or ``../shared/data``."""
    env = os.environ.get("IHGMM_DATA")
    path = Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"
    return path if path.is_dir() else None


def voxel_reference(points, size):
    """Plain numpy voxel filter: the mean point of each occupied cell."""
    keys = np.floor(points / size).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.ravel()
    counts = np.bincount(inv)
    return np.stack([np.bincount(inv, points[:, j]) / counts for j in range(3)], axis=1)
