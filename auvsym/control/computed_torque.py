"""Computed torque (PD plus model feedforward) on a *nominal* vehicle model.

``tau = M_nom nu_dot_ref + n_nom(nu, eta)`` with the body acceleration that makes the earth-frame
error obey ``e1_ddot + k_d e1_dot + k_p e1 = 0``:

``a_ref = eta_d_ddot + k_d e1_dot + k_p e1`` (earth frame, ``e1_dot = eta_d_dot - J(eta) nu``),
``nu_dot_ref = J^-1 a_ref + (d/dt J^-1) eta_dot``, ``eta_dot = J(eta) nu``

(from ``eta_ddot = J nu_dot + J_dot nu`` and ``J^-1 J_dot = -(d/dt J^-1) J``). With the exact
model and no disturbance the closed loop is ``e1_ddot + k_d e1_dot + k_p e1 = 0`` per DOF:
exponential convergence with the poles of ``s^2 + k_d s + k_p``. The model is the vehicle the
controller was built with (the config's, i.e. nominal); a plant with other parameters
(``auvsym compare --model-error``) makes the cancellation inexact.

Default gains (docs/compare.md "Gains"): the poles of the RISE law's linearised error system on
the same config, ``-k1`` (the kinematic rate of (9)) and ``-(k_s + 1) / m_ii`` (the e2 loop,
``m_ii`` the diagonal of the nominal M): ``k_p = k1 (k_s + 1) / m_ii``,
``k_d = k1 + (k_s + 1) / m_ii``.

Config::

    controller:
      type: computed_torque
      settings: {kp: [...], kd: [...]}      # [1/s^2], [1/s]; each optional
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np
from pydantic import BaseModel, ConfigDict

from auvsym.control.base import Controller, ControllerContext, register_controller
from auvsym.control.baselines import linear_part, validated_settings, vector6
from auvsym.layout import Layout, per_axis
from auvsym.model import kinematics as kin

__all__ = ["ComputedTorque", "ComputedTorqueSettings", "default_gains", "from_settings",
           "reference_acceleration"]

Gain = float | list[float]


def reference_acceleration(eta, nu, a_ref):
    """``nu_dot`` that gives the earth-frame acceleration ``eta_ddot = a_ref`` at (eta, nu):
    ``J^-1 a_ref + (d/dt J^-1) J nu``."""
    eta_dot = ca.mtimes(kin.J_function()(eta), nu)
    return ca.mtimes(kin.J_inv_function()(eta), a_ref) + \
        ca.mtimes(kin.J_inv_dot_function()(eta, eta_dot), eta_dot)


def default_gains(gains: Mapping[str, np.ndarray], M) -> dict[str, np.ndarray]:
    """kp, kd placing the PD poles at ``-k1`` and ``-(k_s + 1) / m_ii`` (module docstring)."""
    lp = linear_part(gains)
    lam = lp.kd / np.diag(np.asarray(M, float))
    return {"kp": lp.k1 * lam, "kd": lp.k1 + lam}


class ComputedTorqueSettings(BaseModel):
    """``controller.settings`` of ``computed_torque``."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kp: Gain | None = None
    kd: Gain | None = None


class ComputedTorque(Controller):
    """``tau = M_nom nu_dot_ref + n_nom(nu, eta)`` (module docstring).

    Parameters
    ----------
    vehicle : a registered vehicle form
        The nominal model: ``M`` and ``n_function`` are used.
    kp, kd : array_like
        Earth-frame PD gains on the acceleration [1/s^2], [1/s] (numbers or 6-vectors).
    """

    name = "computed_torque"
    state_layout = Layout("computed_torque.state", [])
    param_layout = Layout("computed_torque.params", [
        ("kp", 6, "proportional gain of a_ref, 1/s^2"),
        ("kd", 6, "derivative gain of a_ref, 1/s"),
    ])

    def __init__(self, vehicle, kp, kd):
        self.vehicle = vehicle
        self.M = np.asarray(vehicle.M, float)
        self.kp = per_axis(kp)
        self.kd = per_axis(kd)

    def expressions(self, eta, nu, jet, x_c, p_c):
        kp, kd = self.param_layout.get(p_c, "kp"), self.param_layout.get(p_c, "kd")
        J = kin.J_function()(eta)
        e1 = jet[:, 0] - eta
        e1_dot = jet[:, 1] - ca.mtimes(J, nu)
        a_ref = jet[:, 2] + kd * e1_dot + kp * e1
        nu_dot_ref = reference_acceleration(eta, nu, a_ref)
        tau = ca.mtimes(ca.DM(self.M), nu_dot_ref) + self.vehicle.n_function(nu, eta)
        e2 = ca.mtimes(kin.J_inv_function()(eta), jet[:, 1]) - nu
        return tau, ca.SX(0, 1), e1, e2

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def parameters(self, eta0, nu0, jet0, overrides: dict | None = None) -> np.ndarray:
        return self.param_layout.pack({"kp": self.kp, "kd": self.kd, **(overrides or {})})

    def describe(self) -> dict:
        return {**super().describe(), "kp": self.kp.tolist(), "kd": self.kd.tolist(),
                "model": self.vehicle.name}


def from_settings(settings, context: ControllerContext, vehicle=None) -> ComputedTorque:
    """``computed_torque`` on the config's nominal vehicle (or ``vehicle``) with default or
    set gains."""
    s = validated_settings(ComputedTorqueSettings, settings)
    vehicle = context.nominal_vehicle() if vehicle is None else vehicle
    given = {key: vector6(getattr(s, key), key) for key in ("kp", "kd")
             if getattr(s, key) is not None}
    rise = context.rise_gains_for(("kp", "kd"), given)
    g = default_gains(rise, vehicle.M) if rise is not None else {}
    g.update(given)
    return ComputedTorque(vehicle, g["kp"], g["kd"])


register_controller("computed_torque", from_settings)
