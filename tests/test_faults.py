"""Faults: concurrency, interrupted runs and resuming, files that vanish or are truncated."""

import hashlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.cli import CommandError, main, write_atomic
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.io import DepthFrame
from sklearn_ihgmm.sequence import FrameError, compress_frames

from .conftest import write_tum_folder

ROOT = Path(__file__).resolve().parents[1]


def digest(model):
    h = hashlib.sha256()
    for a in (
        model.weights_,
        model.means_,
        model.covariances_,
        model.precisions_cholesky_,
        getattr(model, "leaf_sizes_", []),
    ):  # a decoded file has no fit statistics
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def sequence():
    seq = make_depth_sequence(4, width=160, height=120, seed=11)
    return seq, Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)


@pytest.fixture(scope="module")
def tum_like(tmp_path_factory):
    """A TUM-style folder: 6 frames depth/<stamp>.png with groundtruth.txt."""
    seq = make_depth_sequence(6, width=160, height=120, seed=2)
    root = tmp_path_factory.mktemp("tum_faults")
    camera = write_tum_folder(root, seq)
    return root, camera


def decoded(folder):
    """{name: digest} of every .ihgm in folder; fails on a file that does not decode."""
    return {
        p.name: digest(IHGaussianMixture.from_bytes(p.read_bytes()))
        for p in sorted(Path(folder).glob("*.ihgm"))
    }


def leftovers(folder):
    return sorted(p.name for p in Path(folder).iterdir() if p.name.endswith(".tmp"))


# ------------------------------------------------------------------ (a) concurrency
@pytest.mark.parametrize("prefer", ["threads", "processes"])
def test_parallel_backends_bitwise_equal_serial(sequence, prefer):
    seq, camera = sequence
    serial = [digest(f.model) for f in compress_frames(seq.depth, camera, n_jobs=1)]
    parallel = compress_frames(seq.depth, camera, n_jobs=2, prefer=prefer)
    assert [digest(f.model) for f in parallel] == serial
    assert [f.index for f in parallel] == [0, 1, 2, 3]


def test_threads_fitting_side_by_side_match_serial(sequence):
    seq, camera = sequence
    clouds = [
        DepthMapTransformer.from_intrinsics(camera, voxel_size=v).fit_transform(d)
        for d in seq.depth
        for v in (0.05, 0.1)
    ]

    def work(i):
        points = DepthMapTransformer.from_intrinsics(
            camera, voxel_size=(0.05, 0.1)[i % 2]
        ).fit_transform(seq.depth[i // 2])
        return digest(
            IHGaussianMixture(random_state=i, init="k-means++").fit(points)
        ), points.tobytes()

    serial = [work(i) for i in range(len(clouds))]
    assert [s[1] for s in serial] == [c.tobytes() for c in clouds]
    results = {}
    start = threading.Barrier(len(clouds))

    def thread(i):
        start.wait()
        results[i] = [work(i) for _ in range(3)]  # and again, while the others run

    threads = [threading.Thread(target=thread, args=(i,)) for i in range(len(clouds))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i, runs in results.items():
        assert runs == [serial[i]] * 3
    assert len(results) == len(clouds)


def test_write_atomic_racing_threads_never_half_a_file(tmp_path):
    target = tmp_path / "same.bin"
    payloads = [bytes([i]) * (200_000 + 1000 * i) for i in range(8)]
    errors, torn = [], []
    start = threading.Barrier(len(payloads) + 1)

    def writer(data):
        start.wait()
        try:
            for _ in range(10):
                write_atomic(target, data)
        except CommandError as exc:  # the old fixed temporary name: "cannot write"
            errors.append(exc)

    def reader():
        start.wait()
        for _ in range(500):
            try:
                data = target.read_bytes()
            except FileNotFoundError:
                continue
            if data not in payloads:  # the old fixed temporary name: torn files
                torn.append(len(data))

    threads = [threading.Thread(target=writer, args=(p,)) for p in payloads]
    threads.append(threading.Thread(target=reader))
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and torn == []
    assert target.read_bytes() in payloads
    assert leftovers(tmp_path) == []


def cli(*argv, **kwargs):
    return subprocess.Popen(
        [sys.executable, "-m", "sklearn_ihgmm", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        **kwargs,
    )


def test_processes_compressing_at_once_into_the_same_output(tmp_path, tum_like):
    root, camera = tum_like
    png = sorted((root / "depth").glob("*.png"))[0]
    same, one, other = tmp_path / "same", tmp_path / "one.ihgm", tmp_path / "other"
    runs = [cli("compress", str(root), "-o", str(same), *camera) for _ in range(2)]
    runs += [cli("compress", str(png), "-o", str(one), *camera) for _ in range(2)]
    assert main(["compress", str(root), "-o", str(other), *camera]) == 0  # meanwhile
    for run in runs:
        out, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
    reference = decoded(other)
    assert len(reference) == 6
    assert decoded(same) == reference  # whole files, the same models
    assert digest(IHGaussianMixture.from_bytes(one.read_bytes())) == reference[png.stem + ".ihgm"]
    assert leftovers(same) == leftovers(other) == leftovers(tmp_path) == []


# ------------------------------------------------------------ (b) errors, resume
def test_library_failing_frame_is_named(sequence):
    seq, camera = sequence
    depths = list(seq.depth[:3]) + [np.zeros_like(seq.depth[0])]
    with pytest.raises(FrameError, match=r"^frame 3: The depth image has no valid pixel"):
        compress_frames(depths, camera)
    frames = [DepthFrame(0.0, d, None, f"/data/{i}.png") for i, d in enumerate(depths)]
    with pytest.raises(FrameError, match=r"^frame 3 \(/data/3\.png\): .*no valid pixel") as exc:
        compress_frames(frames, camera, n_jobs=2, prefer="processes")
    assert (exc.value.index, exc.value.path) == (3, "/data/3.png")
    assert isinstance(exc.value, ValueError)
    done = []
    with pytest.raises(FrameError, match="frame 3"):
        for frame in compress_frames(depths, camera, return_as="generator"):
            done.append(frame.index)
    assert done == [0, 1, 2]  # the frames before the bad one are delivered
    with pytest.raises(ValueError, match="return_as must be 'list' or 'generator'"):
        compress_frames(depths, camera, return_as="tuple")


def test_cli_failing_frame_is_named_and_earlier_frames_kept(tmp_path, tum_like, capsys):
    from PIL import Image

    root, camera = tum_like
    bad = tmp_path / "bad"
    (bad / "depth").mkdir(parents=True)
    pngs = sorted((root / "depth").glob("*.png"))
    for png in pngs[:3]:
        (bad / "depth" / png.name).write_bytes(png.read_bytes())
    Image.fromarray(np.zeros((120, 160), np.uint16)).save(bad / "depth" / "200.0.png")
    out = tmp_path / "out"
    assert main(["compress", str(bad), "-o", str(out), *camera]) == 1
    err = capsys.readouterr().err
    assert "200.0.png: The depth image has no valid pixel" in err
    assert "3 of 4 frame(s) done" in err and "--resume" in err
    assert len(decoded(out)) == 3 and leftovers(out) == []


def test_resume_skips_frames_done_and_redoes_broken_ones(tmp_path, tum_like, capsys):
    root, camera = tum_like
    out = tmp_path / "out"
    assert main(["compress", str(root), "-o", str(out), *camera]) == 0
    reference = decoded(out)
    names = sorted(reference)
    (out / names[0]).unlink()  # never written
    (out / names[1]).write_bytes((out / names[1]).read_bytes()[:30])  # truncated
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    stale = out / f".{names[2]}.{dead}-0123abcd.tmp"  # a killed run's temp file
    stale.write_bytes(b"partial")
    mine = out / f".{names[2]}.{os.getpid()}-0123abcd.tmp"  # a live writer's: kept
    mine.write_bytes(b"in progress")
    foreign = out / ".notes.txt.tmp"  # not ours: kept
    foreign.write_bytes(b"x")
    before = {n: (out / n).stat().st_ino for n in names[2:]}
    capsys.readouterr()
    assert main(["compress", str(root), "-o", str(out), *camera, "--resume"]) == 0
    assert "6 frames" in capsys.readouterr().out
    assert decoded(out) == reference
    assert {n: (out / n).stat().st_ino for n in names[2:]} == before  # not rewritten
    assert not stale.exists() and mine.exists() and foreign.exists()
    mine.unlink()
    foreign.unlink()
    # a single PNG output too
    png = sorted((root / "depth").glob("*.png"))[0]
    one = tmp_path / "one.ihgm"
    assert main(["compress", str(png), "-o", str(one), *camera]) == 0
    ino = one.stat().st_ino
    capsys.readouterr()
    assert main(["compress", str(png), "-o", str(one), *camera, "--resume"]) == 0
    assert "already done" in capsys.readouterr().out and one.stat().st_ino == ino


SLOW_RUN = """
import sys, time
import sklearn_ihgmm.sequence as sequence
from sklearn_ihgmm.cli import main
compress_one = sequence._compress_one
def slow(*args):
    time.sleep(0.25)  # slow frames, so that the run is still going when it is stopped
    return compress_one(*args)
sequence._compress_one = slow
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize(
    "sig, jobs", [(signal.SIGINT, "1"), (signal.SIGINT, "2"), (signal.SIGKILL, "1")]
)
def test_interrupted_run_then_resume(tmp_path, tum_like, capsys, sig, jobs):
    root, camera = tum_like
    out = tmp_path / "out"
    run = subprocess.Popen(
        [
            sys.executable,
            "-c",
            SLOW_RUN,
            "compress",
            str(root),
            "-o",
            str(out),
            *camera,
            "--jobs",
            jobs,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # Ctrl-C as a terminal sends it: a SIGINT ignored in this process (left so by
        # a test before) would be ignored in the run too, which then never stops
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while len(list(out.glob("*.ihgm"))) < 2 and time.monotonic() < deadline:
        assert run.poll() is None, run.communicate()
        time.sleep(0.02)
    run.send_signal(sig)
    _, err = run.communicate(timeout=60)
    finished = decoded(out)  # every file there is whole
    assert 2 <= len(finished) < 6
    if sig == signal.SIGINT:
        assert run.returncode == 130
        assert "ihgmm: interrupted" in err and "--resume" in err
        assert "Traceback" not in err
        assert leftovers(out) == []
    else:
        assert run.returncode == -signal.SIGKILL
    inodes = {n: (out / n).stat().st_ino for n in finished}
    capsys.readouterr()
    assert main(["compress", str(root), "-o", str(out), *camera, "--resume"]) == 0
    assert f"{len(finished)} done before, {6 - len(finished)} now" in capsys.readouterr().out
    assert len(decoded(out)) == 6 and leftovers(out) == []
    assert {n: (out / n).stat().st_ino for n in finished} == inodes  # not redone


# --------------------------------------------------- (c) vanishing, truncated files
def break_when_read(monkeypatch, victim, how):
    """Delete or truncate ``victim`` just before read_tum_folder reads it (after listing)."""
    import sklearn_ihgmm._tum as io  # where the TUM reader finds read_depth_png

    read = io.read_depth_png

    def racing(path, **kwargs):
        if Path(path) == victim:
            if how == "delete":
                victim.unlink()
            else:
                victim.write_bytes(victim.read_bytes()[:200])
        return read(path, **kwargs)

    monkeypatch.setattr(io, "read_depth_png", racing)


@pytest.mark.parametrize("command", ["compress", "fuse"])
@pytest.mark.parametrize(
    "how, why", [("delete", "vanished|No depth image"), ("truncate", "truncated")]
)
def test_file_vanishing_or_truncated_mid_read(
    tmp_path, tum_like, monkeypatch, capsys, command, how, why
):
    import re

    root, camera = tum_like
    copy = tmp_path / "copy"
    (copy / "depth").mkdir(parents=True)
    (copy / "groundtruth.txt").write_bytes((root / "groundtruth.txt").read_bytes())
    for png in (root / "depth").glob("*.png"):
        (copy / "depth" / png.name).write_bytes(png.read_bytes())
    victim = sorted((copy / "depth").glob("*.png"))[3]
    break_when_read(monkeypatch, victim, how)
    out = tmp_path / ("out" if command == "compress" else "map.ihgm")
    assert main([command, str(copy), "-o", str(out), *camera]) == 1
    err = capsys.readouterr().err
    assert err.startswith("ihgmm: error: ") and "Traceback" not in err
    assert victim.name in err and re.search(why, err), err
    # nothing half-written: compress and fuse read every frame before writing anything
    assert not out.exists() or (out.is_dir() and list(out.iterdir()) == [])
    assert leftovers(tmp_path) == []
