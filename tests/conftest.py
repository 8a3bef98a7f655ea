import os
from pathlib import Path

import numpy as np
import pytest

try:  # the property-based tests: the same examples on every run, unless soaking
    from hypothesis import settings

    # A plain run (CI) is reproducible: a failure is a regression, never the luck of the
    # draw. The soak (IHGMM_SOAK_EXAMPLES, docs/limits.rst) draws new examples each time.
    settings.register_profile("ihgmm", derandomize="IHGMM_SOAK_EXAMPLES" not in os.environ)
    settings.load_profile("ihgmm")
except ImportError:  # hypothesis is a test extra; those tests skip without it
    pass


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


def write_tum_folder(root, seq):
    """``root/depth/<stamp>.png`` and ``root/groundtruth.txt`` of a rendered sequence.

    Returns the camera as ``ihgmm`` command-line options.
    """
    from PIL import Image
    from scipy.spatial.transform import Rotation

    (root / "depth").mkdir()
    lines = []
    for t, depth, pose in zip(seq.timestamps, seq.depth, seq.poses):
        Image.fromarray(depth).save(root / "depth" / f"{100 + t:.6f}.png")
        q = Rotation.from_matrix(pose[:3, :3]).as_quat()
        lines.append(f"{100 + t:.6f} " + " ".join(f"{v:.9f}" for v in (*pose[:3, 3], *q)))
    (root / "groundtruth.txt").write_text(
        "# timestamp tx ty tz qx qy qz qw\n" + "\n".join(lines) + "\n"
    )
    return [
        "--fx",
        str(seq.fx),
        "--fy",
        str(seq.fy),
        "--cx",
        str(seq.cx),
        "--cy",
        str(seq.cy),
        "--depth-scale",
        str(seq.depth_scale),
    ]


def run_cli(capsys, *argv):
    """``ihgmm ARGV...`` in this process: (exit code, stdout, stderr)."""
    from sklearn_ihgmm.cli import main

    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err
