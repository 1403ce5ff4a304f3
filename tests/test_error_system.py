"""The error system (13)-(14), (24)-(32) against independent computations.

References: SymPy (f_d), finite differences along integrated paths (S_dot, N_d), a least-squares
NN fit (N_d), and the closed-loop plant itself differentiated by AD (M r_dot identity (27)).
"""

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from reference_sympy import sym_J_inv, sym_n  # tests/reference_sympy.py (independent SymPy)
from scipy.integrate import solve_ivp

from auvsym.analysis.error_system import ErrorSystem
from auvsym.closed_loop import ClosedLoop
from auvsym.control.rise_nn import RiseNN, gain_vector
from auvsym.model import kinematics as kin
from auvsym.model.disturbance import Disturbance
from auvsym.model.trajectory import Trajectory
from auvsym.model.vehicles import load_vehicle
from auvsym.plant import Plant

pytestmark = pytest.mark.integration

# A trajectory with moving angles, so J, J_inv_dot and the body velocity all vary.
WOBBLE = ["2*sin(t/10)", "2*cos(t/10)", "t/20", "0.3*sin(t/5)", "0.2*cos(t/7)",
          "-t/10 + 0.1*sin(t/3)"]
GAINS = {"k1": [1, 1, 0.5, 3, 3, 5], "ks": [40, 40, 70, 80, 80, 70],
         "alpha": [0.2, 0.2, 0.1, 0.1, 0.1, 0.2], "beta": [0.3, 0.3, 0.3, 0.3, 0.3, 0.1]}


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle("nps_auv")


@pytest.fixture(scope="module")
def wobble():
    return Trajectory("wobble", WOBBLE, horizon=50.0)


@pytest.fixture(scope="module")
def es(vehicle):
    ctrl = RiseNN(5, 20 * np.eye(6), 5 * np.eye(19), 1e6, 1e5)
    return ErrorSystem(Plant(vehicle, Disturbance.paper(kind="smooth", seed=3)), ctrl)


def _jet(traj, t):
    return np.asarray(traj.jet_function(t, np.zeros(0)))


def test_S_vanishes_at_zero_errors(es, wobble):
    g = gain_vector(GAINS)
    for t in np.linspace(0, 50, 7):
        S, _ = es.S_function(np.zeros(6), np.zeros(6), np.zeros(6), _jet(wobble, t), g)
        assert np.abs(np.asarray(S)).max() < 1e-9


def test_open_loop_identity_M_r(es, wobble, vehicle):
    """M r = f_d + S + tau_d - tau (13) at random plant states, tau arbitrary."""
    rng = np.random.default_rng(4)
    g = gain_vector(GAINS)
    alpha = np.asarray(GAINS["alpha"], float)
    k1 = np.asarray(GAINS["k1"], float)
    for _ in range(5):
        t = rng.uniform(0, 50)
        jet = _jet(wobble, t)
        e1, e2 = rng.normal(size=6) * 0.2, rng.normal(size=6) * 0.2
        tau = rng.normal(size=6) * 100
        eta = jet[:, 0] - e1
        nu_d = kin.J_inv(eta) @ (k1 * e1 + jet[:, 1])
        nu = nu_d - e2
        nu_dot = np.linalg.solve(vehicle.M, tau - vehicle.n(nu, eta)
                                 - np.asarray(es.tau_d(t, nu)).ravel())
        e1_dot = kin.J(eta) @ e2 - k1 * e1
        eta_dot = jet[:, 1] - e1_dot
        nu_d_dot = kin.J_inv_dot(eta, eta_dot) @ (k1 * e1 + jet[:, 1]) + \
            kin.J_inv(eta) @ (k1 * e1_dot + jet[:, 2])
        r = nu_d_dot - nu_dot + alpha * e2
        f_d = np.asarray(es.f_d_function(jet)[0]).ravel()
        S = np.asarray(es.S_function(e1, e2, r, jet, g)[0]).ravel()
        lhs = vehicle.M @ r
        rhs = f_d + S + np.asarray(es.tau_d(t, nu)).ravel() - tau
        np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-7)


def _sympy_fd(vehicle_yaml):
    t = sp.Symbol("t", real=True)
    from auvsym.model.expressions import parse_expression

    eta_d = [parse_expression(s, {"t": t}, where="test") for s in WOBBLE]
    eta_d_dot = [sp.diff(e, t) for e in eta_d]
    nu_star = sym_J_inv(eta_d) * sp.Matrix(eta_d_dot)
    nu_star_dot = nu_star.diff(t)
    return t, nu_star, nu_star_dot, eta_d


def test_f_d_sympy_against_casadi(es, wobble, vehicle):
    from pathlib import Path

    import auvsym.model.vehicles as vpkg

    yaml_path = Path(vpkg.__file__).parent / "data" / "nps_auv.yaml"
    t, nu_star, nu_star_dot, eta_d = _sympy_fd(yaml_path)
    M = sp.Matrix(vehicle.M)
    rng = np.random.default_rng(5)
    for tv in rng.uniform(0, 50, 4):
        sub = {t: sp.Float(tv, 30)}
        ns = [sp.N(e.subs(sub), 20) for e in nu_star]
        ed = [sp.N(e.subs(sub), 20) for e in eta_d]
        n_val = sym_n(ns, ed, yaml_path)
        fd_ref = np.array((M * nu_star_dot.subs(sub)).evalf(20) + sp.Matrix(n_val).evalf(20),
                          dtype=float).ravel()
        fd, _, _, nus = es.f_d_function(_jet(wobble, tv))
        np.testing.assert_allclose(np.asarray(nus).ravel(),
                                   np.array([float(v) for v in ns]), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(np.asarray(fd).ravel(), fd_ref, rtol=1e-8, atol=1e-8)


def test_f_d_is_constant_on_the_paper_helix(es):
    helix = Trajectory("helix", ["2*sin(t/10)", "2*cos(t/10)", "t/20", "0", "0", "-t/10"],
                       horizon=100.0)
    vals = [es.f_d_function(_jet(helix, t)) for t in (0.0, 13.0, 77.0)]
    for fd, fd1, fd2, _ in vals:
        np.testing.assert_allclose(np.asarray(fd), np.asarray(vals[0][0]), atol=1e-9)
        assert np.abs(np.asarray(fd1)).max() < 1e-10 and np.abs(np.asarray(fd2)).max() < 1e-10


def _e2_path(t):
    """A smooth e2(t) and its derivative."""
    a = np.array([0.1, -0.05, 0.08, 0.02, -0.03, 0.04])
    w = np.array([0.7, 1.1, 0.5, 1.3, 0.9, 0.6])
    return a * np.sin(w * t + 0.3), a * w * np.cos(w * t + 0.3)


def test_S_dot_against_finite_differences(es, wobble):
    """S_dot along a path where e1 obeys (10) for a chosen e2(t)."""
    g = gain_vector(GAINS)
    k1 = np.asarray(GAINS["k1"], float)
    alpha = np.asarray(GAINS["alpha"], float)

    def rhs(t, e1):
        jet = _jet(wobble, t)
        return kin.J(jet[:, 0] - e1) @ _e2_path(t)[0] - k1 * e1

    sol = solve_ivp(rhs, (0, 6), np.array([0.1, -0.1, 0.05, 0.02, 0.01, -0.03]),
                    rtol=1e-12, atol=1e-13, dense_output=True)
    h = 1e-4
    for t in (1.0, 2.5, 4.2):
        S_of = [np.asarray(es.S_function(sol.sol(s), _e2_path(s)[0], np.zeros(6),
                                         _jet(wobble, s), g)[0]).ravel()
                for s in (t - h, t + h)]
        fd = (S_of[1] - S_of[0]) / (2 * h)
        e2, e2d = _e2_path(t)
        r = e2d + alpha * e2
        _, S_dot = es.S_function(sol.sol(t), e2, r, _jet(wobble, t), g)
        np.testing.assert_allclose(np.asarray(S_dot).ravel(), fd, rtol=1e-5,
                                   atol=1e-6 * np.abs(fd).max())


def test_N_d_against_a_least_squares_nn_fit(es, wobble, vehicle):
    """N_d = W^T sigma' V^T gamma_d_dot + eps_dot + tau_d_dot with fitted ideal weights (29)."""
    g = gain_vector(GAINS)
    ts = np.linspace(0.0, 50.0, 5001)
    jets = np.asarray(wobble.evaluate(ts))  # (n, 6, 5)
    fd = np.array([np.asarray(es.f_d_function(j)[0]).ravel() for j in jets])
    rng = np.random.default_rng(6)
    V = rng.uniform(-0.3, 0.3, size=(19, 12))
    gam = np.concatenate([np.ones((len(ts), 1)), jets[:, :, 0], jets[:, :, 1], jets[:, :, 2]],
                         axis=1)
    sig = np.concatenate([np.ones((len(ts), 1)), 1 / (1 + np.exp(-gam @ V))], axis=1)
    W, *_ = np.linalg.lstsq(sig, fd, rcond=None)
    eps = fd - sig @ W
    nn_part = sig @ W
    dt = ts[1] - ts[0]
    i = np.arange(100, len(ts) - 100, 700)
    approx_fd_dot = (nn_part[i + 1] - nn_part[i - 1]) / (2 * dt) + \
        (eps[i + 1] - eps[i - 1]) / (2 * dt)
    for k, idx in enumerate(i):
        t = ts[idx]
        jet = jets[idx]
        # zero errors: nu = nu*, nu_dot = nu*_dot (r = 0); tau_d_dot by finite differences
        nus = [np.asarray(es.f_d_function(j)[3]).ravel() for j in (jets[idx - 1], jets[idx + 1])]
        td = [np.asarray(es.tau_d(s, n)).ravel()
              for s, n in zip((ts[idx - 1], ts[idx + 1]), nus, strict=True)]
        tau_d_dot = (td[1] - td[0]) / (2 * dt)
        N_d = np.asarray(es.N_d_function(t, np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6),
                                         jet, g)[0]).ravel()
        ref = approx_fd_dot[k] + tau_d_dot
        np.testing.assert_allclose(N_d, ref, rtol=1e-4, atol=1e-4 * np.abs(ref).max() + 1e-9)


def test_N_B_is_the_closed_form(es, wobble):
    rng = np.random.default_rng(7)
    W, V = rng.normal(size=(6, 6)), rng.uniform(size=(19, 5))
    jet = _jet(wobble, 3.0)
    N_B, _ = es.N_B_function(W, V, jet, np.zeros(6))
    gam, gam_dot = np.concatenate([[1], jet[:, 0], jet[:, 1], jet[:, 2]]), \
        np.concatenate([[0], jet[:, 1], jet[:, 2], jet[:, 3]])
    s = 1 / (1 + np.exp(-(V.T @ gam)))
    spm = np.vstack([np.zeros((1, 5)), np.diag(s * (1 - s))])
    np.testing.assert_allclose(np.asarray(N_B).ravel(), -W.T @ spm @ V.T @ gam_dot, rtol=1e-12)


def test_closed_loop_identity_M_r_dot(es, wobble, vehicle):
    """M r_dot = N_tilde + N_d + N_B - e2 - (k_s + 1) r - beta sgn(e2) (27), with r_dot from AD
    of the plant + controller right-hand side itself (an independent composition)."""
    f = ClosedLoop(es.plant, es.controller, wobble).ode_function
    n_x = 12 + es.controller.n_state
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", n_x)
    p = ca.SX.sym("p", 30)
    jet = wobble.jet_expr(t, ca.SX.zeros(0, 1))
    k1, alpha = p[0:6], p[12:18]
    eta, nu = x[0:6], x[6:12]
    e1 = jet[:, 0] - eta
    e2 = ca.mtimes(kin.J_inv_expr(eta), k1 * e1 + jet[:, 1]) - nu
    x_dot = f(t, x, p)[0]

    def ddt(ex):
        return ca.jtimes(ex, x, x_dot) + ca.jacobian(ex, t)

    r = ddt(e2) + alpha * e2
    r_dot = ddt(r)
    fr = ca.Function("fr", [t, x, p], [e1, e2, r, r_dot])
    rng = np.random.default_rng(8)
    g = gain_vector(GAINS)
    for _ in range(4):
        tv = rng.uniform(0, 40)
        W = rng.normal(size=(6, 6)) * 0.5
        V = rng.uniform(size=(19, 5))
        eta0 = _jet(wobble, tv)[:, 0] + rng.normal(size=6) * 0.05
        xv = np.concatenate([eta0, rng.normal(size=6) * 0.1, W.ravel(order="F"),
                             V.ravel(order="F"), rng.normal(size=6)])
        e2_0 = rng.normal(size=6) * 0.1
        pv = np.concatenate([g, e2_0])
        e1v, e2v, rv, rdv = (np.asarray(a).ravel() for a in fr(tv, xv, pv))
        jv = _jet(wobble, tv)
        N_t = np.asarray(es.N_tilde_function(e1v, e2v, rv, W, V, jv, g)).ravel()
        N_d = np.asarray(es.N_d_function(tv, e1v, e2v, rv, rdv, jv, g)[0]).ravel()
        N_B = np.asarray(es.N_B_function(W, V, jv, e2v)[0]).ravel()
        ks, beta = np.asarray(GAINS["ks"], float), np.asarray(GAINS["beta"], float)
        rhs = N_t + N_d + N_B - e2v - (ks + 1) * rv - beta * np.sign(e2v)
        np.testing.assert_allclose(vehicle.M @ rdv, rhs, rtol=1e-8,
                                   atol=1e-8 * np.abs(rhs).max())
