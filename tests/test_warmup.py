"""The warm-up: parts compiled in parallel processes, cold-cache detection, the CLI."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import pytest

from sklearn_ihgmm import warmup as warmup_module
from sklearn_ihgmm._compat import numba_has_cached_code
from sklearn_ihgmm.cli import main
from sklearn_ihgmm.warmup import PARTS, WAVES, warm_up_if_cold, warmup

ROOT = Path(__file__).resolve().parents[1]


def test_waves_hold_every_part_once():
    assert sorted(PARTS) == sorted({part for wave in WAVES for part in wave})
    assert set(warmup_module._RUNNERS) == set(PARTS) == set(warmup_module._SENTINELS)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"parts": ["fit", "mesh"]}, r"unknown warm-up part\(s\) \['mesh'\]; choose among"),
        ({"n_jobs": 0}, r"n_jobs must be a number of processes \(1, 2, ...\) or -1 .*got 0"),
        ({"n_jobs": 1.5}, r"n_jobs must be a number of processes .*got 1.5"),
    ],
)
def test_warmup_refuses_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        warmup(**kwargs)


def test_cli_warmup_refuses_zero_jobs(capsys):
    with pytest.raises(SystemExit):
        main(["warmup", "--jobs", "0"])
    assert "argument --jobs" in capsys.readouterr().err


def test_has_cached_code_follows_numba_s_own_cache(tmp_path, monkeypatch):
    """False before the first call, True once numba has written the kernel's cache."""
    module = tmp_path / "probe_kernel_mod.py"
    module.write_text("import numba\n\n@numba.njit(cache=True)\ndef twice(x):\n    return 2 * x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import probe_kernel_mod

    assert numba_has_cached_code(probe_kernel_mod.twice) is False
    assert probe_kernel_mod.twice(2.0) == 4.0
    assert numba_has_cached_code(probe_kernel_mod.twice) is True
    assert numba_has_cached_code(probe_kernel_mod.twice, "float64") is True
    assert numba_has_cached_code(probe_kernel_mod.twice, "int64") is False
    assert probe_kernel_mod.twice(2) == 4
    assert numba_has_cached_code(probe_kernel_mod.twice, "int64") is True
    # a kernel without a disk cache cannot tell
    assert numba_has_cached_code(numba.njit(lambda x: x)) is None


def test_no_worker_when_cached_on_one_core_or_switched_off(monkeypatch):
    started = []
    monkeypatch.setattr(warmup_module, "_start_worker", lambda part: started.append(part))
    monkeypatch.setattr(warmup_module, "_part_is_cached", lambda part: True)
    assert warm_up_if_cold(("fit", "depth")) is False
    monkeypatch.setattr(warmup_module, "_part_is_cached", lambda part: False)
    monkeypatch.setattr(warmup_module, "usable_cores", lambda: 1)
    assert warm_up_if_cold(("fit", "depth")) is False
    monkeypatch.setattr(warmup_module, "usable_cores", lambda: 4)
    monkeypatch.setenv("SKLEARN_IHGMM_COMPILE_JOBS", "1")
    assert warm_up_if_cold(("fit", "depth")) is False
    assert started == []


def test_negative_jobs_count_back_from_the_usable_cores(monkeypatch):
    seen = []
    monkeypatch.setattr(warmup_module, "usable_cores", lambda: 4)
    monkeypatch.setattr(warmup_module, "_run_wave", lambda parts, n, check: seen.append(n))
    for n_jobs in (-1, -2, -4, -9, 3):
        warmup(n_jobs=n_jobs, parts=["fit"])
    assert seen[:: len(WAVES)] == [4, 3, 1, 1, 3]


def test_workers_are_killed_when_this_process_fails(monkeypatch):
    class Running:
        killed = False

        def poll(self):
            return None if not self.killed else -9

        def kill(self):
            self.killed = True

        def communicate(self, timeout=None):
            return b"", b""

    worker = Running()
    monkeypatch.setattr(warmup_module, "_start_worker", lambda part: worker)

    def boom(part):
        raise KeyboardInterrupt

    monkeypatch.setattr(warmup_module, "run_part", boom)
    with pytest.raises(KeyboardInterrupt):
        warmup_module._run_wave(["fit", "depth"], 2, check=False)
    assert worker.killed


def test_warmup_runs_every_part_here_too(monkeypatch):
    """warmup() also runs each worker's part here (a load, or a compile when the
    worker failed, so that a real error shows); a command's first run does not."""
    ran = []

    class Failed:
        returncode = 1

        def communicate(self, timeout=None):
            return b"", b""

        def poll(self):
            return self.returncode

    monkeypatch.setattr(warmup_module, "_start_worker", lambda part: Failed())
    monkeypatch.setattr(warmup_module, "run_part", lambda part: ran.append(part))
    warmup(n_jobs=2, parts=["fit", "depth"])
    assert ran == ["fit", "depth"]
    ran.clear()
    # the commands' cold start leaves it to compile on first use instead
    monkeypatch.setattr(warmup_module, "_part_is_cached", lambda part: False)
    monkeypatch.setattr(warmup_module, "usable_cores", lambda: 2)
    said = []
    assert warm_up_if_cold(("fit", "depth"), announce=lambda: said.append(1)) is True
    assert ran == ["fit"] and said == [1]


def test_a_stuck_worker_is_killed(monkeypatch):
    import subprocess as sp

    events = []

    class Stuck:
        returncode = None

        def communicate(self, timeout=None):
            events.append(("wait", timeout))
            if len(events) == 1:
                raise sp.TimeoutExpired("python", timeout)
            return b"", b""

        def poll(self):
            return self.returncode

        def kill(self):
            events.append(("kill", None))
            self.returncode = -9

    monkeypatch.setattr(warmup_module, "_start_worker", lambda part: Stuck())
    monkeypatch.setattr(warmup_module, "run_part", lambda part: None)
    warmup_module._run_wave(["fit", "depth"], 2, check=False)
    assert events == [("wait", warmup_module.WORKER_TIMEOUT), ("kill", None), ("wait", None)]


_COUNT = textwrap.dedent(
    """
    import contextlib, io, json, sys
    from numba.core import event

    compiled, kernels = [], []

    class Count(event.Listener):
        def on_start(self, ev):
            func = ev.data["dispatcher"].py_func
            if func.__module__.startswith("sklearn_ihgmm"):
                compiled.append(func.__module__.rsplit(".", 1)[-1])
                kernels.append(compiled[-1] + "." + func.__name__)

        def on_end(self, ev):
            pass

    event.register("numba:compile", Count())
    from sklearn_ihgmm.cli import main

    with contextlib.redirect_stdout(io.StringIO()) as out:
        code = main(["demo", "--frames", "2", "--picture", ""])
    print(json.dumps({"code": code, "compiled": compiled, "kernels": kernels,
                      "out": out.getvalue()}))
    """
)


def _demo_in_fresh_process(cache):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", _COUNT], env=env, capture_output=True, text=True, cwd=cache
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


@pytest.mark.slow
@pytest.mark.skipif(warmup_module.usable_cores() < 2, reason="one core: nothing runs in parallel")
def test_first_demo_compiles_the_depth_kernels_in_a_worker(tmp_path):
    """On an empty cache the demo's process compiles only the fit part itself; a
    worker process compiles the depth part meanwhile; the next run compiles nothing."""
    first, err = _demo_in_fresh_process(tmp_path)
    assert first["code"] == 0
    assert err.count("ihgmm: compiling kernels, first run only") == 1
    here = set(first["compiled"])
    assert {"hierarchy", "em", "node"} <= here  # the fit part, in this process
    # the depth part, and the K-means iteration, voxel cells and counts it compiles
    # first for the fit part
    assert not here & {"voxel", "raster", "segment"}
    first_in_worker = {"kmeans.two_means", "grid.cell_ids_packed", "grid.union_cell_count"}
    assert not set(first["kernels"]) & first_in_worker
    second, err = _demo_in_fresh_process(tmp_path)
    assert second["compiled"] == [] and "compiling" not in err
    table = [line[:52] for line in second["out"].splitlines()]
    assert table == [line[:52] for line in first["out"].splitlines()]  # same numbers


_PART_ALONE = textwrap.dedent(
    """
    import json, sys
    from sklearn_ihgmm.warmup import PARTS, _part_is_cached, run_part

    run_part(sys.argv[1])
    print(json.dumps({part: _part_is_cached(part) for part in PARTS}))
    """
)


@pytest.mark.slow
def test_each_part_alone_reads_as_cached_and_no_other(tmp_path):
    """A part run alone on an empty cache makes itself, and no other part, read as cached
    (so a command's first run neither skips a cold part nor recompiles a warm one)."""
    procs = {}
    for part in ("fit", "depth"):
        cache = tmp_path / part
        cache.mkdir()
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
        procs[part] = subprocess.Popen(
            [sys.executable, "-c", _PART_ALONE, part],
            env=env,
            cwd=cache,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
    for part, proc in procs.items():
        out, err = proc.communicate()
        assert proc.returncode == 0, err
        cached = json.loads(out.strip().splitlines()[-1])
        assert cached == {p: p == part for p in PARTS}, (part, cached)


_THREE_D_ONLY = textwrap.dedent(
    """
    import json
    import numpy as np
    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm._kernels import em, gaussian, kmeans, node

    X = np.random.default_rng(0).normal(size=(60, 3))
    labels = (X[:, 0] > 0).astype(np.int64)
    # the hierarchy's 3-D path skips the any-dimension dispatchers (a level less)
    IHGaussianMixture(segment_distance=None, min_samples_leaf=5).fit(X)
    levels = {"em_from_labels": em.em_from_labels, "labelled_moments": gaussian.labelled_moments,
              "split_labels": node.split_labels, "em_3d_from_labels": em.em_3d_from_labels}
    print(json.dumps({name: len(k.overloads) for name, k in levels.items()}))
    kmeans.two_means(X, kmeans.init_pca(X), 20, 1e-4, None)
    em.em_from_labels(X, labels, 2, 1e-6, 20, 1e-3, None)
    kernels = {"_assign": kmeans._assign, "_assign_3d": kmeans._assign_3d,
               "e_step": em.e_step, "m_step": em.m_step, "_em_3d_two": em._em_3d_two,
               "_labelled_moments_3d": gaussian._labelled_moments_3d}
    print(json.dumps({name: len(k.overloads) for name, k in kernels.items()}))
    """
)


def test_3d_points_compile_only_the_3d_code_of_the_splits(tmp_path):
    """With ``general=None`` (3-D points) numba prunes the any-dimension branches:
    their kernels are never compiled (a fresh process, an empty cache); the
    hierarchy calls the 3-D kernels directly and inlines ``split_labels``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", _THREE_D_ONLY], env=env, capture_output=True, text=True, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    levels, compiled = (json.loads(line) for line in out.stdout.strip().splitlines()[-2:])
    assert levels == {
        "em_from_labels": 0,
        "labelled_moments": 0,
        "split_labels": 0,
        "em_3d_from_labels": 1,
    }
    assert compiled == {
        "_assign": 0,
        "_assign_3d": 1,
        "e_step": 0,
        "m_step": 0,
        "_em_3d_two": 1,
        "_labelled_moments_3d": 1,
    }


_RUN_PARTS = textwrap.dedent(
    """
    import json, sys
    from sklearn_ihgmm.warmup import run_part
    from sklearn_ihgmm._kernels import render, spatial

    for part in sys.argv[1:]:
        run_part(part)
    kernels = {"render.meets_frustum": render.meets_frustum, "spatial.box_rows": spatial.box_rows,
               "spatial.box_mixture": spatial.box_mixture, "spatial.near_rows": spatial.near_rows}
    print(json.dumps({name: len(k.overloads) for name, k in kernels.items()}))
    """
)


def test_the_map_and_render_parts_compile_the_queries_and_the_culling(tmp_path):
    """What render_depth calls for a map's view (the frustum test) and the map's three
    region queries are compiled (or loaded) by the warm-up's render and map parts; a
    fresh process holds none of them before."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))

    def loaded(*parts):
        out = subprocess.run(
            [sys.executable, "-c", _RUN_PARTS, *parts], env=env, capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout.strip().splitlines()[-1])

    assert set(loaded().values()) == {0}
    assert set(loaded("map", "render").values()) == {1}
