"""Shared fixtures: the paper's config as data, and a runner for the installed CLI.

Paths (the repository, the example configs) and shared builders live in ``helpers.py``
(``from helpers import PAPER_CONFIG, EXAMPLES, ...``); this file re-exports the paths as
fixtures.

Parallel runs (pytest-xdist): every test writes under its own ``tmp_path``. The compile cache
``$AUVSYM_CACHE`` is shared by the workers: ``auvsym._casadi.compile_cache.build`` writes each
file to a temporary name in the library's folder and moves it into place with ``os.replace``
(manifest last), so two workers building the same key each get a complete library and neither
loads a half-written one.
"""

import fcntl
import json
import os
import subprocess

import pytest
import yaml
from helpers import CERTIFIED_LINEAR, EXAMPLES, PAPER_CONFIG, ROOT, auvsym_cmd

__all__ = ["EXAMPLES", "PAPER_CONFIG", "ROOT"]


@pytest.fixture(scope="session")
def certified_check(tmp_path_factory):
    """Path of the real ``auvsym check-gains --json`` of helpers.CERTIFIED_LINEAR (holds,
    certain), made once for all xdist workers (under a lock in their shared temp folder)."""
    shared = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        shared = shared.parent
    path = shared / "certified_check.json"
    with open(shared / "certified_check.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not path.exists():
            tmp = path.with_suffix(".part")
            env = {**os.environ, "AUVSYM_CACHE": str(shared / "auvsym-cache")}
            proc = subprocess.run([*auvsym_cmd(), "check-gains", str(CERTIFIED_LINEAR),
                                   "--quiet", "--json", str(tmp)], capture_output=True,
                                  text=True, env=env, timeout=900)
            assert proc.returncode == 0, proc.stdout + proc.stderr
            assert json.loads(tmp.read_text())["certain"] is True
            tmp.replace(path)
    return path


@pytest.fixture
def paper_config_dict():
    return yaml.safe_load(PAPER_CONFIG.read_text())


@pytest.fixture
def run_cli():
    def run(*args, cwd=None, timeout=600):
        return subprocess.run([*auvsym_cmd(), *map(str, args)], capture_output=True, text=True,
                              cwd=cwd, timeout=timeout)
    return run


@pytest.fixture
def write_config(tmp_path):
    def write(data, name="config.yaml"):
        p = tmp_path / name
        p.write_text(yaml.safe_dump(data, sort_keys=False))
        return p
    return write
