"""PID on the earth-frame error, mapped to the body frame by J^T, with a clamped integral.

``tau = J(eta)^T (k_p e1 + k_i I + k_d e1_dot)``, ``e1 = eta_d - eta``,
``e1_dot = eta_d_dot - J(eta) nu``, ``I_dot = e1`` (per DOF), the common practice for ROVs and
AUVs (Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2021): the earth-frame
generalised force is mapped to body forces and moments by J^T (the transpose maps by virtual
work, ``tau . nu = f . eta_dot``).

Anti-windup: the integral is clamped to ``|I_i| <= I_max,i`` (conditional integration: the
integral stops where it is at a limit and the error would push it further out). The discrete
step is the explicit Euler update clipped into the limits. No model knowledge.

Default gains (docs/compare.md "Gains"): the linear part of the RISE law on the same config,
``k_d = k_s + 1``, ``k_p = (k_s + 1)(k1 + alpha)``, ``k_i = (k_s + 1) alpha k1``, so PID and RISE
have the same linearised closed loop and differ by the sign term (and the frame the derivative
acts in); ``I_max = 0.5 k_p / k_i`` (the integral supplies at most the force the proportional
term gives at an error of 0.5 m or 0.5 rad).

Config::

    controller:
      type: pid
      settings: {kp: [...], ki: [...], kd: [...], integral_limit: [...]}   # each optional
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from pydantic import BaseModel, ConfigDict

from auvsym.control.base import LAW_INPUTS, STEP_OUTPUTS, Controller, check_dt, register_controller
from auvsym.control.baselines import linear_part, validated_settings, vector6
from auvsym.layout import Layout, per_axis
from auvsym.model import kinematics as kin

if TYPE_CHECKING:
    from auvsym.control.base import ControllerContext

__all__ = ["PID", "PIDSettings", "WINDUP_ERROR", "default_gains", "from_settings"]

Gain = float | list[float]

#: The error [m, rad] at which the proportional term equals the integral's limit (default rule).
WINDUP_ERROR = 0.5


def default_gains(gains: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """kp, ki, kd of the RISE law's linear part and the default integral limit."""
    lp = linear_part(gains)
    return {"kp": lp.kp, "ki": lp.ki, "kd": lp.kd,
            "integral_limit": WINDUP_ERROR * lp.kp / lp.ki}


class PIDSettings(BaseModel):
    """``controller.settings`` of ``pid``."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kp: Gain | None = None
    ki: Gain | None = None
    kd: Gain | None = None
    integral_limit: Gain | None = None


class PID(Controller):
    """``tau = J^T (kp e1 + ki I + kd e1_dot)``, ``I_dot = e1`` clamped (module docstring).

    Parameters
    ----------
    kp, ki, kd : array_like
        Earth-frame gains [N/m, N/(m s), N s/m; N m/rad, ...] (numbers or 6-vectors).
    integral_limit : array_like
        I_max [m s, rad s] (numbers or 6-vectors, positive).
    """

    name = "pid"
    state_layout = Layout("pid.state", [("integral", 6, "integral of e1, m s or rad s")])
    param_layout = Layout("pid.params", [
        ("kp", 6, "proportional gain"), ("ki", 6, "integral gain"), ("kd", 6, "derivative gain"),
        ("integral_limit", 6, "clamp of the integral, m s or rad s"),
    ])

    def __init__(self, kp, ki, kd, integral_limit):
        self.gains = {name: per_axis(v)
                      for name, v in (("kp", kp), ("ki", ki), ("kd", kd),
                                      ("integral_limit", integral_limit))}

    def _parts(self, eta, nu, jet, x_c, p_c):
        kp, ki, kd, lim = (self.param_layout.get(p_c, n) for n in self.param_layout.names)
        integral = self.state_layout.get(x_c, "integral")
        J = kin.J_function()(eta)
        e1 = jet[:, 0] - eta
        e1_dot = jet[:, 1] - ca.mtimes(J, nu)
        tau = ca.mtimes(J.T, kp * e1 + ki * integral + kd * e1_dot)
        e2 = ca.mtimes(kin.J_inv_function()(eta), jet[:, 1]) - nu
        return tau, integral, lim, e1, e2

    def expressions(self, eta, nu, jet, x_c, p_c):
        tau, integral, lim, e1, e2 = self._parts(eta, nu, jet, x_c, p_c)
        held = ca.logic_or(ca.logic_and(integral >= lim, e1 > 0),
                           ca.logic_and(integral <= -lim, e1 < 0))
        return tau, ca.if_else(held, 0, e1), e1, e2

    def step(self, dt: float) -> ca.Function:
        """tau from the sample (held); ``I_next = clip(I + dt e1, -I_max, I_max)``."""
        check_dt(dt)
        ins = self.symbols()
        tau, integral, lim, e1, e2 = self._parts(*ins)
        nxt = ca.fmin(ca.fmax(integral + dt * e1, -lim), lim)
        return ca.Function(f"{self.name}_step", list(ins), [tau, nxt, e1, e2],
                           list(LAW_INPUTS), list(STEP_OUTPUTS))

    def initial_state(self) -> np.ndarray:
        return np.zeros(6)

    def parameters(self, eta0, nu0, jet0, overrides: dict | None = None) -> np.ndarray:
        return self.param_layout.pack({**self.gains, **(overrides or {})})

    def describe(self) -> dict:
        return {**super().describe(), **{k: v.tolist() for k, v in self.gains.items()}}


def from_settings(settings, context: ControllerContext) -> PID:
    """``pid`` with the gains set in ``settings``, the others by the default rule on the
    config's RISE gains (an integral limit not set: :data:`WINDUP_ERROR` kp / ki)."""
    s = validated_settings(PIDSettings, settings)
    given = {key: vector6(getattr(s, key), key, positive=key != "ki")
             for key in ("kp", "ki", "kd", "integral_limit") if getattr(s, key) is not None}
    rise = context.rise_gains_for(("kp", "ki", "kd"), given)
    g = default_gains(rise) if rise is not None else {}
    g.update(given)
    if "integral_limit" not in g:
        with np.errstate(divide="ignore"):
            g["integral_limit"] = WINDUP_ERROR * g["kp"] / g["ki"]
    if np.any(g["ki"] < 0):
        from auvsym.errors import ConfigError

        raise ConfigError(f"controller.settings.ki: must be >= 0; received {g['ki'].tolist()}")
    return PID(g["kp"], g["ki"], g["kd"], g["integral_limit"])


register_controller("pid", from_settings)
