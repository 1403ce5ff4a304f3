"""The closed loop: a :class:`~auvsym.plant.Plant`, a :class:`~auvsym.control.Controller` and one
desired trajectory. The one owner of the loop's state and parameter layouts and of its forms.

State ``x = [eta (6); nu (6); x_c]`` (:attr:`ClosedLoop.state_layout`, parts ``plant`` and
``controller``); parameters ``p = [trajectory parameters; p_c]``
(:attr:`ClosedLoop.param_layout`, parts ``trajectory`` and ``controller``).

Forms
-----
ODE (CVODES)
    ``x_dot = f(t, x, p)``: the plant's ``nu_dot = M^-1 (tau - n(nu, eta) - tau_d(t, nu))`` with
    the constant M^-1 folded in, and the controller's law.
DAE (IDAS), never inverting M
    The body acceleration is an algebraic variable ``z = nu_dot`` (6): the differential part is
    ``eta_dot = J(eta) nu``, ``nu_dot = z``, ``x_c_dot`` from the law, and the algebraic
    residual is the plant's ``0 = M z - (tau - n(nu, eta) - tau_d(t, nu))`` (3). Its Jacobian
    in z is M, constant and nonsingular, so the DAE has index 1. ``z = nu_dot`` rather than
    ``z = tau``: tau is an explicit function of the state (18), so making it algebraic would add
    6 trivial equations and still need ``nu_dot`` solved from M.
Sampled data
    One sample period ``dt = 1 / rate``: the controller's discrete :meth:`step` (the function
    the embedded C export generates) computes tau from the sampled state, held constant
    (zero-order hold) while the plant advances by ``substeps`` classical RK4 steps
    (:meth:`Plant.rk4_step`, tau_d evaluated at the RK stages).
"""

from __future__ import annotations

import math
from functools import cached_property

import casadi as ca
import numpy as np

from auvsym.layout import Layout

__all__ = ["ClosedLoop"]


_AFFINE_OPS = {ca.OP_ADD, ca.OP_SUB, ca.OP_NEG, ca.OP_MUL, ca.OP_TWICE, ca.OP_DIV}


def _affine(op, args):
    """(slope, offset) of ``op`` on affine functions of t (each (slope, offset) or None)."""
    if op not in _AFFINE_OPS or any(a is None for a in args):
        return None
    if op == ca.OP_ADD:
        return (args[0][0] + args[1][0], args[0][1] + args[1][1])
    if op == ca.OP_SUB:
        return (args[0][0] - args[1][0], args[0][1] - args[1][1])
    if op == ca.OP_NEG:
        return (-args[0][0], -args[0][1])
    if op == ca.OP_TWICE:
        return (2 * args[0][0], 2 * args[0][1])
    a, b = args
    if op == ca.OP_MUL:
        if a[0] == 0:
            return (a[1] * b[0], a[1] * b[1])
        if b[0] == 0:
            return (b[1] * a[0], b[1] * a[1])
        return None
    if b[0] == 0 and b[1] != 0:  # OP_DIV by a constant
        return (a[0] / b[1], a[1] / b[1])
    return None


def _shared_sinusoids(f: ca.Function, t_index: int) -> ca.Function:
    """``f`` (an SX Function) with every ``sin(w t + o)`` / ``cos(w t + o)`` of its scalar input
    ``t_index`` (w, o numbers) rewritten over one sin and cos per frequency w: with
    ``a = w t + o0`` the first such argument, ``sin(a + d) = sin a cos d + cos a sin d`` and
    ``cos(a + d) = cos a cos d - sin a sin d`` (``d = o - o0``; cos d, sin d numbers). Every other
    operation is rebuilt unchanged, but ``tan(a)``, which becomes ``sin(a) / cos(a)`` (the
    kinematics take sin and cos of the same angle: after ``casadi.cse`` and gcc's fusion one
    ``sincos``). An RK4 step evaluates the disturbance's sinusoids at three times per sample:
    this leaves one sin and cos (one ``sincos``) of each."""
    ins = f.sx_in()
    nz = [ca.vertsplit(ca.vec(x)) if x.numel() else [] for x in ins]
    outs: list[list] = [[ca.SX(0)] * f.sparsity_out(i).nnz() for i in range(f.n_out())]
    work: dict[int, ca.SX] = {}
    aff: dict[int, tuple[float, float] | None] = {}
    groups: dict[float, tuple[float, ca.SX, ca.SX]] = {}
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        i, o = f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_CONST:
            c = float(f.instruction_constant(k))
            work[o[0]], aff[o[0]] = ca.SX(c), (0.0, c)
        elif op == ca.OP_INPUT:
            work[o[0]] = nz[i[0]][i[1]]
            aff[o[0]] = (1.0, 0.0) if i[0] == t_index else None
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = work[i[0]]
        elif op in (ca.OP_SIN, ca.OP_COS) and (arg := aff.get(i[0])) is not None and arg[0]:
            w, off = arg
            if w not in groups:
                groups[w] = (off, ca.sin(work[i[0]]), ca.cos(work[i[0]]))
            off0, S, C = groups[w]
            d = off - off0
            if d == 0:
                work[o[0]] = S if op == ca.OP_SIN else C
            elif op == ca.OP_SIN:
                work[o[0]] = S * math.cos(d) + C * math.sin(d)
            else:
                work[o[0]] = C * math.cos(d) - S * math.sin(d)
            aff[o[0]] = None
        elif op == ca.OP_TAN:  # sin / cos: with the sin and cos of the same argument
            work[o[0]] = ca.sin(work[i[0]]) / ca.cos(work[i[0]])  # (J(eta)), one sincos
            aff[o[0]] = None
        else:
            args = [work[j] for j in i]
            work[o[0]] = (ca.SX.unary(op, args[0]) if len(args) == 1
                          else ca.SX.binary(op, args[0], args[1]))
            aff[o[0]] = _affine(op, [aff.get(j) for j in i])
    res = [ca.SX(f.sparsity_out(j), ca.vertcat(*outs[j])) if outs[j] else
           ca.SX(f.sparsity_out(j)) for j in range(f.n_out())]
    return ca.Function(f.name(), ins, res, f.name_in(), f.name_out())


class ClosedLoop:
    """The loop of ``plant``, ``controller`` and ``trajectory``.

    Parameters
    ----------
    plant : auvsym.plant.Plant
    controller : auvsym.control.Controller
    trajectory : auvsym.model.trajectory.Trajectory

    Attributes
    ----------
    state_layout, param_layout : Layout
    n_x, n_p : int
        Sizes of the state and the parameter vector.
    """

    def __init__(self, plant, controller, trajectory):
        self.plant = plant
        self.controller = controller
        self.trajectory = trajectory
        self.trajectory_layout = Layout(
            "trajectory.params", [(name, 1) for name in trajectory.parameter_names])
        self.state_layout = Layout.compose(
            "closed_loop.state", {"plant": plant.state_layout,
                                  "controller": controller.state_layout})
        self.param_layout = Layout.compose(
            "closed_loop.params", {"trajectory": self.trajectory_layout,
                                   "controller": controller.param_layout})
        self.n_x = self.state_layout.size
        self.n_p = self.param_layout.size

    # ------------------------------------------------------------------ pieces
    def symbols(self):
        """Fresh (t, x, p) symbols."""
        return ca.SX.sym("t"), self.state_layout.symbol("x"), self.param_layout.symbol("p")

    def split(self, x, p):
        """(eta, nu, x_c, trajectory parameters, p_c) views of (x, p)."""
        sl, pl = self.state_layout, self.param_layout
        return (sl.get(x, "plant.eta"), sl.get(x, "plant.nu"), sl.get(x, "controller"),
                pl.get(p, "trajectory"), pl.get(p, "controller"))

    def jet(self, t, p):
        """The desired (6, 5) jet at time t for the trajectory parameters inside p."""
        return self.trajectory.jet_expr(t, self.param_layout.get(p, "trajectory"))

    def law(self, t, x, p):
        """(tau, x_c_dot, e1, e2) of the controller's continuous law at (t, x, p)."""
        eta, nu, x_c, _, p_c = self.split(x, p)
        return self.controller.law()(eta, nu, self.jet(t, p), x_c, p_c)

    # ------------------------------------------------------------------ forms
    @cached_property
    def ode_function(self) -> ca.Function:
        """``closed_loop``: (t, x, p) -> (x_dot, tau)."""
        t, x, p = self.symbols()
        eta, nu, *_ = self.split(x, p)
        tau, x_c_dot, _, _ = self.law(t, x, p)
        plant_x = self.state_layout.get(x, "plant")
        x_dot = ca.vertcat(self.plant.rhs(t, plant_x, tau), x_c_dot)
        return ca.Function("closed_loop", [t, x, p], [x_dot, tau], ["t", "x", "p"],
                           ["x_dot", "tau"])

    @cached_property
    def ode(self) -> ca.Function:
        """``cl_ode``: (t, x, p) -> ode (n_x): the closed loop as an explicit ODE."""
        t, x, p = self.symbols()
        return ca.Function("cl_ode", [t, x, p], [self.ode_function(t, x, p)[0]],
                           ["t", "x", "p"], ["ode"])

    @cached_property
    def dae(self) -> ca.Function:
        """``cl_dae``: (t, x, z, p) -> (ode (n_x), alg (6)) with z = nu_dot; M is not inverted."""
        t, x, p = self.symbols()
        z = ca.SX.sym("z", 6)
        eta, nu, *_ = self.split(x, p)
        tau, x_c_dot, _, _ = self.law(t, x, p)
        ode = ca.vertcat(self.plant.eta_dot(eta, nu), z, x_c_dot)
        alg = self.plant.residual(t, eta, nu, z, tau)
        return ca.Function("cl_dae", [t, x, z, p], [ode, alg], ["t", "x", "z", "p"],
                           ["ode", "alg"])

    def sample_function(self, dt: float, substeps: int = 1) -> ca.Function:
        """``cl_sample``: (x, t, p) -> (x_next, tau, e1, e2): one controller sample with ZOH.

        The controller step and the plant's RK4 steps are one expression graph with common
        subexpressions merged (``casadi.cse``: the NN's hidden layer, shared by tau and both
        update laws, J(eta) of the controller and of the first RK stage, the disturbance at the
        two mid-stage times are each computed once), which changes no operation's result; and
        the sinusoids of time (the disturbance's at the RK stage times t, t + dt/2, t + dt, the
        trajectory's) share one sin and cos per frequency and tan is sin / cos
        (:func:`_shared_sinusoids`), which changes results by rounding only (about 1e-16 of
        the amplitude; over the paper's 100 s at 1 kHz the state moved by 3e-20)."""
        t, x, p = self.symbols()
        eta, nu, x_c, _, p_c = self.split(x, p)
        tau, x_c_next, e1, e2 = self.controller.step(dt)(eta, nu, self.jet(t, p), x_c, p_c)
        plant_next = self.plant.rk4_step(t, self.state_layout.get(x, "plant"), tau, dt,
                                         substeps)
        raw = ca.Function("cl_sample", [x, t, p], [ca.vertcat(plant_next, x_c_next), tau, e1,
                                                     e2])
        outs = ca.cse(_shared_sinusoids(raw, 1)(x, t, p))
        return ca.Function("cl_sample", [x, t, p], outs, ["x", "t", "p"],
                           ["x_next", "tau", "e1", "e2"])

    def sample_step(self, rate: float, substeps: int = 1) -> ca.Function:
        """``cl_step``: xk (n_x + 1 + n_p) -> xk_next: one controller sample with ZOH.

        ``xk = [x; k; p]`` carries the sample counter k, so the time ``t = k / rate`` stays
        exact, and the parameters p unchanged, so ``fold`` / ``mapaccum`` need no mapped input.
        """
        dt = 1.0 / float(rate)
        xk = ca.SX.sym("xk", self.n_x + 1 + self.n_p)
        x, k, p = xk[0 : self.n_x], xk[self.n_x], xk[self.n_x + 1 :]
        x_next = self.sample_function(dt, substeps)(x, k * dt, p)[0]
        return ca.Function("cl_step", [xk], [ca.vertcat(x_next, k + 1, p)], ["xk"],
                           ["xk_next"])

    # ------------------------------------------------------------------ numbers
    def initial_state(self, eta0, nu0) -> np.ndarray:
        """x(0) = [eta(0); nu(0); x_c(0)]."""
        return np.concatenate([np.asarray(eta0, float).reshape(6),
                               np.asarray(nu0, float).reshape(6),
                               np.asarray(self.controller.initial_state(), float).reshape(-1)])

    def parameters(self, eta0, nu0, traj_params=None, overrides: dict | None = None
                   ) -> np.ndarray:
        """p = [trajectory parameters; p_c], p_c from the first measurement (eta0, nu0)."""
        traj = self.trajectory
        tp = traj.nominal_vector if traj_params is None else traj_params
        tp = np.asarray(tp, float).reshape(-1)
        jet0 = np.asarray(traj.jet_function(0.0, tp))
        p_c = self.controller.parameters(eta0, nu0, jet0, overrides)
        return np.concatenate([tp, np.asarray(p_c, float).reshape(-1)])
