"""The ihgmm command on random and hostile command lines: exit codes, messages, outputs.

Exit codes (see ``sklearn_ihgmm.cli``): 0 success, 1 a file or its data
could not be used, 2 usage. Every failure prints ``ihgmm: error: ...`` (or
argparse's usage error) on stderr, never a traceback, and an output file is
never left half-written: it is either absent, unchanged, or complete.

For a soak: ``IHGMM_SOAK_EXAMPLES=20000 python -m pytest tests/test_cli_errors.py``.
"""

import contextlib
import io
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture, cli  # noqa: E402
from sklearn_ihgmm.cli import main  # noqa: E402

EXAMPLES = int(os.environ.get("IHGMM_SOAK_EXAMPLES", "25"))
# every health check on (a run with none suppressed passes; the timing ones too)
SETTINGS = settings(max_examples=EXAMPLES, deadline=None)
OLD = b"previous content"


def wall_depth(width=64, height=48, z=2000):
    depth = np.full((height, width), z, dtype=np.uint16)
    depth[:, : width // 3] = z + 500  # a step, so that there is more than one plane
    depth[:2, :2] = 0
    return depth


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from PIL import Image

    root = tmp_path_factory.mktemp("cli_inputs")
    rng = np.random.default_rng(0)
    X = np.vstack([rng.normal(c, 0.05, (200, 3)) for c in ((0, 0, 2), (0.5, 0, 2.5))])
    blob = IHGaussianMixture().fit(X).to_bytes()
    paths = {}
    for name, data in {
        "model.ihgm": blob,
        "truncated.ihgm": blob[: len(blob) // 2],
        "header_only.ihgm": blob[:16],
        "garbage.ihgm": bytes(range(256)) * 3,
        "empty.ihgm": b"",
        "flipped.ihgm": blob[:20] + bytes([blob[20] ^ 1]) + blob[21:],
    }.items():
        (root / name).write_bytes(data)
        paths[name] = root / name
    Image.fromarray(wall_depth()).save(root / "depth.png")
    Image.fromarray(np.zeros((8, 8), dtype=np.uint16)).save(root / "zeros.png")
    Image.new("RGB", (4, 4)).save(root / "colour.png")
    (root / "text.png").write_text("not a png")
    paths.update({n: root / n for n in ("depth.png", "zeros.png", "colour.png", "text.png")})
    folder = root / "tum"
    (folder / "depth").mkdir(parents=True)
    lines = []
    for i in range(2):
        stamp = f"{100 + i:.6f}"
        Image.fromarray(wall_depth(z=2000 + 20 * i)).save(folder / "depth" / f"{stamp}.png")
        lines.append(f"{stamp} {0.01 * i:.3f} 0 0 0 0 0 1")
    (folder / "groundtruth.txt").write_text(
        "# timestamp tx ty tz qx qy qz qw\n" + "\n".join(lines) + "\n"
    )
    no_poses = root / "no_poses"
    shutil.copytree(folder / "depth", no_poses / "depth")
    paths.update(
        {
            "tum": folder,
            "no_poses": no_poses,
            "emptydir": root / "emptydir",
            "missing": root / "missing.ihgm",
        }
    )
    (root / "emptydir").mkdir()
    return paths


def run_main(argv):
    """(exit code, stdout, stderr) of main(argv) in-process; nothing else may escape."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def check_outcome(code, err, argv):
    assert "Traceback" not in err, (argv, err)
    if code == 2:
        assert "usage: ihgmm" in err and "error:" in err, (argv, err)
    elif code == 1:
        lines = err.strip().splitlines()
        assert lines and lines[-1].startswith("ihgmm: error: ") and len(lines[-1]) > 20, (argv, err)
    else:
        assert code == 0, (argv, code, err)


def check_outputs(out_dir, target, code, existed):
    leftovers = [p.name for p in Path(out_dir).rglob(".*.tmp")]
    assert not leftovers, leftovers
    if target is None:
        return
    target = Path(target)
    if code != 0 and existed and target.is_file():
        assert target.read_bytes() == OLD  # a failure never touches an existing output


NUMBERS = [
    "1",
    "3",
    "0",
    "-1",
    "nan",
    "inf",
    "-inf",
    "1e999",
    "abc",
    "",
    "1e308",
    "2.5",
    "99999999999999999999",
    "16",
    "0.5",
]
CAMERAS = [
    ["--intrinsics", "kinect"],
    ["--intrinsics", "tum_fr1"],
    ["--intrinsics", "nosuch"],
    [],
    ["--fx", "500"],
    ["--fx", "50", "--fy", "50", "--cx", "32", "--cy", "24"],
    ["--intrinsics", "kinect", "--depth-scale", "0"],
    ["--intrinsics", "kinect", "--fx", "nan"],
]
MODELS = [
    "model.ihgm",
    "truncated.ihgm",
    "header_only.ihgm",
    "garbage.ihgm",
    "empty.ihgm",
    "flipped.ihgm",
    "missing",
    "emptydir",
    "depth.png",
    "",
]
INPUTS = [
    "depth.png",
    "zeros.png",
    "colour.png",
    "text.png",
    "tum",
    "no_poses",
    "emptydir",
    "missing",
    "",
]
OUTPUTS = ["new", "existing", "no_such_dir", "the_dir", "empty", "wrong_suffix"]
SUFFIX = {"render": ".png", "mesh": ".ply", "compress": ".ihgm", "fuse": ".ihgm"}


@st.composite
def command_lines(draw, files):
    command = draw(st.sampled_from(["info", "render", "mesh", "compress", "fuse", "demo", "bogus"]))
    argv = [command]
    number = st.sampled_from(NUMBERS)
    if command in ("info", "render", "mesh"):
        name = draw(st.sampled_from(MODELS))
        argv.append(files[name] if name else "")
    elif command in ("compress", "fuse"):
        name = draw(st.sampled_from(INPUTS))
        argv.append(files[name] if name else "")
    elif command == "demo":
        name = draw(st.sampled_from(["depth.png", "zeros.png", "tum", "missing"]))
        argv += ["--input", files[name], "--frames", draw(st.sampled_from(["1", "0", "x"]))]
    output = draw(st.sampled_from(OUTPUTS)) if command in SUFFIX or command == "demo" else None
    if command == "render":
        for option in ("--width", "--height", "--n-sigma"):
            if draw(st.booleans()):
                argv += [option, draw(number)]
        if "--width" not in argv:
            argv += ["--width", "32"]  # keep the renders small
        argv += draw(st.sampled_from(CAMERAS))
    elif command == "mesh":
        if draw(st.booleans()):
            argv += ["--n-sigma", draw(number)]
    elif command in ("compress", "fuse"):
        argv += draw(st.sampled_from(CAMERAS))
        argv += ["--precision", draw(st.sampled_from(["float32", "float16", "float64", "float8"]))]
        if command == "compress" and draw(st.booleans()):
            argv += ["--jobs", draw(st.sampled_from(["1", "0", "-1", "x"]))]
        if command == "fuse" and draw(st.booleans()):
            argv += ["--threshold", draw(number)]
    elif command == "demo":
        argv += draw(st.sampled_from(CAMERAS[:2] + CAMERAS[4:]))
        if draw(st.booleans()):
            argv += ["--seed", draw(number)]
    if draw(st.booleans()) and command != "bogus":
        argv.append(draw(st.sampled_from(["--no-such-option", "extra", "-o"])))
    return argv, output


@SETTINGS
@given(st.data())
def test_random_command_lines_exit_cleanly(files, data):
    argv, output = data.draw(command_lines(files))
    out_dir = Path(tempfile.mkdtemp(prefix="ihgmm_cli_"))
    cwd, here = Path.cwd(), Path(tempfile.mkdtemp(prefix="ihgmm_cwd_"))
    os.chdir(here)  # every path given is absolute: nothing may land in the current folder
    target, existed = None, False
    try:
        if output is not None:
            suffix = SUFFIX.get(argv[0], ".png")
            target = {
                "new": out_dir / f"out{suffix}",
                "existing": out_dir / f"old{suffix}",
                "no_such_dir": out_dir / "nope" / f"out{suffix}",
                "the_dir": out_dir,
                "empty": "",
                "wrong_suffix": out_dir / "out.txt",
            }[output]
            if output == "existing":
                target.write_bytes(OLD)
                existed = True
            argv += ["--picture" if argv[0] == "demo" else "-o", target]
        code, _, err = run_main(argv)
        check_outcome(code, err, argv)
        check_outputs(
            out_dir, target if output not in ("the_dir", "empty") else None, code, existed
        )
        if code == 0 and target is not None and output in ("new", "existing", "wrong_suffix"):
            written = Path(target)
            if written.is_file():
                assert written.stat().st_size > 0 and written.read_bytes() != OLD
                if argv[0] in ("fuse",) or (argv[0] == "compress" and Path(argv[1]).is_file()):
                    IHGaussianMixture.from_bytes(written.read_bytes())
        assert not list(here.iterdir()), list(here.iterdir())
    finally:
        os.chdir(cwd)
        shutil.rmtree(out_dir, ignore_errors=True)
        shutil.rmtree(here, ignore_errors=True)


# ---------------------------------------------------------- targeted cases
@pytest.mark.parametrize(
    "argv, message",
    [
        (
            [
                "render",
                "{model}",
                "-o",
                "{out}/r.png",
                "--intrinsics",
                "kinect",
                "--n-sigma",
                "nan",
            ],
            "argument --n-sigma: must be a finite number above 0",
        ),  # was a ValueError traceback
        (
            ["render", "{model}", "-o", "{out}/r.png", "--intrinsics", "kinect", "--n-sigma", "-1"],
            "argument --n-sigma: must be a finite number above 0",
        ),
        (
            ["mesh", "{model}", "-o", "{out}/m.ply", "--n-sigma", "0"],
            "argument --n-sigma: must be a finite number above 0",
        ),
        (["demo", "--seed", "-1", "--picture", ""], "argument --seed: must be 0 or more"),
        (
            ["fuse", "{tum}", "-o", "{out}/f.ihgm", "--intrinsics", "kinect", "--threshold", "2"],
            r"argument --threshold: must be a Hellinger distance in \[0, 1\)",
        ),
    ],
)
def test_bad_numbers_are_usage_errors(files, tmp_path, argv, message):
    argv = [a.format(model=files["model.ihgm"], tum=files["tum"], out=tmp_path) for a in argv]
    code, _, err = run_main(argv)
    assert code == 2 and "Traceback" not in err
    import re

    assert re.search(message, err), err


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["mesh", "{model}", "-o", "{out}/m.ply", "--n-sigma", "1e308"],
            "exceeds the float32 range of PLY files",
        ),  # was a PLY of inf vertices and exit 0
        (
            ["render", "{model}", "-o", "", "--intrinsics", "kinect"],
            "the output must be a file name",
        ),  # was ValueError: PosixPath('.') has an empty name
        (
            ["render", "{model}", "-o", "{out}", "--intrinsics", "kinect"],
            "the output must be a file name",
        ),
        (
            [
                "render",
                "{model}",
                "-o",
                "{out}/r.png",
                "--intrinsics",
                "kinect",
                "--width",
                "99999999",
                "--height",
                "99999999",
            ],
            "too large to render",
        ),
        (
            ["demo", "--input", "{png}", "--intrinsics", "kinect", "--picture", "{out}/no/x.png"],
            "no such folder for the output",
        ),  # was FileNotFoundError traceback from savefig
        (
            ["demo", "--input", "{png}", "--intrinsics", "kinect", "--picture", "{out}/x.unknown"],
            "cannot write the picture",
        ),  # was a matplotlib ValueError traceback
        (
            ["compress", "{tum}", "-o", "{model}", "--intrinsics", "kinect"],
            "cannot create the output folder",
        ),  # was FileExistsError traceback
        (
            ["compress", "{tum}", "-o", "", "--intrinsics", "kinect"],
            "the output must be a folder name",
        ),  # wrote the frames into the current folder
    ],
)
def test_runtime_failures_exit_1_with_a_message(files, tmp_path, monkeypatch, argv, message):
    pytest.importorskip("matplotlib")
    monkeypatch.chdir(tmp_path)  # relative outputs ('' is '.') would land here
    argv = [
        a.format(model=files["model.ihgm"], tum=files["tum"], png=files["depth.png"], out=tmp_path)
        for a in argv
    ]
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    code, _, err = run_main(argv)
    assert code == 1 and "Traceback" not in err
    assert err.startswith("ihgmm: error: ") and message in err, err
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before  # nothing written, nothing half-written


@pytest.mark.parametrize("command", ["render", "mesh", "compress", "fuse", "demo"])
def test_a_failed_write_leaves_no_partial_output(files, tmp_path, monkeypatch, command):
    """The rename fails (a read-only folder, a full disk): no temporary, old file intact."""
    pytest.importorskip("matplotlib")
    target = tmp_path / (
        "out.png"
        if command in ("render", "demo")
        else "out.ply"
        if command == "mesh"
        else "out.ihgm"
    )
    target.write_bytes(OLD)
    argv = {
        "render": [
            "render",
            files["model.ihgm"],
            "-o",
            target,
            "--intrinsics",
            "kinect",
            "--width",
            "32",
            "--height",
            "24",
        ],
        "mesh": ["mesh", files["model.ihgm"], "-o", target],
        "compress": ["compress", files["depth.png"], "-o", target, "--intrinsics", "kinect"],
        "fuse": ["fuse", files["tum"], "-o", target, "--intrinsics", "kinect"],
        "demo": [
            "demo",
            "--input",
            files["depth.png"],
            "--intrinsics",
            "kinect",
            "--picture",
            target,
        ],
    }[command]
    real_replace = os.replace
    seen = []

    def failing_replace(src, dst, *args, **kwargs):
        src = Path(src)
        if not (src.name.startswith(".") and src.name.endswith(".tmp") and Path(dst) == target):
            return real_replace(src, dst, *args, **kwargs)  # not the CLI's output
        assert src.read_bytes()  # the whole file was written under the temporary name
        seen.append(src)
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "replace", failing_replace)
    code, _, err = run_main(argv)
    monkeypatch.setattr(os, "replace", real_replace)
    assert seen
    assert code == 1 and "cannot write (Permission denied)" in err and "Traceback" not in err
    assert target.read_bytes() == OLD
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes into read-only folders"
)
def test_read_only_output_folder(files, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code, _, err = run_main(["mesh", files["model.ihgm"], "-o", ro / "m.ply"])
        assert code == 1 and "cannot write" in err
        assert not list(ro.iterdir())
    finally:
        ro.chmod(0o755)


def test_unexpected_value_errors_are_reported_not_raised(monkeypatch, files):
    def boom(args):
        raise ValueError("a check deep in the library failed")

    monkeypatch.setattr(cli._info, "run_info", boom)  # the info command's module
    code, _, err = run_main(["info", files["model.ihgm"]])
    assert code == 1
    assert err == "ihgmm: error: ValueError: a check deep in the library failed\n"


def test_garbage_and_truncated_model_files(files, tmp_path):
    for name in (
        "truncated.ihgm",
        "header_only.ihgm",
        "garbage.ihgm",
        "empty.ihgm",
        "flipped.ihgm",
    ):
        for argv in (
            ["info", files[name]],
            ["mesh", files[name], "-o", tmp_path / "m.ply"],
            ["render", files[name], "-o", tmp_path / "r.png", "--intrinsics", "kinect"],
        ):
            code, _, err = run_main(argv)
            assert code == 1 and f"{name}: not a valid mixture file: " in err
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------- subprocesses
def ihgmm(*argv):
    return subprocess.run(
        [sys.executable, "-m", "sklearn_ihgmm", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_subprocess_exit_codes_and_messages(files, tmp_path):
    done = ihgmm("info", files["garbage.ihgm"])
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert "garbage.ihgm: not a valid mixture file: Not a GMM blob" in done.stderr
    done = ihgmm("render", files["model.ihgm"], "-o", tmp_path / "r.png", "--n-sigma", "nan")
    assert done.returncode == 2 and "argument --n-sigma" in done.stderr
    done = ihgmm()
    assert done.returncode == 2 and "usage: ihgmm" in done.stderr
    done = ihgmm("mesh", files["model.ihgm"], "-o", tmp_path / "m.ply")
    assert done.returncode == 0 and (tmp_path / "m.ply").stat().st_size > 0
    assert not list(tmp_path.glob(".*.tmp"))
