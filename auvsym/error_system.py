"""The controller's error systems (5)-(14), (24)-(32) as CasADi Functions (SPEC sections 3-6).

All functions are built once per :class:`ErrorSystem` from SX symbols created inside the
instance, and shared by ``verify``, ``sim`` and ``codegen``. The desired trajectory enters as its
*jet*: a (6, 5) matrix whose column k is the k-th time derivative of eta_d (k = 0..4), so the
error system does not depend on which trajectory is flown. The RISE gains enter as the (24,)
parameter vector of :class:`~auvsym.controller.GainSymbols` (order k1, ks, alpha, beta).

Time derivatives are formed by the chain rule with forward-mode AD (``jtimes``) along the known
derivatives of every argument::

    e1_dot = J(eta) e2 - k1 e1          (10)
    e2_dot = r - alpha e2               (11)
    d/dt jet[:, k] = jet[:, k + 1]
    W_hat_dot, V_hat_dot                (22), (23)

Function inputs are named; see :meth:`ErrorSystem.functions` for the table.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from . import kinematics as kin
from . import network as nn
from .controller import Controller, GainSymbols

__all__ = ["ErrorSystem", "JET_ORDERS"]

#: Number of columns of the desired jet: eta_d and its derivatives up to order 4.
JET_ORDERS = 5


def _ddt(expr, pairs):
    """Total time derivative of ``expr`` given (symbol, symbol_dot) pairs (chain rule)."""
    out = ca.SX.zeros(expr.shape)
    for x, xd in pairs:
        out = out + ca.reshape(ca.jtimes(ca.vec(expr), ca.vec(x), ca.vec(xd)), *expr.shape)
    return out


class ErrorSystem:
    """Symbolic error system of the RISE + NN controller for one vehicle and disturbance model.

    Parameters
    ----------
    vehicle : auvsym.dynamics.Vehicle
        Supplies the constant inertia ``M`` (6, 6) and ``n_expr(nu, eta)``.
    controller : auvsym.controller.Controller
        Network sizes, adaptation gains and projection radii.
    disturbance : auvsym.disturbance.Disturbance
        Supplies ``tau_d_expr(t, nu)``.
    """

    def __init__(self, vehicle, controller: Controller, disturbance):
        self.vehicle = vehicle
        self.controller = controller
        self.disturbance = disturbance
        n2 = controller.hidden
        sym = ca.SX.sym
        # symbols are per instance (STYLE.md): two error systems never share them
        self.t = sym("t")
        self.e1 = sym("e1", 6)
        self.e2 = sym("e2", 6)
        self.r = sym("r", 6)
        self.r_dot = sym("r_dot", 6)
        self.jet = sym("jet", 6, JET_ORDERS)
        self.W = sym("W_hat", n2 + 1, 6)
        self.V = sym("V_hat", nn.INPUT_SIZE, n2)
        self.gains = GainSymbols.create(sym)
        self.M = ca.DM(np.asarray(vehicle.M, dtype=float))
        self.M_inv = ca.DM(np.linalg.inv(np.asarray(vehicle.M, dtype=float)))
        self._nu_s = sym("nu_s", 6)
        self._eta_s = sym("eta_s", 6)
        self._n_fn = ca.Function("n", [self._nu_s, self._eta_s],
                                 [vehicle.n_expr(self._nu_s, self._eta_s)])
        self._tau_d_fn = ca.Function("tau_d", [self.t, self._nu_s],
                                     [disturbance.tau_d_expr(self.t, self._nu_s)])

    # ------------------------------------------------------------------ building blocks
    def _jet_pairs(self, upto: int):
        """(jet columns 0..upto-1, their time derivatives) for the chain rule."""
        return [(self.jet[:, 0:upto], self.jet[:, 1 : upto + 1])]

    def _n(self, nu, eta):
        return self._n_fn(nu, eta)

    def tau_d(self, t, nu):
        return self._tau_d_fn(t, nu)

    @cached_property
    def _tau_d_derivs(self):
        """tau_d, tau_d_dot, tau_d_ddot as Functions of (t, nu, nu_dot, nu_ddot)."""
        t, nu = self.t, self._nu_s
        nu_dot = ca.SX.sym("nu_dot_s", 6)
        nu_ddot = ca.SX.sym("nu_ddot_s", 6)
        td = self._tau_d_fn(t, nu)
        td1 = _ddt(td, [(t, ca.SX(1)), (nu, nu_dot)])
        td2 = _ddt(td1, [(t, ca.SX(1)), (nu, nu_dot), (nu_dot, nu_ddot)])
        f1 = ca.Function("tau_d_dot", [t, nu, nu_dot], [td1])
        f2 = ca.Function("tau_d_ddot", [t, nu, nu_dot, nu_ddot], [td2])
        return f1, f2

    @cached_property
    def _fd_exprs(self):
        """f_d (14) and its first two time derivatives as expressions of the jet."""
        jet = self.jet
        eta_d, eta_d_dot, eta_d_ddot = jet[:, 0], jet[:, 1], jet[:, 2]
        Ji = kin.J_inv_function()(eta_d)
        Jid = kin.J_inv_dot_function()(eta_d, eta_d_dot)
        nu_star = ca.mtimes(Ji, eta_d_dot)
        nu_star_dot = ca.mtimes(Jid, eta_d_dot) + ca.mtimes(Ji, eta_d_ddot)
        f_d = ca.mtimes(self.M, nu_star_dot) + self._n(nu_star, eta_d)
        f_d_dot = _ddt(f_d, self._jet_pairs(3))
        f_d_ddot = _ddt(f_d_dot, self._jet_pairs(4))
        return nu_star, f_d, f_d_dot, f_d_ddot

    @cached_property
    def _tracking(self):
        """eta, nu_d, e1_dot, nu_d_dot, nu in terms of (e1, e2, jet, gains)."""
        g = self.gains
        jet, e1, e2 = self.jet, self.e1, self.e2
        eta = jet[:, 0] - e1
        Ji = kin.J_inv_function()(eta)
        Jm = kin.J_function()(eta)
        nu_d = ca.mtimes(Ji, g.k1 * e1 + jet[:, 1])  # (9)
        e1_dot = ca.mtimes(Jm, e2) - g.k1 * e1  # (10)
        eta_dot = jet[:, 1] - e1_dot
        nu_d_dot = ca.mtimes(kin.J_inv_dot_function()(eta, eta_dot), g.k1 * e1 + jet[:, 1]) + \
            ca.mtimes(Ji, g.k1 * e1_dot + jet[:, 2])
        nu = nu_d - e2
        e2_dot = self.r - g.alpha * e2
        return eta, nu_d, e1_dot, nu_d_dot, nu, e2_dot

    def _chain(self, e1_dot, e2_dot, jet_upto: int, extra=()):
        return [(self.e1, e1_dot), (self.e2, e2_dot), *self._jet_pairs(jet_upto), *extra]

    @cached_property
    def _S_exprs(self):
        """S (13) and S_dot in terms of (e1, e2, r, jet, gains)."""
        eta, nu_d, e1_dot, nu_d_dot, nu, e2_dot = self._tracking
        _, f_d, _, _ = self._fd_exprs
        S = ca.mtimes(self.M, nu_d_dot) + self._n(nu, eta) + \
            ca.mtimes(self.M, self.gains.alpha * self.e2) - f_d
        S_dot = _ddt(S, self._chain(e1_dot, e2_dot, 3))
        return S, S_dot

    @cached_property
    def _nn_exprs(self):
        c = self.controller
        W, V, jet, e2 = self.W, self.V, self.jet, self.e2
        gam, gam_dot = nn.gamma_d(jet), nn.gamma_d_dot(jet)
        x = ca.mtimes(V.T, gam)
        sig, sp = nn.sigma(x), nn.sigma_prime(x)
        W_dot = c.W_hat_dot(W, V, jet, e2)
        V_dot = c.V_hat_dot(W, V, jet, e2)
        N_B = -ca.mtimes([W.T, sp, V.T, gam_dot])
        N_B_dot = _ddt(N_B, [(W, W_dot), (V, V_dot), *self._jet_pairs(4)])
        return sig, sp, W_dot, V_dot, N_B, N_B_dot

    # ------------------------------------------------------------------ public Functions
    @cached_property
    def f_d_function(self) -> ca.Function:
        """jet (6, 5) -> f_d, f_d_dot, f_d_ddot (6, 1) and nu_star = J(eta_d)^-1 eta_d_dot."""
        nu_star, f_d, f_d_dot, f_d_ddot = self._fd_exprs
        return ca.Function("f_d", [self.jet], [f_d, f_d_dot, f_d_ddot, nu_star],
                           ["jet"], ["f_d", "f_d_dot", "f_d_ddot", "nu_star"])

    @cached_property
    def nu_d_function(self) -> ca.Function:
        """(e1, e2, jet, gains) -> nu_d (9), nu_d_dot, e1_dot (10), nu = nu_d - e2, eta."""
        eta, nu_d, e1_dot, nu_d_dot, nu, _ = self._tracking
        return ca.Function("nu_d", [self.e1, self.e2, self.jet, self.gains.p],
                           [nu_d, nu_d_dot, e1_dot, nu, eta],
                           ["e1", "e2", "jet", "gains"],
                           ["nu_d", "nu_d_dot", "e1_dot", "nu", "eta"])

    @cached_property
    def S_function(self) -> ca.Function:
        """(e1, e2, r, jet, gains) -> S (13), S_dot. S does not depend on r."""
        S, S_dot = self._S_exprs
        return ca.Function("S", [self.e1, self.e2, self.r, self.jet, self.gains.p], [S, S_dot],
                           ["e1", "e2", "r", "jet", "gains"], ["S", "S_dot"])

    @cached_property
    def N_d_function(self) -> ca.Function:
        """(t, e1, e2, r, r_dot, jet, gains) -> N_d = f_d_dot + tau_d_dot, N_d_dot.

        tau_d depends on the actual nu = nu_d - e2, so tau_d_dot needs
        nu_dot = nu_d_dot - e2_dot and tau_d_ddot needs nu_ddot, which involves r_dot
        (SPEC section 6).
        """
        eta, nu_d, e1_dot, nu_d_dot, nu, e2_dot = self._tracking
        _, _, f_d_dot, f_d_ddot = self._fd_exprs
        nu_dot = nu_d_dot - e2_dot
        chain = self._chain(e1_dot, e2_dot, 3, extra=[(self.r, self.r_dot)])
        nu_ddot = _ddt(nu_dot, chain)
        td1_fn, td2_fn = self._tau_d_derivs
        N_d = f_d_dot + td1_fn(self.t, nu, nu_dot)
        N_d_dot = f_d_ddot + td2_fn(self.t, nu, nu_dot, nu_ddot)
        return ca.Function(
            "N_d", [self.t, self.e1, self.e2, self.r, self.r_dot, self.jet, self.gains.p],
            [N_d, N_d_dot, nu, nu_dot], ["t", "e1", "e2", "r", "r_dot", "jet", "gains"],
            ["N_d", "N_d_dot", "nu", "nu_dot"])

    @cached_property
    def N_B_function(self) -> ca.Function:
        """(W_hat, V_hat, jet, e2) -> N_B = -W_hat^T sigma' V_hat^T gamma_d_dot, N_B_dot.

        N_B_dot runs the weights along the update laws (22), (23), hence its e2 argument.
        """
        _, _, _, _, N_B, N_B_dot = self._nn_exprs
        return ca.Function("N_B", [self.W, self.V, self.jet, self.e2], [N_B, N_B_dot],
                           ["W_hat", "V_hat", "jet", "e2"], ["N_B", "N_B_dot"])

    @cached_property
    def N_tilde_function(self) -> ca.Function:
        """(e1, e2, r, W_hat, V_hat, jet, gains) -> N_tilde (28) in the body formulation.

        ``N_tilde = -W_hat_dot^T sigma_hat - W_hat^T sigma_hat' V_hat_dot^T gamma_d + S_dot + e2``
        """
        sig, sp, W_dot, V_dot, _, _ = self._nn_exprs
        _, S_dot = self._S_exprs
        gam = nn.gamma_d(self.jet)
        N_t = -ca.mtimes(W_dot.T, sig) - ca.mtimes([self.W.T, sp, V_dot.T, gam]) + S_dot + self.e2
        return ca.Function("N_tilde",
                           [self.e1, self.e2, self.r, self.W, self.V, self.jet, self.gains.p],
                           [N_t], ["e1", "e2", "r", "W_hat", "V_hat", "jet", "gains"],
                           ["N_tilde"])

    # ------------------------------------------------------------------ controller & loop
    @cached_property
    def controller_function(self) -> ca.Function:
        """(eta, nu, jet, x_c, e2_0, gains) -> tau (18), x_c_dot, e1, e2.

        What runs on the vehicle: measured eta, nu (6,), the desired jet (6, 5) (columns 0..3
        used), the controller state x_c = [vec W_hat; vec V_hat; v] and e2(0).
        """
        return self._controller(project=True)

    def _controller(self, project: bool) -> ca.Function:
        c = self.controller
        eta = ca.SX.sym("eta", 6)
        nu = ca.SX.sym("nu", 6)
        x_c = ca.SX.sym("x_c", c.n_state)
        e2_0 = ca.SX.sym("e2_0", 6)
        g = self.gains
        jet = self.jet
        e1 = jet[:, 0] - eta
        nu_d = ca.mtimes(kin.J_inv_function()(eta), g.k1 * e1 + jet[:, 1])
        e2 = nu_d - nu
        W, V, v = c.unpack_state(x_c)
        tau = c.tau(e2, e2_0, W, V, v, jet, g)
        x_c_dot = c.state_dot(x_c, jet, e2, g, project=project)
        return ca.Function("controller", [eta, nu, jet, x_c, e2_0, g.p], [tau, x_c_dot, e1, e2],
                           ["eta", "nu", "jet", "x_c", "e2_0", "gains"],
                           ["tau", "x_c_dot", "e1", "e2"])

    def controller_step_function(self, dt: float, rule: str = "euler") -> ca.Function:
        """The discrete-time controller of the sampled-data loop and the embedded export.

        ``(eta, nu, jet, x_c, e2_0, gains) -> (tau, x_c_next, e1, e2)``: ``tau`` is computed from
        the state at the sample and held (zero-order hold) for ``dt``; the controller state
        advances by one explicit Euler step of (20), (22), (23) (``rule="euler"``, the only rule
        for now: the sign term makes higher-order rules no more accurate), after which the
        weight estimates are projected radially back onto their balls
        ``||W_hat||_F^2 <= W_B``, ``||V_hat||_F^2 <= V_B`` (the continuous projection cannot
        keep a finite step inside).

        With isotropic adaptation gains (Gamma1, Gamma2 multiples of I, as in the paper) the
        step is the *projected Euler* rule: the unprojected update, then the radial projection.
        Its limit as dt -> 0 is the projected ODE of (22), (23) (for Gamma = gamma I, proj is
        the Euclidean projection onto the tangent cone of the ball), and it skips the projection
        terms that otherwise dominate the step's cost. With anisotropic gains the continuous
        projection term (an oblique projection) is kept inside the step as well.
        """
        if rule != "euler":
            raise ValueError(f"controller step: unknown rule `{rule}`; expected euler")
        if not dt > 0:
            raise ValueError(f"controller step: `dt` must be positive; received {dt}")
        c = self.controller
        f = self._controller(project=not c.isotropic_gains)
        ins = f.sx_in()
        tau, x_c_dot, e1, e2 = f(*ins)
        x_c = ins[3]
        x_next = x_c + dt * x_c_dot
        W, V, v = c.unpack_state(x_next)

        def radial(theta, bound):
            n2 = ca.sumsqr(theta)
            return theta * ca.if_else(n2 > bound, ca.sqrt(bound / ca.fmax(n2, 1e-300)), 1)

        x_next = ca.vertcat(ca.vec(radial(W, c.W_B)), ca.vec(radial(V, c.V_B)), v)
        return ca.Function("controller_step", ins, [tau, x_next, e1, e2],
                           f.name_in(), ["tau", "x_c_next", "e1", "e2"])

    @property
    def n_closed_loop_state(self) -> int:
        """State size of the closed loop: eta, nu (12) plus the controller state."""
        return 12 + self.controller.n_state

    def closed_loop_function(self, trajectory) -> ca.Function:
        """(t, x, p) -> x_dot, tau for the closed loop with ``trajectory``.

        x = [eta (6); nu (6); x_c], p = [trajectory parameters; gains (24); e2_0 (6)].
        Plant: ``eta_dot = J(eta) nu`` (1), ``M nu_dot = tau - n(nu, eta) - tau_d(t, nu)`` (3),
        with M constant (SPEC section 2).
        """
        n_p = len(trajectory.parameter_names)
        t = self.t
        x = ca.SX.sym("x", self.n_closed_loop_state)
        p = ca.SX.sym("p", n_p + 24 + 6)
        jet = trajectory.jet_expr(t, p[0:n_p])
        gains_p = p[n_p : n_p + 24]
        e2_0 = p[n_p + 24 :]
        eta, nu, x_c = x[0:6], x[6:12], x[12:]
        tau, x_c_dot, _, _ = self.controller_function(eta, nu, jet, x_c, e2_0, gains_p)
        nu_dot = ca.mtimes(self.M_inv, tau - self._n(nu, eta) - self.tau_d(t, nu))
        eta_dot = ca.mtimes(kin.J_function()(eta), nu)
        return ca.Function("closed_loop", [t, x, p], [ca.vertcat(eta_dot, nu_dot, x_c_dot), tau],
                           ["t", "x", "p"], ["x_dot", "tau"])

    def functions(self) -> dict[str, ca.Function]:
        """All trajectory-independent Functions by name."""
        return {
            "f_d": self.f_d_function,
            "nu_d": self.nu_d_function,
            "S": self.S_function,
            "N_d": self.N_d_function,
            "N_B": self.N_B_function,
            "N_tilde": self.N_tilde_function,
            "controller": self.controller_function,
        }
