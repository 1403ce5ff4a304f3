"""auvsym.plant: the one owner of M nu_dot + n + tau_d = tau, against numpy and scipy."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvsym.model import kinematics as kin
from auvsym.model.disturbance import Disturbance
from auvsym.model.vehicles import load_vehicle
from auvsym.plant import Plant

pytestmark = pytest.mark.integration


def _plant():
    return Plant(load_vehicle("nps_auv"), Disturbance.paper(kind="smooth", seed=1))


def test_rhs_and_residual_against_numpy():
    pl = _plant()
    veh = pl.vehicle
    rng = np.random.default_rng(2)
    t, x, tau = ca.SX.sym("t"), ca.SX.sym("x", 12), ca.SX.sym("tau", 6)
    z = ca.SX.sym("z", 6)
    f = ca.Function("f", [t, x, tau, z], [pl.rhs(t, x, tau),
                                         pl.residual(t, x[0:6], x[6:12], z, tau)])
    for _ in range(5):
        tv = rng.uniform(0, 50)
        eta = rng.normal(size=6) * 0.3
        nu = rng.normal(size=6) * 0.5
        tv_tau = rng.normal(size=6) * 1e3
        td = np.asarray(pl.disturbance.tau_d_function(tv, nu)).ravel()
        nu_dot = np.linalg.solve(veh.M, tv_tau - veh.n(nu, eta) - td)
        x_dot, res = (np.asarray(a).ravel() for a in f(tv, np.r_[eta, nu], tv_tau, nu_dot))
        np.testing.assert_allclose(x_dot[0:6], kin.J(eta) @ nu, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(x_dot[6:12], nu_dot, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(res, 0, atol=1e-9 * np.abs(tv_tau).max())


def test_rk4_step_with_held_tau_against_scipy():
    pl = _plant()
    veh = pl.vehicle
    t, x, tau = ca.SX.sym("t"), ca.SX.sym("x", 12), ca.SX.sym("tau", 6)
    step = ca.Function("s", [t, x, tau], [pl.rk4_step(t, x, tau, 0.01, substeps=4)])
    x0 = np.r_[0.1, -0.2, 0.3, 0.05, -0.04, 0.2, 1.0, 0.1, -0.1, 0.02, 0.01, -0.03]
    tau0 = np.array([2e3, -1e3, 5e2, 10.0, -20.0, 30.0])

    def rhs(tt, s):
        eta, nu = s[0:6], s[6:12]
        td = np.asarray(pl.disturbance.tau_d_function(tt, nu)).ravel()
        return np.r_[kin.J(eta) @ nu, np.linalg.solve(veh.M, tau0 - veh.n(nu, eta) - td)]

    ref = solve_ivp(rhs, (3.0, 3.01), x0, rtol=1e-12, atol=1e-14).y[:, -1]
    got = np.asarray(step(3.0, x0, tau0)).ravel()
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
