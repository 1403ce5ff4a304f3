"""Figures for every t >= 0 (verify/lift.py, docs/derivation.md D10) and zeta3 on the
closed-loop r_dot (D11): each against an independent computation."""

import math

import casadi as ca
import numpy as np
import pytest
import yaml
from helpers import EXAMPLES, TOY_VEHICLE

from auvsym import build_problem
from auvsym.model import kinematics as kin
from auvsym.verify import bounds as bd
from auvsym.verify import check_gains
from auvsym.verify.bounds import BoundContext, BoundSettings
from auvsym.verify.figures import ALL_TIME
from auvsym.verify.lift import N_MAX, lift_time, lifts
from auvsym.verify.sampling import Evaluator

pytestmark = pytest.mark.integration

LINEAR = EXAMPLES["linear_hold"]


def _config(tmp_path, **changes):
    data = yaml.safe_load(LINEAR.read_text())
    data["vehicle"] = str(TOY_VEHICLE)
    for key, value in changes.items():
        if key in ("gains", "network"):  # rise_nn's settings
            data["controller"]["settings"][key] = value
        else:
            data[key] = value
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# ---------------------------------------------------------------------- lift_time itself
def _angles_at(lifted, t, p):
    """The angles a time t maps to: theta = base t (mod 2 pi is not needed for sin/cos)."""
    out = []
    for g in lifted.groups:
        out.append(g.base * t if g.base is not None else p * t)
    return np.array(out)


def test_lift_reproduces_the_function_at_every_time():
    """G(theta(t)) = F(t) at random times up to 1e5 s, with commensurate frequencies sharing
    an angle (t/16, t/20, t/25: one group of harmonics 25, 20, 16), a second group, and a
    parametric frequency; and the angle count is what the grouping promises."""
    t, p = ca.SX.sym("t"), ca.SX.sym("p")
    ex = ca.vertcat(0.25 * (1 - ca.cos(t / 16)) ** 2 + ca.sin(t / 20) * ca.cos(t / 25),
                    ca.sin(0.5 * t + p) - 2 * ca.cos(-t / 4),
                    ca.sin(p * t) * ca.cos(t * p) + ca.sin(math.sqrt(2) * t))
    F = ca.Function("F", [t, p], [ex])
    lifted = lift_time(F)
    assert lifted.all_time
    bases = sorted(g.base for g in lifted.groups if g.base is not None)
    # 1/400 (harmonics 25, 20, 16), 1/4 (0.5 = 2/4), sqrt(2): incommensurate with both
    np.testing.assert_allclose(bases, [1 / 400, 0.25, math.sqrt(2)], rtol=1e-15)
    assert sum(g.base is None for g in lifted.groups) == 1  # p t and t p are one angle
    assert all(max(abs(n) for n in g.harmonics) <= N_MAX for g in lifted.groups)
    rng = np.random.default_rng(3)
    for tv in rng.uniform(0, 1e5, 50):
        pv = rng.uniform(0.2, 2.0)
        ref = np.asarray(F(tv, pv)).ravel()
        got = np.asarray(lifted.function(_angles_at(lifted, tv, pv), pv)).ravel()
        # the angles are taken without reduction mod 2 pi: the rounding of base * t
        np.testing.assert_allclose(got, ref, atol=1e-9)


def test_lift_keeps_time_that_is_not_in_a_sinusoid():
    t = ca.SX.sym("t")
    for ex in (ca.sin(t / 10) + t / 20, ca.exp(-t), ca.sin(t**2)):
        F = ca.Function("F", [t], [ex])
        lifted = lift_time(F)
        assert not lifted.all_time and lifted.function is None
        assert not lifts(F)  # the first pass alone says the same
    assert lifts(ca.Function("G", [t], [ca.sin(t / 10) * ca.cos(t / 4)]))


# ---------------------------------------------------------------------- all-time figures
def _trajectory_sups(problem):
    ctx = BoundContext(problem, problem.gains, BoundSettings(samples=2000, multistart=2),
                       Evaluator(False))
    return bd.trajectory_sups(ctx)


def test_peak_after_the_horizon_is_bounded(tmp_path):
    """Two incommensurate frequencies: ||eta_d_dot|| = |sin t + sin(sqrt(2) t)| has its
    largest values long after a 5 s horizon. The certified all-time bound is at or above the
    largest value found by dense sampling up to 2e5 s (an independent search), which is above
    every value on [0, 5] (so a sup over the horizon would not bound it)."""
    traj = {"name": "beat", "horizon": 5.0,
            "eta_d": ["-cos(t) - cos(sqrt(2)*t)/sqrt(2)", "0", "0", "0", "0", "0"]}
    problem = build_problem(_config(tmp_path, trajectories=[traj]))
    fig = _trajectory_sups(problem).eta_d["eta_d^(1)"]
    assert fig.method == "bound" and fig.t_domain == ALL_TIME
    tt = np.linspace(0, 2e5, 20_000_001)
    dense = float(np.max(np.abs(np.sin(tt) + np.sin(math.sqrt(2) * tt))))
    early = np.linspace(0, 5, 50001)
    horizon_max = float(np.max(np.abs(np.sin(early) + np.sin(math.sqrt(2) * early))))
    assert dense > 1.99 and dense > horizon_max + 0.05
    assert fig.bound >= dense
    assert fig.bound <= 2.0 * (1 + 1e-3)  # the true sup is 2: the enclosure is tight


def test_growing_components_are_horizon_figures(tmp_path):
    """The helix-like z_d = t/20 grows: sup ||eta_d|| and sup ||gamma_d|| are [0, T] figures,
    while eta_d_dot (constant in z) is certified for every t."""
    traj = {"name": "climb", "horizon": 10.0,
            "eta_d": ["0.1*sin(t/10)", "0", "t/20", "0", "0", "0"]}
    problem = build_problem(_config(tmp_path, trajectories=[traj]))
    sups = _trajectory_sups(problem)
    assert sups.eta_d["eta_d^(0)"].t_domain == "[0, 10]"
    assert sups.gamma_d["gamma_d"].t_domain == "[0, 10]"
    assert not sups.gamma_d["gamma_d"].certified
    assert sups.eta_d["eta_d^(1)"].t_domain == ALL_TIME
    assert sups.eta_d["eta_d^(1)"].certified


# ---------------------------------------------------------------------- zeta3 and r_dot
def _r_dot_at_start(problem):
    """r_dot at t = 0+ by AD of the simulated closed loop (plant + controller), an
    independent composition of the same equations, and the matching N_d_dot."""
    f = problem.closed_loop_function()
    traj = problem.trajectories[0]
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", f.size1_in(1))
    p = ca.SX.sym("p", f.size1_in(2))
    jet = traj.jet_expr(t, ca.SX.zeros(0, 1))
    g = problem.gain_vector
    k1, alpha = g[0:6], g[12:18]
    eta, nu = x[0:6], x[6:12]
    e1 = jet[:, 0] - eta
    e2 = ca.mtimes(kin.J_inv_expr(eta), k1 * e1 + jet[:, 1]) - nu
    x_dot = f(t, x, p)[0]

    def ddt(ex):
        return ca.jtimes(ex, x, x_dot) + ca.jacobian(ex, t)

    r = ddt(e2) + alpha * e2
    fr = ca.Function("fr", [t, x, p], [e1, e2, r, ddt(r)])
    x0, p0 = problem.initial_state(), problem.parameter_vector()
    e1v, e2v, rv, rdv = (np.asarray(a).ravel() for a in fr(1e-9, x0, p0))
    jv = np.asarray(traj.jet_function(1e-9, np.zeros(0)))
    nd = problem.error_system.N_d_function(1e-9, e1v, e2v, rv, rdv, jv, g)[1]
    return np.concatenate([e1v, e2v, rv]), rdv, float(np.linalg.norm(np.asarray(nd)))


@pytest.mark.slow
def test_zeta3_covers_the_closed_loop_r_dot_at_the_start(tmp_path):
    """A nu-dependent disturbance, a large k_s and r(0) != 0 (the vehicle starts moving): the
    closed loop's ||r_dot(0+)|| is far above the 1.0 the old assumption declared, and the
    certified zeta3 still covers ||N_d_dot(0+)||; the report lists no r_dot assumption."""
    path = _config(tmp_path,
                   disturbance={"model": "expression",
                                "tau_d": ["0.5*u*sin(t/2)", "0.3*v", "0", "0", "0", "0"]},
                   gains={"k1": 1.0, "ks": 2000.0, "alpha": 2.0, "beta": 1.0},
                   initial_state={"eta": [0.02, 0.01, 0, 0, 0, 0.02],
                                  "nu": [0.01, -0.01, 0, 0, 0, 0]})
    problem = build_problem(path)
    z0, rd0, nd0 = _r_dot_at_start(problem)
    assert np.linalg.norm(z0) < problem.region.R_op
    assert np.linalg.norm(rd0) > 10.0  # the assumption r_dot_max = 1 would be broken
    res = check_gains(problem, samples=2000, multistart=2, suggest=False)
    z3 = res.bounds["zeta3"]
    assert z3.bound is not None and z3.bound >= nd0
    assert z3.estimate <= z3.bound
    assert not any("r_dot_max" in a for a in res.bounds.assumptions)
    assert any("closed-loop r_dot" in a for a in res.bounds.assumptions)


@pytest.mark.slow
def test_zeta3_without_nu_needs_no_r_dot(tmp_path):
    problem = build_problem(_config(tmp_path, disturbance={"model": "none"}))
    res = check_gains(problem, samples=2000, multistart=2, suggest=False)
    assert any("r_dot: not needed" in a for a in res.bounds.assumptions)
    assert res.bounds["zeta3"].t_domain == ALL_TIME


@pytest.mark.slow
def test_station_all_time_gamma_d_dot_covers_the_audit_value():
    """The audit found ||gamma_d_dot|| = 0.043873 at t = 837.758 s on the station trajectory,
    above the [0, 100] bound 0.04257; the all-time bound covers it (and a dense search)."""
    problem = build_problem(EXAMPLES["bluerov2_station"])
    fig = _trajectory_sups(problem).gamma_d["gamma_d_dot"]
    assert fig.t_domain == ALL_TIME and fig.bound >= 0.043873
    traj = problem.trajectories[0]
    tt = np.linspace(0, 2600, 260001)  # the period is 800 pi = 2513 s
    jet = traj.evaluate(tt)
    dense = np.max(np.linalg.norm(np.concatenate([jet[:, :, 1], jet[:, :, 2], jet[:, :, 3]],
                                                 axis=1), axis=1))
    assert fig.bound >= dense
