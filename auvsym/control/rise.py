"""RISE without the network: the law (19)-(20) of Fischer, Bhasin and Dixon with f_d_hat = 0.

``tau = mu = (k_s + 1)(e2 - e2(0)) + v``, ``v_dot = (k_s + 1) alpha e2 + beta sgn(e2)``,
``v(0) = 0``, with ``e2 = J(eta)^-1 (k1 e1 + eta_d_dot) - nu`` (8), (9). It is the paper's law
with the feedforward network removed, so a comparison against ``rise_nn`` isolates what the
network adds. (The University of Florida MIL ``rise_6dof`` controller is the same structure
without the network; it integrates v by the trapezoidal rule, here the state is integrated by
the simulator, or by explicit Euler in the sampled loop, as for ``rise_nn``.)

Gains: by default the config's ``gains`` section (the numbers ``rise_nn`` flies), so the two
rows of a comparison differ by the network only. ``controller.settings`` may override any of
``k1``, ``ks``, ``alpha``, ``beta`` (a number or 6).

What the baselines share (settings validation, the rule of their default gains) is
:mod:`auvsym.control.baselines`.

Config::

    controller:
      type: rise
      settings: {}                 # or {ks: [...], beta: 0.5, ...}
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from pydantic import BaseModel, ConfigDict

from auvsym.control.base import Controller, ControllerContext, register_controller
from auvsym.control.baselines import validated_settings, vector6
from auvsym.control.rise_nn import GAIN_NAMES, GAINS, gain_vector
from auvsym.layout import Layout, per_axis
from auvsym.model import kinematics as kin

__all__ = ["Rise", "RiseSettings", "from_settings"]

Gain = float | list[float]


class RiseSettings(BaseModel):
    """``controller.settings`` of ``rise``: optional overrides of the config's gains."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    k1: Gain | None = None
    ks: Gain | None = None
    alpha: Gain | None = None
    beta: Gain | None = None


class Rise(Controller):
    """RISE feedback (19), (20) without the network: ``tau = (k_s + 1)(e2 - e2(0)) + v``.

    Parameters
    ----------
    gains : mapping
        k1, ks, alpha, beta (numbers or 6-vectors).
    cos_min : float
        Pitch singularity guard used when e2(0) is captured.

    Attributes
    ----------
    state_layout : Layout
        ``v`` (6), the integral term of (20).
    param_layout : Layout
        ``k1``, ``ks``, ``alpha``, ``beta``, ``e2_0`` (6 each), the layout of ``rise_nn``.
    """

    name = "rise"
    state_layout = Layout("rise.state", [("v", 6, "RISE integral term of (20)")])
    param_layout = Layout("rise.params", [
        *((f.name, f.shape, f.description) for f in GAINS),
        ("e2_0", 6, "e2(0), captured from the first measurement (19)"),
    ])

    def __init__(self, gains, cos_min: float = kin.COS_MIN_DEFAULT):
        self.gains = {k: per_axis(gains[k])
                      for k in GAIN_NAMES}
        self.cos_min = float(cos_min)

    def expressions(self, eta, nu, jet, x_c, p_c):
        lay = self.param_layout
        k1, ks, alpha, beta, e2_0 = (lay.get(p_c, k) for k in (*GAIN_NAMES, "e2_0"))
        e1 = jet[:, 0] - eta
        e2 = ca.mtimes(kin.J_inv_function()(eta), k1 * e1 + jet[:, 1]) - nu
        v = self.state_layout.get(x_c, "v")
        tau = (ks + 1) * (e2 - e2_0) + v
        v_dot = (ks + 1) * alpha * e2 + beta * ca.sign(e2)
        return tau, v_dot, e1, e2

    def initial_state(self) -> np.ndarray:
        return np.zeros(6)

    def parameters(self, eta0, nu0, jet0, overrides: dict | None = None) -> np.ndarray:
        gains = {**self.gains, **(overrides or {})}
        g = gain_vector(gains)
        eta0 = np.asarray(eta0, float).reshape(6)
        jet0 = np.asarray(jet0, float)
        kin.check_pitch(eta0, self.cos_min, "initial_state.eta")
        k1 = GAINS.get(g, "k1")
        e2_0 = kin.J_inv(eta0, self.cos_min) @ (k1 * (jet0[:, 0] - eta0) + jet0[:, 1]) - \
            np.asarray(nu0, float).reshape(6)
        return np.concatenate([g, e2_0])

    def describe(self) -> dict:
        return {**super().describe(), "gains": {k: v.tolist() for k, v in self.gains.items()}}


def from_settings(settings, context: ControllerContext) -> Rise:
    """``rise`` with the config's RISE gains, overridden by its ``settings``."""
    s = validated_settings(RiseSettings, settings)
    given = {key: vector6(getattr(s, key), key) for key in GAIN_NAMES
             if getattr(s, key) is not None}
    base = context.rise_gains_for(GAIN_NAMES, given) or {}
    return Rise({**{k: np.array(v, float) for k, v in base.items()}, **given},
                cos_min=context.cos_min)


register_controller("rise", from_settings)
