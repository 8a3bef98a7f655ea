"""The ihgmm command's first-contact details: progress bar, depth options, --jobs,
warnings as one line, help headings, the render preview."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.cli import build_parser, main
from sklearn_ihgmm.io import read_depth_png

from .conftest import run_cli as run
from .conftest import write_tum_folder

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(3, width=320, height=240, seed=5)
    root = tmp_path_factory.mktemp("tum_like")
    camera = write_tum_folder(root, seq)
    return root, camera, seq


def test_progress_bar_ends_at_n_of_n_and_the_summary_has_its_own_line(
    capsys, monkeypatch, tmp_path, folder
):
    root, camera, _ = folder
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    code, out, err = run(capsys, "compress", str(root), "-o", str(tmp_path / "out"), *camera)
    assert code == 0
    assert err.endswith(f"\rcompress [{'#' * 30}] 3/3\n")  # the bar's last state, then newline
    assert out.startswith("3 frames -> ")  # stdout: the summary alone on its line


def test_depth_options_reach_the_transformer(capsys, tmp_path, folder):
    root, camera, seq = folder
    png = sorted((root / "depth").glob("*.png"))[0]
    depth = read_depth_png(png)
    for options in (
        {"voxel_size": 0.2},
        {"min_depth": 1.5},
        {"max_depth": 2.0},
        {"voxel_size": 0.05, "min_depth": 1.0, "max_depth": 3.0},
    ):
        argv = [f"--{k.replace('_', '-')}={v}" for k, v in options.items()]
        blob = tmp_path / "f.ihgm"
        code, out, _ = run(capsys, "compress", str(png), "-o", str(blob), *camera, *argv)
        assert code == 0
        points = DepthMapTransformer(
            seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale, **options
        ).fit_transform(depth)
        assert f": {len(points)} points" in out
        expected = IHGaussianMixture().fit(points)
        got = IHGaussianMixture.from_bytes(blob.read_bytes())
        assert got.n_components_ == expected.n_components_
    code, _, err = run(
        capsys,
        "compress",
        str(png),
        "-o",
        str(blob),
        *camera,
        "--min-depth",
        "2",
        "--max-depth",
        "1",
    )
    assert code == 1 and "--max-depth 1 must be greater than --min-depth 2" in err
    for bad in (["--voxel-size", "0"], ["--min-depth", "-1"], ["--max-depth", "nan"]):
        with pytest.raises(SystemExit) as stop:
            main(["compress", str(png), "-o", str(blob), *camera, *bad])
        assert stop.value.code == 2 and bad[0] in capsys.readouterr().err
    # fuse and demo take them too: a 0.5 m voxel leaves fewer points than 0.1 m
    code, out, _ = run(
        capsys, "demo", "--input", str(png), *camera, "--picture", "", "--voxel-size", "0.5"
    )
    rows = [line.split() for line in out.splitlines() if line.split()[:1] == ["0"]]
    points = DepthMapTransformer(
        seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale, voxel_size=0.5
    ).fit_transform(depth)
    assert code == 0 and int(rows[0][2]) == len(points)
    code, out, _ = run(
        capsys, "fuse", str(root), "-o", str(tmp_path / "m.ihgm"), *camera, "--max-depth", "2.5"
    )
    assert code == 0 and "3 frames fused" in out


def test_jobs_zero_is_a_usage_error(capsys, tmp_path, folder):
    root, camera, _ = folder
    with pytest.raises(SystemExit) as stop:
        main(["compress", str(root), "-o", str(tmp_path / "o"), *camera, "--jobs", "0"])
    err = capsys.readouterr().err
    assert stop.value.code == 2
    assert "argument --jobs: must be a number of frames at once" in err and "got 0" in err
    assert "ValueError" not in err
    code, out, _ = run(
        capsys, "compress", str(root), "-o", str(tmp_path / "o"), *camera, "--jobs", "-1"
    )
    assert code == 0 and "3 frames" in out


def test_camera_heading_says_input_only_where_there_is_input():
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    for name, sub in commands.items():
        help_text = sub.format_help()
        has_input = "--input" in help_text
        assert ("camera (needed with --input)" in help_text) == has_input, name
        if name in ("compress", "render", "fuse"):
            assert "\ncamera:" in help_text


def test_warnings_are_one_line(tmp_path, folder):
    root, camera, _ = folder
    listing = tmp_path / "partial"
    (listing / "depth").mkdir(parents=True)
    pngs = sorted((root / "depth").glob("*.png"))
    lines = []
    for i, png in enumerate(pngs):
        lines.append(f"{i}.0 depth/{png.name}")
        if i:  # the first listed image is missing
            (listing / "depth" / png.name).write_bytes(png.read_bytes())
    (listing / "depth.txt").write_text("\n".join(lines) + "\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("PYTHONWARNINGS", None)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sklearn_ihgmm",
            "compress",
            str(listing),
            "-o",
            str(tmp_path / "out"),
            *camera,
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    warning_lines = [line for line in proc.stderr.splitlines() if "warning" in line.lower()]
    assert warning_lines == [
        f"ihgmm: warning: 1 of the 3 images listed in {str(listing / 'depth.txt')!r} are "
        "missing; reading the 2 present."
    ]
    assert "cli.py" not in proc.stderr and "warnings.warn" not in proc.stderr


def test_render_writes_a_colour_preview(capsys, tmp_path, folder):
    root, camera, seq = folder
    png = sorted((root / "depth").glob("*.png"))[0]
    blob = tmp_path / "f.ihgm"
    assert run(capsys, "compress", str(png), "-o", str(blob), *camera)[0] == 0
    size = ["--width", str(seq.width), "--height", str(seq.height)]
    out_png = tmp_path / "back.png"
    code, out, _ = run(capsys, "render", str(blob), "-o", str(out_png), *camera, *size)
    preview = tmp_path / "back_preview.png"
    assert code == 0 and f"-> {preview}" in out
    depth = read_depth_png(out_png)
    with Image.open(preview) as img:
        assert img.mode == "RGB" and img.size == (seq.width, seq.height)
        rgb = np.asarray(img)
    assert np.array_equal(rgb.any(axis=2), depth > 0)  # black exactly where empty
    filled = depth > 0
    assert len(np.unique(rgb[filled].reshape(-1, 3), axis=0)) > 20  # a colour ramp, not flat
    # near is red, far is blue: the nearest pixels redder than the farthest
    z = depth[filled].astype(float)
    near, far = rgb[filled][z <= np.percentile(z, 5)], rgb[filled][z >= np.percentile(z, 95)]
    assert near[:, 0].mean() > far[:, 0].mean() and near[:, 2].mean() < far[:, 2].mean()
    # --preview NAME, and '' for none
    chosen = tmp_path / "look.png"
    code, out, _ = run(
        capsys,
        "render",
        str(blob),
        "-o",
        str(tmp_path / "b2.png"),
        *camera,
        *size,
        "--preview",
        str(chosen),
    )
    assert code == 0 and chosen.is_file() and not (tmp_path / "b2_preview.png").exists()
    code, out, _ = run(
        capsys, "render", str(blob), "-o", str(tmp_path / "b3.png"), *camera, *size, "--preview", ""
    )
    assert code == 0 and "preview" not in out and not (tmp_path / "b3_preview.png").exists()
    code, _, err = run(
        capsys,
        "render",
        str(blob),
        "-o",
        str(tmp_path / "b4.png"),
        *camera,
        *size,
        "--preview",
        str(tmp_path / "b4.png"),
    )
    assert code == 1 and "would overwrite the depth image" in err
    assert not (tmp_path / "b4.png").exists()


def test_compile_notice_once_and_warmup(capsys):
    import numba
    from numba.core import event

    from sklearn_ihgmm.cli import _announce_compilation

    listener = _announce_compilation()
    try:
        namespace = {"__name__": "sklearn_ihgmm._probe"}  # a kernel "of the package"
        exec("def probe(x):\n    return x + 1\n\ndef probe2(x):\n    return x * 2\n", namespace)
        assert numba.njit(namespace["probe"])(1) == 2  # compiles now
        assert numba.njit(namespace["probe2"])(2) == 4
    finally:
        event.unregister("numba:compile", listener)
    err = capsys.readouterr().err
    assert err.count("ihgmm: compiling kernels, first run only, about ") == 1
    assert "`ihgmm warmup` does it ahead of time" in err
    # warmup: compiled already here (cached), so quick; it says where the cache is
    assert main(["warmup"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("kernels ready in ") and "cached in " in out
