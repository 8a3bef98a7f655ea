"""The camera stored in mixture files: compress writes it, info shows it, render uses it."""

import numpy as np
import pytest
from PIL import Image

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._wire import read_header
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.render import render_depth

from .conftest import run_cli as run


@pytest.fixture(scope="module")
def frame_png(tmp_path_factory):
    seq = make_depth_sequence(1, seed=2)
    path = tmp_path_factory.mktemp("cam") / "frame.png"
    Image.fromarray(seq.depth[0][::2, ::2].copy()).save(path)  # a 320x240 image
    camera = [
        "--fx",
        str(seq.fx / 2),
        "--fy",
        str(seq.fy / 2),
        "--cx",
        str(seq.cx / 2),
        "--cy",
        str(seq.cy / 2),
        "--depth-scale",
        str(seq.depth_scale),
    ]
    return path, camera, seq


@pytest.mark.parametrize("precision", ["float32", "quantized"])
def test_compress_stores_camera_info_shows_it_render_defaults_to_it(
    capsys, tmp_path, frame_png, precision
):
    png, camera, seq = frame_png
    blob = tmp_path / "f.ihgm"
    assert (
        run(capsys, "compress", str(png), "-o", str(blob), "--precision", precision, *camera)[0]
        == 0
    )
    header = read_header(blob.read_bytes())
    assert header.version == 2 and header.precision == precision
    assert (header.camera.width, header.camera.height, header.camera.frame) == (320, 240, "camera")
    assert header.camera.intrinsics.fx == pytest.approx(seq.fx / 2)
    assert header.camera.intrinsics.depth_scale == seq.depth_scale

    code, out, _ = run(capsys, "info", str(blob))
    assert code == 0
    assert f"format      version 2, {precision}" in out
    assert f"camera      fx {seq.fx / 2:g}  fy {seq.fy / 2:g}" in out
    assert f"depth scale {seq.depth_scale:g} units/m" in out
    assert "image       320x240 pixels" in out and "frame       camera" in out

    out_png = tmp_path / "r.png"
    code, out, _ = run(capsys, "render", str(blob), "-o", str(out_png))  # no camera options
    assert code == 0 and "rendered 320x240 depth" in out
    rendered = np.asarray(Image.open(out_png))
    model = IHGaussianMixture.from_bytes(blob.read_bytes())
    expected = render_depth(model, seq.fx / 2, seq.fy / 2, seq.cx / 2, seq.cy / 2, 320, 240)
    np.testing.assert_array_equal(
        rendered, np.clip(np.rint(expected * seq.depth_scale), 0, 65535).astype(np.uint16)
    )
    # an option overrides one field of the stored camera
    code, out, _ = run(
        capsys,
        "render",
        str(blob),
        "-o",
        str(out_png),
        "--depth-scale",
        "1000",
        "--width",
        "64",
        "--height",
        "48",
    )
    assert code == 0 and "rendered 64x48 depth" in out and "1000 units per metre" in out


def test_no_camera_writes_version_1_and_render_then_asks(capsys, tmp_path, frame_png):
    png, camera, _ = frame_png
    blob = tmp_path / "v1.ihgm"
    assert run(capsys, "compress", str(png), "-o", str(blob), "--no-camera", *camera)[0] == 0
    assert blob.read_bytes()[4] == 1
    code, out, _ = run(capsys, "info", str(blob))
    assert "format      version 1, float32" in out and "camera      not stored" in out
    code, _, err = run(capsys, "render", str(blob), "-o", str(tmp_path / "r.png"))
    assert code == 1 and "stores no camera, so the camera intrinsics are missing" in err


def test_fuse_writes_a_quantized_world_map(capsys, tmp_path):
    from sklearn_ihgmm.datasets import make_depth_sequence

    from .conftest import write_tum_folder

    root = tmp_path / "seq"
    root.mkdir()
    camera = write_tum_folder(root, make_depth_sequence(2, seed=3))
    out = tmp_path / "map.ihgm"
    code, text, _ = run(
        capsys, "fuse", str(root), "-o", str(out), "--precision", "quantized", *camera
    )
    assert code == 0, text
    header = read_header(out.read_bytes())
    assert header.version == 2 and header.precision == "quantized"
    assert out.stat().st_size == 24 + 52 + 16 * header.n_components
