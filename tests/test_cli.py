"""The ihgmm command end to end."""

import subprocess
import sys

import pytest

from sklearn_ihgmm.cli import main

from .conftest import shared_data_dir

DATA = shared_data_dir()


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def table_rows(out):
    return [line.split() for line in out.splitlines() if line.split()[:1] and
            line.split()[0].isdigit()]


def test_demo_on_the_built_in_scene(capsys, tmp_path):
    picture = tmp_path / "demo.png"
    code, out, _ = run(capsys, "demo", "--frames", "2", "--picture", str(picture))
    assert code == 0
    assert "built-in synthetic room" in out
    rows = table_rows(out)
    assert len(rows) == 2
    for frame, valid, points, comps, r, cover, rate, ms in rows:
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
    code, out, _ = run(capsys, "demo", "--input", str(png), "--intrinsics", "tum_fr1",
                       "--picture", "")
    assert code == 0 and len(table_rows(out)) == 1
    with pytest.warns(UserWarning, match="images listed .* are missing"):
        code, out, _ = run(capsys, "demo", "--input", str(DATA / "tum_fr1_xyz"), "--frames",
                           "3", "--intrinsics", "tum_fr1", "--picture", "")
    assert code == 0 and len(table_rows(out)) == 3


def test_demo_errors(capsys, tmp_path):
    code, _, err = run(capsys, "demo", "--input", str(tmp_path / "nope.png"),
                       "--intrinsics", "kinect")
    assert code == 1 and "nope.png: no such file or folder" in err
    code, _, err = run(capsys, "demo", "--input", str(tmp_path), "--fx", "500")
    assert code == 1 and "intrinsics are missing (fy, cx, cy)" in err
    code, _, err = run(capsys, "demo", "--input", str(tmp_path), "--intrinsics", "nosuch")
    assert code == 1 and "nosuch" in err
    bad = tmp_path / "colour.png"
    from PIL import Image
    Image.new("RGB", (4, 4)).save(bad)
    code, _, err = run(capsys, "demo", "--input", str(bad), "--intrinsics", "kinect")
    assert code == 1 and "colour.png" in err and "16-bit" in err
    import numpy as np
    empty = tmp_path / "empty.png"
    Image.fromarray(np.zeros((8, 8), dtype=np.uint16)).save(empty)
    code, _, err = run(capsys, "demo", "--input", str(empty), "--intrinsics", "kinect")
    assert code == 1 and "valid" in err
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--frames", "0"])
    assert exc.value.code == 2
    assert "must be at least 1" in capsys.readouterr().err


def test_module_entry_point_and_help():
    out = subprocess.run([sys.executable, "-m", "sklearn_ihgmm", "demo", "--help"],
                         capture_output=True, text=True, check=True).stdout
    assert "--intrinsics" in out and "built-in" in out
