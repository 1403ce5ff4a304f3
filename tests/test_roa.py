"""``auvsym roa`` and sim/roa.py: the radius of Theorem 2 (against verify.conditions.initial_y
on a problem built with the produced initial state), Clopper-Pearson (against scipy's
binomtest), reproducible directions, and the command end to end on the paper's config."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import PAPER_CONFIG
from scipy.stats import binomtest

import auvsym
from auvsym import config as cfgmod
from auvsym.cli.main import main
from auvsym.config.schema import rise_section
from auvsym.sim.montecarlo import ProblemSource, problem_for
from auvsym.sim.roa import clopper_pearson_lower, direction, radius_map_for
from auvsym.verify.conditions import initial_y

pytestmark = pytest.mark.e2e


def _s_independent(eta0, nu0) -> float:
    """s of (35d) for a problem built from the paper's config with this initial state."""
    data = yaml.safe_load(PAPER_CONFIG.read_text())
    data["initial_state"] = {"eta": [float(v) for v in eta0], "nu": [float(v) for v in nu0]}
    pb = auvsym.build_problem(cfgmod.from_dict(data, base_dir=PAPER_CONFIG.parent))
    y = initial_y(pb, None, float(pb.gains["beta"].min()), float(pb.gains["alpha"].max()))
    eig = np.linalg.eigvalsh(np.asarray(pb.vehicle.M, float))
    return y["y0_norm"] * math.sqrt(2 * max(eig.max() / 2, 1.0) / min(1.0, eig.min()))


@pytest.mark.parametrize(("k", "n"), [(0, 10), (1, 10), (5, 10), (10, 10), (37, 50), (99, 100),
                                      (3, 1000)])
def test_clopper_pearson_lower(k, n):
    # one-sided 95 % lower bound = lower end of the two-sided 90 % exact interval
    want = binomtest(k, n).proportion_ci(confidence_level=0.90, method="exact").low
    assert clopper_pearson_lower(k, n) == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_clopper_pearson_no_runs():
    assert clopper_pearson_lower(0, 0) is None


def test_radius_scaling_matches_initial_y():
    """The produced initial state's s equals the requested radius, recomputed independently on
    a problem built with that initial state; a radius below s at zero error is unreachable."""
    src = ProblemSource.of(PAPER_CONFIG)
    pb = problem_for(src)
    rm = radius_map_for(src)
    g = pb.gain_vector
    floor = rm.s_floor(g)
    ie = pb.initial_errors()
    assert rm.s_of_errors(ie["e1"], ie["e2"], g) == pytest.approx(
        _s_independent(pb.eta0, pb.nu0), rel=1e-12)
    for ri, radius in enumerate((1.001 * floor, 2500.0)):
        u = direction(11, ri, 4)
        st = rm.scale_to(radius, u, g)
        assert st is not None and st.pitch_ok
        assert st.s == pytest.approx(radius, rel=1e-9)
        assert _s_independent(st.eta0, st.nu0) == pytest.approx(radius, rel=1e-9)
        jet0 = np.asarray(pb.trajectories[0].jet_function(0.0, pb.trajectories[0].nominal_vector))
        np.testing.assert_allclose(st.eta0, jet0[:, 0] - st.e1, rtol=0, atol=1e-15)
        np.testing.assert_allclose(np.r_[st.e1, st.e2] / st.scale, u, rtol=1e-12)
    assert rm.scale_to(0.99 * floor, direction(11, 0, 0), g) is None


def test_direction_reproducible():
    a, b = direction(3, 1, 2), direction(3, 1, 2)
    assert np.array_equal(a, b) and np.linalg.norm(a) == pytest.approx(1.0, rel=1e-15)
    assert not np.array_equal(a, direction(3, 1, 3))
    assert not np.array_equal(a, direction(3, 2, 2))


@pytest.fixture(scope="module")
def check_json(tmp_path_factory) -> Path:
    """A real `auvsym check-gains --json` of the paper's config (few samples: about 10 s)."""
    path = tmp_path_factory.mktemp("check") / "check.json"
    assert main(["check-gains", str(PAPER_CONFIG), "--samples", "200", "--multistart", "1",
                 "--quiet", "--json", str(path)]) == 1  # the paper's gains fail (35)
    return path


@pytest.mark.slow
def test_roa_cli_end_to_end(tmp_path, capsys, check_json):
    check = check_json
    out = tmp_path / "roa"
    pb = problem_for(ProblemSource.of(PAPER_CONFIG))
    floor = radius_map_for(ProblemSource.of(PAPER_CONFIG)).s_floor(pb.gain_vector)
    radii = [1000.0, 1.0005 * floor, 2500.0]
    code = main(["roa", str(PAPER_CONFIG), "--samples", "3", "--horizon", "2", "--scheduler",
                 "synchronous", "--radii", ",".join(repr(r) for r in radii), "--seed", "4",
                 "--check-json", str(check), "--quiet", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "certified radius   none" in printed
    data = json.loads((out / "roa.json").read_text())
    assert data["certified_radius"] is None  # the paper's verdict fails
    assert data["scheduler"] == "synchronous"
    assert data["failed_tasks"] == [] and data["contradictions"] == []
    assert data["theorem_checked_runs"] == 0  # no certified radius: no prediction to check
    assert data["unresolved"] == [] and "no certified radius" in data["theorem_checks_note"]
    assert [r["radius"] for r in data["radii"]] == radii
    first, second, third = data["radii"]
    assert first["runs"] == 0 and "below the smallest reachable s" in first["note"]
    assert first["fraction"] is None and first["lower95"] is None
    assert second["runs"] == third["runs"] == 3
    assert set(second) >= {"radius", "runs", "converged", "fraction", "lower95",
                           "worst_final_e1"}
    check_data = json.loads(check.read_text())
    # sim/roa's radial coordinate is the paper's set-S s (reported beside the V(0) test)
    assert data["s_config"] == pytest.approx(check_data["choices"]["s_required_set_S"],
                                             rel=1e-12)
    assert data["uncertified_radius"] == check_data["choices"]["region_of_attraction_radius"]
    # runs.csv: one row per run; the convergence rule recomputed from its columns
    with open(out / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6
    R_op, thr = 1.0, 1e-3
    for r in rows:
        assert float(r["s"]) == pytest.approx(float(r["radius"]), rel=1e-9)
        rule = (r["success"] == "True" and float(r["max_z"]) <= R_op
                and float(r["final_e1_max"]) < thr)
        assert (r["converged"] == "True") == rule
        e = np.array([float(r[f"e1_0_{n}"]) for n in ("x", "y", "z", "phi", "theta", "psi")])
        u = direction(4, int(r["radius_index"]), int(r["run_index"]))
        np.testing.assert_allclose(e / np.linalg.norm(np.r_[e, [float(r[f"e2_0_{n}"]) for n in
                                                                 ("u", "v", "w", "p", "q",
                                                                  "r")]]), u[:6], rtol=1e-9)
    for ri in (1, 2):
        mine = [r for r in rows if int(r["radius_index"]) == ri]
        k = sum(r["converged"] == "True" for r in mine)
        assert data["radii"][ri]["converged"] == k
        assert data["radii"][ri]["lower95"] == pytest.approx(
            binomtest(k, 3).proportion_ci(confidence_level=0.9, method="exact").low, abs=1e-12)
        assert data["radii"][ri]["worst_final_e1"] == pytest.approx(
            max(float(r["final_e1_max"]) for r in mine), rel=1e-15)
        assert data["radii"][ri]["tracked"] == sum(
            r["success"] == "True" and float(r["final_e1_max"]) < thr for r in mine)
    with open(out / "roa.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [float(t["radius"]) for t in table] == radii
    assert (out / "roa.png").stat().st_size > 1000


@pytest.mark.slow
def test_roa_refuses_check_json_of_another_config(tmp_path, capsys, check_json):
    check = json.loads(check_json.read_text())
    data = yaml.safe_load(PAPER_CONFIG.read_text())
    rise_section(data, "gains")["ks"] = [5000] * 6
    data["vehicle"] = "nps_auv"
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump(data))
    path = tmp_path / "check2.json"
    path.write_text(json.dumps(check))
    code = main(["roa", str(other), "--samples", "1", "--scheduler", "synchronous",
                 "--check-json", str(path), "--quiet", "--out", str(tmp_path / "o")])
    assert code == 2
    assert "was made for another config" in capsys.readouterr().err
    assert not (tmp_path / "o" / "roa.json").exists()


def test_roa_output_path_errors_before_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = main(["roa", str(PAPER_CONFIG), "--samples", "1", "--scheduler", "synchronous",
                 "--out", str(blocker)])
    assert code == 2
    assert "--out" in capsys.readouterr().err
    code = main(["roa", str(PAPER_CONFIG), "--samples", "1", "--radii", "1,-2", "--out",
                 str(tmp_path / "x")])
    assert code == 2


@pytest.mark.slow
def test_theorem_task_reproduces_simulate_table(tmp_path, check_json):
    """The full diagnostic run of item 4 is `auvsym simulate --check-json`'s theorem table:
    same rows, same outcome, same failures (here for the config's own initial state)."""
    from auvsym.sim.montecarlo import KernelSettings
    from auvsym.sim.roa import certified_radius, theorem_task
    from auvsym.verify.record import CheckRecord

    src = ProblemSource.of(PAPER_CONFIG)
    pb = problem_for(src)
    check = CheckRecord.from_json(json.loads(check_json.read_text()))
    assert certified_radius(check) == (None, check.choice("region_of_attraction_radius"))
    settings = KernelSettings.resolve(pb, horizon=20.0)
    got = theorem_task((src, settings, check, "test"), (pb.eta0, pb.nu0))
    out = tmp_path / "sim"
    code = main(["simulate", str(PAPER_CONFIG), "--horizon", "20", "--check-json", str(check_json),
                 "--quiet", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    table = summary["theorem_checks"]
    assert got["outcome"] == table["outcome"]
    assert got["failures"] == table["failures"]
    assert [(r["check"], r["holds"]) for r in got["rows"]] == \
        [(r["check"], r["holds"]) for r in table["rows"]]
    assert code == {"held": 0, "failed": 5, "did not track": 6}[table["outcome"]]


@pytest.mark.slow
def test_roa_failed_task_exit_3_with_partial_results(tmp_path, capsys, monkeypatch, check_json):
    """A run that raises on every attempt: its task is reported (error text, items), the
    other runs are written, exit 3."""
    import auvsym.sim.roa as roa_mod

    real = roa_mod.run_at_radius

    def broken(source, settings, seed, ri, k, radius, gains=None, direction_index=None):
        if k == 1:
            raise FloatingPointError(f"injected failure of run {k}")
        return real(source, settings, seed, ri, k, radius, gains, direction_index)

    monkeypatch.setattr(roa_mod, "run_at_radius", broken)
    out = tmp_path / "roa"
    code = main(["roa", str(PAPER_CONFIG), "--samples", "3", "--horizon", "1", "--radii", "2000",
                 "--batch", "1", "--scheduler", "synchronous", "--check-json", str(check_json),
                 "--quiet", "--out", str(out)])
    assert code == 3
    err = capsys.readouterr().err
    assert "FloatingPointError: injected failure of run 1" in err
    data = json.loads((out / "roa.json").read_text())
    assert len(data["failed_tasks"]) == 1
    assert data["failed_tasks"][0]["items"] == [[0, 1, 2000.0]]
    assert data["failed_tasks"][0]["error"] == "FloatingPointError: injected failure of run 1"
    assert data["radii"][0]["runs"] == 2 and "1 run(s) lost" in data["radii"][0]["note"]
    with open(out / "runs.csv", newline="") as fh:
        assert [r["run_index"] for r in csv.DictReader(fh)] == ["0", "2"]


@pytest.mark.slow
def test_contradiction_reported_exit_5(tmp_path, capsys, monkeypatch, check_json):
    """The plumbing of the theorem checks (item 4). The paper's config is not certified, so
    the decision is replaced: the real check-gains result is taken as certifying radius 1890,
    and its zeta1 is lowered on purpose below the realized ||N_d|| (a certified figure
    broken). Each run inside the radius contradicts it in its full diagnostic run
    (validate's zeta1 row), with its seed and initial state; runs of 1 s have not converged
    either, which is no contradiction (Theorem 2 gives no rate: listed as unsettled); the run
    outside the radius is not checked; exit 5 after all outputs are written."""
    import auvsym.sim.roa as roa_mod

    monkeypatch.setattr(roa_mod, "certified_radius", lambda check: (1890.0, 1890.0))
    # and the verdict with it: the full diagnostic run predicts only what a holding, certain
    # verdict covers
    cert = json.loads(check_json.read_text())
    cert.update(verdict="holds", certain=True)
    cert["bounds"]["zeta1"].update(value=1e-9, bound=1e-9, method="bound")
    certified = tmp_path / "certified.json"
    certified.write_text(json.dumps(cert))
    out = tmp_path / "roa"
    code = main(["roa", str(PAPER_CONFIG), "--samples", "2", "--horizon", "1", "--radii",
                 "1889,1895", "--scheduler", "synchronous", "--check-json", str(certified),
                 "--quiet", "--out", str(out)])
    assert code == 5
    err = capsys.readouterr().err
    assert err.count("CONTRADICTION") == 2  # 2 runs x validate's zeta1 row
    data = json.loads((out / "roa.json").read_text())
    assert data["certified_radius"] == 1890.0 and data["theorem_checked_runs"] == 2
    assert data["unresolved"] == []  # both runs finished: nothing left unchecked
    assert {(c["radius_index"], c["run_index"]) for c in data["unsettled"]} == {(0, 0), (0, 1)}
    assert all("no rate" in c["reasons"][0] for c in data["unsettled"])
    cons = data["contradictions"]
    assert {(c["radius_index"], c["run_index"], c["found_by"]) for c in cons} == \
        {(0, 0, "validate"), (0, 1, "validate")}
    with open(out / "runs.csv", newline="") as fh:
        rows = {(int(r["radius_index"]), int(r["run_index"])): r for r in csv.DictReader(fh)}
    for c in cons:
        row = rows[(c["radius_index"], c["run_index"])]
        assert c["seed"] == 0 and c["s"] == pytest.approx(1889.0, rel=1e-9)
        np.testing.assert_allclose(c["e1_0"], [float(row[f"e1_0_{n}"]) for n in
                                               ("x", "y", "z", "phi", "theta", "psi")])
        assert any("zeta1" in r for r in c["reasons"])
        assert not any(r.startswith("e1 -> 0") for r in c["reasons"])
    assert (out / "roa.png").is_file() and (out / "roa.csv").is_file()
