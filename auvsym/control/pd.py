"""A PD law on the tracking errors: the smallest controller behind the seam.

``e1 = eta_d - eta`` (earth frame), ``e2 = J(eta)^-1 eta_d_dot - nu`` (body frame),
``tau = J(eta)^T (k_p e1) + k_d e2``: the proportional force acts along the earth-frame error
mapped to the body frame by J^T, the derivative term on the body velocity error. No state, no
model knowledge. It is here to show (and test) that a controller is one module and one
registry entry; it is not a baseline tuned for comparison.

Config::

    controller:
      type: pd
      settings: {kp: [...6 values or one...], kd: [...]}
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from auvsym.config.errors import format_validation_error
from auvsym.control.base import Controller, register_controller
from auvsym.errors import ConfigError
from auvsym.layout import Layout, per_axis
from auvsym.model import kinematics as kin

__all__ = ["PD", "PDSettings", "from_settings"]


class PDSettings(BaseModel):
    """``controller.settings`` of the PD law."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kp: float | list[float]
    kd: float | list[float]


class PD(Controller):
    """``tau = J(eta)^T (kp e1) + kd e2`` with gains as 6-vectors (or scalars)."""

    name = "pd"
    state_layout = Layout("pd.state", [])
    param_layout = Layout("pd.params", [("kp", 6, "proportional gain, N/m or N m/rad"),
                                        ("kd", 6, "derivative gain, N s/m or N m s/rad")])

    def __init__(self, kp, kd):
        self.kp = per_axis(kp)
        self.kd = per_axis(kd)

    def expressions(self, eta, nu, jet, x_c, p_c):
        kp, kd = self.param_layout.get(p_c, "kp"), self.param_layout.get(p_c, "kd")
        e1 = jet[:, 0] - eta
        e2 = ca.mtimes(kin.J_inv_function()(eta), jet[:, 1]) - nu
        tau = ca.mtimes(kin.J_function()(eta).T, kp * e1) + kd * e2
        return tau, ca.SX(0, 1), e1, e2

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def parameters(self, eta0, nu0, jet0, overrides: dict | None = None) -> np.ndarray:
        vals = {"kp": self.kp, "kd": self.kd, **(overrides or {})}
        return self.param_layout.pack(vals)


def from_settings(settings, context=None) -> PD:
    """``pd`` with its ``settings`` (kp, kd); the context is not used."""
    try:
        s = PDSettings.model_validate(dict(settings))
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, "controller.settings")) from None
    for key in ("kp", "kd"):
        v = np.asarray(getattr(s, key), float)
        if v.size not in (1, 6) or not np.all(np.isfinite(v)):
            raise ConfigError(f"controller.settings.{key}: expected one finite number or 6; "
                              f"received {getattr(s, key)!r}")
    return PD(s.kp, s.kd)


register_controller("pd", from_settings)
