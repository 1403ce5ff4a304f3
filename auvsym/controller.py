"""The RISE + NN control law (18)-(23) as CasADi expressions.

``tau = f_d_hat + mu`` (18), ``mu = (k_s + 1)(e2 - e2(0)) + v`` (19),
``v_dot = (k_s + 1) alpha e2 + beta sgn(e2)``, ``v(0) = 0`` (20).

Gains may be scalars or 6-vectors (diagonal matrices applied elementwise, SPEC section 5). Inside
the expressions the gains are symbols (:class:`GainSymbols`), so a gain sweep evaluates the same
compiled functions with new parameter values and never rebuilds them.

The controller state is ``x_c = [vec(W_hat); vec(V_hat); v]`` (column-major vec), of size
``6 (N2 + 1) + 19 N2 + 6``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import network as nn

__all__ = ["GAIN_NAMES", "GainSymbols", "Controller", "gain_vector"]

#: Order of the RISE gains in the gain parameter vector (each a 6-vector).
GAIN_NAMES = ("k1", "ks", "alpha", "beta")


def gain_vector(gains) -> np.ndarray:
    """Stack a mapping of RISE gains (scalars or 6-vectors) into the (24,) parameter vector."""
    out = []
    for name in GAIN_NAMES:
        g = np.broadcast_to(np.asarray(gains[name], dtype=float), (6,))
        out.append(g)
    return np.concatenate(out)


@dataclass(frozen=True)
class GainSymbols:
    """The RISE gains as CasADi symbols, each (6, 1); ``p`` is their (24, 1) concatenation."""

    p: object
    k1: object
    ks: object
    alpha: object
    beta: object

    @classmethod
    def create(cls, sym=ca.SX.sym, prefix: str = "gain") -> GainSymbols:
        p = sym(f"{prefix}_p", 24)
        return cls(p=p, k1=p[0:6], ks=p[6:12], alpha=p[12:18], beta=p[18:24])


class Controller:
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
    """

    def __init__(self, hidden: int, Gamma1, Gamma2, W_B: float, V_B: float):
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

    @property
    def W_shape(self) -> tuple[int, int]:
        return (self.hidden + 1, nn.OUTPUT_SIZE)

    @property
    def V_shape(self) -> tuple[int, int]:
        return (nn.INPUT_SIZE, self.hidden)

    @property
    def n_W(self) -> int:
        return (self.hidden + 1) * nn.OUTPUT_SIZE

    @property
    def n_V(self) -> int:
        return nn.INPUT_SIZE * self.hidden

    @property
    def n_state(self) -> int:
        """Size of the controller state [vec(W_hat); vec(V_hat); v]."""
        return self.n_W + self.n_V + 6

    def unpack_state(self, x_c):
        """Split a controller state vector into (W_hat, V_hat, v) expressions."""
        W = ca.reshape(x_c[0 : self.n_W], *self.W_shape)
        V = ca.reshape(x_c[self.n_W : self.n_W + self.n_V], *self.V_shape)
        v = x_c[self.n_W + self.n_V :]
        return W, V, v

    def pack_state(self, W_hat, V_hat, v) -> np.ndarray:
        """Numeric (n_state,) controller state from W_hat (N2+1, 6), V_hat (19, N2), v (6,)."""
        return np.concatenate(
            [
                np.asarray(W_hat, float).reshape(-1, order="F"),
                np.asarray(V_hat, float).reshape(-1, order="F"),
                np.asarray(v, float).reshape(-1),
            ]
        )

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
