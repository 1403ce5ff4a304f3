"""`auvsym simulate` end to end: files, exit codes, the no-compiler fallback."""

import json

import numpy as np
import pytest
from helpers import PAPER_CONFIG

from auvsym.verify.registry import DEFAULT_REGISTRY

pytestmark = pytest.mark.e2e


def _hook(key):
    v = DEFAULT_REGISTRY[key].validation
    return None if v is None else v.to_dict()


#: Hand-made check-gains results (estimates only, so no row can be a contradiction whatever
#: the run does; a real result of the paper's config costs a 26 s check); each figure carries
#: its validation hook as check-gains writes it (from the bound registry).
CHECK = {
    "record_version": 2,
    "certain": False,
    "bounds": {k: {"value": v, "method": "estimate", "estimate": v, "bound": None,
                   "validation": _hook(k)}
               for k, v in (("zeta1", 1e3), ("zeta2", 1e5), ("zeta3", 1e4), ("zeta4", 1e6),
                            ("zeta5", 1e3))},
    "conditions": [],
    "verdict": "fails",
    "choices": {"k_B": 0.25, "beta2": 0.01, "lambda1": 0.01},
}


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("AUVSYM_CACHE", str(tmp_path_factory.getbasetemp() / "auvsym-cache"))


@pytest.mark.needs_cc
def test_simulate_writes_series_summary_figures_and_table(run_cli, tmp_path):
    check = tmp_path / "check.json"
    check.write_text(json.dumps(CHECK))
    out = tmp_path / "run"
    proc = run_cli("simulate", PAPER_CONFIG, "--out", out, "--horizon", "4",
                   "--check-json", check, "--svg")
    # 4 s is too short for e1 to settle, and check-gains' verdict fails (no certificate): the
    # run did not track, exit 6 (no contradiction), outputs written
    assert proc.returncode == 6, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["failures"] == [] and s["verdict"] == "did not track"
    assert len(s["not_tracking"]) == 1 and s["not_tracking"][0].startswith("e1 -> 0"), s
    assert "theorem checks" in proc.stdout and "sup ||N_d|| <= zeta1" in proc.stdout
    for name in ("timeseries.npz", "timeseries.csv", "summary.json", "W_hat0.csv", "V_hat0.csv",
                 "fig2_tracking_errors.png", "fig2_tracking_errors.svg", "control.png",
                 "weights.png", "path3d.png"):
        assert (out / name).is_file(), name
    data = np.load(out / "timeseries.npz")
    n = data["t"].size
    assert n == 81 and data["t"][-1] == pytest.approx(4.0)
    for key in ("eta", "nu", "tau", "e1", "e2"):
        assert data[key].shape == (n, 6), key
    assert data["W_hat0"].shape == (6, 6) and data["V_hat0"].shape == (19, 5)
    assert data["W_norm"].shape == (n,) and data["V_norm"].shape == (n,)
    np.testing.assert_allclose(data["V_norm"][0], np.linalg.norm(data["V_hat0"]))
    csv = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert csv.shape == (n, 1 + 5 * 6 + 3)
    np.testing.assert_allclose(csv[:, 1:7], data["eta"], rtol=1e-9, atol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["tracking_error"]) == {"x", "y", "z", "phi", "theta", "psi"}
    assert summary["run"]["success"] and summary["run"]["compiled"]
    assert set(summary["run"]["wall_time_s"]) == {"build", "integrate"}
    assert summary["run"]["stats"]["nsteps"] > 0
    assert summary["max_W_hat_fro"] > 0 and "control_effort" in summary
    rows = summary["theorem_checks"]["rows"]
    assert any(r["check"].startswith("e1 -> 0") for r in rows)


def test_integrator_failure_exits_3_with_partial_results(run_cli, tmp_path):
    out = tmp_path / "fail"
    proc = run_cli("simulate", PAPER_CONFIG, "--out", out, "--horizon", "2", "--rtol", "1e-30",
                   "--atol", "1e-30", "--no-validate", "--no-compile")
    assert proc.returncode == 3, proc.stderr
    assert "t = 0" in proc.stderr and "Try" in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["success"] is False and summary["run"]["t_fail_s"] == 0.0
    data = np.load(out / "timeseries.npz")
    assert data["t"].tolist() == [0.0]


def test_diverging_sampled_loop_exits_6_with_partial_results(run_cli, tmp_path):
    """At 1 Hz the paper's gains destabilise the sampled loop: the state becomes non-finite,
    the discrete loop diverged (not an integrator failure) and nothing certifies it: exit 6."""
    out = tmp_path / "diverge"
    proc = run_cli("simulate", PAPER_CONFIG, "--out", out, "--mode", "sampled", "--rate", "1",
                   "--horizon", "50", "--output-dt", "2", "--no-validate", "--no-compile")
    assert proc.returncode == 6, proc.stderr
    assert "non-finite" in proc.stderr and "--rate" in proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["verdict"] == "did not track" and s["success"] is False
    data = np.load(out / "timeseries.npz")
    assert 0 < data["t"][-1] < 50 and np.all(np.isfinite(data["x"]))
    assert (out / "fig2_tracking_errors.png").is_file()


@pytest.mark.slow
def test_no_compiler_falls_back_with_one_warning(run_cli, tmp_path, monkeypatch):
    monkeypatch.setenv("AUVSYM_CC", "/nonexistent")
    out = tmp_path / "vm"
    proc = run_cli("simulate", PAPER_CONFIG, "--out", out, "--horizon", "2", "--no-validate")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("no C compiler") == 1, proc.stderr
    assert "CasADi VM" in proc.stdout
    assert json.loads((out / "summary.json").read_text())["run"]["compiled"] is False


@pytest.mark.slow
@pytest.mark.needs_cc
def test_sampled_mode_from_the_cli(run_cli, tmp_path):
    out = tmp_path / "sampled"
    proc = run_cli("simulate", PAPER_CONFIG, "--out", out, "--horizon", "2", "--mode", "sampled",
                   "--rate", "200", "--no-validate")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["mode"] == "sampled" and summary["run"]["options"]["rate"] == 200.0


def test_bad_trajectory_index_is_a_usage_error(run_cli, tmp_path):
    proc = run_cli("simulate", PAPER_CONFIG, "--out", tmp_path / "x", "--trajectory", "3")
    assert proc.returncode == 2 and "--trajectory" in proc.stderr


def test_simulate_help_lists_the_flags(run_cli):
    proc = run_cli("simulate", "--help")
    assert proc.returncode == 0
    for flag in ("--integrator", "--mode", "--rtol", "--atol", "--rate", "--horizon",
                 "--no-validate", "--svg", "--no-compile", "--out"):
        assert flag in proc.stdout


def test_config_sets_the_method_and_the_e1_check(run_cli, tmp_path, paper_config_dict,
                                                 write_config):
    """simulation.method reaches the integrator; simulation.e1_threshold the theorem table."""
    paper_config_dict["simulation"].update(method="bdf", e1_threshold=1e-9, final_window=0.5)
    cfg = write_config(paper_config_dict)
    out = tmp_path / "cfg"
    check = tmp_path / "check.json"
    check.write_text(json.dumps(None))
    proc = run_cli("simulate", cfg, "--out", out, "--horizon", "2", "--check-json", check)
    assert proc.returncode == 6, proc.stderr  # e1 above 1e-9 with no certificate: exit 6
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["method"] == "bdf"
    row = next(r for r in summary["theorem_checks"]["rows"] if r["check"].startswith("e1 -> 0"))
    assert row["predicted"] == 1e-9 and row["holds"] is False
    assert "t >= 1 s" in row["check"]
