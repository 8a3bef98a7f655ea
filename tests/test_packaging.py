"""Packaging: the oldest-versions pins of CI are pyproject.toml's lower bounds."""

import re
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11+

ROOT = Path(__file__).resolve().parents[1]


def lower_bounds():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    bounds = {}
    for requirement in project["dependencies"]:
        match = re.match(r"^([A-Za-z0-9_.-]+)\s*(?:\[.*\])?\s*>=\s*([0-9][0-9.]*)", requirement)
        assert match, f"runtime dependency without a lower bound: {requirement!r}"
        bounds[match.group(1).lower()] = match.group(2)
    return bounds


def pins():
    out = {}
    for line in (ROOT / ".ci" / "oldest.txt").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            out[name.strip().lower()] = version.strip()
    return out


def release(version):
    """``1.24`` and ``1.24.0`` are one release."""
    parts = [int(p) for p in version.split(".")]
    while parts and parts[-1] == 0:
        parts.pop()
    return tuple(parts)


def test_oldest_pins_are_the_lower_bounds():
    bounds, pinned = lower_bounds(), pins()
    assert set(pinned) == set(bounds), "pin every runtime dependency in .ci/oldest.txt"
    for name, bound in bounds.items():
        assert release(pinned[name]) == release(bound), (name, pinned[name], bound)
