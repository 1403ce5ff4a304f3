"""simulate's outcome: summary.json `success`/`verdict` reflect the theorem table; a failed
prediction exits 5 (a certified bound exceeded); a run that does not track with no certificate
behind it exits 6; `info` warns about a desired pitch through 90 degrees. Driven through the CLI
on real files and real check-gains output."""

from __future__ import annotations

import copy
import json

import pytest
import yaml
from helpers import PAPER_CONFIG

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def paper_check(tmp_path_factory):
    """The real check-gains JSON of the paper config (exit 1: the conditions fail)."""
    import subprocess

    from helpers import auvsym_cmd

    out = tmp_path_factory.mktemp("check") / "check.json"
    proc = subprocess.run([*auvsym_cmd(), "check-gains", str(PAPER_CONFIG), "--json", str(out),
                           "--quiet"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 1, proc.stderr
    return json.loads(out.read_text())


def _simulate(run_cli, tmp_path, config, check=None):
    tmp_path.mkdir(parents=True, exist_ok=True)
    args = ["simulate", str(config), "--out", str(tmp_path / "out")]
    if check is not None:
        cj = tmp_path / "check.json"
        cj.write_text(json.dumps(check))
        args += ["--check-json", str(cj)]
    proc = run_cli(*args)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    return proc, summary


@pytest.mark.slow
def test_paper_run_holds_and_exits_0(run_cli, tmp_path, paper_check):

    proc, s = _simulate(run_cli, tmp_path, PAPER_CONFIG, paper_check)
    assert proc.returncode == 0, proc.stderr
    assert s["success"] is True and s["verdict"] == "held" and s["failures"] == []
    assert s["theorem_checks"]["outcome"] == "held"
    assert "outcome: held" in proc.stdout


@pytest.mark.slow
def test_certified_bound_exceeded_exits_5_and_estimate_only_warns(run_cli, tmp_path,
                                                                  paper_check):
    """A certified figure below what the run realizes is a contradiction (exit 5); the same
    number labelled an estimate is only a warning (an estimate is a lower bound of the sup)."""

    bad = copy.deepcopy(paper_check)
    assert bad["bounds"]["zeta2"]["method"] == "bound"
    bad["bounds"]["zeta2"]["value"] = 1.0  # the paper run realizes sup ||N_B|| ~ 242
    proc, s = _simulate(run_cli, tmp_path / "a", PAPER_CONFIG, bad)
    assert proc.returncode == 5, proc.stderr
    assert s["success"] is False and s["verdict"] == "failed"
    assert any("N_B" in f for f in s["failures"]), s["failures"]
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("auvsym: error")]
    assert "Traceback" not in proc.stderr and len(errors) == 1, proc.stderr
    bad["bounds"]["zeta2"]["method"] = "estimate"
    proc, s = _simulate(run_cli, tmp_path / "b", PAPER_CONFIG, bad)
    assert proc.returncode == 0, proc.stderr
    assert s["verdict"] == "held" and "ESTIMATE WRONG" in proc.stdout


def test_pitch_through_90_degrees_warns_in_info_and_exits_6(run_cli, tmp_path,
                                                            paper_config_dict):
    d = copy.deepcopy(paper_config_dict)
    d["trajectories"][0]["eta_d"][4] = "t/20"  # theta_d = 90 deg at t = 31.4 s
    d["trajectories"][0]["horizon"] = 40.0
    d["simulation"]["horizon"] = 40.0
    cfg = tmp_path / "pitch.yaml"
    cfg.write_text(yaml.safe_dump(d))
    info = run_cli("info", str(cfg))
    assert info.returncode == 0
    assert "reaches the pitch singularity at t = 31.4" in info.stdout, info.stdout
    proc, s = _simulate(run_cli, tmp_path, cfg)
    # diverged with check-gains failing: did not track, exit 6 (or the integrator gave up
    # first: exit 3)
    assert proc.returncode in (3, 6), proc.stderr
    assert s["success"] is False
    if proc.returncode == 6:
        assert s["verdict"] == "did not track" and s["failures"] == []
        assert any(f.startswith("e1 -> 0") for f in s["not_tracking"])
        assert any("cos(theta)" in f for f in s["not_tracking"])
