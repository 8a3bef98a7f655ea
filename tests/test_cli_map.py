"""``ihgmm map``: a TUM-style folder (with poses, or tracked) to one global map and its picture."""

import shutil

import numpy as np
import pytest

from sklearn_ihgmm.cli import main

from .conftest import write_tum_folder


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(3, width=320, height=240, seed=4)
    root = tmp_path_factory.mktemp("tum_like")
    return root, write_tum_folder(root, seq), seq


def test_map_writes_the_map_a_summary_and_a_picture(capsys, tmp_path, folder):
    from PIL import Image

    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.depth import DepthMapTransformer
    from sklearn_ihgmm.fusion import GaussianMixtureMap

    root, camera, seq = folder
    out = tmp_path / "map.ihgm"
    assert main(["map", str(root), "-o", str(out), *camera]) == 0
    text = capsys.readouterr().out
    model = IHGaussianMixture.from_bytes(out.read_bytes())
    assert f"3 frames -> {model.n_components_} components, {out.stat().st_size} bytes" in text
    assert "R on the sequence's" in text and "one refit on all of them" in text
    with Image.open(tmp_path / "map.png") as picture:
        assert picture.size[0] > 300
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.ihgm", "map.png"]
    # the same map as the Python API: camera-frame fits, posed, added
    cam = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    gmap = GaussianMixtureMap()
    for depth, pose in zip(seq.depth, seq.poses):
        points = DepthMapTransformer.from_intrinsics(cam).fit_transform(depth)
        gmap.add(IHGaussianMixture().fit(points).apply_pose(pose))
    np.testing.assert_allclose(model.means_, gmap.means_, atol=1e-5)


def test_map_without_poses_tracks_the_camera(capsys, tmp_path, folder):
    from sklearn_ihgmm import IHGaussianMixture

    root, camera, seq = folder
    bare = tmp_path / "bare"
    shutil.copytree(root / "depth", bare / "depth")
    code = main(["map", str(bare), "-o", str(tmp_path / "m.ihgm"), "--picture", "", *camera])
    out = capsys.readouterr().out
    assert code == 0 and "3 camera poses found by registration" in out
    # the map is in the first camera's frame: moved by the first true pose it lies where
    # the map built with the true poses does
    tracked = IHGaussianMixture.from_bytes((tmp_path / "m.ihgm").read_bytes())
    assert main(["map", str(root), "-o", str(tmp_path / "gt.ihgm"), "--picture", "", *camera]) == 0
    truth = IHGaussianMixture.from_bytes((tmp_path / "gt.ihgm").read_bytes())
    moved = tracked.apply_pose(seq.poses[0])
    assert np.linalg.norm(moved.weights_ @ moved.means_ - truth.weights_ @ truth.means_) < 0.02
