"""``ihgmm register`` and ``ihgmm track``."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import IHGaussianMixture

from .conftest import run_cli as run
from .conftest import write_tum_folder


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(4, seed=2)
    root = tmp_path_factory.mktemp("seq")
    return root, write_tum_folder(root, seq), seq


def test_register_prints_and_writes_the_pose(capsys, tmp_path, sequence):
    root, camera, seq = sequence
    code, _, _ = run(
        capsys,
        "compress",
        str(next((root / "depth").glob("*.png"))),
        "-o",
        str(tmp_path / "a.ihgm"),
        "--precision",
        "float64",
        *camera,
    )
    assert code == 0
    a = IHGaussianMixture.from_bytes((tmp_path / "a.ihgm").read_bytes())
    M = np.eye(4)
    M[:3, :3] = Rotation.from_rotvec([0.02, -0.03, 0.01]).as_matrix()
    M[:3, 3] = [0.04, 0.01, -0.02]
    (tmp_path / "b.ihgm").write_bytes(a.apply_pose(M).to_bytes("float64"))
    code, out, err = run(
        capsys,
        "register",
        str(tmp_path / "a.ihgm"),
        str(tmp_path / "b.ihgm"),
        "-o",
        str(tmp_path / "pose.txt"),
    )
    assert code == 0 and "fitness 1.0000" in out and "converged yes" in out, (out, err)
    pose = np.loadtxt(tmp_path / "pose.txt")
    np.testing.assert_allclose(pose, M, atol=1e-6)
    code, out, _ = run(
        capsys, "register", str(tmp_path / "b.ihgm"), str(tmp_path / "a.ihgm"), "--global"
    )
    assert code == 0 and "converged yes" in out


def test_register_errors(capsys, tmp_path):
    code, _, err = run(capsys, "register", str(tmp_path / "none.ihgm"), str(tmp_path / "x"))
    assert code == 1 and "no such file" in err


def test_track_writes_a_tum_trajectory(capsys, tmp_path, sequence):
    root, camera, seq = sequence
    out_file = tmp_path / "trajectory.txt"
    code, out, err = run(capsys, "track", str(root), "-o", str(out_file), *camera)
    assert code == 0 and "4 frames tracked (map)" in out and "ATE" in out, (out, err)
    rows = np.loadtxt(out_file)
    assert rows.shape == (4, 8)
    truth = np.linalg.inv(seq.poses[0]) @ seq.poses
    assert np.abs(rows[:, 1:4] - truth[:, :3, 3]).max() < 0.02
    np.testing.assert_allclose(rows[:, 0], 100 + seq.timestamps, atol=1e-6)
