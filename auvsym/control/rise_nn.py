"""The RISE + NN control law (18)-(23) of Fischer, Bhasin and Dixon, as a :class:`Controller`.

``tau = f_d_hat + mu`` (18), ``mu = (k_s + 1)(e2 - e2(0)) + v`` (19),
``v_dot = (k_s + 1) alpha e2 + beta sgn(e2)``, ``v(0) = 0`` (20), with the weight updates (22),
(23) under the projection of Property 3.

Gains may be scalars or 6-vectors (diagonal matrices applied elementwise, docs/formulation.md
section 5). Inside the expressions the gains are symbols (:class:`GainSymbols`), so a gain sweep
evaluates the same compiled functions with new parameter values and never rebuilds them.

Layouts (:mod:`auvsym.layout`): the state is ``x_c = [vec(W_hat); vec(V_hat); v]``
(column-major vec), of size ``6 (N2 + 1) + 19 N2 + 6``; the parameters are
``p_c = [k1; ks; alpha; beta; e2(0)]`` (:data:`GAINS` then the captured initial error).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from auvsym.config.schema import RiseNNSettings
from auvsym.control import network as nn
from auvsym.control.base import (
    LAW_INPUTS,
    STEP_OUTPUTS,
    Controller,
    ControllerContext,
    check_dt,
    register_controller,
)
from auvsym.control.baselines import validated_settings
from auvsym.layout import Layout, per_axis
from auvsym.model import kinematics as kin

__all__ = ["GAIN_NAMES", "GAINS", "GainSymbols", "RiseNN", "gain_vector", "RiseNNSettings",
           "from_settings"]

#: Order of the RISE gains in the gain parameter vector (each a 6-vector).
GAIN_NAMES = ("k1", "ks", "alpha", "beta")
#: The RISE gains as one vector (what the error system's Functions take as ``gains``).
GAINS = Layout("rise_nn.gains", [
    ("k1", 6, "tracking gain of (9), 1/s"),
    ("ks", 6, "RISE feedback gain k_s of (19)"),
    ("alpha", 6, "filter gain of (11), 1/s"),
    ("beta", 6, "sign-term gain of (20)"),
])


def gain_vector(gains) -> np.ndarray:
    """Stack a mapping of RISE gains (scalars or 6-vectors) into the :data:`GAINS` vector."""
    return GAINS.pack({name: per_axis(gains[name])
                       for name in GAIN_NAMES})


@dataclass(frozen=True)
class GainSymbols:
    """The RISE gains as CasADi expressions, each (6, 1); ``p`` is the :data:`GAINS` vector."""

    p: Any
    k1: Any
    ks: Any
    alpha: Any
    beta: Any

    @classmethod
    def create(cls, sym=ca.SX.sym, prefix: str = "gain") -> GainSymbols:
        return cls.of(sym(f"{prefix}_p", GAINS.size))

    @classmethod
    def of(cls, p) -> GainSymbols:
        """Views of a :data:`GAINS`-shaped expression."""
        return cls(p=p, **{n: GAINS.get(p, n) for n in GAIN_NAMES})


class WeightState(NamedTuple):
    """The controller state split by the state layout."""

    W_hat: Any
    V_hat: Any
    v: Any


class RiseNN(Controller):
    """The RISE + NN controller of Fischer, Bhasin and Dixon, (18)-(23).

    Parameters
    ----------
    hidden : int
        N2, the number of hidden neurons.
    Gamma1 : array_like, shape (N2 + 1, N2 + 1)
        Adaptation gain of W_hat (22), symmetric positive definite.
    Gamma2 : array_like, shape (19, 19)
        Adaptation gain of V_hat (23), symmetric positive definite.
    W_B, V_B : float
        Squared Frobenius radii of the projection balls (Property 3).
    W_hat0 : array_like, shape (N2 + 1, 6), optional
        Initial output weights (default zero).
    V_hat0 : array_like, shape (19, N2), optional
        Initial input weights (default zero).
    gains : mapping, optional
        k1, ks, alpha, beta (scalars or 6-vectors): the numeric gains :meth:`parameters` packs.
    cos_min : float
        Pitch singularity guard used when e2(0) is captured.

    Attributes
    ----------
    state_layout : Layout
        ``W_hat`` (N2 + 1, 6), ``V_hat`` (19, N2), ``v`` (6).
    param_layout : Layout
        ``k1``, ``ks``, ``alpha``, ``beta``, ``e2_0`` (6 each).
    """

    name = "rise_nn"

    def __init__(self, hidden: int, Gamma1, Gamma2, W_B: float, V_B: float, *,
                 W_hat0=None, V_hat0=None, gains=None,
                 cos_min: float = kin.COS_MIN_DEFAULT):
        self.hidden = int(hidden)
        self.Gamma1 = np.asarray(Gamma1, dtype=float)
        self.Gamma2 = np.asarray(Gamma2, dtype=float)
        self.W_B = float(W_B)
        self.V_B = float(V_B)
        n2 = self.hidden
        if self.Gamma1.shape != (n2 + 1, n2 + 1) or self.Gamma2.shape != (nn.INPUT_SIZE,) * 2:
            raise ValueError("Gamma sizes do not match N2 (the config layer checks this first)")
        # sparsify drops structural zeros of diagonal gains from the expression graph
        self._G1 = ca.sparsify(ca.DM(self.Gamma1))
        self._G2 = ca.sparsify(ca.DM(self.Gamma2))
        self.state_layout = Layout("rise_nn.state", [
            ("W_hat", (n2 + 1, nn.OUTPUT_SIZE), "output-layer weight estimate (22)"),
            ("V_hat", (nn.INPUT_SIZE, n2), "input-layer weight estimate (23)"),
            ("v", 6, "RISE integral term of (20)"),
        ])
        self.param_layout = Layout("rise_nn.params", [
            *((f.name, f.shape, f.description) for f in GAINS),
            ("e2_0", 6, "e2(0), captured from the first measurement (19)"),
        ])
        self.W_hat0 = np.zeros(self.W_shape) if W_hat0 is None else np.asarray(W_hat0, float)
        self.V_hat0 = np.zeros(self.V_shape) if V_hat0 is None else np.asarray(V_hat0, float)
        self.gains = None if gains is None else {k: per_axis(gains[k]) for k in GAIN_NAMES}
        self.cos_min = float(cos_min)

    @property
    def W_shape(self) -> tuple[int, int]:
        return self.state_layout["W_hat"].shape

    @property
    def V_shape(self) -> tuple[int, int]:
        return self.state_layout["V_hat"].shape

    @property
    def n_W(self) -> int:
        return self.state_layout["W_hat"].size

    @property
    def n_V(self) -> int:
        return self.state_layout["V_hat"].size

    @property
    def n_state(self) -> int:
        """Size of the controller state [vec(W_hat); vec(V_hat); v]."""
        return self.state_layout.size

    def unpack_state(self, x_c) -> WeightState:
        """Split a controller state vector into (W_hat, V_hat, v)."""
        lay = self.state_layout
        return WeightState(lay.get(x_c, "W_hat"), lay.get(x_c, "V_hat"), lay.get(x_c, "v"))

    def pack_state(self, W_hat, V_hat, v) -> np.ndarray:
        """Numeric (n_state,) controller state from W_hat (N2+1, 6), V_hat (19, N2), v (6,)."""
        return self.state_layout.pack(W_hat=W_hat, V_hat=V_hat, v=np.reshape(v, -1))

    @staticmethod
    def split_parameters(p_c) -> tuple[GainSymbols, Any]:
        """(gains, e2_0) views of a parameter vector laid out as :attr:`param_layout`."""
        return GainSymbols.of(p_c[0 : GAINS.size]), p_c[GAINS.size :]

    # ------------------------------------------------------------------ protocol
    def tracking_errors(self, eta, nu, jet, k1):
        """e1 = eta_d - eta (5) and e2 = J(eta)^-1 (k1 e1 + eta_d_dot) - nu (8), (9)."""
        e1 = jet[:, 0] - eta
        nu_d = ca.mtimes(kin.J_inv_function()(eta), k1 * e1 + jet[:, 1])
        return e1, nu_d - nu

    def _expressions(self, eta, nu, jet, x_c, p_c, project: bool):
        g, e2_0 = self.split_parameters(p_c)
        e1, e2 = self.tracking_errors(eta, nu, jet, g.k1)
        W, V, v = self.unpack_state(x_c)
        tau = self.tau(e2, e2_0, W, V, v, jet, g)
        x_c_dot = self.state_dot(x_c, jet, e2, g, project=project)
        return tau, x_c_dot, e1, e2

    def expressions(self, eta, nu, jet, x_c, p_c):
        """(18)-(23) with the projection of Property 3."""
        return self._expressions(eta, nu, jet, x_c, p_c, project=True)

    def step(self, dt: float, rule: str = "euler") -> ca.Function:
        """The discrete-time controller of the sampled-data loop and the embedded export.

        ``(eta, nu, jet, x_c, p_c) -> (tau, x_c_next, e1, e2)``: ``tau`` is computed from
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
        check_dt(dt)
        ins = self.symbols()
        eta, nu, jet, x_c, p_c = ins
        tau, x_c_dot, e1, e2 = self._expressions(eta, nu, jet, x_c, p_c,
                                                 project=not self.isotropic_gains)
        W, V, v = self.unpack_state(x_c + dt * x_c_dot)

        def radial(theta, bound):
            n2 = ca.sumsqr(theta)
            return theta * ca.if_else(n2 > bound, ca.sqrt(bound / ca.fmax(n2, 1e-300)), 1)

        x_next = ca.vertcat(ca.vec(radial(W, self.W_B)), ca.vec(radial(V, self.V_B)), v)
        return ca.Function("controller_step", list(ins), [tau, x_next, e1, e2],
                           list(LAW_INPUTS), list(STEP_OUTPUTS))

    def step_head(self, eta, nu, jet, f_d_hat, v, e2_0, gains: GainSymbols, dt: float) -> dict:
        """The part of :meth:`step` outside the network, given the NN output ``f_d_hat``:
        ``e1, e2`` of (5), (8), (9), ``tau = f_d_hat + mu`` (18), (19) and ``v_next = v + dt
        v_dot`` (20), by the same methods :meth:`step` composes (the C export's ``loops``
        kernel runs the network and the weight updates as C loops around it)."""
        e1, e2 = self.tracking_errors(eta, nu, jet, gains.k1)
        return {"tau": f_d_hat + self.mu(e2, e2_0, v, gains), "e1": e1, "e2": e2,
                "v_next": v + dt * self.v_dot(e2, gains)}

    def initial_state(self) -> np.ndarray:
        """x_c(0) = [vec W_hat(0); vec V_hat(0); v(0) = 0]."""
        return self.pack_state(self.W_hat0, self.V_hat0, np.zeros(6))

    def e2_0(self, eta0, nu0, jet0, k1) -> np.ndarray:
        """e2(0) = J(eta(0))^-1 (k1 e1(0) + eta_d_dot(0)) - nu(0), captured by (19)."""
        eta0 = np.asarray(eta0, float).reshape(6)
        jet0 = np.asarray(jet0, float)
        kin.check_pitch(eta0, self.cos_min, "initial_state.eta")
        e1 = jet0[:, 0] - eta0
        return kin.J_inv(eta0, self.cos_min) @ (np.asarray(k1, float) * e1 + jet0[:, 1]) - \
            np.asarray(nu0, float).reshape(6)

    def parameters(self, eta0, nu0, jet0, overrides: dict | None = None) -> np.ndarray:
        """p_c = [k1; ks; alpha; beta; e2(0)] with e2(0) captured from (eta0, nu0)."""
        gains = dict(self.gains or {})
        gains.update(overrides or {})
        missing = [k for k in GAIN_NAMES if k not in gains]
        if missing:
            raise ValueError(f"rise_nn: no value for gain(s) {', '.join(missing)}")
        g = gain_vector(gains)
        return np.concatenate([g, self.e2_0(eta0, nu0, jet0, GAINS.get(g, "k1"))])

    def describe(self) -> dict:
        return {**super().describe(), "N2": self.hidden, "W_B": self.W_B, "V_B": self.V_B}

    def mu(self, e2, e2_0, v, gains: GainSymbols):
        """RISE feedback (19): ``(k_s + 1)(e2 - e2(0)) + v``."""
        return (gains.ks + 1) * (e2 - e2_0) + v

    def tau(self, e2, e2_0, W_hat, V_hat, v, jet, gains: GainSymbols):
        """Control law (18): ``tau = W_hat^T sigma(V_hat^T gamma_d) + mu``, shape (6, 1)."""
        return nn.fd_hat(W_hat, V_hat, nn.gamma_d(jet)) + self.mu(e2, e2_0, v, gains)

    def v_dot(self, e2, gains: GainSymbols):
        """(20): ``(k_s + 1) alpha e2 + beta sgn(e2)`` (sign(0) = 0)."""
        return (gains.ks + 1) * gains.alpha * e2 + gains.beta * ca.sign(e2)

    def W_hat_dot(self, W_hat, V_hat, jet, e2, project: bool = True):
        """(22), with projection unless ``project`` is False, shape (N2 + 1, 6)."""
        return nn.W_hat_dot(W_hat, V_hat, nn.gamma_d(jet), nn.gamma_d_dot(jet), e2, self._G1,
                            self.W_B if project else None)

    def V_hat_dot(self, W_hat, V_hat, jet, e2, project: bool = True):
        """(23), with projection unless ``project`` is False, shape (19, N2)."""
        return nn.V_hat_dot(W_hat, V_hat, nn.gamma_d(jet), nn.gamma_d_dot(jet), e2, self._G2,
                            self.V_B if project else None)

    @property
    def isotropic_gains(self) -> bool:
        """Both adaptation gains are multiples of the identity (Gamma = gamma I)."""
        return all(np.allclose(G, G[0, 0] * np.eye(G.shape[0]), rtol=0, atol=0)
                   for G in (self.Gamma1, self.Gamma2))

    def state_dot(self, x_c, jet, e2, gains: GainSymbols, project: bool = True):
        """Derivative of the controller state [vec(W_hat_dot); vec(V_hat_dot); v_dot]."""
        W, V, _ = self.unpack_state(x_c)
        return ca.vertcat(
            ca.vec(self.W_hat_dot(W, V, jet, e2, project)),
            ca.vec(self.V_hat_dot(W, V, jet, e2, project)),
            self.v_dot(e2, gains),
        )


def from_settings(settings, context: ControllerContext) -> RiseNN:
    """The paper's controller from its ``gains`` and ``network`` settings."""
    s = validated_settings(RiseNNSettings, settings)
    net = s.network
    n2 = net.hidden
    return RiseNN(n2, net.gamma_matrix("Gamma1"), net.gamma_matrix("Gamma2"), net.W_B, net.V_B,
                  W_hat0=net.W_hat0.build((n2 + 1, nn.OUTPUT_SIZE), "network.W_hat0"),
                  V_hat0=net.V_hat0.build((nn.INPUT_SIZE, n2), "network.V_hat0"),
                  gains=s.gains.as_arrays(), cos_min=context.cos_min)


register_controller("rise_nn", from_settings)
