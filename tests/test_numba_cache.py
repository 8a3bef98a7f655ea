"""The package imports and fits when its folder is read-only or its numba cache corrupt.

Each case runs a fresh interpreter on a copy of the package (PYTHONPATH puts
the copy ahead of the installed one). To keep this fast the copy's numba
cache is warmed once (seconds when the source tree's cache is warm, about
30-50 s on a cold one) and copied wherever a case needs it, so a case tests
where numba looks for its files, not a compilation. The subprocess cases
take about 25 s together on a warm cache, hence ``slow``.
"""

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

import sklearn_ihgmm
from sklearn_ihgmm import _numba_config
from sklearn_ihgmm._numba_config import configure_numba_cache

SOURCE = Path(sklearn_ihgmm.__file__).resolve().parent
INIT_LINES = (
    "from ._numba_config import configure_numba_cache\n"
    "\n"
    "configure_numba_cache()  # before any numba kernel is decorated\n"
)

SCRIPT = textwrap.dedent("""
    import json, os, warnings
    import numpy as np
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        import sklearn_ihgmm
        from sklearn_ihgmm import IHGaussianMixture
        rng = np.random.default_rng(0)
        X = np.vstack([rng.normal(c, 0.05, size=(300, 3)) for c in (0.0, 1.0)])
        gmm = IHGaussianMixture().fit(X)
    print(json.dumps({
        "file": sklearn_ihgmm.__file__,
        "n_components": int(gmm.n_components_),
        "cache_dir": os.environ.get("NUMBA_CACHE_DIR"),
        "warnings": [f"{w.category.__name__}: {w.message}" for w in caught],
    }))
""")


# ----------------------------------------------------------------- helpers
def _copy_package(dest):
    """Copy the package (with its __pycache__) to dest/sklearn_ihgmm; return that."""
    pkg = dest / "sklearn_ihgmm"
    shutil.copytree(SOURCE, pkg, ignore=shutil.ignore_patterns("*.pyc", "*.tmp.*"))
    init = pkg / "__init__.py"
    text = init.read_text()
    if "configure_numba_cache" not in text:  # until the lead adds the call
        doc_end = text.index('"""', 3) + 3
        init.write_text(text[:doc_end] + "\n\n" + INIT_LINES + text[doc_end:])
    return pkg


def _source_dirs(pkg):
    return [Path(d) for d in _numba_config._source_dirs(str(pkg))]


def _cache_files(folder):
    return sorted(p for p in Path(folder).glob("*.nb[ic]"))


def _env(root, **extra):
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH")
    }
    env.update(PYTHONPATH=str(root), PYTHONDONTWRITEBYTECODE="1", TMPDIR=str(root / "tmp"))
    (root / "tmp").mkdir(exist_ok=True)
    env.update(extra)
    return env


def _run(root, env, wrap=None, timeout=300, prelude="", raw=False):
    script = root / "fit_script.py"
    script.write_text(prelude + SCRIPT)
    cmd = [sys.executable, str(script)]
    if wrap is not None:
        cmd = wrap(cmd)
    proc = subprocess.run(
        cmd, env=env, capture_output=True, text=True, timeout=timeout, cwd=str(root)
    )
    assert proc.returncode == 0, f"subprocess failed:\n{proc.stdout}\n{proc.stderr}"
    if raw:
        return proc.stdout
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _cache_warnings(out):
    return [w for w in out["warnings"] if "cache" in w.lower() or w.startswith("Numba")]


def _seed_cache_dir(cache_dir, warm_pkg, pkg):
    """Copy the warm in-tree cache of warm_pkg into cache_dir, laid out as numba's
    NUMBA_CACHE_DIR locator would for the package at pkg."""
    for warm, dest in zip(_source_dirs(warm_pkg), _source_dirs(pkg)):
        sub = "_".join([dest.name, hashlib.sha1(str(dest).encode()).hexdigest()])
        target = Path(cache_dir) / sub
        target.mkdir(parents=True, exist_ok=True)
        for f in _cache_files(warm / "__pycache__"):
            shutil.copy2(f, target / f.name)


def _drop_kernel(folder, kernel):
    """Remove the cache files of one kernel; return how many."""
    files = _files_of(folder, kernel)
    for f in files:
        f.unlink()
    return len(files)


@dataclass
class Warm:
    pkg: Path
    kernels: list  # cache-file stems ("node.split_labels-13") the fit script loads,
    # smallest compiled code first


@pytest.fixture(scope="module")
def warm_package(tmp_path_factory):
    """A copy of the package whose in-tree numba cache is complete for the fit script,
    and the kernels (of _kernels/) the script loads from it, as numba's cache log says."""
    root = tmp_path_factory.mktemp("warm")
    pkg = _copy_package(root)
    _run(root, _env(root), timeout=600)
    log = _run(root, _env(root, NUMBA_DEBUG_CACHE="1"), raw=True)
    out = json.loads(log.strip().splitlines()[-1])
    assert Path(out["file"]).resolve().parent == pkg.resolve()
    loaded = re.findall(r"\[cache\] data loaded from '([^']+)'", log)
    sizes = {}
    for f in map(Path, loaded):
        if f.parent == pkg / "_kernels" / "__pycache__":
            stem = f.name.split(".py")[0]
            sizes[stem] = sizes.get(stem, 0) + f.stat().st_size
    kernels = sorted(sizes, key=sizes.get)  # smallest (quickest to recompile) first
    assert len(kernels) >= 2, log
    return Warm(pkg, kernels)


def _files_of(folder, kernel, suffix=".nb"):
    return [
        f
        for f in _cache_files(folder)
        if f.name.startswith(kernel + ".") and f.suffix.startswith(suffix)
    ]


def _kernels_sub(cache_dir, pkg):
    d = pkg / "_kernels"
    return Path(cache_dir) / "_".join(["_kernels", hashlib.sha1(str(d).encode()).hexdigest()])


# ------------------------------------------------------- in-process unit tests
def test_writable_package_sets_nothing(tmp_path):
    (tmp_path / "a.py").write_text("")
    env = {}
    assert configure_numba_cache(str(tmp_path), env) is None
    assert env == {}


def test_user_setting_wins(tmp_path):
    (tmp_path / "a.py").write_text("")
    (tmp_path / "__pycache__").write_text("not a folder")  # unwritable, even for root
    env = {"NUMBA_CACHE_DIR": "/somewhere"}
    assert configure_numba_cache(str(tmp_path), env) is None
    assert env == {"NUMBA_CACHE_DIR": "/somewhere"}


def test_unwritable_package_picks_first_usable_folder(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("")
    (pkg / "sub" / "b.py").write_text("")
    (pkg / "sub" / "__pycache__").write_text("not a folder")  # one subpackage suffices
    env = {"XDG_CACHE_HOME": str(tmp_path / "xdg")}
    chosen = configure_numba_cache(str(pkg), env)
    assert chosen == str(tmp_path / "xdg" / "sklearn-ihgmm" / "numba")
    assert env["NUMBA_CACHE_DIR"] == chosen and os.path.isdir(chosen)
    # an unusable XDG folder (beneath a file) falls through to the next candidate
    (tmp_path / "file").write_text("")
    env = {"XDG_CACHE_HOME": str(tmp_path / "file" / "xdg")}
    chosen = configure_numba_cache(str(pkg), env)
    assert chosen is not None and not chosen.startswith(str(tmp_path / "file"))


# ------------------------------------------------------ subprocess end-to-end
@pytest.mark.slow
@pytest.mark.parametrize("prelude", ["", "import numba\n"], ids=["plain", "numba_first"])
def test_unwritable_pycache_falls_back_to_temp_dir(warm_package, tmp_path, prelude):
    """Root-proof simulation: each __pycache__ is a file, home is unusable.

    Without the fallback numba raises "cannot cache function ...: no locator
    available" at import. With numba imported first, its configuration must
    be re-read.
    """
    pkg = _copy_package(tmp_path)
    for d in _source_dirs(pkg):
        shutil.rmtree(d / "__pycache__", ignore_errors=True)
        (d / "__pycache__").write_text("a file where numba wants a folder")
    env = _env(tmp_path, HOME=str(tmp_path / "fit_script.py" / "home"))
    expected = tmp_path / "tmp" / f"sklearn-ihgmm-{os.getuid()}" / "numba"
    _seed_cache_dir(expected, warm_package.pkg, pkg)
    kernel = warm_package.kernels[0]
    assert _drop_kernel(_kernels_sub(expected, pkg), kernel)  # must be rewritten
    out = _run(tmp_path, env, prelude=prelude)
    assert out["n_components"] == 2
    assert out["cache_dir"] == str(expected)
    assert _cache_warnings(out) == []
    assert _files_of(_kernels_sub(expected, pkg), kernel), "the recompiled kernel was not cached"


def _read_only_wrapper(tmp_path, pkg):
    """How to run a subprocess that sees pkg read-only, or None with a reason."""
    if hasattr(os, "geteuid") and os.geteuid() != 0:
        for p in [pkg, *pkg.rglob("*")]:
            p.chmod(p.stat().st_mode & ~0o222)
        return (lambda cmd: cmd), None
    # root writes through chmod: try a read-only bind mount in a private mount namespace
    unshare = shutil.which("unshare")
    if unshare is None:
        return None, "running as root (chmod does not stop root) and no unshare(1)"

    def wrap(cmd):
        inner = f"mount --bind -o ro {pkg} {pkg} && exec " + " ".join(map(str, cmd))
        return [unshare, "-m", "sh", "-c", inner]

    probe = subprocess.run(wrap(["touch", str(pkg / "probe")]), capture_output=True)
    if probe.returncode == 0 or "Read-only" not in probe.stderr.decode():
        return None, (
            "running as root (chmod does not stop root) and a read-only bind "
            f"mount is not permitted here: {probe.stderr.decode().strip()}"
        )
    return wrap, None


@pytest.mark.slow
def test_read_only_package(warm_package, tmp_path):
    pkg = _copy_package(tmp_path)
    env = _env(tmp_path, HOME=str(tmp_path / "fit_script.py" / "home"))
    expected = tmp_path / "tmp" / f"sklearn-ihgmm-{os.getuid()}" / "numba"
    _seed_cache_dir(expected, warm_package.pkg, pkg)
    kernel = warm_package.kernels[0]
    assert _drop_kernel(_kernels_sub(expected, pkg), kernel)
    (tmp_path / "fit_script.py").write_text(SCRIPT)
    wrap, reason = _read_only_wrapper(tmp_path, pkg)
    try:
        if wrap is None:
            pytest.skip(reason)
        out = _run(tmp_path, env, wrap=wrap)
    finally:
        for p in [pkg, *pkg.rglob("*")]:  # let pytest clean up
            p.chmod(p.stat().st_mode | 0o200)
    assert out["n_components"] == 2
    assert out["cache_dir"] == str(expected)
    assert _cache_warnings(out) == []
    assert _files_of(_kernels_sub(expected, pkg), kernel)


@pytest.mark.slow
def test_corrupt_cache_files_are_recompiled(warm_package, tmp_path):
    pkg = _copy_package(tmp_path)
    cache = pkg / "_kernels" / "__pycache__"
    bad_index, bad_data = warm_package.kernels[:2]
    index, data = _files_of(cache, bad_index, ".nbi"), _files_of(cache, bad_data, ".nbc")
    assert index and data
    for f in index:
        f.write_bytes(b"garbage")
    for f in data:
        f.write_bytes(os.urandom(64))
    env = _env(tmp_path)
    out = _run(tmp_path, env)
    assert out["n_components"] == 2
    warned = _cache_warnings(out)
    assert warned and all("unreadable numba cache file" in w for w in warned), warned
    assert any(bad_index in w for w in warned) and any(bad_data in w for w in warned), warned
    # the files were rewritten: a second run reads them silently
    out = _run(tmp_path, env)
    assert out["n_components"] == 2
    assert _cache_warnings(out) == []
