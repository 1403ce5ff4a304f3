"""Sliding-mode control with a boundary layer on a nominal model (the smooth SMC of AUVs).

Sliding variable in the body frame, ``s = nu_r - nu`` with the reference velocity
``nu_r = J(eta)^-1 (eta_d_dot + Lambda e1)``; ``s = 0`` is ``e1_dot + Lambda e1 = 0`` (the
earth-frame surface mapped by J^-1). The law is the equivalent control on the nominal model plus
a saturated switching term (Slotine and Li 1991, ch. 7; Healey and Lienard 1993 for AUVs):

``tau = M_nom nu_r_dot + n_nom(nu, eta) + K sat(s / phi)``,
``nu_r_dot = (d/dt J^-1) (eta_d_dot + Lambda e1) + J^-1 (eta_d_ddot + Lambda e1_dot)``,

``sat`` the unit saturation per DOF. With the exact model,
``M s_dot = -K sat(s / phi) + tau_d``: outside the layer ``|s_i| <= phi_i`` the switching term
drives s into it whenever K dominates the disturbance; inside it the loop is linear with gain
``K / phi``.

Default gains (docs/compare.md "Gains"): ``Lambda = k1`` (the surface is the RISE law's e2 of
(8), (9)), ``phi = 0.05`` (m/s, rad/s), and ``K = (k_s + 1) phi``, so that inside the boundary
layer the feedback gain on s is the RISE law's ``k_s + 1`` on e2 (a ``phi`` set without ``k``
keeps the rule: ``K = (k_s + 1) phi``).

Config::

    controller:
      type: smc
      settings: {lambda: [...], k: [...], phi: [...]}    # each optional
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from auvsym.control.base import Controller, ControllerContext, register_controller
from auvsym.control.baselines import linear_part, validated_settings, vector6
from auvsym.layout import Layout, per_axis
from auvsym.model import kinematics as kin

__all__ = ["SlidingMode", "SlidingModeSettings", "DEFAULT_PHI", "default_gains", "from_settings"]

Gain = float | list[float]

#: Default boundary-layer half-width [m/s, rad/s].
DEFAULT_PHI = 0.05


def default_gains(gains: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """lambda = k1, phi = :data:`DEFAULT_PHI`, k = (k_s + 1) phi (module docstring)."""
    lp = linear_part(gains)
    phi = np.full(6, DEFAULT_PHI)
    return {"lambda": lp.k1, "phi": phi, "k": lp.kd * phi}


class SlidingModeSettings(BaseModel):
    """``controller.settings`` of ``smc``."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)
    lambda_: Gain | None = Field(None, alias="lambda")
    k: Gain | None = None
    phi: Gain | None = None


class SlidingMode(Controller):
    """``tau = M_nom nu_r_dot + n_nom(nu, eta) + K sat(s / phi)`` (module docstring).

    Parameters
    ----------
    vehicle : a registered vehicle form
        The nominal model (``M``, ``n_function``).
    lam, k, phi : array_like
        Surface slope Lambda [1/s], switching gain K [N, N m], boundary layer phi [m/s, rad/s].
    """

    name = "smc"
    state_layout = Layout("smc.state", [])
    param_layout = Layout("smc.params", [
        ("lambda", 6, "surface slope, 1/s"),
        ("k", 6, "switching gain, N or N m"),
        ("phi", 6, "boundary-layer half-width, m/s or rad/s"),
    ])

    def __init__(self, vehicle, lam, k, phi):
        self.vehicle = vehicle
        self.M = np.asarray(vehicle.M, float)
        self.gains = {name: per_axis(v)
                      for name, v in (("lambda", lam), ("k", k), ("phi", phi))}

    def expressions(self, eta, nu, jet, x_c, p_c):
        lam, k, phi = (self.param_layout.get(p_c, n) for n in ("lambda", "k", "phi"))
        J = kin.J_function()(eta)
        J_inv = kin.J_inv_function()(eta)
        eta_dot = ca.mtimes(J, nu)
        e1 = jet[:, 0] - eta
        e1_dot = jet[:, 1] - eta_dot
        w = jet[:, 1] + lam * e1
        s = ca.mtimes(J_inv, w) - nu
        nu_r_dot = ca.mtimes(kin.J_inv_dot_function()(eta, eta_dot), w) + \
            ca.mtimes(J_inv, jet[:, 2] + lam * e1_dot)
        sat = ca.fmin(ca.fmax(s / phi, -1), 1)
        tau = ca.mtimes(ca.DM(self.M), nu_r_dot) + self.vehicle.n_function(nu, eta) + k * sat
        return tau, ca.SX(0, 1), e1, s

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def parameters(self, eta0, nu0, jet0, overrides: dict | None = None) -> np.ndarray:
        return self.param_layout.pack({**self.gains, **(overrides or {})})

    def describe(self) -> dict:
        return {**super().describe(), **{k: v.tolist() for k, v in self.gains.items()},
                "model": self.vehicle.name}


def from_settings(settings, context: ControllerContext, vehicle=None) -> SlidingMode:
    """``smc`` on the config's nominal vehicle (or ``vehicle``) with default or set gains."""
    s = validated_settings(SlidingModeSettings, settings)
    vehicle = context.nominal_vehicle() if vehicle is None else vehicle
    given = {key: vector6(value, key)
             for key, value in (("lambda", s.lambda_), ("k", s.k), ("phi", s.phi))
             if value is not None}
    rise = context.rise_gains_for(("lambda", "k"), given)
    g = default_gains(rise) if rise is not None else {"phi": np.full(6, DEFAULT_PHI)}
    g.update(given)
    if rise is not None and s.phi is not None and s.k is None:
        g["k"] = linear_part(rise).kd * g["phi"]  # the rule K = (k_s + 1) phi follows a set phi
    return SlidingMode(vehicle, g["lambda"], g["k"], g["phi"])


register_controller("smc", from_settings)
