"""The closed loop as one ODE, as an index-1 DAE for IDAS, and as a sampled-data step.

State ``x = [eta (6); nu (6); vec W_hat (6 (N2+1)); vec V_hat (19 N2); v (6)]`` (149 for
N2 = 5), parameters ``p = [trajectory parameters; gains (24); e2(0) (6)]`` as in
:meth:`auvsym.problem.Problem.parameter_vector`.

Forms
-----
ODE (CVODES)
    ``x_dot = f(t, x, p)`` from :meth:`auvsym.problem.Problem.closed_loop_function`:
    ``nu_dot = M^-1 (tau - n(nu, eta) - tau_d(t, nu))`` with the constant M^-1 folded in.
DAE (IDAS), never inverting M
    The body acceleration is an algebraic variable ``z = nu_dot`` (6): the differential part is
    ``eta_dot = J(eta) nu``, ``nu_dot = z``, ``x_c_dot`` from the update laws, and the algebraic
    residual is ``0 = M z - (tau - n(nu, eta) - tau_d(t, nu))`` (3). Its Jacobian in z is M,
    constant and nonsingular, so the DAE has index 1 and IDAS solves the residual with M inside
    its Newton iteration. We chose ``z = nu_dot`` over ``z = tau`` because tau is an explicit
    function of the state (18): making it algebraic would add 6 trivial equations and still
    need ``nu_dot`` to be solved from M.
Sampled data
    One sample period ``dt = 1 / rate``: the discrete controller of
    :meth:`auvsym.error_system.ErrorSystem.controller_step_function` (the function the embedded
    C export generates: tau from the sampled state, explicit Euler for the controller state,
    radial projection) computes tau, held constant (zero-order hold) while the plant
    ``(eta, nu)`` advances by ``substeps`` classical RK4 steps with ``tau_d(t, nu)`` evaluated
    at the RK stages.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from auvsym import kinematics as kin

__all__ = ["ClosedLoop"]


class ClosedLoop:
    """The closed loop of one trajectory of a :class:`~auvsym.problem.Problem`.

    Parameters
    ----------
    problem : auvsym.problem.Problem
    index : int, optional
        Trajectory index, default 0.

    Attributes
    ----------
    n_x : int
        State size (149 for N2 = 5).
    n_p : int
        Parameter size.
    x0 : ndarray, shape (n_x,)
    p : ndarray, shape (n_p,)
    """

    def __init__(self, problem, index: int = 0):
        self.problem = problem
        self.index = index
        self.trajectory = problem.trajectories[index]
        es = problem.error_system
        self.error_system = es
        self.n_x = es.n_closed_loop_state
        self.n_traj_p = len(self.trajectory.parameter_names)
        self.n_p = self.n_traj_p + 24 + 6
        self.x0 = np.asarray(problem.initial_state(index), float)
        self.p = np.asarray(problem.parameter_vector(index), float)
        self.M = np.asarray(problem.vehicle.M, float)

    # ------------------------------------------------------------------ helpers
    def _split_p(self, p):
        n = self.n_traj_p
        return p[0:n], p[n : n + 24], p[n + 24 :]

    def _symbols(self):
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", self.n_x)
        p = ca.SX.sym("p", self.n_p)
        return t, x, p

    def _loop_terms(self, t, x, p):
        """tau, x_c_dot, n + tau_d and eta_dot for symbolic (t, x, p)."""
        es = self.error_system
        tp, gains, e2_0 = self._split_p(p)
        jet = self.trajectory.jet_expr(t, tp)
        eta, nu, x_c = x[0:6], x[6:12], x[12:]
        tau, x_c_dot, _, _ = es.controller_function(eta, nu, jet, x_c, e2_0, gains)
        load = self.problem.vehicle.n_function(nu, eta) + \
            self.problem.disturbance.tau_d_function(t, nu)
        eta_dot = ca.mtimes(kin.J_function()(eta), nu)
        return tau, x_c_dot, load, eta_dot

    # ------------------------------------------------------------------ forms
    @cached_property
    def ode(self) -> ca.Function:
        """``cl_ode``: (t, x, p) -> ode (n_x): the closed loop as an explicit ODE."""
        f = self.problem.closed_loop_function(self.index)
        t, x, p = self._symbols()
        return ca.Function("cl_ode", [t, x, p], [f(t, x, p)[0]], ["t", "x", "p"], ["ode"])

    @cached_property
    def dae(self) -> ca.Function:
        """``cl_dae``: (t, x, z, p) -> (ode (n_x), alg (6)) with z = nu_dot; M is not inverted."""
        t, x, p = self._symbols()
        z = ca.SX.sym("z", 6)
        tau, x_c_dot, load, eta_dot = self._loop_terms(t, x, p)
        ode = ca.vertcat(eta_dot, z, x_c_dot)
        alg = ca.mtimes(ca.DM(self.M), z) - (tau - load)
        return ca.Function("cl_dae", [t, x, z, p], [ode, alg], ["t", "x", "z", "p"],
                           ["ode", "alg"])

    def sample_step(self, rate: float, substeps: int = 1) -> ca.Function:
        """``cl_step``: xk (n_x + 1 + n_p) -> xk_next: one controller sample with ZOH.

        ``xk = [x; k; p]`` carries the sample counter k, so the time ``t = k / rate`` stays
        exact, and the parameters p unchanged, so ``fold`` / ``mapaccum`` need no mapped input.
        """
        dt = 1.0 / float(rate)
        h = dt / int(substeps)
        es = self.error_system
        step = es.controller_step_function(dt)
        xk = ca.SX.sym("xk", self.n_x + 1 + self.n_p)
        p = xk[self.n_x + 1 :]
        tp, gains, e2_0 = self._split_p(p)
        x, k = xk[0 : self.n_x], xk[self.n_x]
        t = k * dt
        jet = self.trajectory.jet_expr(t, tp)
        eta, nu, x_c = x[0:6], x[6:12], x[12:]
        tau, x_c_next, _, _ = step(eta, nu, jet, x_c, e2_0, gains)
        M_inv = ca.DM(np.linalg.inv(self.M))
        veh, dist = self.problem.vehicle, self.problem.disturbance
        J = kin.J_function()

        def plant(tt, s):
            et, nn = s[0:6], s[6:12]
            nu_dot = ca.mtimes(M_inv, tau - veh.n_function(nn, et) - dist.tau_d_function(tt, nn))
            return ca.vertcat(ca.mtimes(J(et), nn), nu_dot)

        s = x[0:12]
        for i in range(int(substeps)):
            ti = t + i * h
            k1 = plant(ti, s)
            k2 = plant(ti + h / 2, s + h / 2 * k1)
            k3 = plant(ti + h / 2, s + h / 2 * k2)
            k4 = plant(ti + h, s + h * k3)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out = ca.vertcat(s, x_c_next, k + 1, p)
        return ca.Function("cl_step", [xk], [out], ["xk"], ["xk_next"])

    # ------------------------------------------------------------------ diagnostics
    @cached_property
    def diagnostics(self) -> ca.Function:
        """``cl_diag``: (t, x, p) -> the signals the outputs and the theorem checks need.

        Outputs (column vectors): tau (6), tau_d (6), e1, e2, r, r_dot, N_d, N_d_dot, N_B,
        N_B_dot, N_tilde (6 each), W_norm, V_norm (Frobenius), z_norm = ||[e1; e2; r]||, nu_dot (6).
        r = e2_dot + alpha e2 (11) and r_dot are taken along the continuous closed loop (the
        sign term has zero derivative almost everywhere).
        """
        es = self.error_system
        c = self.problem.controller
        t, x, p = self._symbols()
        tp, gains, e2_0 = self._split_p(p)
        jet = self.trajectory.jet_expr(t, tp)
        eta, nu, x_c = x[0:6], x[6:12], x[12:]
        tau, _, e1, e2 = es.controller_function(eta, nu, jet, x_c, e2_0, gains)
        x_dot = self.ode(t, x, p)
        nu_dot = x_dot[6:12]
        _, nu_d_dot, _, _, _ = es.nu_d_function(e1, e2, jet, gains)
        e2_dot = nu_d_dot - nu_dot
        alpha = gains[12:18]
        r = e2_dot + alpha * e2
        r_dot = ca.jtimes(r, x, x_dot) + ca.jacobian(r, t)
        N_d, N_d_dot, _, _ = es.N_d_function(t, e1, e2, r, r_dot, jet, gains)
        W, V, _ = c.unpack_state(x_c)
        N_B, N_B_dot = es.N_B_function(W, V, jet, e2)
        N_tilde = es.N_tilde_function(e1, e2, r, W, V, jet, gains)
        z = ca.vertcat(e1, e2, r)
        tau_d = self.problem.disturbance.tau_d_function(t, nu)
        names = ["tau", "tau_d", "e1", "e2", "r", "r_dot", "N_d", "N_d_dot", "N_B", "N_B_dot",
                 "N_tilde", "W_norm", "V_norm", "z_norm", "nu_dot"]
        outs = [tau, tau_d, e1, e2, r, r_dot, N_d, N_d_dot, N_B, N_B_dot,
                N_tilde, ca.norm_fro(W), ca.norm_fro(V), ca.norm_2(z), nu_dot]
        return ca.Function("cl_diag", [t, x, p], outs, ["t", "x", "p"], names)

    def evaluate_diagnostics(self, t, X, p=None) -> dict[str, np.ndarray]:
        """Diagnostics on a grid: t (N,), X (N, n_x) -> name -> ndarray (N, k) or (N,)."""
        t = np.asarray(t, float).reshape(-1)
        X = np.asarray(X, float)
        n = t.size
        p = self.p if p is None else np.asarray(p, float)
        f = self.diagnostics.map(n)
        res = f(t.reshape(1, n), X.T, np.tile(p.reshape(-1, 1), (1, n)))
        out = {}
        for name, val in zip(self.diagnostics.name_out(), res, strict=True):
            a = np.asarray(val, float).T
            out[name] = a[:, 0] if a.shape[1] == 1 else a
        return out
