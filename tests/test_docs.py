"""The documentation: its code runs, its API reference is complete, and it builds.

The full Sphinx build (``-W``: every warning is an error; it runs every example) is
marked slow; the other tests take a few seconds and need no Sphinx unless they say so.
"""

import importlib
import importlib.util
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import sklearn_ihgmm

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
EXAMPLES = ROOT / "examples"
REFERENCE_JSON = ROOT / "benchmarks" / "results" / "reference.json"
EXCHANGE_JSON = ROOT / "benchmarks" / "results" / "exchange.json"

PUBLIC_MODULES = [
    "criteria",
    "metrics",
    "depth",
    "segmentation",
    "camera",
    "io",
    "datasets",
    "model_selection",
    "sequence",
    "registration",
    "fusion",
    "render",
    "mesh",
    "plotting",
    "viewer",
    "warmup",
]
TOP_LEVEL = [name for name in sklearn_ihgmm.__all__ if not name.startswith("_")]


def _load(path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ----------------------------------------------------------------- fast checks
def test_quickstart_code_runs(capsys):
    """The code blocks of docs/quickstart.rst, run in order in one namespace."""
    text = (DOCS / "quickstart.rst").read_text(encoding="utf-8")
    blocks = re.findall(r"\.\. code-block:: python\n\n((?:    .*\n|\n)+)", text)
    assert len(blocks) >= 3
    namespace = {"__name__": "quickstart"}
    for block in blocks:
        code = "\n".join(line[4:] for line in block.splitlines())
        exec(compile(code, str(DOCS / "quickstart.rst"), "exec"), namespace)
    assert namespace["gmm"].n_components_ > 1
    assert namespace["again"].shape == (480, 640)
    assert "components" in capsys.readouterr().out


def test_api_reference_lists_every_public_name():
    """docs/api.rst names every top-level name and every public module.

    The module pages list each module's ``__all__`` themselves (the autosummary
    template), so a name added to a module's ``__all__`` is documented without editing
    api.rst; the slow build test checks the result in the built inventory.
    """
    text = (DOCS / "api.rst").read_text(encoding="utf-8")
    entries = set(re.findall(r"^   (\w+)$", text, flags=re.MULTILINE))
    assert set(TOP_LEVEL) <= entries, sorted(set(TOP_LEVEL) - entries)
    assert set(PUBLIC_MODULES) <= entries, sorted(set(PUBLIC_MODULES) - entries)
    public = {
        p.stem for p in (ROOT / "sklearn_ihgmm").glob("*.py") if not p.stem.startswith("_")
    } - {"cli"}
    assert public == set(PUBLIC_MODULES), "a public module is missing from the docs"


def test_every_import_path_of_the_api_reference_imports():
    """Each entry of docs/api.rst imports (``sklearn_ihgmm.X``), and so does every name
    in the ``__all__`` of each module it lists; the map's former module,
    ``sklearn_ihgmm.fusion``, still names the same objects as ``sklearn_ihgmm.maps``."""
    text = (DOCS / "api.rst").read_text(encoding="utf-8")
    assert ".. currentmodule:: sklearn_ihgmm\n" in text
    entries = re.findall(r"^   ([A-Za-z_][\w.]*)$", text, flags=re.MULTILINE)
    assert len(entries) > 30
    for entry in entries:
        try:
            obj = importlib.import_module(f"sklearn_ihgmm.{entry}")
        except ModuleNotFoundError:
            obj = getattr(importlib.import_module("sklearn_ihgmm"), entry)
        for name in getattr(obj, "__all__", []) if isinstance(obj, type(sys)) else []:
            assert getattr(obj, name) is not None, f"sklearn_ihgmm.{entry}.{name}"
    from sklearn_ihgmm import fusion, maps

    assert fusion.__all__ == maps.__all__
    for name in fusion.__all__:
        assert getattr(fusion, name) is getattr(maps, name), name


def test_gallery_order_names_every_example():
    order = _load(DOCS / "_ext" / "gallery_order.py").ORDER
    assert sorted(order) == sorted(p.name for p in EXAMPLES.glob("plot_*.py"))


def test_perf_table_without_results(tmp_path):
    perf = _load(DOCS / "_ext" / "perf_table.py")
    text = "\n".join(perf.render(tmp_path / "absent.json", "benchmarks/results/x.json"))
    assert "No benchmark results yet" in text and "run_benchmarks.py" in text
    broken = tmp_path / "broken.json"
    broken.write_text("{ not json", encoding="utf-8")
    assert "could not be read" in "\n".join(perf.render(broken))


def test_perf_table_renders_results(tmp_path):
    perf = _load(DOCS / "_ext" / "perf_table.py")
    method = {
        "n_frames": 2,
        "ms_median": 3.25,
        "ms_min": 2.0,
        "ms_max": 4.5,
        "components_mean": 27.0,
        "R_mean": 0.9641,
        "coverage_mean": 0.99,
        "compression_mean": 0.2,
        "ratio_to_ours_median": 1.0,
        "note": "",
    }
    results = {
        "machine": {"cpu": "test CPU", "cores": 2},
        "settings": {"mode": "quick", "repeats": 2, "voxel_size": 0.1},
        "datasets": {
            "toy": {
                "title": "toy frames",
                "n_frames": 2,
                "points_median": 400.0,
                "methods": {
                    "IH-GMM E fit": method,
                    "IH-GMM E e2e": dict(method, ms_median=4.0),
                    "partial row": {"ms_median": 9.0},
                },
            }
        },
        "startup": {"import_ms": {"median": 850.0, "n": 3}},
    }
    path = tmp_path / "results.json"
    path.write_text(json.dumps(results), encoding="utf-8")
    text = "\n".join(perf.render(path))
    assert "list-table" in text and "toy frames" in text and "0.964" in text
    assert "partial row" in text and "--" in text  # missing numbers are shown as --
    assert "test CPU" in text and "850 ms" in text
    if REFERENCE_JSON.is_file():  # the real file, as the docs build reads it
        assert "list-table" in "\n".join(perf.render(REFERENCE_JSON))


def test_exchange_tables_render_results_or_a_note(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(DOCS / "_ext"))  # it reuses perf_table's helpers
    tables = _load(DOCS / "_ext" / "exchange_tables.py")
    assert "bench_exchange.py" in "\n".join(tables.render(tmp_path / "absent.json", "wire"))
    meta = {"title": "toy frames", "n_frames": 2, "components_mean": 27.0, "points_mean": 439.0}
    results = {
        "machine": {"cpu": "test CPU", "numpy": "2.0"},
        "wire": {
            "toy": {
                **meta,
                "rows": {
                    "fitted": {"bytes_mean": None, "R_mean": 0.96354, "H_mean": 2.4531},
                    "float16": {
                        "bytes_mean": 559.0,
                        "R_mean": 0.9634,
                        "H_mean": 2.4518,
                        "H_max_loss": 0.003,
                    },
                },
            }
        },
        "render": {
            "toy": {
                **meta,
                "rows": {
                    "mode 3": {
                        "method": "mode",
                        "n_sigma": 3.0,
                        "MAE": 0.0331,
                        "RMSE": 0.106,
                        "empty": 0.0,
                        "overfilled": 0.225,
                        "ms_median": 7.25,
                    }
                },
            }
        },
    }
    path = tmp_path / "exchange.json"
    path.write_text(json.dumps(results), encoding="utf-8")
    wire = "\n".join(tables.render(path, "wire"))
    assert "list-table" in wire and "0.9635" in wire and "559" in wire and "test CPU" in wire
    render = "\n".join(tables.render(path, "render"))
    assert "0.0331" in render and "22.5 %" in render
    with pytest.raises(ValueError, match="table must be one of"):
        tables.render(path, "fusion")  # measured by bench_fusion.py, tabled elsewhere
    if EXCHANGE_JSON.is_file():  # the real file, as the docs build reads it
        for table in tables.TABLES:
            assert "list-table" in "\n".join(tables.render(EXCHANGE_JSON, table))


def test_perf_directive_builds_without_results(tmp_path):
    """A Sphinx build with -W succeeds, with a note, when the JSON is absent."""
    pytest.importorskip("sphinx")
    src = tmp_path / "src"
    src.mkdir()
    (src / "conf.py").write_text(
        f"import sys\nsys.path.insert(0, {str(DOCS / '_ext')!r})\nextensions = ['perf_table']\n",
        encoding="utf-8",
    )
    (src / "index.rst").write_text(
        "Performance\n===========\n\n.. benchmark-results:: missing/reference.json\n",
        encoding="utf-8",
    )
    out = tmp_path / "html"
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "-q", "-b", "html", str(src), str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "No benchmark results yet" in (out / "index.html").read_text(encoding="utf-8")


# ------------------------------------------------------------------ full build
@pytest.mark.slow
def test_docs_build_without_warnings(tmp_path):
    """``python -m sphinx -W --keep-going -b html docs ...`` succeeds.

    The build runs on a copy of docs/ and examples/ (and the benchmark results), so
    the examples all run afresh and nothing is written into the working tree.
    """
    pytest.importorskip("sphinx")
    for name in ("numpydoc", "sphinx_gallery", "pydata_sphinx_theme", "matplotlib"):
        pytest.importorskip(name)
    repo = tmp_path / "repo"
    shutil.copytree(
        DOCS,
        repo / "docs",
        ignore=shutil.ignore_patterns(
            "_build", "auto_examples", "generated", "sg_execution_times.rst"
        ),
    )
    shutil.copytree(EXAMPLES, repo / "examples", ignore=shutil.ignore_patterns("__pycache__"))
    (repo / "benchmarks" / "results").mkdir(parents=True)
    for results in (REFERENCE_JSON, REFERENCE_JSON.with_name("bytes.json")):
        if results.is_file():
            shutil.copy2(results, repo / "benchmarks" / "results" / results.name)
    out = tmp_path / "html"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-b",
            "html",
            str(repo / "docs"),
            str(out),
            "-d",
            str(tmp_path / "doctrees"),
        ],
        capture_output=True,
        text=True,
        timeout=1800,
        cwd=repo,
    )
    log = result.stdout[-5000:] + result.stderr[-5000:]
    assert result.returncode == 0, log

    # every public name has a page: check the built inventory
    from sphinx.util.inventory import InventoryFile

    with open(out / "objects.inv", "rb") as f:
        inventory = InventoryFile.load(f, "", lambda base, uri: uri)
    documented = (
        {name for kind in inventory.data if kind.startswith("py:") for name in inventory.data[kind]}
        if hasattr(inventory, "data")
        else {name for kind, items in inventory.items() if kind.startswith("py:") for name in items}
    )
    expected = {f"sklearn_ihgmm.{name}" for name in TOP_LEVEL}
    for modname in PUBLIC_MODULES:
        module = importlib.import_module(f"sklearn_ihgmm.{modname}")
        expected.add(module.__name__)
        for name in module.__all__:
            if name in TOP_LEVEL and getattr(module, name) is getattr(sklearn_ihgmm, name):
                continue  # documented once, at the top level
            expected.add(f"{module.__name__}.{name}")
    assert expected <= documented, sorted(expected - documented)
    for page in (
        "index",
        "install",
        "quickstart",
        "user_guide",
        "exchange",
        "api",
        "performance",
        "auto_examples/index",
    ):
        assert (out / f"{page}.html").is_file(), page
    assert (out / "auto_examples" / "plot_hierarchy_levels.html").is_file()
    assert "sphx_glr_plot_hierarchy_levels_001.png" in (out / "user_guide.html").read_text(
        encoding="utf-8"
    )


def test_perf_table_renders_the_speed_of_light(tmp_path):
    perf = _load(DOCS / "_ext" / "perf_table.py")
    sol = {
        "n_frames": 2,
        "ms_median": {"plain voxel kernel": 1.132, "transform": 0.925},
        "ratios_median": {
            "transform / plain voxel kernel": 0.8172,
            "pipeline fit - (transform + fit), ms": 0.3271,
            "pipeline fit - (transform + fit) - no-op pipeline, ms": 0.0384,
            "pipeline fit - (transform + fit), skip validation, ms": 0.1291,
        },
    }
    results = {
        "machine": {"cpu": "test CPU"},
        "datasets": {
            "toy": {
                "title": "toy frames",
                "speed_of_light": sol,
                "hem_over_e2e_median": 91.6,
                "methods": {},
            }
        },
        "startup": {"import_ms": {"median": 850.0, "n": 3}},
    }
    path = tmp_path / "results.json"
    path.write_text(json.dumps(results), encoding="utf-8")
    full = "\n".join(perf.render(path))
    assert "Speed of light: toy frames" in full and "1.13" in full and "850 ms" in full
    assert "transform / plain voxel kernel 0.82" in full and "0.327 ms" in full
    assert "no-op Pipeline 0.038 ms" in full and "validation 0.129 ms" in full
    assert "H-EM-GMM / IH-GMM E e2e 92x" in full
    only = "\n".join(perf.render(path, sections="speed-of-light"))
    assert "Speed of light: toy frames" in only and "850 ms" not in only
