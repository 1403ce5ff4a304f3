"""The wheel holds the tree: every module of auvsym/, verify/ and sim/ under the name it is
imported by (verify/ and sim/ install as auvsym.verify and auvsym.sim through the
``package-dir`` of pyproject.toml), and the package data.

The wheel is built by ``pip wheel . --no-deps`` at the root of a copy of the source tree (build
artefacts of an earlier build in the working tree, such as ``build/lib``, cannot leak into it).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import pytest
from helpers import ROOT

pytestmark = pytest.mark.e2e

#: source folder -> the package it installs as
SOURCES = {"auvsym": "auvsym", "verify": "auvsym/verify", "sim": "auvsym/sim"}
_NOT_SOURCE = (".venv", ".git", "build", "*.egg-info", "__pycache__", ".hypothesis",
               ".pytest_cache", ".ruff_cache", ".mypy_cache", ".auvsym_cache", "run", "dist")


def expected_wheel_files() -> set[str]:
    """Every file of the three source folders (modules and package data) by its installed
    path."""
    out = set()
    for folder, package in SOURCES.items():
        for path in (ROOT / folder).rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
                out.add(f"{package}/{path.relative_to(ROOT / folder).as_posix()}")
    return out


def test_expected_files_cover_modules_and_package_data():
    """The expected list itself: the three folders' modules and the data files."""
    want = expected_wheel_files()
    assert {"auvsym/__init__.py", "auvsym/verify/__init__.py", "auvsym/sim/__init__.py",
            "auvsym/verify/bounds/__init__.py", "auvsym/sim/closed_loop.py", "auvsym/py.typed",
            "auvsym/model/vehicles/data/bluerov2_heavy.yaml",
            "auvsym/export/templates/Makefile.in"} <= want
    assert not any(n.startswith(("verify/", "sim/")) for n in want)


@pytest.mark.slow
def test_wheel_holds_every_module_and_data_file(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*_NOT_SOURCE))
    dist = tmp_path / "dist"
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "-q",
                           "-w", str(dist)], cwd=src, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    wheels = sorted(dist.glob("auvsym-*.whl"))
    assert len(wheels) == 1, wheels
    with zipfile.ZipFile(wheels[0]) as zf:
        names = {n for n in zf.namelist() if not n.endswith("/")}
    shipped = {n for n in names if ".dist-info/" not in n}
    want = expected_wheel_files()
    assert sorted(want - shipped) == [], "in the tree, missing from the wheel"
    assert sorted(shipped - want) == [], "in the wheel, not in the tree"
    entry = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    with zipfile.ZipFile(wheels[0]) as zf:
        assert "auvsym = auvsym.cli.main:main" in zf.read(entry).decode()
