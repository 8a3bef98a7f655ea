"""The private scikit-learn and numba API goes through _compat, within the tested range."""

import os
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

import sklearn_ihgmm

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "sklearn_ihgmm"
# the dependencies whose private names the package uses (through _compat only)
PRIVATE_API_USERS = ("scikit-learn", "numba")


def requirements():
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    block = re.search(r"^dependencies = \[(.*?)^\]", text, re.S | re.M).group(1)
    reqs = [Requirement(m) for m in re.findall(r'^\s*"([^"]+)"', block, re.M)]
    return {r.name: r for r in reqs}


@pytest.mark.parametrize("name", PRIVATE_API_USERS)
def test_installed_version_is_within_the_tested_range(name):
    req = requirements()[name]
    uppers = [s for s in req.specifier if s.operator == "<"]
    assert uppers, f"{name} needs an upper bound in pyproject.toml: its private API is used"
    installed = Version(version(name))
    assert installed in req.specifier, (
        f"{name} {installed} is outside the range sklearn-ihgmm is tested with "
        f"({req.specifier}, pyproject.toml). Check the private names in "
        "sklearn_ihgmm/_compat.py against this release, run the tests, then widen the range."
    )


def test_private_api_is_imported_only_in_compat():
    private = re.compile(
        r"^\s*(from|import)\s+(sklearn(\.\w+)*\.(_\w+)|numba\.core)|"
        r"^\s*from\s+sklearn(\.\w+)*\s+import\s+.*\b_[a-z]\w*",
        re.M,
    )
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        if path.name == "_compat.py":
            continue
        for match in private.finditer(path.read_text(encoding="utf-8")):
            offenders.append(f"{path.relative_to(ROOT)}: {match.group(0).strip()}")
    assert not offenders, "import these through sklearn_ihgmm._compat:\n" + "\n".join(offenders)


def test_compat_names_work():
    from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
    from sklearn_ihgmm._compat import (
        InvalidParameterError,
        check_feature_names_in,
        numba_cache_file_class,
    )

    with pytest.raises(InvalidParameterError):
        IHGaussianMixture(max_iter=0).fit([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    est = DepthMapTransformer(1.0, 1.0, 0.0, 0.0).fit([[1.0, 2.0]])
    assert list(check_feature_names_in(est)) == ["x0", "x1"]
    cls = numba_cache_file_class()  # the corrupt-cache guard wraps its loaders
    assert cls is not None and hasattr(cls, "_load_index") and hasattr(cls, "_load_data")


_LAZY = """
import sys
import sklearn_ihgmm
before = "sklearn" in sys.modules
model = sklearn_ihgmm.IHGaussianMixture()
from sklearn_ihgmm import *  # noqa: F403
print(before, "sklearn" in sys.modules, sklearn_ihgmm.io.MAX_PIXELS > 0, AIC.__name__)
"""


def test_import_is_lazy_and_every_public_name_resolves():
    """``import sklearn_ihgmm`` imports no scikit-learn (the first run starts its parallel
    compile sooner); a public name or a submodule imports it on first use."""
    out = subprocess.run(
        [sys.executable, "-c", _LAZY],
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True", "True", "AIC"]
    for name in sklearn_ihgmm.__all__:
        assert getattr(sklearn_ihgmm, name) is not None
    assert set(sklearn_ihgmm.__all__) <= set(dir(sklearn_ihgmm))
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        sklearn_ihgmm.no_such_name  # noqa: B018
