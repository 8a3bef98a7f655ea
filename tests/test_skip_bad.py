"""Big or broken inputs in a long run: --skip-bad, and the image-size limit from the header."""

import warnings

import numpy as np
import pytest
from PIL import Image

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm.cli import EXIT_SKIPPED
from sklearn_ihgmm.io import MAX_PIXELS, read_depth_png, read_tum_folder

from .conftest import run_cli as run
from .conftest import write_tum_folder


@pytest.fixture
def folder(tmp_path):
    """Four listed frames: good, not an image, good, no valid pixel."""
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(2, width=160, height=120, seed=2)
    root = tmp_path / "seq"
    root.mkdir()
    camera = write_tum_folder(root, seq)
    good = sorted((root / "depth").glob("*.png"))
    (root / "depth" / "junk.png").write_text("not an image")
    Image.fromarray(np.zeros((120, 160), np.uint16)).save(root / "depth" / "empty.png")
    names = [f"depth/{good[0].name}", "depth/junk.png", f"depth/{good[1].name}", "depth/empty.png"]
    (root / "depth.txt").write_text("".join(f"{i}.0 {n}\n" for i, n in enumerate(names)))
    return root, camera


def test_strict_by_default(capsys, tmp_path, folder):
    root, camera = folder
    code, _, err = run(capsys, "compress", str(root), "-o", str(tmp_path / "out"), *camera)
    assert code == 1 and "junk.png" in err and "not an image file" in err
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_skip_bad_compresses_the_rest_and_names_each_skipped_frame(capsys, tmp_path, folder):
    root, camera = folder
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "compress", str(root), "-o", str(out), *camera, "--skip-bad")
    assert code == EXIT_SKIPPED == 3
    skipped = [line for line in err.splitlines() if line.startswith("ihgmm: skipped ")]
    assert len(skipped) == 2
    assert "junk.png: " in skipped[0] and "not an image file" in skipped[0]
    assert "empty.png: " in skipped[1] and "no valid pixel" in skipped[1]
    assert "2 frame(s) skipped (1 unreadable, 1 not compressible)" in err
    assert stdout.startswith("2 frames -> ")
    blobs = sorted(out.glob("*.ihgm"))
    assert len(blobs) == 2
    for blob in blobs:
        assert IHGaussianMixture.from_bytes(blob.read_bytes()).n_components_ > 0
    # the same with the good frames alone: exit 0
    for bad in ("junk.png", "empty.png"):
        (root / "depth" / bad).unlink()
    code, _, err = run(
        capsys, "compress", str(root), "-o", str(tmp_path / "o2"), *camera, "--skip-bad"
    )
    assert code == 0 and "skipped" not in err


def test_reader_on_error_keyword(folder):
    root, _ = folder
    with pytest.raises(ValueError, match="junk.png"):
        read_tum_folder(root)
    seen = []
    frames = read_tum_folder(root, on_error=lambda path, exc: seen.append((path, type(exc))))
    assert len(frames) == 3 and frames[2].path.endswith("empty.png")  # readable, if empty
    assert seen == [(str(root / "depth" / "junk.png"), ValueError)]


def huge_png(path, w, h):
    """A small file that declares a w x h 16-bit image (all zeros compress to nothing)."""
    Image.fromarray(np.zeros((h, w), np.uint16)).save(path)
    return path


def test_image_size_checked_from_the_header(tmp_path, capsys):
    big = huge_png(tmp_path / "big.png", 12000, 12000)  # 144 megapixels, a few hundred KB
    assert big.stat().st_size < 1_000_000
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no DecompressionBombWarning, nor any other
        with pytest.raises(
            ValueError,
            match=r"is a 12000x12000 image \(144,000,000 pixels\), "
            r"above the limit of 33,177,600 pixels",
        ):
            read_depth_png(big)
    assert MAX_PIXELS == 7680 * 4320
    small = huge_png(tmp_path / "small.png", 64, 48)
    with pytest.raises(ValueError, match="pass max_pixels="):
        read_depth_png(small, max_pixels=1000)
    assert read_depth_png(small, max_pixels=64 * 48).shape == (48, 64)
    assert read_depth_png(small, max_pixels=None).shape == (48, 64)
    with pytest.raises(ValueError, match="max_pixels must be a positive integer"):
        read_depth_png(small, max_pixels=0)
    # the command line: a clear error, and --max-pixels to raise the limit
    code, _, err = run(
        capsys, "compress", str(big), "-o", str(tmp_path / "b.ihgm"), "--intrinsics", "kinect"
    )
    assert code == 1 and "--max-pixels" in err and "DecompressionBomb" not in err
    code, _, err = run(
        capsys,
        "compress",
        str(small),
        "-o",
        str(tmp_path / "s.ihgm"),
        "--intrinsics",
        "kinect",
        "--max-pixels",
        "100",
    )
    assert code == 1 and "above the limit of 100 pixels" in err
