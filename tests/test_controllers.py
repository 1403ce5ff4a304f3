"""The baselines of ``auvsym compare``: rise (no network), pid, computed_torque, smc.

Each law is checked against a second implementation in numpy (the kinematic derivative by
finite differences, not by CasADi), each discrete step against its continuous law at a sample,
computed torque against the closed form of its error dynamics, and RISE without the network
against RISE + NN with the network frozen at zero.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

import auvsym
from auvsym import config as cfgmod
from auvsym.control import ControllerContext, controller_factory
from auvsym.control import pid as pid_mod
from auvsym.control.baselines import linear_part
from auvsym.control.computed_torque import ComputedTorque
from auvsym.control.pid import PID
from auvsym.control.rise import Rise
from auvsym.control.rise_nn import RiseNN
from auvsym.control.smc import SlidingMode
from auvsym.errors import ConfigError
from auvsym.model import kinematics as kin
from auvsym.model.vehicles import load_vehicle
from auvsym.sim import simulate

pytestmark = pytest.mark.integration

RNG = np.random.default_rng(7)
GAINS = {"k1": [1, 1, 0.5, 3, 3, 5], "ks": [4000, 4000, 7000, 8000, 8000, 7000],
         "alpha": [0.2, 0.2, 0.1, 0.1, 0.1, 0.2], "beta": [0.3, 0.3, 0.3, 0.3, 0.3, 0.1]}


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle("nps_auv")


def _sample():
    """A random (eta, nu, jet) away from the pitch singularity."""
    eta = RNG.uniform(-0.6, 0.6, 6)
    nu = RNG.uniform(-0.5, 0.5, 6)
    jet = RNG.uniform(-1, 1, (6, 5))
    return eta, nu, jet


def _J_inv_dot_fd(eta, eta_dot, h=1e-6):
    """d/dt J^-1 by central differences of the numeric J^-1 (independent of CasADi's AD)."""
    return (kin.J_inv(eta + h * eta_dot) - kin.J_inv(eta - h * eta_dot)) / (2 * h)


def _law(ctrl, eta, nu, jet, x_c, p_c):
    out = ctrl.law()(eta, nu, jet, x_c, p_c)
    return [np.asarray(o, float).ravel() for o in out]


def _p(ctrl, eta, nu, jet):
    return ctrl.parameters(eta, nu, jet)


# ------------------------------------------------------------------------------ numpy twins
def test_rise_law_against_numpy():
    ctrl = Rise(GAINS)
    eta, nu, jet = _sample()
    eta0, nu0, jet0 = _sample()
    p = _p(ctrl, eta0, nu0, jet0)
    v = RNG.normal(size=6)
    tau, v_dot, e1, e2 = _law(ctrl, eta, nu, jet, v, p)
    g = {k: np.asarray(v_, float) for k, v_ in GAINS.items()}
    e2_0 = kin.J_inv(eta0) @ (g["k1"] * (jet0[:, 0] - eta0) + jet0[:, 1]) - nu0
    e1_np = jet[:, 0] - eta
    e2_np = kin.J_inv(eta) @ (g["k1"] * e1_np + jet[:, 1]) - nu
    assert np.allclose(e2, e2_np, rtol=1e-12, atol=1e-12)
    assert np.allclose(tau, (g["ks"] + 1) * (e2_np - e2_0) + v, rtol=1e-12, atol=1e-9)
    assert np.allclose(v_dot, (g["ks"] + 1) * g["alpha"] * e2_np + g["beta"] * np.sign(e2_np),
                       rtol=1e-12, atol=1e-9)


def test_pid_law_against_numpy():
    kp, ki, kd = RNG.uniform(1, 10, 6), RNG.uniform(0.1, 1, 6), RNG.uniform(1, 5, 6)
    lim = np.full(6, 0.5)
    ctrl = PID(kp, ki, kd, lim)
    eta, nu, jet = _sample()
    integral = np.array([0.1, -0.2, 0.5, -0.5, 0.0, 0.3])
    tau, x_dot, e1, _ = _law(ctrl, eta, nu, jet, integral, _p(ctrl, eta, nu, jet))
    J = kin.J(eta)
    e1_np = jet[:, 0] - eta
    assert np.allclose(tau, J.T @ (kp * e1_np + ki * integral + kd * (jet[:, 1] - J @ nu)),
                       rtol=1e-12, atol=1e-12)
    # conditional integration: held only at a limit with the error pushing outward
    expect = e1_np.copy()
    expect[(integral >= lim) & (e1_np > 0)] = 0
    expect[(integral <= -lim) & (e1_np < 0)] = 0
    assert np.array_equal(x_dot, expect)


def test_computed_torque_law_against_numpy(vehicle):
    kp, kd = RNG.uniform(0.5, 3, 6), RNG.uniform(1, 4, 6)
    ctrl = ComputedTorque(vehicle, kp, kd)
    eta, nu, jet = _sample()
    tau, _, _, _ = _law(ctrl, eta, nu, jet, np.zeros(0), _p(ctrl, eta, nu, jet))
    J = kin.J(eta)
    eta_dot = J @ nu
    a_ref = jet[:, 2] + kd * (jet[:, 1] - eta_dot) + kp * (jet[:, 0] - eta)
    # nu_dot such that d/dt (J nu) = a_ref, with J_dot nu by finite differences of J
    h = 1e-6
    J_dot = (kin.J(eta + h * eta_dot) - kin.J(eta - h * eta_dot)) / (2 * h)
    nu_dot = np.linalg.solve(J, a_ref - J_dot @ nu)
    tau_np = vehicle.M @ nu_dot + vehicle.n(nu, eta)
    assert np.allclose(tau, tau_np, rtol=1e-7, atol=1e-5 * np.abs(tau_np).max())


def test_smc_law_against_numpy(vehicle):
    lam, k, phi = RNG.uniform(0.5, 3, 6), RNG.uniform(10, 100, 6), RNG.uniform(0.01, 0.5, 6)
    ctrl = SlidingMode(vehicle, lam, k, phi)
    eta, nu, jet = _sample()
    tau, _, _, s = _law(ctrl, eta, nu, jet, np.zeros(0), _p(ctrl, eta, nu, jet))
    J = kin.J(eta)
    e1 = jet[:, 0] - eta
    e1_dot = jet[:, 1] - J @ nu
    w = jet[:, 1] + lam * e1
    s_np = kin.J_inv(eta) @ w - nu
    nu_r_dot = _J_inv_dot_fd(eta, J @ nu) @ w + kin.J_inv(eta) @ (jet[:, 2] + lam * e1_dot)
    tau_np = vehicle.M @ nu_r_dot + vehicle.n(nu, eta) + k * np.clip(s_np / phi, -1, 1)
    assert np.allclose(s, s_np, rtol=1e-12, atol=1e-12)
    assert np.allclose(tau, tau_np, rtol=1e-7, atol=1e-5 * np.abs(tau_np).max())


# ------------------------------------------------------------------------------ step = law
def _controllers(vehicle):
    lp = linear_part({k: np.asarray(v, float) for k, v in GAINS.items()})
    return [Rise(GAINS), PID(lp.kp, lp.ki, lp.kd, np.full(6, 10.0)),
            ComputedTorque(vehicle, [1, 2, 3, 1, 2, 3], [2, 3, 4, 2, 3, 4]),
            SlidingMode(vehicle, GAINS["k1"], [50] * 6, [0.1] * 6)]


@pytest.mark.parametrize("which", range(4))
def test_step_equals_the_law_at_a_sample(vehicle, which):
    ctrl = _controllers(vehicle)[which]
    dt = 2e-3
    step = ctrl.step(dt)
    for _ in range(5):
        eta, nu, jet = _sample()
        x_c = RNG.uniform(-1, 1, ctrl.state_layout.size)  # inside the PID limits (10)
        p = _p(ctrl, *_sample())
        tau, x_dot, e1, e2 = _law(ctrl, eta, nu, jet, x_c, p)
        s_tau, s_next, s_e1, s_e2 = (np.asarray(o, float).ravel()
                                     for o in step(eta, nu, jet, x_c, p))
        assert np.array_equal(s_tau, tau) and np.array_equal(s_e1, e1)
        assert np.array_equal(s_e2, e2)
        assert np.allclose(s_next, x_c + dt * x_dot, rtol=0, atol=1e-15)


def test_pid_step_clamps_the_integral():
    ctrl = PID(np.ones(6), np.ones(6), np.ones(6), np.full(6, 0.5))
    eta, nu, jet = _sample()
    jet[:, 0] = eta + np.array([1, -1, 1, -1, 1, -1])  # e1 = +-1
    x_c = np.array([0.5, -0.5, 0.499, -0.499, 0.0, 0.2])
    nxt = np.asarray(ctrl.step(0.01)(eta, nu, jet, x_c, _p(ctrl, eta, nu, jet))[1]).ravel()
    assert np.allclose(nxt, [0.5, -0.5, 0.5, -0.5, 0.01, 0.19], rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------ closed loops
def _problem(paper_config_dict, controller, **changes):
    d = copy.deepcopy(paper_config_dict)
    for key, value in changes.items():
        d[key] = value
    return auvsym.build_problem(d, controller=controller)


def test_computed_torque_exact_model_converges_as_its_poles_predict(paper_config_dict, vehicle):
    """No disturbance, the plant's own model: e1_ddot + kd e1_dot + kp e1 = 0 exactly, poles
    -2 and -3, so e1_i(t) = A e^{-2t} + B e^{-3t} from e1(0), e1_dot(0)."""
    kp, kd = np.full(6, 6.0), np.full(6, 5.0)
    ctrl = ComputedTorque(vehicle, kp, kd)
    eta0 = np.array([0.3, 2.2, -0.2, 0.05, -0.08, 0.1])
    nu0 = np.array([0.1, 0.0, -0.05, 0.0, 0.02, 0.0])
    sim = dict(paper_config_dict["simulation"], horizon=15.0, rtol=1e-11, atol=1e-13,
               mode="continuous", method="bdf")
    prob = _problem(paper_config_dict, ctrl, disturbance={"model": "none"},
                    initial_state={"eta": eta0.tolist(), "nu": nu0.tolist()}, simulation=sim)
    run = simulate(prob)
    assert run.success
    traj = prob.trajectories[0]
    jet0 = np.asarray(traj.jet_function(0.0, traj.nominal_vector))
    e0 = jet0[:, 0] - eta0
    v0 = jet0[:, 1] - kin.J(eta0) @ nu0
    A, B = 3 * e0 + v0, -2 * e0 - v0
    t = run.t[:, None]
    closed = A * np.exp(-2 * t) + B * np.exp(-3 * t)
    assert np.max(np.abs(run.e1 - closed)) < 1e-8 * np.max(np.abs(e0))
    # rate: |e1| falls by e^-2 per second once the -3 mode has died out (its share at t = 5 s
    # is |B/A| e^-5, below 1e-3 here)
    i5, i10 = np.searchsorted(run.t, [5.0, 10.0])
    rate = np.log(np.abs(run.e1[i10, 0] / run.e1[i5, 0])) / (run.t[i10] - run.t[i5])
    assert rate == pytest.approx(-2.0, abs=2e-3)
    # at t = 15 s the closed form is below 1e-13: what is left is the integration's own error,
    # rtol 1e-11 of |eta| ~ 2 m
    assert np.max(np.abs(closed[-1])) < 1e-12
    assert np.max(np.abs(run.e1[-1])) < 1e-10


def test_rise_equals_rise_nn_with_the_network_frozen_at_zero(paper_config_dict):
    """Gamma1 = Gamma2 = 0 and W_hat(0) = 0: f_d_hat = W_hat^T sigma(.) = 0 for all time, so
    the RISE + NN law is the RISE law: equal laws at random points and equal closed loops."""
    n2 = 5
    V0 = RNG.uniform(0, 1, (19, n2))
    frozen = RiseNN(n2, np.zeros((n2 + 1, n2 + 1)), np.zeros((19, 19)), 1e6, 1e5,
                    V_hat0=V0, gains=GAINS)
    plain = Rise(GAINS)
    for _ in range(5):
        eta, nu, jet = _sample()
        p = plain.parameters(*_sample())
        v = RNG.normal(size=6)
        x_nn = frozen.pack_state(np.zeros((n2 + 1, 6)), V0, v)
        a = _law(plain, eta, nu, jet, v, p)
        b = _law(frozen, eta, nu, jet, x_nn, p)
        assert np.allclose(a[0], b[0], rtol=1e-13, atol=1e-9)
        assert np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3])
        assert np.allclose(b[1][: frozen.n_W + frozen.n_V], 0.0)
        assert np.allclose(a[1], b[1][-6:], rtol=1e-13, atol=1e-9)
    # sampled data: the same deterministic arithmetic in both loops (an adaptive integrator
    # would pick other steps for the larger state)
    sim = dict(paper_config_dict["simulation"], horizon=10.0, mode="sampled", rate=500.0)
    ra = simulate(_problem(paper_config_dict, plain, simulation=sim))
    rb = simulate(_problem(paper_config_dict, frozen, simulation=sim))
    assert ra.success and rb.success
    assert np.max(np.abs(ra.e1 - rb.e1)) < 1e-12 * np.max(np.abs(ra.e1))
    assert np.max(np.abs(ra.e1)) > 1e-2  # the runs are not trivially zero


def test_factories_take_their_settings_and_refuse_bad_ones(paper_config_dict):
    cfg = cfgmod.from_dict(paper_config_dict)
    ctx = ControllerContext.of(cfg)
    for name, cls in (("rise", Rise), ("pid", PID), ("computed_torque", ComputedTorque),
                      ("smc", SlidingMode)):
        assert isinstance(controller_factory(name)({}, ctx), cls)
    # the default PID is the RISE law's linear part (ks + 1, (ks + 1)(k1 + alpha), ...)
    pid = controller_factory("pid")({}, ctx)
    ks, k1, al = (np.asarray(GAINS[k], float) for k in ("ks", "k1", "alpha"))
    assert np.allclose(pid.gains["kd"], ks + 1)
    assert np.allclose(pid.gains["kp"], (ks + 1) * (k1 + al))
    assert np.allclose(pid.gains["ki"], (ks + 1) * al * k1)
    smc = controller_factory("smc")({"phi": 0.02}, ctx)
    assert np.allclose(smc.gains["k"], (ks + 1) * 0.02) and np.allclose(smc.gains["lambda"], k1)
    with pytest.raises(ConfigError, match="kk"):
        controller_factory("smc")({"kk": 1}, ctx)
    with pytest.raises(ConfigError, match=r"controller.settings.kp"):
        controller_factory("pid")({"kp": [1, 2]}, ctx)
    # the rise_nn factory takes its own gains and network (as a config holds them)
    rise_nn = controller_factory("rise_nn")(cfg.controller_settings(), ctx)
    assert np.allclose(rise_nn.gains["ks"], ks)
    with pytest.raises(ConfigError, match=r"controller.settings.*network"):
        controller_factory("rise_nn")({"gains": cfg.gains}, ctx)


def test_a_baseline_config_needs_no_rise_gains_when_it_sets_its_own(paper_config_dict):
    """A pid config names only its own gains; with some missing and no RISE gains to derive
    them from, the message names the missing key."""
    d = copy.deepcopy(paper_config_dict)
    d["controller"] = {"type": "pid", "settings": {"kp": 2.0, "ki": 0.5, "kd": 3.0}}
    pb = auvsym.build_problem(d)
    assert pb.config.gains is None and pb.config.network is None
    assert np.allclose(pb.controller.gains["kp"], 2.0)
    assert np.allclose(pb.controller.gains["integral_limit"], pid_mod.WINDUP_ERROR * 2.0 / 0.5)
    d["controller"]["settings"].pop("kd")
    with pytest.raises(ConfigError, match=r"controller.settings.kd: missing"):
        auvsym.build_problem(d)
    # a rise_nn config without its settings names them
    d["controller"] = {"type": "rise_nn"}
    with pytest.raises(ConfigError, match=r"controller.settings.gains: missing"):
        auvsym.build_problem(d)
