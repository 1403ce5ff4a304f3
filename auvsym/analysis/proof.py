"""Theorem 2's proof quantities of one loop, each with one owner (docs/formulation.md sections
5-7): the filtered error r (11), z = [e1; e2; r], P(0) (37), the bound of Q(0) (38), y(0) (36)
and V(y(0), 0) (39).

:class:`RiseAnalysis` is what a :class:`~auvsym.problem.Problem` flown by the RISE + NN
controller offers as ``problem.analysis`` (None for a controller without a proof): ``verify``
evaluates these Functions at the configured initial state, ``sim.roa`` maps them over initial
states, the simulator's diagnostics and the Monte Carlo kernel take r and z from here.

The formulas take CasADi symbols or numbers alike:

- ``r = e2_dot + alpha e2`` (11) with ``e2_dot = nu_d_dot - nu_dot`` (9), nu_dot the plant's
  along the continuous loop (the sign term has zero derivative almost everywhere);
- ``P(0) = sum_i beta_i |e2_i(0)| - e2(0)^T (N_d(0) + N_B(0))`` (37) (the proof's scalar beta1 =
  min beta in check-gains, the per-axis beta in the run's P(t));
- ``Q(0) <= alpha / 2 ((sqrt(W_B) + ||W_hat(0)||_F)^2 / lambda(Gamma1) + (sqrt(V_B) +
  ||V_hat(0)||_F)^2 / lambda(Gamma2))`` (38) with ``||W~||_F <= sqrt(W_B) + ||W_hat(0)||_F``
  (the ideal weights lie in the ball, the estimate at W_hat(0)); lambda_min gives the bound,
  lambda_max a lower bound of its worst case over the ideal weights;
- ``y(0) = [z(0); sqrt(P(0)); sqrt(Q(0))]`` with ``max(P(0), 0)``, and ``V(y(0), 0) = e1^T e1 /
  2 + e2^T e2 / 2 + r^T M r / 2 + max(P(0), 0) + Q(0)``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from auvsym.control.rise_nn import GAINS, GainSymbols
from auvsym.layout import per_axis

__all__ = ["RiseAnalysis", "LoopSignals", "filtered", "p0", "q0_coefficient"]


def filtered(e2_dot, e2, alpha):
    """r = e2_dot + alpha e2 (11)."""
    return e2_dot + alpha * e2


def p0(beta, e2, N0):
    """P(0) = sum_i beta_i |e2_i(0)| - e2(0)^T N(0) (37), N(0) = N_d(0) + N_B(0); ``beta`` a
    scalar or per axis. CasADi in, CasADi out; numbers in, a float out."""
    if isinstance(e2, (ca.SX, ca.MX)):
        return ca.sum1(beta * ca.fabs(e2)) - ca.dot(e2, N0)
    e2 = np.asarray(e2, float).reshape(-1)
    return float(np.sum(np.asarray(beta, float) * np.abs(e2)) -
                 e2 @ np.asarray(N0, float).reshape(-1))


def q0_coefficient(W_B: float, V_B: float, W0_norm: float, V0_norm: float, lam1: float,
                   lam2: float) -> float:
    """c with Q(0) <= alpha / 2 c (38): (sqrt(W_B) + ||W_hat(0)||_F)^2 / lam1 + (sqrt(V_B) +
    ||V_hat(0)||_F)^2 / lam2, lam_i an eigenvalue bound of Gamma_i (lambda_min: the bound;
    lambda_max: a lower bound of the worst case over the ideal weights)."""
    return (math.sqrt(W_B) + W0_norm) ** 2 / lam1 + (math.sqrt(V_B) + V0_norm) ** 2 / lam2


class LoopSignals(NamedTuple):
    """The RISE + NN signals of a loop at symbolic (t, x, p), from :meth:`RiseAnalysis.signals`."""

    jet: Any
    e1: Any
    e2: Any
    r: Any
    x_dot: Any
    nu_dot: Any
    gains: GainSymbols


class RiseAnalysis:
    """The proof quantities of a loop flown by :class:`~auvsym.control.RiseNN`.

    Parameters
    ----------
    error_system : auvsym.analysis.ErrorSystem
    controller : auvsym.control.RiseNN
        Its adaptation gains, weight radii and initial weights enter Q(0); its gains are
        Function inputs everywhere (a copy of the problem with other gains shares this object).
    M : ndarray (6, 6)
        The vehicle's inertia (V's r^T M r / 2).
    """

    def __init__(self, error_system, controller, M):
        self.error_system = error_system
        self.controller = controller
        self.M = np.asarray(M, float)
        self._initial: dict[int, ca.Function] = {}

    # ------------------------------------------------------------------ r and z
    def filtered_error(self, e1, e2, nu_dot, jet, g):
        """r (11) at errors (e1, e2) with the plant's nu_dot, the jet and the gain vector g:
        e2_dot = nu_d_dot - nu_dot with nu_d_dot from the error system (9)."""
        nu_d_dot = self.error_system.nu_d_function(e1, e2, jet, g)[1]
        return filtered(nu_d_dot - nu_dot, e2, GAINS.get(g, "alpha"))

    def signals(self, loop, t, x, p, *, jet=None, errors=None, x_dot=None) -> LoopSignals:
        """e1, e2 (the controller's), x_dot, nu_dot (the loop's continuous dynamics) and r at
        symbolic (t, x, p) of ``loop`` (a :class:`~auvsym.closed_loop.ClosedLoop`); ``jet``,
        ``errors`` (e1, e2 of the controller's law) and ``x_dot`` at (t, x, p) when the caller
        has them, so that the graph holds each once."""
        eta, nu, x_c, _, p_c = loop.split(x, p)
        if jet is None:
            jet = loop.jet(t, p)
        if errors is None:
            errors = loop.controller.law()(eta, nu, jet, x_c, p_c)[2:4]
        e1, e2 = errors
        if x_dot is None:
            x_dot = loop.ode(t, x, p)
        nu_dot = loop.state_layout.get(x_dot, "plant.nu")
        gains, _ = loop.controller.split_parameters(p_c)
        r = self.filtered_error(e1, e2, nu_dot, jet, gains.p)
        return LoopSignals(jet, e1, e2, r, x_dot, nu_dot, gains)

    # ------------------------------------------------------------------ Q(0)
    def q0_coefficients(self) -> tuple[float, float]:
        """(c with lambda_min(Gamma_i): the bound's, c with lambda_max: the lower bound's) of
        :func:`q0_coefficient` at the controller's Gammas, radii and initial weights."""
        c = self.controller
        W0n = float(np.linalg.norm(c.W_hat0))
        V0n = float(np.linalg.norm(c.V_hat0))
        e1, e2 = np.linalg.eigvalsh(c.Gamma1), np.linalg.eigvalsh(c.Gamma2)
        return (q0_coefficient(c.W_B, c.V_B, W0n, V0n, float(e1.min()), float(e2.min())),
                q0_coefficient(c.W_B, c.V_B, W0n, V0n, float(e1.max()), float(e2.max())))

    # ------------------------------------------------------------------ y(0), V(0)
    def initial_function(self, loop, index: int) -> ca.Function:
        """``initial``: (eta0, nu0, g, beta, alpha_q, q_coef) -> e1, e2, r, z_norm, N0, P0,
        Q0, y0_norm, V0 at t = 0 of ``loop`` (trajectory ``index``, its nominal parameters),
        for the initial state (eta0, nu0) (e2(0) captured from it, as the controller does),
        the gain vector g, P(0)'s beta (scalar or (6,)) and Q(0) = alpha_q / 2 q_coef.

        r(0) = e2_dot(0) + alpha e2(0) with nu_dot(0) from the plant at tau(0) (mu(0) = 0 since
        v(0) = 0 and e2 - e2(0) = 0). Cached per trajectory."""
        got = self._initial.get(index)
        if got is not None:
            return got
        es, ctrl = self.error_system, self.controller
        traj = loop.trajectory
        tp = np.asarray(traj.nominal_vector, float).reshape(-1)
        jet0 = ca.DM(np.asarray(traj.jet_function(0.0, tp), float))
        eta0, nu0 = ca.SX.sym("eta0", 6), ca.SX.sym("nu0", 6)
        g = ca.SX.sym("g", GAINS.size)
        beta, alpha_q, q_coef = ca.SX.sym("beta", 6), ca.SX.sym("alpha_q"), ca.SX.sym("q_coef")
        e1, e2 = ctrl.tracking_errors(eta0, nu0, jet0, GAINS.get(g, "k1"))
        x0 = ca.vertcat(eta0, nu0, ca.DM(np.asarray(ctrl.initial_state(), float).reshape(-1)))
        p = ca.vertcat(ca.DM(tp), g, e2)  # [trajectory; gains; e2(0)] (the param layout)
        if loop.param_layout.size != p.shape[0]:
            raise ValueError("initial: unexpected closed-loop parameter layout")
        nu_dot0 = loop.state_layout.get(loop.ode(0.0, x0, p), "plant.nu")
        r = self.filtered_error(e1, e2, nu_dot0, jet0, g)
        N_d0 = es.N_d_function(0.0, e1, e2, r, ca.DM.zeros(6), jet0, g)[0]
        N_B0 = es.N_B_function(ca.DM(ctrl.W_hat0), ca.DM(ctrl.V_hat0), jet0,
                               ca.DM.zeros(6))[0]
        N0 = N_d0 + N_B0
        P0 = p0(beta, e2, N0)
        Q0 = alpha_q / 2 * q_coef
        z2 = ca.sumsqr(e1) + ca.sumsqr(e2) + ca.sumsqr(r)
        kinetic = 0.5 * ca.sumsqr(e1) + 0.5 * ca.sumsqr(e2) + \
            0.5 * ca.dot(r, ca.mtimes(ca.DM(self.M), r))
        Pp = ca.fmax(P0, 0)
        F = ca.Function("initial", [eta0, nu0, g, beta, alpha_q, q_coef],
                        [e1, e2, r, ca.sqrt(z2), N0, P0, Q0, ca.sqrt(z2 + Pp + Q0),
                         kinetic + Pp + Q0],
                        ["eta0", "nu0", "g", "beta", "alpha_q", "q_coef"],
                        ["e1", "e2", "r", "z_norm", "N0", "P0", "Q0", "y0_norm", "V0"])
        self._initial[index] = F
        return F

    def initial_values(self, loop, index: int, eta0, nu0, g, beta, alpha_q: float,
                       q_coef: float) -> dict:
        """:meth:`initial_function` evaluated: vectors as ndarray (6,), the rest as floats."""
        F = self.initial_function(loop, index)
        out = F(eta0=np.asarray(eta0, float), nu0=np.asarray(nu0, float),
                g=np.asarray(g, float), beta=per_axis(beta),
                alpha_q=float(alpha_q), q_coef=float(q_coef))
        return {k: (np.asarray(v, float).reshape(-1) if v.numel() > 1 else float(v))
                for k, v in out.items()}
