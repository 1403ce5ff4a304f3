"""The plant with thrusters and an ocean current: B sat(u) reaches the vehicle, the applied
wrench stays in the attainable set along a saturated closed-loop run, the scaled rule keeps the
wrench's direction, and a current drags a vehicle at rest along with it."""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np
import pytest
from helpers import EXAMPLES

import auvsym
from auvsym.config.schema import rise_section
from auvsym.errors import ConfigError
from auvsym.model.disturbance import Disturbance
from auvsym.model.vehicles import load_vehicle
from auvsym.plant import Plant
from auvsym.sim import outputs, simulate

pytestmark = pytest.mark.e2e

ROV_GAINS = {"k1": [2] * 6, "ks": [500, 500, 500, 50, 50, 50], "alpha": [2] * 6,
             "beta": [2, 2, 2, 0.2, 0.2, 0.2]}


def _rov_config(paper, eta_d, horizon=10.0, **sim):
    d = copy.deepcopy(paper)
    d["vehicle"] = "bluerov2_heavy"
    d["controller"]["settings"]["gains"] = ROV_GAINS
    rise_section(d, "network").update(Gamma1=10, Gamma2=1, W_B=1e4, V_B=1e3)
    d["trajectories"][0].update(eta_d=eta_d, horizon=horizon)
    d["initial_state"] = {"eta": [0] * 6, "nu": [0] * 6}
    d["simulation"].update(horizon=horizon, mode="sampled", rate=500.0, **sim)
    return d


def _wrench(plant, tau):
    t = ca.SX.sym("tau", 6)
    u_cmd, u = plant.thrust(t)
    f = ca.Function("w", [t], [u_cmd, u, plant.applied(t)])
    return [np.asarray(a).ravel() for a in f(tau)]


def test_applied_wrench_is_B_sat_u_and_scaling_keeps_direction():
    veh = load_vehicle("bluerov2_heavy")
    B, T = veh.allocation_matrix, veh.thrusters
    scaled = Plant(veh, Disturbance.none())
    clipped = Plant(veh, Disturbance.none(), allocation="clip")
    small = np.array([5.0, -3.0, 2.0, 0.1, -0.1, 0.2])
    u_cmd, u, tau_a = _wrench(scaled, small)
    np.testing.assert_allclose(tau_a, small, rtol=1e-12, atol=1e-12)  # attainable: exact
    np.testing.assert_allclose(B @ u, tau_a, rtol=1e-12, atol=1e-12)
    big = np.array([400.0, 150.0, -300.0, 5.0, -5.0, 8.0])  # far outside the thrust box
    u_cmd, u, tau_a = _wrench(scaled, big)
    assert np.all(u >= T.u_min - 1e-12) and np.all(u <= T.u_max + 1e-12)
    assert np.any(np.isclose(u, T.u_min) | np.isclose(u, T.u_max))  # on the boundary
    cos = tau_a @ big / (np.linalg.norm(tau_a) * np.linalg.norm(big))
    assert cos == pytest.approx(1.0, abs=1e-12)  # same direction, shorter
    _, u_c, tau_c = _wrench(clipped, big)
    np.testing.assert_allclose(u_c, np.clip(u_cmd, T.u_min, T.u_max), rtol=1e-12)
    np.testing.assert_allclose(tau_c, B @ u_c, rtol=1e-12, atol=1e-12)


def test_saturated_closed_loop_keeps_the_applied_wrench_attainable(paper_config_dict):
    """A desired surge of 2 m/s amplitude needs more than the T200s give: the thrusters
    saturate, and at every output time u is in its box and the applied tau is B u."""
    cfg = _rov_config(paper_config_dict, ["2*sin(t)", "0", "0", "0", "0", "0"], horizon=8.0)
    pb = auvsym.build_problem(cfg)
    run = simulate(pb)
    assert run.success
    s = run.series()
    T, B = pb.plant.thrusters, pb.plant.B
    summary = outputs.summarize(run, s)
    assert sum(summary["thrusters"]["saturated_time_s"].values()) > 1.0
    u, tau_a = s["u"], s["tau_applied"]
    assert u.shape == (run.t.size, 8)
    assert np.all(u >= T.u_min - 1e-9) and np.all(u <= T.u_max + 1e-9)
    np.testing.assert_allclose(tau_a, u @ B.T, rtol=1e-10, atol=1e-9)
    assert np.abs(s["tau"] - tau_a).max() > 1.0  # commanded and applied differ while saturated


def test_rov_example_tracks_without_saturating(paper_config_dict):
    cfg = _rov_config(paper_config_dict, ["1.5*sin(t/6)", "1.5*(1 - cos(t/6))",
                                          "0.5*(1 - cos(t/20))", "0.05*sin(t/4)",
                                          "0.05*sin(t/5)", "-t/12"], horizon=30.0)
    run = simulate(auvsym.build_problem(cfg))
    s = run.series()
    summary = outputs.summarize(run, s)
    assert run.success and sum(summary["thrusters"]["saturated_time_s"].values()) == 0.0
    assert np.abs(run.e1[run.t >= 25]).max() < 5e-3


def test_a_current_drags_a_vehicle_at_rest_along_it():
    veh = load_vehicle("bluerov2_heavy")
    none = Plant(veh, Disturbance.none())
    zero = Plant(veh, Disturbance.none(), current=[0.0, 0.0, 0.0])
    north = Plant(veh, Disturbance.none(), current=[0.3, 0.0, 0.0])
    t, x, tau = ca.SX.sym("t"), ca.SX.sym("x", 12), ca.SX.sym("tau", 6)
    f = {k: ca.Function(k, [t, x, tau], [p.rhs(t, x, tau)])
         for k, p in (("none", none), ("zero", zero), ("north", north))}
    x0 = np.zeros(12)
    hover = veh.g(np.zeros(6))  # tau = g(eta) cancels the restoring force at rest
    a0 = np.asarray(f["none"](0, x0, hover)).ravel()
    np.testing.assert_allclose(np.asarray(f["zero"](0, x0, hover)).ravel(), a0, atol=0)
    np.testing.assert_allclose(a0, 0, atol=1e-12)
    a = np.asarray(f["north"](0, x0, hover)).ravel()
    # drag on the relative velocity nu_r = -v_c: the force on the vehicle points along v_c
    d = veh.d_linear[0] * 0.3 + veh.d_quadratic[0] * 0.3**2
    assert a[6] == pytest.approx(d / veh.M[0, 0], rel=1e-9) and a[6] > 0
    # yawed 90 deg, the same northward current pushes along the body's -y axis (sway)
    x90 = np.zeros(12)
    x90[5] = np.pi / 2
    b = np.asarray(f["north"](0, x90, hover)).ravel()
    assert b[7] < 0 and abs(b[6]) < 1e-9
    with pytest.raises(ConfigError, match="fossen"):
        Plant(load_vehicle("nps_auv"), Disturbance.none(), current=[0.3, 0, 0])


@pytest.mark.slow
def test_rov_example_simulates_inside_the_thrust_limits(run_cli, tmp_path):
    """`auvsym simulate examples/bluerov2_heavy.yaml` converges with no thruster saturated."""
    import json


    proc = run_cli("simulate", EXAMPLES["bluerov2_heavy"], "--out", tmp_path,
                   "--no-validate", "--quiet")
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["run"]["success"] and sum(s["thrusters"]["saturated_time_s"].values()) == 0.0
    assert max(v["final_abs_e1"] for v in s["tracking_error"].values()) < 1e-3
    data = np.load(tmp_path / "timeseries.npz")
    assert data["u"].shape == (data["t"].size, 8)


@pytest.mark.slow
def test_rov_example_check_gains_and_simulate_hold(run_cli, tmp_path):
    """The whole job on the BlueROV2 example: check-gains (certain FAIL, exit 1) and simulate
    with its result (every applicable check held, exit 0)."""

    cfg = EXAMPLES["bluerov2_heavy"]
    cg = run_cli("check-gains", cfg, "--json", tmp_path / "cg.json", "--quiet")
    assert cg.returncode == 1, cg.stderr
    sim = run_cli("simulate", cfg, "--out", tmp_path / "run", "--check-json",
                  tmp_path / "cg.json", "--quiet")
    assert sim.returncode == 0, sim.stderr


def test_current_against_an_independent_relative_velocity_integration():
    """With rotation (omega != 0) every term of the current model matters (C_A(nu_r),
    D(nu_r), M_A nu_c_dot): the plant, integrated in nu, against Fossen's relative-velocity
    form written out in the test with state [eta; nu_r] (test_fossen.Reference: an independent
    numpy model) and its own rotation matrices."""
    from scipy.integrate import solve_ivp
    from test_fossen import REF

    veh = load_vehicle("bluerov2_heavy")
    v_c = np.array([0.3, -0.2, 0.1])
    plant = Plant(veh, Disturbance.none(), current=v_c, allocation="clip")
    tau0 = np.array([5.0, 3.0, -2.0, 0.5, -0.3, 1.0])
    f = plant.rhs_function
    t_s = ca.SX.sym("q", 6)
    applied = np.asarray(ca.Function("a", [t_s], [plant.applied(t_s)])(tau0)).ravel()

    def R(phi, th, psi):
        c, s = np.cos, np.sin
        return np.array([
            [c(psi) * c(th), -s(psi) * c(phi) + c(psi) * s(th) * s(phi),
             s(psi) * s(phi) + c(psi) * c(phi) * s(th)],
            [s(psi) * c(th), c(psi) * c(phi) + s(phi) * s(th) * s(psi),
             -c(psi) * s(phi) + s(th) * s(psi) * c(phi)],
            [-s(th), c(th) * s(phi), c(th) * c(phi)]])

    def T(phi, th):
        return np.array([[1, np.sin(phi) * np.tan(th), np.cos(phi) * np.tan(th)],
                         [0, np.cos(phi), -np.sin(phi)],
                         [0, np.sin(phi) / np.cos(th), np.cos(phi) / np.cos(th)]])

    def relative(t, x):
        eta, nu_r = x[:6], x[6:]
        Rm = R(*eta[3:6])
        nu = nu_r + np.r_[Rm.T @ v_c, 0, 0, 0]
        nu_c_dot = np.r_[-np.cross(nu_r[3:], Rm.T @ v_c), 0, 0, 0]
        # M_RB (nu_r_dot + nu_c_dot) + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D nu_r + g
        rhs = applied - REF.C_RB_nu(nu) - REF.C_A_nu(nu_r) - REF.D(nu_r) @ nu_r - \
            REF.g(eta) - REF.MRB @ nu_c_dot
        return np.r_[Rm @ nu[:3], T(*eta[3:5]) @ nu[3:], np.linalg.solve(REF.M, rhs)]

    x0 = np.r_[0, 0, 0, 0.1, -0.2, 0.3, 0.2, 0.1, -0.1, 0.3, -0.2, 0.5]
    nu_r0 = x0[6:] - np.r_[R(*x0[3:6]).T @ v_c, 0, 0, 0]
    ours = solve_ivp(lambda t, x: np.asarray(f(t, x, tau0)).ravel(), (0, 5), x0,
                     rtol=1e-10, atol=1e-12).y[:, -1]
    ref = solve_ivp(relative, (0, 5), np.r_[x0[:6], nu_r0], rtol=1e-10, atol=1e-12).y[:, -1]
    ref_nu = ref[6:] + np.r_[R(*ref[3:6]).T @ v_c, 0, 0, 0]
    np.testing.assert_allclose(ours, np.r_[ref[:6], ref_nu], rtol=0, atol=1e-8)


def test_saturation_takes_a_run_outside_the_theorem_premises(paper_config_dict):
    """A run whose thrusters saturate is not the system Theorem 2 is about (the applied tau is
    not the commanded one): even with a check result that holds for certain, the P/V rows are
    no predictions and cannot fail the run. The check result is the real one of this config
    (estimates only), with its verdict set to a certain `holds` to reach that branch."""
    from auvsym.sim import validate
    from auvsym.verify import check_gains

    cfg = _rov_config(paper_config_dict, ["2*sin(t)", "0", "0", "0", "0", "0"], horizon=8.0)
    pb = auvsym.build_problem(cfg)
    run = simulate(pb)
    from auvsym.verify.record import CheckRecord

    check = check_gains(pb, samples=200, multistart=1, certify=False, compile=False).to_dict()
    check.update(verdict="holds", certain=True)
    table = validate.validate(run, run.series(), CheckRecord.from_json(check),
                              check_source="test")
    lyap = [r for r in table["rows"] if r.get("kind") == "lyapunov"]
    assert lyap and not any(r["predicted_by_theorem"] for r in lyap)
    assert not any(f.startswith(("P(t)", "V(t)")) for f in table["failures"])
    assert any("thruster saturated" in w for w in table["warnings"])
