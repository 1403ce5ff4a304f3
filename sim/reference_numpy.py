"""An independent closed loop in plain numpy, integrated by ``scipy.integrate.solve_ivp``.

Written separately from the CasADi path to cross-check it (tests/test_sim_reference.py) and as
the baseline of ``benchmarks/simulate.py``. It reads only *data* from the problem (the vehicle's
constants and hull-term table, the gains, the network sizes and initial weights, the desired
trajectory's SymPy derivatives, which it turns into numpy with ``sympy.lambdify``) and rewrites
every formula: J(eta) (2), n(nu, eta) (C_RB nu - hull - cross-flow + g), the network (15),
(21)-(23) with projection, and the RISE law (18)-(20). Disturbances: none, or the paper's
``[u sin(t/2), 0.5 v sin(t/4), 0.2 w n(t), 0, 0, 0]`` with ``n`` evaluated by the noise
channel's own numpy code.
"""

from __future__ import annotations

import time

import numpy as np
import sympy

from auvsym.layout import WRENCH_NAMES
from auvsym.model.vehicles.coefficients import parse_factor

__all__ = ["NumpyClosedLoop", "solve_reference"]

_PAPER_TAU_D = ("u*sin(t/2)", "0.5*v*sin(t/4)", "0.2*w*n(t)", "0", "0", "0")


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _J(eta):
    phi, th, psi = eta[3], eta[4], eta[5]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), \
        np.sin(psi)
    J1 = np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                   [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                   [-st, ct * sf, ct * cf]])
    J2 = np.array([[1.0, sf * st / ct, cf * st / ct], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])
    J = np.zeros((6, 6))
    J[:3, :3], J[3:, 3:] = J1, J2
    return J


def _J_inv(eta):
    phi, th = eta[3], eta[4]
    J = _J(eta)
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    Ji = np.zeros((6, 6))
    Ji[:3, :3] = J[:3, :3].T
    Ji[3:, 3:] = np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])
    return Ji


def _logistic(x):
    return 0.5 * (1.0 + np.tanh(0.5 * x))


class NumpyClosedLoop:
    """The closed loop's right-hand side in numpy for trajectory ``index`` of ``problem``."""

    def __init__(self, problem, index: int = 0):
        veh = problem.vehicle
        self.M = np.array(veh.M, float)
        self.M_RB = np.array(veh.M_RB, float)
        c = veh.constants
        self.rho = c["rho"]
        self.W, self.B = c["W"], c["B"]
        self.r_g, self.r_b = np.array(c["r_g"], float), np.array(c["r_b"], float)
        self.ky = -0.5 * c["rho"] * c["Cdy"] * c["Hx"]
        self.kz = -0.5 * c["rho"] * c["Cdz"] * c["Bx"]
        self.eps_cf = c["eps_cf"]
        self.x_st, self.w_st = veh.crossflow_stations()
        rows = WRENCH_NAMES
        self.hull = []
        for term in veh.hull_terms:
            coef = term.coefficient * 0.5 * c["rho"] * c["L"] ** term.power
            self.hull.append((rows.index(term.row), coef,
                              [parse_factor(f) for f in term.factors]))
        ctrl = problem.controller
        self.n2 = ctrl.hidden
        self.G1, self.G2 = np.array(ctrl.Gamma1, float), np.array(ctrl.Gamma2, float)
        self.W_B, self.V_B = ctrl.W_B, ctrl.V_B
        g = problem.gains
        self.k1, self.ks, self.alpha, self.beta = (np.array(g[k], float)
                                                   for k in ("k1", "ks", "alpha", "beta"))
        traj = problem.trajectories[index]
        subs = dict(zip(traj.parameter_symbols, traj.nominal_vector, strict=True))
        self._jet = [sympy.lambdify(traj.t_symbol, sympy.Matrix(d).subs(subs), "numpy")
                     for d in traj.derivatives_sym[:4]]
        dist = problem.disturbance
        text = tuple(s.replace(" ", "") for s in dist.tau_d_text)
        if all(s in ("0", "0.0") for s in text):
            self.noise = None
        elif text == _PAPER_TAU_D:
            self.noise = dist.noise["n"]
        else:
            raise NotImplementedError("the numpy reference knows tau_d = 0 and the paper's "
                                      f"tau_d only; received {list(dist.tau_d_text)}")
        self.x0 = np.asarray(problem.initial_state(index), float)
        self.e2_0 = np.asarray(problem.e2_0(index), float)
        self.nW = (self.n2 + 1) * 6
        self.nV = 19 * self.n2

    # -- plant
    def n(self, nu, eta):
        """C_RB(nu) nu - hull(nu) - cross-flow(nu) + g(eta)."""
        M = self.M_RB
        a = M[:3, :3] @ nu[:3] + M[:3, 3:] @ nu[3:]
        b = M[3:, :3] @ nu[:3] + M[3:, 3:] @ nu[3:]
        C = np.zeros((6, 6))
        C[:3, 3:] = -_skew(a)
        C[3:, :3] = -_skew(a)
        C[3:, 3:] = -_skew(b)
        hull = np.zeros(6)
        for row, coef, factors in self.hull:
            prod = coef
            for k, absolute in factors:
                prod *= abs(nu[k]) if absolute else nu[k]
            hull[row] += prod
        v, w, q, r = nu[1], nu[2], nu[4], nu[5]
        vx = v + self.x_st * r
        wx = w - self.x_st * q
        U = np.sqrt(vx * vx + wx * wx + self.eps_cf**2)
        dFy = self.ky * vx * U * self.w_st
        dFz = self.kz * wx * U * self.w_st
        cf = np.array([0.0, dFy.sum(), dFz.sum(), 0.0, -(self.x_st * dFz).sum(),
                       (self.x_st * dFy).sum()])
        phi, th = eta[3], eta[4]
        sf, cfi, st, ct = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th)
        W, B = self.W, self.B
        gx, gy, gz = self.r_g * W - self.r_b * B
        g = np.array([(W - B) * st, -(W - B) * ct * sf, -(W - B) * ct * cfi,
                      -gy * ct * cfi + gz * ct * sf, gz * st + gx * ct * cfi,
                      -gx * ct * sf - gy * st])
        return C @ nu - hull - cf + g

    def tau_d(self, t, nu):
        if self.noise is None:
            return np.zeros(6)
        nt = float(self.noise.evaluate(np.array([t]))[0])
        return np.array([nu[0] * np.sin(t / 2), 0.5 * nu[1] * np.sin(t / 4), 0.2 * nu[2] * nt,
                         0.0, 0.0, 0.0])

    # -- controller
    @staticmethod
    def _proj(theta, Y, G, bound):
        inner = np.sum(theta * Y)
        if np.sum(theta**2) >= bound and inner > 0:
            gt = G @ theta
            return Y - gt * (inner / max(np.sum(theta * gt), 1e-300))
        return Y

    def rhs(self, t, x):
        eta, nu = x[:6], x[6:12]
        Wh = x[12 : 12 + self.nW].reshape(6, self.n2 + 1).T
        Vh = x[12 + self.nW : 12 + self.nW + self.nV].reshape(self.n2, 19).T
        v = x[12 + self.nW + self.nV :]
        jet = [np.asarray(f(t), float).reshape(6) for f in self._jet]
        e1 = jet[0] - eta
        e2 = _J_inv(eta) @ (self.k1 * e1 + jet[1]) - nu
        gam = np.concatenate([[1.0], jet[0], jet[1], jet[2]])
        gam_dot = np.concatenate([[0.0], jet[1], jet[2], jet[3]])
        s = _logistic(Vh.T @ gam)
        sig = np.concatenate([[1.0], s])
        sp = np.vstack([np.zeros((1, self.n2)), np.diag(s * (1 - s))])
        tau = Wh.T @ sig + (self.ks + 1) * (e2 - self.e2_0) + v
        W_dot = self._proj(Wh, self.G1 @ np.outer(sp @ (Vh.T @ gam_dot), e2), self.G1, self.W_B)
        V_dot = self._proj(Vh, self.G2 @ np.outer(gam_dot, sp.T @ Wh @ e2), self.G2, self.V_B)
        v_dot = (self.ks + 1) * self.alpha * e2 + self.beta * np.sign(e2)
        nu_dot = np.linalg.solve(self.M, tau - self.n(nu, eta) - self.tau_d(t, nu))
        return np.concatenate([_J(eta) @ nu, nu_dot, W_dot.T.ravel(), V_dot.T.ravel(), v_dot])


def solve_reference(problem, horizon: float, output_dt: float = 0.05, index: int = 0,
                    rtol: float = 1e-8, atol: float = 1e-10, method: str = "RK45"):
    """Integrate the numpy closed loop with solve_ivp; returns (t, X (N, n_x), seconds, sol)."""
    from scipy.integrate import solve_ivp

    loop = NumpyClosedLoop(problem, index)
    n_out = max(1, int(round(horizon / output_dt)))
    t_eval = np.linspace(0.0, horizon, n_out + 1)
    start = time.perf_counter()
    sol = solve_ivp(loop.rhs, (0.0, horizon), loop.x0, method=method, t_eval=t_eval,
                    rtol=rtol, atol=atol)
    seconds = time.perf_counter() - start
    return sol.t, sol.y.T, seconds, sol
