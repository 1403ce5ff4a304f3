"""``auvsym compare``: the rise_nn row is what ``auvsym simulate`` reports, the figures agree with
a recomputation from the simulator's own time series, the model error perturbs what it says
(closed forms on the vehicle data) and nothing else, and bad arguments exit 2 before any work.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import yaml
from helpers import EXAMPLES

import auvsym
from auvsym.model import perturb
from auvsym.model.vehicles import load_vehicle
from auvsym.sim import compare as cmp

pytestmark = pytest.mark.e2e


def _short(paper_config_dict, horizon=20.0, **sim):
    d = copy.deepcopy(paper_config_dict)
    d["simulation"] = {**d["simulation"], "horizon": horizon, **sim}
    return d


# ------------------------------------------------------------------------------ CLI, real runs
@pytest.mark.slow
def test_rise_nn_row_equals_simulate_and_figures_recompute(paper_config_dict, write_config,
                                                            run_cli, tmp_path):
    cfg = write_config(_short(paper_config_dict))
    sim_out, cmp_out = tmp_path / "sim", tmp_path / "cmp"
    r = run_cli("simulate", cfg, "--out", sim_out, "--no-validate", "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("compare", cfg, "--controllers", "rise_nn,computed_torque", "--out", cmp_out,
                "--quiet")
    assert r.returncode == 0, r.stderr
    assert "rise_nn" in r.stdout and "computed_torque" in r.stdout
    summary = json.loads((sim_out / "summary.json").read_text())
    data = json.loads((cmp_out / "compare.json").read_text())
    row = data["controllers"]["rise_nn"]
    te = summary["tracking_error"]
    dofs = ["x", "y", "z", "phi", "theta", "psi"]
    assert np.allclose(row["max_abs_e1"], [te[k]["max_abs_e1"] for k in dofs], rtol=1e-12,
                       atol=0)
    assert np.allclose(row["rms_e1"], [te[k]["rms_e1"] for k in dofs], rtol=1e-12, atol=0)
    assert row["effort"] == pytest.approx(
        summary["control_effort"]["integral_tau_squared"], rel=1e-12)
    # every other figure, recomputed here from simulate's timeseries.npz
    ts = np.load(sim_out / "timeseries.npz")
    t, e1, tau = ts["t"], ts["e1"], ts["tau"]
    fin = t >= 20.0 - 0.1 * 20.0 - 1e-9
    assert np.allclose(row["max_abs_e1_final"], np.abs(e1[fin]).max(0), rtol=1e-12)
    rms_fin = np.sqrt(np.sum((e1[fin][1:] ** 2 + e1[fin][:-1] ** 2) / 2
                             * np.diff(t[fin])[:, None], 0) / (t[fin][-1] - t[fin][0]))
    assert np.allclose(row["rms_e1_final"], rms_fin, rtol=1e-10)
    assert np.allclose(row["tv_tau"], [sum(abs(tau[k + 1, i] - tau[k, i])
                                           for k in range(len(t) - 1)) for i in range(6)],
                       rtol=1e-10)
    assert np.allclose(row["peak_abs_tau"], np.abs(tau).max(0), rtol=1e-12)
    band = paper_config_dict["simulation"]["e1_threshold"]
    for i in range(6):
        settled = None
        for k in range(len(t)):
            if all(abs(e1[j, i]) <= band for j in range(k, len(t))):
                settled = float(t[k])
                break
        assert row["settling_time_s"][i] == settled
    assert row["saturated_time_s"] is None  # the paper's vehicle has no thrusters
    # the other row is another controller, and the outputs are all there
    ct = data["controllers"]["computed_torque"]
    assert not np.allclose(ct["rms_e1"], row["rms_e1"])
    for name in ("compare.csv", "compare.md", *(f"{f}.png" for f in cmp.FIGURES)):
        assert (cmp_out / name).stat().st_size > 0
    lines = (cmp_out / "compare.csv").read_text().splitlines()
    assert [ln.split(",")[0] for ln in lines[1:]] == ["rise_nn", "computed_torque"]
    header = lines[0].split(",")
    first = dict(zip(header, lines[1].split(","), strict=True))
    assert float(first["max_abs_e1_x"]) == pytest.approx(row["max_abs_e1"][0], rel=1e-9)


def test_usage_errors_exit_2_before_any_work(paper_config_dict, write_config, tmp_path,
                                             capsys):
    from auvsym.cli.main import main

    cfg = write_config(_short(paper_config_dict))
    for args, needle in ((["--model-error", "mass=0.2,stiffness=0.1"], "`stiffness`"),
                         (["--model-error", "mass=1.5"], "`mass`"),
                         (["--seeds", "3"], "--seeds"),
                         (["--controllers", "rise_nn,lqr"], "`lqr`")):
        out = tmp_path / f"o{len(needle)}"
        code = main(["compare", str(cfg), *args, "--out", str(out), "--quiet"])
        err = capsys.readouterr().err
        assert code == 2, (args, err)
        assert needle in err and "Traceback" not in err
        assert not (out / "compare.json").exists()


# ------------------------------------------------------------------------------ model error
def test_zero_model_error_is_the_nominal_run_and_aggregates_are_right(paper_config_dict):
    prob = auvsym.build_problem(_short(paper_config_dict, horizon=30.0))
    nominal = cmp.compare(prob, ["computed_torque"], keep_series=False)
    zero = cmp.compare(prob, ["computed_torque"], model_error=perturb.ModelErrorSpec(0, 0),
                       seeds=1, keep_series=False)
    a, b = nominal.rows["computed_torque"], zero.rows["computed_torque"]
    assert a["rms_e1"] == b["rms_e1"] and a["effort"] == b["effort"]
    spec = perturb.ModelErrorSpec(mass=0.2, damping=0.3)
    res = cmp.compare(prob, ["computed_torque"], model_error=spec, seeds=2, keep_series=False)
    row = res.rows["computed_torque"]
    per = row["per_seed"]
    assert len(per) == 2 and res.seeds == [0, 1]
    assert row["max_abs_e1"] == [max(p["max_abs_e1"][i] for p in per) for i in range(6)]
    assert row["mean"]["effort"] == pytest.approx(np.mean([p["effort"] for p in per]))
    for s, plant in zip(res.seeds, res.plants, strict=True):
        assert plant["mass"] == perturb.draw(spec, s).mass
    # the nominal model no longer cancels the plant: the steady error of computed torque grows
    assert min(p["max_abs_e1_final"][0] for p in per) > 10 * a["max_abs_e1_final"][0]


def test_perturbation_closed_forms_on_the_vehicle_data():
    nps, rov = load_vehicle("nps_auv"), load_vehicle("bluerov2_heavy")
    one = perturb.Perturbation(0, 1.0, 1.0, 1.0, (1.0,) * 6)

    def build(name, p):
        data, where = perturb.vehicle_data(name)
        from auvsym.model.vehicles import vehicle_from_mapping
        return vehicle_from_mapping(perturb.perturb_data(data, p, where), where)

    rng = np.random.default_rng(3)
    nu, eta = rng.uniform(-0.5, 0.5, 6), rng.uniform(-0.3, 0.3, 6)
    for v in (nps, rov):
        same = build(v.name, one)
        assert np.array_equal(same.M, v.M) and np.array_equal(same.n(nu, eta), v.n(nu, eta))
    # derivatives form: m = W / g, so mass x 1.1 adds 0.1 m to the translational block only
    m = 53400.0 / 9.81
    dM = build("nps_auv", perturb.Perturbation(0, 1.1, 1.0, 1.0, (1.0,) * 6)).M - nps.M
    assert np.allclose(dM[0:3, 0:3], 0.1 * m * np.eye(3), rtol=1e-12)
    assert np.allclose(dM[3:, 3:], 0.0, atol=1e-9)
    dI = build("nps_auv", perturb.Perturbation(0, 1.0, 1.3, 1.0, (1.0,) * 6)).M - nps.M
    I_o = np.array([[2038.0, 13.58, 13.58], [13.58, 13587.0, 13.58], [13.58, 13.58, 13587.0]])
    assert np.allclose(dI[3:, 3:], 0.3 * I_o, rtol=1e-12) and np.allclose(dI[0:3], 0.0)
    dA = build("nps_auv", perturb.Perturbation(0, 1.0, 1.0, 0.8, (1.0,) * 6)).M - nps.M
    assert np.allclose(dA, -0.2 * nps.M_A, rtol=1e-12, atol=1e-9)
    # damping of row X doubled: n changes in X only, by twice what 1.5 changes it
    n0 = nps.n(nu, eta)
    d15 = build("nps_auv", perturb.Perturbation(0, 1, 1, 1, (1.5, 1, 1, 1, 1, 1))).n(nu, eta)
    d20 = build("nps_auv", perturb.Perturbation(0, 1, 1, 1, (2.0, 1, 1, 1, 1, 1))).n(nu, eta)
    assert abs(d15[0] - n0[0]) > 1e-3 and np.allclose((d15 - n0)[1:], 0, atol=1e-9)
    assert d20[0] - n0[0] == pytest.approx(2 * (d15[0] - n0[0]), rel=1e-9)
    # fossen form: M = diag(m, m, m, I) + diag(a) from the file (r_g = 0), D scaled per DOF
    f = (1.0, 0.9, 1.2, 0.8, 1.1, 1.3)
    p = perturb.Perturbation(0, 1.15, 0.9, 1.25, f)
    w = build("bluerov2_heavy", p)
    a = np.array([6.36, 7.12, 18.68, 0.189, 0.135, 0.222])
    rb = np.array([13.5, 13.5, 13.5, 0.26, 0.23, 0.37]) * np.array([1.15] * 3 + [0.9] * 3)
    assert np.allclose(w.M, np.diag(rb + 1.25 * a), rtol=1e-12)
    dl = np.array([13.7, 0.0, 33.0, 0.0, 0.8, 0.0]) * f
    dq = np.array([141.0, 217.0, 190.0, 1.19, 0.47, 1.5]) * f
    assert np.allclose(w.D(nu), np.diag(dl + dq * np.abs(nu)), rtol=1e-12)
    # weight and buoyancy scale together: g(eta) keeps the nominal W - B ratio
    g_nom, g_new = rov.n(np.zeros(6), eta), w.n(np.zeros(6), eta)
    assert np.allclose(g_new, 1.15 * g_nom, rtol=1e-12, atol=1e-12)


def test_perturbed_plants_are_seeded_and_spd():
    spec = perturb.parse_model_error("mass=0.2, damping=0.3")
    assert spec == perturb.ModelErrorSpec(0.2, 0.3)
    a = perturb.perturbed_vehicle("nps_auv", spec, 4)
    b = perturb.perturbed_vehicle("nps_auv", spec, 4)
    c = perturb.perturbed_vehicle("nps_auv", spec, 5)
    assert np.array_equal(a.vehicle.M, b.vehicle.M) and not np.array_equal(a.vehicle.M,
                                                                            c.vehicle.M)
    p = a.perturbation
    assert all(0.8 <= x <= 1.2 for x in (p.mass, p.inertia, p.added_mass))
    assert all(0.7 <= x <= 1.3 for x in p.damping)
    assert min(a.M_eigenvalues) > 0
    assert np.allclose(np.sort(np.linalg.eigvalsh(a.vehicle.M)), a.M_eigenvalues)


# ------------------------------------------------------------------------------ thrusters
def test_saturation_time_on_the_thruster_vehicle():
    """PID's derivative kick at t = 0 saturates the BlueROV2's horizontal thrusters; the time
    is recomputed from tau through the Moore-Penrose inverse of B (identity weights)."""
    d = yaml.safe_load((EXAMPLES["bluerov2_heavy"]).read_text())
    d["simulation"]["horizon"] = 2.0
    prob = auvsym.build_problem(d)
    res = cmp.compare(prob, ["pid"], output_dt=0.002)
    rec = res.runs[0]
    s = rec.series
    assert s is not None
    B = np.asarray(prob.plant.B, float)
    T = prob.plant.thrusters
    u = s["tau"] @ np.linalg.pinv(B).T
    out = np.any((u < T.u_min - 1e-9) | (u > T.u_max + 1e-9), axis=1)
    expect = float(np.sum(np.diff(s["t"], prepend=0.0)[out]))
    assert expect > 0
    assert rec.figures["saturated_time_s"] == pytest.approx(expect, abs=1e-9)


def test_a_diverging_run_is_reported_and_exits_3(paper_config_dict, write_config, tmp_path,
                                                 capsys):
    """PID with absurd gains at 20 Hz blows up; the files are written, the row says so, the
    other controller's row is intact, and the command ends with exit 3."""
    from auvsym.cli.main import main

    cfg = write_config(_short(paper_config_dict, horizon=2.0, mode="sampled", rate=20.0))
    settings = tmp_path / "settings.yaml"
    settings.write_text("pid: {kp: 1.0e7, kd: 1.0e7}\n")
    out = tmp_path / "out"
    code = main(["compare", str(cfg), "--controllers", "rise,pid", "--settings", str(settings),
                 "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 3 and "pid" in err and "non-finite" in err
    data = json.loads((out / "compare.json").read_text())
    assert data["success"] is False and len(data["failures"]) == 1
    assert data["controllers"]["pid"]["success"] is False
    assert data["controllers"]["pid"]["t_end_s"] < 2.0
    assert data["controllers"]["rise"]["success"] is True
    assert data["controllers"]["rise"]["t_end_s"] == pytest.approx(2.0)
