"""The simulator's view of the closed loop, :class:`DiagnosedLoop`: the core
:class:`auvsym.closed_loop.ClosedLoop` (the ODE, the IDAS DAE and the sampled-data step) with
the problem's initial state and parameters, and the diagnostics the outputs and the theorem
checks need.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from auvsym.closed_loop import ClosedLoop

__all__ = ["DiagnosedLoop"]


class DiagnosedLoop(ClosedLoop):
    """The closed loop of one trajectory of a :class:`~auvsym.problem.Problem`, with its
    initial state, parameters and diagnostics.

    Parameters
    ----------
    problem : auvsym.problem.Problem
    index : int, optional
        Trajectory index, default 0.

    Attributes
    ----------
    n_x : int
        State size (149 for the paper's controller with N2 = 5).
    n_p : int
        Parameter size.
    x0 : ndarray, shape (n_x,)
    p : ndarray, shape (n_p,)
    """

    def __init__(self, problem, index: int = 0):
        super().__init__(problem.plant, problem.controller, problem.trajectories[index])
        self.problem = problem
        self.index = index
        self.x0 = np.asarray(problem.initial_state(index), float)
        self.p = np.asarray(problem.parameter_vector(index), float)
        self.M = np.asarray(problem.plant.M, float)

    # ------------------------------------------------------------------ diagnostics
    @cached_property
    def diagnostics(self) -> ca.Function:
        """``cl_diag``: (t, x, p) -> the signals the outputs and the theorem checks need.

        Every controller: tau (6), tau_d (6), e1, e2 (6 each), nu_dot (6). The RISE + NN
        controller adds r, r_dot, N_d, N_d_dot, N_B, N_B_dot, N_tilde (6 each), W_norm, V_norm
        (Frobenius) and z_norm = ||[e1; e2; r]||. r = e2_dot + alpha e2 (11) and r_dot are taken
        along the continuous closed loop (the sign term has zero derivative almost everywhere).
        """
        t, x, p = self.symbols()
        eta, nu, x_c, _, p_c = self.split(x, p)
        jet = self.jet(t, p)
        tau, _, e1, e2 = self.controller.law()(eta, nu, jet, x_c, p_c)
        x_dot = self.ode(t, x, p)
        nu_dot = self.state_layout.get(x_dot, "plant.nu")
        tau_d = self.plant.tau_d(t, nu)
        names = ["tau", "tau_d", "e1", "e2", "nu_dot"]
        outs = [tau, tau_d, e1, e2, nu_dot]
        if self.plant.thrusters is not None:  # commanded thrust, applied thrust, applied wrench
            u_cmd, u = self.plant.thrust(tau)
            names += ["u_command", "u", "tau_applied"]
            outs += [u_cmd, u, self.plant.applied(tau)]
        an = self.problem.analysis
        if an is not None:
            es = an.error_system
            sg = an.signals(self, t, x, p, jet=jet, errors=(e1, e2), x_dot=x_dot)
            r, gains = sg.r, sg.gains
            r_dot = ca.jtimes(r, x, x_dot) + ca.jacobian(r, t)
            N_d, N_d_dot = es.N_d_function(t, e1, e2, r, r_dot, jet, gains.p)[0:2]
            W, V, _ = self.controller.unpack_state(x_c)
            N_B, N_B_dot = es.N_B_function(W, V, jet, e2)
            N_tilde = es.N_tilde_function(e1, e2, r, W, V, jet, gains.p)
            z = ca.vertcat(e1, e2, r)
            names += ["r", "r_dot", "N_d", "N_d_dot", "N_B", "N_B_dot", "N_tilde", "W_norm",
                      "V_norm", "z_norm"]
            outs += [r, r_dot, N_d, N_d_dot, N_B, N_B_dot, N_tilde, ca.norm_fro(W),
                     ca.norm_fro(V), ca.norm_2(z)]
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
