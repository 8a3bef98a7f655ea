"""The ihgmm command end to end."""

import subprocess
import sys

import numpy as np
import pytest

from sklearn_ihgmm.cli import main

from .conftest import run_cli as run
from .conftest import shared_data_dir, write_tum_folder

DATA = shared_data_dir()


def table_rows(out):
    return [
        line.split() for line in out.splitlines() if line.split()[:1] and line.split()[0].isdigit()
    ]


def test_demo_on_the_built_in_scene(capsys, tmp_path):
    picture = tmp_path / "demo.png"
    code, out, _ = run(capsys, "demo", "--frames", "2", "--picture", str(picture))
    assert code == 0
    assert "built-in synthetic room" in out
    rows = table_rows(out)
    assert len(rows) == 2
    for _frame, valid, points, comps, r, cover, rate, ms in rows:
        assert int(valid) > int(points) > int(comps) > 0
        assert 0.5 < float(r) <= 1 and 0.5 < float(cover) <= 1
        assert 0 < float(rate) < 100 and float(ms) > 0
    if "picture skipped" not in out:
        assert picture.stat().st_size > 1000


def test_demo_without_picture(capsys, tmp_path):
    code, out, _ = run(capsys, "demo", "--frames", "1", "--picture", "")
    assert code == 0 and "picture" not in out


@pytest.mark.skipif(DATA is None, reason="shared data not found (set IHGMM_DATA)")
def test_demo_on_a_tum_png_and_folder(capsys):
    png = sorted((DATA / "tum_fr1_xyz" / "depth").glob("*.png"))[0]
    code, out, _ = run(
        capsys, "demo", "--input", str(png), "--intrinsics", "tum_fr1", "--picture", ""
    )
    assert code == 0 and len(table_rows(out)) == 1
    with pytest.warns(UserWarning, match="images listed .* are missing"):
        code, out, _ = run(
            capsys,
            "demo",
            "--input",
            str(DATA / "tum_fr1_xyz"),
            "--frames",
            "3",
            "--intrinsics",
            "tum_fr1",
            "--picture",
            "",
        )
    assert code == 0 and len(table_rows(out)) == 3


def write_tum_folder_without_camera(root):
    from PIL import Image

    (root / "depth").mkdir(parents=True)
    Image.fromarray(np.full((4, 4), 5000, np.uint16)).save(root / "depth" / "1.0.png")


def test_demo_errors(capsys, tmp_path):
    code, _, err = run(
        capsys, "demo", "--input", str(tmp_path / "nope.png"), "--intrinsics", "kinect"
    )
    assert code == 1 and "nope.png: no such file or folder" in err
    from PIL import Image

    png = tmp_path / "depth.png"  # a PNG has no camera of its own: checked before the read
    Image.fromarray(np.full((4, 4), 1000, np.uint16)).save(png)
    code, _, err = run(capsys, "demo", "--input", str(png), "--fx", "500")
    assert code == 1 and "intrinsics are missing (fy, cx, cy)" in err
    # a folder may have its own camera: read first, and then the camera is missing
    write_tum_folder_without_camera(tmp_path / "seq")
    code, _, err = run(capsys, "demo", "--input", str(tmp_path / "seq"), "--fx", "500")
    assert code == 1 and "the TUM RGB-D folder has no camera" in err
    assert "intrinsics are missing (fy, cx, cy)" in err
    code, _, err = run(capsys, "demo", "--input", str(tmp_path), "--intrinsics", "nosuch")
    assert code == 1 and "nosuch" in err
    bad = tmp_path / "colour.png"
    from PIL import Image

    Image.new("RGB", (4, 4)).save(bad)
    code, _, err = run(capsys, "demo", "--input", str(bad), "--intrinsics", "kinect")
    assert code == 1 and "colour.png" in err and "16-bit" in err

    empty = tmp_path / "empty.png"
    Image.fromarray(np.zeros((8, 8), dtype=np.uint16)).save(empty)
    code, _, err = run(capsys, "demo", "--input", str(empty), "--intrinsics", "kinect")
    assert code == 1 and "valid" in err
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--frames", "0"])
    assert exc.value.code == 2
    assert "must be at least 1" in capsys.readouterr().err


def test_module_entry_point_and_help():
    out = subprocess.run(
        [sys.executable, "-m", "sklearn_ihgmm", "demo", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "--intrinsics" in out and "built-in" in out


_EXIT_PROBE = """
import atexit, sys
sys.argv = ["ihgmm"] + sys.argv[1:]
atexit.register(lambda: print("exit handler ran", file=sys.stderr))
from sklearn_ihgmm.cli import console_main
sys.exit(console_main())
"""


def test_console_entry_point_exits_at_once_with_status_output_and_exit_handlers(tmp_path):
    """The console script skips the interpreter's teardown, but not the exit handlers,
    the flushed output or the exit status (a pipe, not a terminal: all buffered)."""
    missing = tmp_path / "missing.ihgmm"
    out = subprocess.run(
        [sys.executable, "-c", _EXIT_PROBE, "info", str(missing)], capture_output=True, text=True
    )
    assert out.returncode == 1
    assert "ihgmm: error:" in out.stderr and str(missing) in out.stderr
    assert out.stderr.rstrip().endswith("exit handler ran")
    demo = subprocess.run(
        [sys.executable, "-c", _EXIT_PROBE, "demo", "--frames", "1", "--picture", ""],
        capture_output=True,
        text=True,
    )
    assert demo.returncode == 0, demo.stderr
    assert "frame" in demo.stdout and demo.stdout.endswith("\n")  # the whole table
    usage = subprocess.run(
        [sys.executable, "-c", _EXIT_PROBE, "demo", "--frames", "0"], capture_output=True, text=True
    )
    assert usage.returncode == 2 and "must be at least 1" in usage.stderr
    assert usage.stderr.rstrip().endswith("exit handler ran")


# ------------------------------------------------------- compress, info, render, mesh, fuse
@pytest.fixture(scope="module")
def tum_like_folder(tmp_path_factory):
    """A TUM-style folder of the built-in scene: depth/<stamp>.png and groundtruth.txt."""
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(3, seed=4)
    root = tmp_path_factory.mktemp("tum_like")
    camera = write_tum_folder(root, seq)
    return root, camera, seq


def test_compress_info_render_mesh_round_trip(capsys, tmp_path, tum_like_folder):
    import numpy as np
    import trimesh

    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.io import read_depth_png

    root, camera, seq = tum_like_folder
    png = sorted((root / "depth").glob("*.png"))[0]
    blob = tmp_path / "frame.ihgm"
    code, out, _ = run(capsys, "compress", str(png), "-o", str(blob), *camera)
    assert code == 0 and "components" in out
    model = IHGaussianMixture.from_bytes(blob.read_bytes())
    assert blob.stat().st_size == 24 + 48 + 40 * model.n_components_  # v2, with the camera

    code, out, _ = run(capsys, "info", str(blob))
    assert code == 0 and f"components  {model.n_components_}" in out

    rendered = tmp_path / "rendered.png"
    code, out, _ = run(
        capsys,
        "render",
        str(blob),
        "-o",
        str(rendered),
        *camera,
        "--width",
        str(seq.width),
        "--height",
        str(seq.height),
    )
    assert code == 0
    back = read_depth_png(rendered).astype(float) / seq.depth_scale
    orig = seq.depth[0].astype(float) / seq.depth_scale
    both = (back > 0) & (orig > 0)
    assert both.mean() > 0.8
    assert np.median(np.abs(back[both] - orig[both])) < 0.1  # metres

    ply = tmp_path / "model.ply"
    code, out, _ = run(capsys, "mesh", str(blob), "-o", str(ply))
    assert code == 0 and len(trimesh.load(ply).vertices) > 0


def test_compress_folder_and_fuse(capsys, tmp_path, tum_like_folder):
    from sklearn_ihgmm import IHGaussianMixture

    root, camera, _ = tum_like_folder
    out_dir = tmp_path / "frames"
    code, out, _ = run(capsys, "compress", str(root), "-o", str(out_dir), *camera)
    assert code == 0 and "3 frames" in out
    blobs = sorted(out_dir.glob("*.ihgm"))
    assert len(blobs) == 3 and not list(out_dir.glob(".*tmp"))
    per_frame = sum(IHGaussianMixture.from_bytes(b.read_bytes()).n_components_ for b in blobs)

    fused = tmp_path / "map.ihgm"
    code, out, _ = run(capsys, "fuse", str(root), "-o", str(fused), *camera)
    assert code == 0 and "3 frames fused" in out
    world = IHGaussianMixture.from_bytes(fused.read_bytes())
    assert world.n_components_ < per_frame  # overlapping frames share components


def test_compress_with_a_pixel_stride(capsys, tmp_path, tum_like_folder):
    from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
    from sklearn_ihgmm.io import read_depth_png

    root, camera, seq = tum_like_folder
    png = sorted((root / "depth").glob("*.png"))[0]
    blob = tmp_path / "frame.ihgm"
    code, out, _ = run(
        capsys, "compress", str(png), "-o", str(blob), *camera, "--pixel-stride", "2"
    )
    assert code == 0
    points = DepthMapTransformer(
        seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale, pixel_stride=2
    ).fit_transform(read_depth_png(png))
    expected = IHGaussianMixture().fit(points).n_components_
    assert IHGaussianMixture.from_bytes(blob.read_bytes()).n_components_ == expected
    with pytest.raises(SystemExit) as stop:
        run(capsys, "compress", str(png), "-o", str(blob), *camera, "--pixel-stride", "0")
    assert stop.value.code == 2 and "must be at least 1" in capsys.readouterr().err


def test_exchange_command_errors(capsys, tmp_path, tum_like_folder):
    root, camera, _ = tum_like_folder
    code, _, err = run(capsys, "info", str(tmp_path / "missing.ihgm"))
    assert code == 1 and "missing.ihgm: no such file" in err
    junk = tmp_path / "junk.ihgm"
    junk.write_bytes(b"IHGM" + bytes(40))
    code, _, err = run(
        capsys, "render", str(junk), "-o", str(tmp_path / "x.png"), "--intrinsics", "kinect"
    )
    assert code == 1 and "not a valid mixture file" in err
    code, _, err = run(capsys, "mesh", str(junk), "-o", str(tmp_path / "x.txt"))
    assert code == 1 and "not a valid mixture file" in err
    png = sorted((root / "depth").glob("*.png"))[0]
    code, _, err = run(capsys, "compress", str(png), "-o", str(tmp_path / "no" / "x.ihgm"), *camera)
    assert code == 1 and "no such folder" in err
    no_poses = tmp_path / "no_poses"
    (no_poses / "depth").mkdir(parents=True)
    (no_poses / "depth" / png.name).write_bytes(png.read_bytes())
    code, _, err = run(capsys, "fuse", str(no_poses), "-o", str(tmp_path / "m.ihgm"), *camera)
    assert code == 1 and "needs a pose for every frame" in err
    for command in ("compress", "info", "render", "mesh", "fuse"):
        with pytest.raises(SystemExit) as exc:
            main([command, "--help"])
        assert exc.value.code == 0
        assert "usage: ihgmm " + command in capsys.readouterr().out
