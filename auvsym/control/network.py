"""The three-layer neural network of (15)-(23): activation, feedforward, update laws, projection.

Shapes (N2 hidden neurons, input size 19 = 1 + 3*6, docs/formulation.md section 4):

* ``gamma_d``: NN input, (19, 1) ``[1, eta_d, eta_d_dot, eta_d_ddot]`` (16)
* ``V_hat``: (19, N2), first-to-second layer weights
* ``W_hat``: (N2 + 1, 6), second-to-third layer weights (bias row first)
* ``sigma``: (N2 + 1, 1), ``sigma_prime``: (N2 + 1, N2)

Every function takes and returns CasADi expressions (SX or MX) and creates no symbols.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from auvsym.layout import NN_INPUT_SIZE

__all__ = [
    "INPUT_SIZE",
    "OUTPUT_SIZE",
    "logistic",
    "sigma",
    "sigma_prime",
    "gamma_d",
    "gamma_d_dot",
    "gamma_d_ddot",
    "fd_hat",
    "project",
    "W_hat_dot",
    "V_hat_dot",
    "LOGISTIC_D1_MAX",
    "LOGISTIC_D2_MAX",
]

#: Size of the NN input gamma_d: 1 + 6 + 6 + 6 (:data:`auvsym.layout.NN_INPUT_SIZE`).
INPUT_SIZE = NN_INPUT_SIZE
#: Size of the NN output (one per DOF).
OUTPUT_SIZE = 6
#: sup |s'| of the logistic s(x) = 1/(1 + exp(-x)): s' = s(1 - s) <= 1/4 at x = 0.
LOGISTIC_D1_MAX = 0.25
#: sup |s''| of the logistic: s'' = s'(1 - 2s), maximal at s = 1/2 -+ 1/(2 sqrt 3): 1/(6 sqrt 3).
LOGISTIC_D2_MAX = 1.0 / (6.0 * np.sqrt(3.0))


def logistic(x):
    """Logistic function written as 0.5 (1 + tanh(x/2)): equal to 1/(1+exp(-x)) without overflow."""
    return 0.5 * (1 + ca.tanh(x / 2))


def sigma(x):
    """Activation with bias row first, (15): ``[1; s(x)]``, shape (N2 + 1, 1) for x (N2, 1)."""
    return ca.vertcat(1, logistic(x))


def sigma_prime(x):
    """d sigma / d x: ``[0_(1 x N2); diag(s (1 - s))]``, shape (N2 + 1, N2)."""
    s = logistic(x)
    n2 = x.shape[0]
    return ca.vertcat(ca.DM.zeros(1, n2), ca.diag(s * (1 - s)))


def gamma_d(jet):
    """NN input (16) from the desired jet (6, >= 3): ``[1, eta_d, eta_d_dot, eta_d_ddot]``."""
    return ca.vertcat(1, jet[:, 0], jet[:, 1], jet[:, 2])


def gamma_d_dot(jet):
    """Time derivative of (16): ``[0, eta_d_dot, eta_d_ddot, eta_d_dddot]``; jet (6, >= 4)."""
    return ca.vertcat(0, jet[:, 1], jet[:, 2], jet[:, 3])


def gamma_d_ddot(jet):
    """Second time derivative of (16): ``[0, eta_d_ddot, eta_d_dddot, eta_d_ddddot]``; jet
    (6, 5)."""
    return ca.vertcat(0, jet[:, 2], jet[:, 3], jet[:, 4])


def fd_hat(W_hat, V_hat, gamma):
    """NN feedforward (21): ``W_hat^T sigma(V_hat^T gamma_d)``, shape (6, 1)."""
    return ca.mtimes(W_hat.T, sigma(ca.mtimes(V_hat.T, gamma)))


def project(theta, Y, Gamma, bound: float):
    """Projection keeping ``||theta||_F^2 <= bound`` (Property 3, docs/formulation.md section 4).

    For an estimate ``theta`` with nominal update ``Y = Gamma G``::

        proj(Y) = Y                                            if ||theta||_F^2 < bound
                                                                or tr(theta^T Y) <= 0
                = Y - Gamma theta tr(theta^T Y) / tr(theta^T Gamma theta)   otherwise

    Outside the ball the correction makes ``tr(theta^T proj(Y)) = 0``: the estimate moves
    tangentially to the sphere ``||theta||_F^2 = const`` and its norm does not grow.

    Parameters
    ----------
    theta, Y : casadi expression, same shape
    Gamma : casadi.DM, shape (rows(theta), rows(theta)), symmetric positive definite
    bound : float, the squared radius (W_B or V_B)
    """
    inner = ca.dot(theta, Y)
    gtheta = ca.mtimes(Gamma, theta)
    den = ca.fmax(ca.dot(theta, gtheta), 1e-300)
    outside = ca.logic_and(ca.sumsqr(theta) >= bound, inner > 0)
    return ca.if_else(outside, Y - gtheta * (inner / den), Y)


def W_hat_dot(W_hat, V_hat, gamma, gamma_dot, e2, Gamma1, W_B: float | None):
    """Update law (22): ``proj(Gamma1 sigma_hat' V_hat^T gamma_d_dot e2^T)``, shape (N2+1, 6).

    ``W_B = None`` returns the update without projection."""
    sp = sigma_prime(ca.mtimes(V_hat.T, gamma))
    Y = ca.mtimes([Gamma1, sp, V_hat.T, gamma_dot, e2.T])
    return Y if W_B is None else project(W_hat, Y, Gamma1, W_B)


def V_hat_dot(W_hat, V_hat, gamma, gamma_dot, e2, Gamma2, V_B: float | None):
    """Update law (23): ``proj(Gamma2 gamma_d_dot (sigma_hat'^T W_hat e2)^T)``, shape (19, N2).

    ``V_B = None`` returns the update without projection."""
    sp = sigma_prime(ca.mtimes(V_hat.T, gamma))
    Y = ca.mtimes([Gamma2, gamma_dot, ca.mtimes([sp.T, W_hat, e2]).T])
    return Y if V_B is None else project(V_hat, Y, Gamma2, V_B)
