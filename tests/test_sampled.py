"""The sampled loop's necessary condition (verify/sampled.py, docs/derivation.md D12) against
independent computations, and what a prediction is (simulate exit 5 / 6, roa exit 6).

The condition is checked against (1) the spectral radius of the exact zero-order-hold map of
the per-axis linear loop, computed here with a matrix exponential, and (2) the flown discrete
controller step itself: the linear test vehicle sampled just below and just above the
predicted rate diverges and converges."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import CERTIFIED_LINEAR, EXAMPLES, TOY_VEHICLE
from scipy.linalg import expm

import auvsym
from auvsym import config as cfgmod
from auvsym.config.schema import rise_section
from auvsym.sim import simulate
from auvsym.verify.record import CheckRecord
from auvsym.verify.sampled import fast_mode_limit, rate_needed, sampled_condition

pytestmark = pytest.mark.e2e

LINEAR = EXAMPLES["linear_hold"]
#: a certified config whose sampled-loop condition fails at low rates (5 Hz); conftest's
#: ``certified_check`` is its real check-gains JSON
CERTIFIED = CERTIFIED_LINEAR
TOY = TOY_VEHICLE


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("AUVSYM_CACHE", str(tmp_path_factory.getbasetemp() / "auvsym-cache"))


def _zoh_spectral_radius(m, d, K, alpha, k1, h) -> float:
    """The per-axis linear loop sampled as the code does it (tau = K e2 + v held over h, the
    plant m nu_dot = tau - d nu integrated exactly, v advanced by one Euler step), at station
    keeping: the spectral radius of its one-sample map of (eta, nu, v)."""
    # continuous plant with tau as an input: x = (eta, nu)
    A = np.array([[0.0, 1.0], [0.0, -d / m]])
    B = np.array([[0.0], [1.0 / m]])
    big = np.zeros((3, 3))
    big[:2, :2], big[:2, 2:] = A * h, B * h
    E = expm(big)
    Ad, Bd = E[:2, :2], E[:2, 2:]
    C = np.array([[-k1, -1.0]])  # e2 = k1 e1 - nu with e1 = -eta
    Phi = np.zeros((3, 3))
    Phi[:2, :2] = Ad + Bd @ (K * C)
    Phi[:2, 2:] = Bd
    Phi[2, :2] = (h * K * alpha * C).ravel()
    Phi[2, 2] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))


def test_condition_matches_the_exact_linear_zoh_loop():
    """The fast-mode limit 4 / (2 - alpha dt) is where the spectral radius of the exact
    sampled linear loop (damping included, which the derivation drops) crosses 1."""
    m, d, alpha, k1 = 2.0, 3.0, 1.5718713510869504, 0.25
    for K in (32.0, 2000.0, 2.0e5):
        f = rate_needed(K / m, alpha)
        assert K / m / f == pytest.approx(fast_mode_limit(alpha / f), rel=1e-12)
        rho_below = _zoh_spectral_radius(m, d, K, alpha, k1, 1 / (0.99 * f))
        rho_above = _zoh_spectral_radius(m, d, K, alpha, k1, 1 / (1.01 * f))
        assert rho_below > 1.0 > rho_above, (K, rho_below, rho_above)
        # and the crossing itself, by bisection on the rate, within 1 % (the damping's share)
        lo, hi = 0.5 * f, 2.0 * f
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if _zoh_spectral_radius(m, d, K, alpha, k1, 1 / mid) > 1 \
                else (lo, mid)
        assert hi == pytest.approx(f, rel=1e-2), (K, hi, f)


def test_condition_on_the_certified_linear_config():
    pb = auvsym.build_problem(CERTIFIED)
    sc = sampled_condition(pb)
    lam = (float(pb.gains["ks"][0]) + 1.0) / 2.0  # M = 2 I
    assert sc["rate"] == 1000.0 and sc["dt"] == 1e-3 and sc["mode"] == "continuous"
    assert sc["lambda"] == pytest.approx([lam] * 6, rel=1e-12)
    assert sc["fast_mode"] == pytest.approx(lam * 1e-3, rel=1e-12)
    assert sc["limit"] == pytest.approx(4 / (2 - float(pb.gains["alpha"].max()) * 1e-3))
    assert sc["holds"] is True and sc["margin"] == pytest.approx(sc["limit"] - sc["fast_mode"])
    assert "NECESSARY" in sc["method"] and "not a certificate" in sc["method"].lower()
    low = sampled_condition(pb, 5.0)
    assert low["holds"] is False and low["rate_needed"] == pytest.approx(sc["rate_needed"])


@pytest.mark.parametrize("factor", [0.99, 1.01])
def test_the_flown_step_diverges_and_converges_where_the_condition_says(factor):
    """The linear test vehicle with k_s = 1999 (lambda = 1000 /s, limit near 499 Hz), run by
    the sampled loop (the exported controller step, tau held, RK4 plant) at 1 % below and
    above the predicted rate for 2 s."""
    pb = auvsym.build_problem(CERTIFIED).with_gains(ks=np.full(6, 1999.0))
    need = sampled_condition(pb)["rate_needed"]
    assert need == pytest.approx(499.2, rel=1e-3)
    rate = factor * need
    sc = sampled_condition(pb, rate)
    res = simulate(pb, mode="sampled", rate=rate, horizon=2.0, output_dt=0.01, compile=False)
    e2 = np.abs(np.asarray(res.series()["e2"]))
    start = e2[0].max()
    diverged = not res.success or not np.all(np.isfinite(e2)) or e2.max() > 100 * start
    converged = res.success and e2.max() <= 1.01 * start and e2[-1].max() < start
    assert sc["holds"] is (factor > 1)
    assert (diverged, converged) == ((True, False) if factor < 1 else (False, True)), \
        (factor, e2.max(), start)


def test_check_gains_reports_the_section(certified_check):
    from auvsym.verify import report as rep

    d = json.loads(certified_check.read_text())
    sc = d["sampled"]
    assert set(sc) >= {"rate", "dt", "fast_mode", "limit", "holds", "margin", "method", "mode"}
    assert sc["holds"] is True and sc["mode"] == "continuous" and sc["rate"] == 1000.0
    text = rep.terminal(d)
    assert "Sampled controller at 1000 Hz" in text and "NECESSARY" in text
    assert "outside the certificate" not in text
    # the same certified result at a rate the condition fails: said plainly, in both reports
    pb = auvsym.build_problem(CERTIFIED)
    d["sampled"] = sampled_condition(pb, 5.0)
    line = "certified in continuous time; at 5 Hz the controller is outside the certificate"
    assert line in rep.terminal(d) and line in rep.markdown(d)


def _certified_copy(tmp_path: Path, **simulation) -> Path:
    """CERTIFIED in tmp_path (its vehicle file beside it, so the
    check-gains JSON of the original still matches) with `simulation` entries replaced."""
    (tmp_path / "vehicles").mkdir(parents=True, exist_ok=True)
    shutil.copy(TOY, tmp_path / "vehicles" / TOY.name)
    data = yaml.safe_load(CERTIFIED.read_text())
    data["simulation"].update(simulation)
    out = tmp_path / "certified.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def test_a_certified_figure_below_the_run_exits_5_naming_it(run_cli, tmp_path, certified_check):
    """The real check-gains JSON with zeta1 (a certified bound) lowered below the realized
    sup ||N_d||: the one contradiction, exit 5, and the row says BOUND VIOLATED."""
    d = json.loads(certified_check.read_text())
    assert d["verdict"] == "holds" and d["certain"] is True
    z1 = d["bounds"]["zeta1"]
    assert z1["method"] in ("bound", "exact")
    z1["value"] = 0.5 * z1["value"]  # the run realizes ~ 0.9999 of it
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    out = tmp_path / "run"
    proc = run_cli("simulate", CERTIFIED, "--out", out, "--check-json", bad, "--quiet")
    assert proc.returncode == 5, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["verdict"] == "failed" and len(s["failures"]) == 1, s["failures"]
    assert "zeta1" in s["failures"][0] and "zeta1" in proc.stderr
    assert "BOUND VIOLATED" in proc.stdout


def test_a_figure_over_0_T_is_not_held_to_the_run_after_T(run_cli, tmp_path, certified_check):
    """The same lowered zeta1 as a figure over [0, 1e-9] only (its t_domain): the run's N_d
    exceeds it only after that, where the figure says nothing, so no contradiction (exit 0);
    the same value marked for every t >= 0 is one (exit 5, the test above)."""
    d = json.loads(certified_check.read_text())
    z1 = d["bounds"]["zeta1"]
    z1["value"] = 0.5 * z1["value"]
    z1["t_domain"] = "[0, 1e-09]"
    short = tmp_path / "short.json"
    short.write_text(json.dumps(d))
    out = tmp_path / "run"
    proc = run_cli("simulate", CERTIFIED, "--out", out, "--check-json", short, "--quiet")
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert not any("zeta1" in f for f in s["failures"])
    assert "BOUND VIOLATED" not in proc.stdout


def test_a_not_applicable_row_never_says_bound_violated(tmp_path, certified_check):
    """Outside the region the figures do not apply: a realized value above a certified figure
    is listed as not applicable, never as a violated bound, and is no failure."""
    from auvsym.sim import outputs, validate

    data = yaml.safe_load(CERTIFIED.read_text())
    data["vehicle"] = str(TOY)
    data["region"]["R_op"] = 1e-3  # the run starts outside it
    pb = auvsym.build_problem(cfgmod.from_dict(data, base_dir=CERTIFIED.parent))
    res = simulate(pb, horizon=2.0, compile=False)
    d = json.loads(certified_check.read_text())
    d["bounds"]["zeta1"]["value"] = 1e-9
    series = outputs.time_series(res)
    # with the certified verdict, leaving the region is itself the contradiction (the run is
    # continuous and covered); zeta1's row is not one: the figure does not apply there
    for verdict, outcome in (("holds", "failed"), ("fails", "did not track")):
        d["verdict"] = verdict
        table = validate.validate(res, series, CheckRecord.from_json(d), check_source="test")
        row = next(r for r in table["rows"] if "zeta1" in r["check"])
        assert row["holds"] is False and row["applies"] is False
        assert "not applicable" in row["note"] and "BOUND VIOLATED" not in row["note"]
        assert not any("BOUND VIOLATED" in w for w in table["warnings"])
        assert not any("zeta1" in f for f in table["failures"])
        assert any("zeta1" in u for u in table["not_applicable"])
        assert table["outcome"] == outcome
        assert bool(table["failures"]) is (verdict == "holds")
        assert any(u.startswith("max ||z|| <= R_op") for u in table["not_tracking"])


def _absurd_config(tmp_path: Path) -> Path:
    """examples/linear_hold.yaml with k_s = 1e4 sampled at 50 Hz (its fast mode needs about
    2500 Hz) for 1 s, and few check-gains samples."""
    data = yaml.safe_load(LINEAR.read_text())
    data["vehicle"] = str(TOY)
    rise_section(data, "gains")["ks"] = 1.0e4
    data["estimation"] = {"samples": 100, "seed": 0, "multistart": 1}
    data["simulation"].update(mode="sampled", rate=50.0, horizon=1.0, output_dt=0.02)
    cfg = tmp_path / "absurd.yaml"
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    return cfg


def _assert_did_not_track(proc, out: Path) -> dict:
    assert proc.returncode == 6, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["verdict"] == "did not track" and s["failures"] == [] and s["not_tracking"]
    assert s["success"] is False
    assert "did not track" in proc.stderr and "BOUND VIOLATED" not in proc.stdout
    assert s["theorem_checks"]["sampled"]["holds"] is False
    return s


def test_a_bound_exceeded_inside_the_region_is_still_violated(certified_check):
    """A run that is outside the region for part of the time: the samples inside it are still
    held to the figures. Above the figure there: BOUND VIOLATED, a failure; above it only
    outside: not applicable."""
    from auvsym.sim import outputs, validate

    data = yaml.safe_load(CERTIFIED.read_text())
    data["vehicle"] = str(TOY)
    pb = auvsym.build_problem(cfgmod.from_dict(data, base_dir=CERTIFIED.parent))
    res = simulate(pb, horizon=2.0, compile=False)
    series = outputs.time_series(res)
    zn, nd = series["z_norm"], np.linalg.norm(series["N_d"], axis=1)
    data["region"]["R_op"] = float(0.9 * zn[0])  # the first samples are outside, then inside
    pb = auvsym.build_problem(cfgmod.from_dict(data, base_dir=CERTIFIED.parent))
    res = simulate(pb, horizon=2.0, compile=False)
    series = outputs.time_series(res)
    inside = series["z_norm"] <= pb.region.R_op
    assert 0 < inside.sum() < inside.size
    d = json.loads(certified_check.read_text())
    d["verdict"] = "fails"  # no certificate: leaving the region alone is no failure
    for value, violated in ((0.5 * nd[inside].max(), True),
                            (0.5 * (nd[inside].max() + nd.max()), False)):
        if not nd[inside].max() < value < nd.max() and not violated:
            continue  # N_d peaks inside the region: no value separates the two cases
        d["bounds"]["zeta1"]["value"] = float(value)
        table = validate.validate(res, series, CheckRecord.from_json(d), check_source="test")
        row = next(r for r in table["rows"] if "zeta1" in r["check"])
        assert row["holds"] is False
        assert ("BOUND VIOLATED" in row["note"]) is violated
        assert any("zeta1" in f for f in table["failures"]) is violated
        assert (row.get("applies") is False) is (not violated)


def test_a_diverged_run_without_check_gains_results_exits_6(run_cli, tmp_path):
    """Absurd gains sampled far below the fast mode's rate, with no check-gains results (JSON
    null): the run diverges, nothing predicted otherwise: exit 6, "did not track"."""
    none = tmp_path / "none.json"
    none.write_text("null")
    out = tmp_path / "run"
    proc = run_cli("simulate", _absurd_config(tmp_path), "--out", out, "--check-json", none,
                   "--quiet")
    _assert_did_not_track(proc, out)


@pytest.mark.slow
def test_a_diverged_run_without_a_certificate_exits_6(run_cli, tmp_path):
    """The same without --check-json: simulate runs check-gains itself, which does not
    certify these gains (about 40 s on a loaded 2-core machine)."""
    out = tmp_path / "run"
    proc = run_cli("simulate", _absurd_config(tmp_path), "--out", out, "--quiet")
    s = _assert_did_not_track(proc, out)
    assert s["theorem_checks"]["verdict"] == "fails"


def test_certified_run_sampled_outside_the_certificate_exits_6(run_cli, tmp_path,
                                                               certified_check):
    """The certified linear config sampled at 5 Hz (its fast mode needs 7.06 Hz) with its real
    check-gains JSON: not a contradiction but "outside the certificate (sampled at 5 Hz)"."""
    cfg = _certified_copy(tmp_path, mode="sampled", rate=5.0, horizon=4.0)
    out = tmp_path / "run"
    proc = run_cli("simulate", cfg, "--out", out, "--check-json", certified_check, "--quiet")
    assert proc.returncode == 6, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["verdict"] == "outside the certificate" and s["failures"] == []
    assert s["verdict_detail"] == "outside the certificate (sampled at 5 Hz)"
    assert "outside the certificate (sampled at 5 Hz)" in proc.stdout
    assert "BOUND VIOLATED" not in proc.stdout


def test_roa_sampled_runs_inside_the_certified_radius_exit_6(tmp_path, capsys,
                                                             certified_check):
    """roa in sampled mode at 5 Hz: every run inside the certified radius diverges; they are
    counted and named "outside the certificate (sampled at 5 Hz)", exit 6, no
    contradiction."""
    from auvsym.cli.main import main

    cfg = _certified_copy(tmp_path, mode="sampled", rate=5.0)
    cert = json.loads(certified_check.read_text())["choices"]["region_of_attraction_radius"]
    out = tmp_path / "roa"
    code = main(["roa", str(cfg), "--samples", "3", "--horizon", "2", "--radii",
                 f"{0.9 * cert!r}", "--scheduler", "synchronous", "--check-json",
                 str(certified_check), "--quiet", "--out", str(out)])
    assert code == 6
    captured = capsys.readouterr()
    data = json.loads((out / "roa.json").read_text())
    assert data["certified_radius"] == pytest.approx(cert)
    assert data["contradictions"] == [] and len(data["outside_certificate"]) == 3
    assert data["outside_certificate_label"] == "outside the certificate (sampled at 5 Hz)"
    assert data["radii"][0]["converged"] == 0 and data["radii"][0]["outside_certificate"] == 3
    assert data["sampled_condition"]["holds"] is False
    assert "outside the certificate (sampled at 5 Hz): 3 run(s)" in captured.out
    assert captured.err.count("outside the certificate (sampled at 5 Hz): run") == 3
    assert "3 run(s) inside the certified radius did not converge" in captured.err


def test_roa_sampled_inside_radius_that_converge_exit_0(tmp_path, capsys, certified_check):
    """The same at 200 Hz, where the runs converge: nothing outside the certificate, exit 0."""
    from auvsym.cli.main import main

    cfg = _certified_copy(tmp_path, mode="sampled", rate=200.0)
    cert = json.loads(certified_check.read_text())["choices"]["region_of_attraction_radius"]
    out = tmp_path / "roa"
    code = main(["roa", str(cfg), "--samples", "2", "--horizon", "20", "--radii",
                 f"{0.5 * cert!r}", "--scheduler", "synchronous", "--check-json",
                 str(certified_check), "--quiet", "--out", str(out)])
    data = json.loads((out / "roa.json").read_text())
    assert code == 0, data["outside_certificate"]
    assert data["outside_certificate"] == [] and data["radii"][0]["converged"] == 2
    assert data["sampled_condition"]["holds"] is True
