"""Body-frame rigid-body and hydrodynamic model of the vehicle: M and n(nu, eta)
(docs/formulation.md section 2).

The equation of motion is written in the body frame,

.. math::

    M \\dot\\nu + n(\\nu, \\eta) + \\tau_d = \\tau, \\qquad M = M_{RB} + M_A,

with ``nu = [u, v, w, p, q, r]`` and ``eta = [x, y, z, phi, theta, psi]``. A vehicle is described
by data (a YAML file read by :func:`auvsym.model.vehicles.load_vehicle`) in one of the *model
forms* of :data:`MODEL_FORMS`. The only form so far, ``derivatives``, writes the hydrodynamics as
sums of nondimensional hydrodynamic derivatives (the Swimmer Delivery Vehicle set of Smith, Crane
and Summey 1978, used by Healey and Lienard 1993: ``docs/vehicles/nps_auv.md``):

.. math::

    n(\\nu, \\eta) = C_{RB}(\\nu)\\nu - \\tau_{hull}(\\nu) - \\tau_{cf}(\\nu) + g(\\eta).

There is no separate added-mass Coriolis matrix and no damping matrix D in this form: the Munk
and damping effects are inside the coefficient sums, so :attr:`Vehicle.has_matrices` is False.

Symbols are created inside each :class:`Vehicle` (unique names per instance); every ``*_expr``
method builds a CasADi expression from the caller's SX or MX symbols with CasADi operations only.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import cast

import casadi as ca
import numpy as np

from auvsym.errors import ConfigError, ModelError
from auvsym.layout import VELOCITY_NAMES, WRENCH_NAMES
from auvsym.model.vehicles.common import (
    VehicleForm,
    as_column,
    readonly,
    restoring_expr,
    skew,
)

__all__ = [
    "VELOCITIES",
    "ROWS",
    "FORCE_ROWS",
    "REQUIRED_CONSTANTS",
    "SYMMETRY_RTOL",
    "AddedMassTerm",
    "HullTerm",
    "VehicleData",
    "Vehicle",
    "parse_factor",
    "expected_power",
    "skew",
]

#: Names of the body-frame velocities, in the order of ``nu``.
VELOCITIES = VELOCITY_NAMES
#: Names of the generalised-force rows, in the order of ``tau``.
ROWS = WRENCH_NAMES
#: Rows that are forces (N); the others are moments (N m).
FORCE_ROWS = ("X", "Y", "Z")
#: Velocities with unit m/s; the others are angular rates (rad/s).
LINEAR_VELOCITIES = ("u", "v", "w")

#: Constants the ``derivatives`` form needs: name -> (unit, shape, what it is for).
#: ``shape`` is () for a scalar, (3,) for a vector.
REQUIRED_CONSTANTS: dict[str, tuple[str, tuple[int, ...], str]] = {
    "L": ("m", (), "reference length, in r_k = 1/2 rho L^k and the strip range"),
    "g": ("m/s^2", (), "gravitational acceleration, m = W/g"),
    "rho": ("kg/m^3", (), "water density, in r_k and the cross-flow drag"),
    "W": ("N", (), "weight, m = W/g and g(eta)"),
    "B": ("N", (), "buoyancy, g(eta)"),
    "r_g": ("m", (3,), "centre of gravity in body axes, M_RB and g(eta)"),
    "r_b": ("m", (3,), "centre of buoyancy in body axes, g(eta)"),
    "Ix": ("kg m^2", (), "moment of inertia about x"),
    "Iy": ("kg m^2", (), "moment of inertia about y"),
    "Iz": ("kg m^2", (), "moment of inertia about z"),
    "Ixy": ("kg m^2", (), "product of inertia, I_o[0,1] = -Ixy"),
    "Iyz": ("kg m^2", (), "product of inertia, I_o[1,2] = -Iyz"),
    "Ixz": ("kg m^2", (), "product of inertia, I_o[0,2] = -Ixz"),
    "Cdy": ("1", (), "lateral cross-flow drag coefficient"),
    "Cdz": ("1", (), "vertical cross-flow drag coefficient"),
    "Hx": ("m", (), "strip height (lateral cross-flow area per length)"),
    "Bx": ("m", (), "strip width (vertical cross-flow area per length)"),
    "eps_cf": ("m/s", (), "regularisation of the cross-flow speed"),
    "n_stations": ("1", (), "number of strip-theory stations (trapezoid rule)"),
}

#: Relative asymmetry of M below which it is symmetrised; above it M is refused.
SYMMETRY_RTOL = 1e-12

_FACTOR_RE = re.compile(r"^\s*abs\(\s*([A-Za-z_]\w*)\s*\)\s*$")


def parse_factor(text: str) -> tuple[int, bool]:
    """Parse a velocity factor of a hull term: ``"v"`` or ``"abs(u)"``.

    Returns
    -------
    index : int
        Position of the velocity in ``nu`` (0..5).
    absolute : bool
        True for ``abs(<velocity>)``.

    Raises
    ------
    ValueError
        With the unknown name as its only argument, for anything else.
    """
    name, absolute = text.strip(), False
    match = _FACTOR_RE.match(text)
    if match:
        name, absolute = match.group(1), True
    if name not in VELOCITIES:
        raise ValueError(name)
    return VELOCITIES.index(name), absolute


def expected_power(row: str, factors) -> int | None:
    """The k of r_k = 1/2 rho L^k that makes a hull term dimensionally a force or moment.

    With ``n_lin`` linear-velocity factors (m/s) among two velocity factors, r_k times the
    product has units kg m^(k-3+n_lin) s^-2, so k = 4 - n_lin for a force row and k = 5 - n_lin
    for a moment row. Returns None when the product is not quadratic (no k fits).
    """
    if len(factors) != 2:
        return None
    n_lin = sum(VELOCITIES[parse_factor(f)[0]] in LINEAR_VELOCITIES for f in factors)
    return (4 if row in FORCE_ROWS else 5) - n_lin


def _skew_np(a) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


@dataclass(frozen=True)
class AddedMassTerm:
    """One nondimensional added-mass derivative, e.g. ``Yrdot``: row Y, column r."""

    name: str
    row: str
    column: str
    value: float


@dataclass(frozen=True)
class HullTerm:
    """One hull term ``sign * value * r_k * prod(factors)`` of the force/moment ``row``.

    ``factors`` are velocity names or ``abs(<velocity>)``; ``power`` is the k of
    r_k = 1/2 rho L^k; ``sign`` is +1 or -1 (a term printed as ``-Zwn u w`` has sign -1).
    """

    row: str
    name: str
    value: float
    power: int
    factors: tuple[str, ...]
    sign: int = 1

    @property
    def coefficient(self) -> float:
        """The signed nondimensional coefficient, ``sign * value``."""
        return self.sign * self.value


@dataclass(frozen=True)
class VehicleData:
    """Validated numbers of a ``derivatives``-form vehicle (what a vehicle file holds).

    ``constants`` maps a name to a float, or to a tuple of 3 floats for ``r_g``, ``r_b``; it
    must hold :data:`REQUIRED_CONSTANTS`. ``crossflow_x_range`` is the strip range in units of L.
    """

    name: str
    description: str
    sources: tuple[str, ...]
    constants: Mapping[str, float | tuple[float, ...]]
    added_mass: tuple[AddedMassTerm, ...]
    hull_terms: tuple[HullTerm, ...]
    crossflow_x_range: tuple[float, float] = (-0.5, 0.5)
    model_form: str = field(default="derivatives")


def _zero_like(x):
    for kind in (ca.MX, ca.SX):
        if isinstance(x, kind):
            return kind(0)
    return ca.DM(0)


def _as_column(x, name: str):
    return as_column(x, name, "Vehicle")


class Vehicle(VehicleForm):
    """A vehicle of the ``derivatives`` model form: constant M and the vector n(nu, eta).

    Parameters
    ----------
    data : VehicleData
        Validated numbers (usually from :func:`auvsym.model.vehicles.load_vehicle`).

    Attributes
    ----------
    name, description : str
    sources : tuple of str
        ``"key: citation"`` for every source of the data.
    constants : dict
        Name -> float (``r_g``, ``r_b`` -> tuple of 3 floats, m).
    mass : float
        m = W / g, kg (the file gives the weight W, not the mass).
    M_RB, M_A, M : ndarray, shape (6, 6)
        Rigid-body, added and total mass matrix; read-only. M is symmetric positive definite.
    m_low, m_high : float
        Smallest and largest eigenvalue of M (Property 1; docs/formulation.md section 2).
    hull_terms : tuple of HullTerm
    has_matrices : bool
        False: this form has no separate C_A or D matrix (damping and Munk terms are inside the
        coefficient sums); only M and n, and C_RB for the rigid body, are available.

    Raises
    ------
    ConfigError
        A required constant is missing, or fewer than 2 strip stations.
    ModelError
        M is not symmetric (relative asymmetry > :data:`SYMMETRY_RTOL`) or not positive definite.
    """

    model_form = "derivatives"
    has_matrices = False

    def __init__(self, data: VehicleData):
        self._take_identity(data)
        self.hull_terms = tuple(data.hull_terms)
        self.added_mass_terms = tuple(data.added_mass)
        missing = [k for k in REQUIRED_CONSTANTS if k not in data.constants]
        if missing:
            raise ConfigError(
                f"vehicle `{self.name}`: constants: missing constant(s) "
                + ", ".join(f"`{k}`" for k in missing)
            )
        self.constants = {
            k: (
                tuple(float(x) for x in v) if isinstance(v, (tuple, list, np.ndarray)) else float(v)
            )
            for k, v in data.constants.items()
        }
        c = self.constants
        num = cast(dict[str, float], c)  # the constants read through it are numbers
        self.L, self.rho = num["L"], num["rho"]
        self.W, self.B = num["W"], num["B"]
        self.r_g = self._readonly(np.asarray(c["r_g"], dtype=float))
        self.r_b = self._readonly(np.asarray(c["r_b"], dtype=float))
        self.mass = num["W"] / num["g"]
        self.eps_cf = num["eps_cf"]
        self.n_stations = int(round(num["n_stations"]))
        if self.n_stations < 2:
            raise ConfigError(
                f"vehicle `{self.name}`: constants.n_stations: expected an integer >= 2; "
                f"received {c['n_stations']}"
            )
        self.crossflow_x_range = tuple(float(x) for x in data.crossflow_x_range)

        self.M_RB = self._readonly(self._rigid_body_mass())
        self.M_A = self._readonly(self._added_mass())
        self._set_mass_matrix(self._check_symmetry(self.M_RB + self.M_A), advice=(
            "check `added_mass` (M_A = -r_3 T A' T, so diagonal derivatives such as Xudot must "
            "be negative or small) and `constants.inertia` (Ix, Iy, Iz, Ixy, Iyz, Ixz), "
            "`constants.W`, `constants.r_g`"))

    _readonly = staticmethod(readonly)

    def r_k(self, k: int) -> float:
        """Scale factor r_k = 1/2 rho L^k (units kg m^(k-3))."""
        return 0.5 * self.rho * self.L**k

    # ------------------------------------------------------------------ mass matrices
    def _inertia(self) -> np.ndarray:
        c = cast(dict[str, float], self.constants)  # inertias are numbers
        return np.array(
            [
                [c["Ix"], -c["Ixy"], -c["Ixz"]],
                [-c["Ixy"], c["Iy"], -c["Iyz"]],
                [-c["Ixz"], -c["Iyz"], c["Iz"]],
            ]
        )

    def _rigid_body_mass(self) -> np.ndarray:
        """M_RB = [[m I3, -m S(r_g)], [m S(r_g), I_o]] about the body origin (Fossen 2011 ch. 3)."""
        m, S = self.mass, _skew_np(self.r_g)
        return np.block([[m * np.eye(3), -m * S], [m * S, self._inertia()]])

    def _added_mass(self) -> np.ndarray:
        """M_A = -r_3 T A' T, T = diag(1, 1, 1, L, L, L), A' the nondimensional derivatives."""
        A = np.zeros((6, 6))
        for term in self.added_mass_terms:
            A[ROWS.index(term.row), VELOCITIES.index(term.column)] += term.value
        T = np.diag([1.0, 1.0, 1.0, self.L, self.L, self.L])
        return -self.r_k(3) * T @ A @ T

    def _check_symmetry(self, M: np.ndarray) -> np.ndarray:
        scale = float(np.max(np.abs(M)))
        asym = np.abs(M - M.T)
        rel = float(np.max(asym)) / scale if scale > 0 else 0.0
        if rel > SYMMETRY_RTOL:
            i, j = np.unravel_index(int(np.argmax(asym)), asym.shape)
            a = f"{ROWS[i]}{VELOCITIES[j]}dot"
            b = f"{ROWS[j]}{VELOCITIES[i]}dot"
            raise ModelError(
                f"vehicle `{self.name}`: added_mass: M = M_RB + M_A is not symmetric "
                f"(relative asymmetry {rel:.3g} > {SYMMETRY_RTOL:g}): M[{i},{j}] = {M[i, j]:.6g} "
                f"but M[{j},{i}] = {M[j, i]:.6g}; the added-mass derivatives `{a}` and `{b}` "
                f"must agree after scaling by T = diag(1, 1, 1, L, L, L)"
            )
        return M

    # ------------------------------------------------------------------ expressions
    def C_RB_expr(self, nu):
        """Rigid-body Coriolis-centripetal matrix C_RB(nu), shape (6, 6).

        The skew-symmetric parametrisation from M_RB (Fossen 2011, (3.57)): with
        M_RB = [[M11, M12], [M21, M22]], a = M11 nu1 + M12 nu2, b = M21 nu1 + M22 nu2,

        .. math:: C_{RB} = \\begin{bmatrix} 0 & -S(a) \\\\ -S(a) & -S(b) \\end{bmatrix},

        so that C_RB = -C_RB^T and nu^T C_RB nu = 0.

        Parameters
        ----------
        nu : casadi.SX or casadi.MX or array_like, shape (6,) or (6, 1)
        """
        nu = _as_column(nu, "nu")
        M = self.M_RB
        nu1, nu2 = nu[0:3], nu[3:6]
        a = ca.mtimes(ca.DM(M[0:3, 0:3]), nu1) + ca.mtimes(ca.DM(M[0:3, 3:6]), nu2)
        b = ca.mtimes(ca.DM(M[3:6, 0:3]), nu1) + ca.mtimes(ca.DM(M[3:6, 3:6]), nu2)
        Sa, Sb = skew(a), skew(b)
        Z = ca.DM.zeros(3, 3)
        return ca.vertcat(ca.horzcat(Z, -Sa), ca.horzcat(-Sa, -Sb))

    def hull_expr(self, nu):
        """Hull forces tau_hull(nu), shape (6, 1): sum of ``sign * value * r_k * prod(factors)``.

        Parameters
        ----------
        nu : casadi.SX or casadi.MX or array_like, shape (6,) or (6, 1)
        """
        nu = _as_column(nu, "nu")
        rows = [_zero_like(nu) for _ in ROWS]
        for term in self.hull_terms:
            product = term.coefficient * self.r_k(term.power)
            for text in term.factors:
                k, absolute = parse_factor(text)
                product = product * (ca.fabs(nu[k]) if absolute else nu[k])
            i = ROWS.index(term.row)
            rows[i] = rows[i] + product
        return ca.vertcat(*rows)

    def crossflow_stations(self) -> tuple[np.ndarray, np.ndarray]:
        """Strip stations x_i (m) and trapezoid weights (m), each shape (n_stations,)."""
        lo, hi = (f * self.L for f in self.crossflow_x_range)
        x = np.linspace(lo, hi, self.n_stations)
        w = np.full(self.n_stations, (hi - lo) / (self.n_stations - 1))
        w[0] *= 0.5
        w[-1] *= 0.5
        return x, w

    def crossflow_expr(self, nu):
        """Cross-flow drag tau_cf(nu) by strip theory, shape (6, 1) (``docs/vehicles/nps_auv.md``).

        At station x: v_x = v + x r, w_x = w - x q, U_x = sqrt(v_x^2 + w_x^2 + eps_cf^2),
        dF_y = -1/2 rho Cdy Hx v_x U_x dx, dF_z = -1/2 rho Cdz Bx w_x U_x dx, and
        tau_cf = sum_x [0, dF_y, dF_z, 0, -x dF_z, x dF_y] (trapezoid rule). eps_cf keeps every
        derivative finite at nu = 0.

        Parameters
        ----------
        nu : casadi.SX or casadi.MX or array_like, shape (6,) or (6, 1)
        """
        nu = _as_column(nu, "nu")
        c = self.constants
        ky = -0.5 * self.rho * c["Cdy"] * c["Hx"]
        kz = -0.5 * self.rho * c["Cdz"] * c["Bx"]
        v, w, q, r = nu[1], nu[2], nu[4], nu[5]
        Y = Z = Mm = N = _zero_like(nu)
        for x, dx in zip(*self.crossflow_stations(), strict=True):
            x, dx = float(x), float(dx)
            vx = v + x * r
            wx = w - x * q
            U = ca.sqrt(vx * vx + wx * wx + self.eps_cf**2)
            dFy = ky * vx * U * dx
            dFz = kz * wx * U * dx
            Y, Z = Y + dFy, Z + dFz
            Mm, N = Mm - x * dFz, N + x * dFy
        zero = _zero_like(nu)
        return ca.vertcat(zero, Y, Z, zero, Mm, N)

    def restoring_expr(self, eta):
        """Restoring forces g(eta), shape (6, 1) (Fossen 2011, (4.6)).

        With W, B, r_g = [xg, yg, zg], r_b = [xb, yb, zb] and (phi, theta) = (eta[3], eta[4]):

        .. math::

            g = \\begin{bmatrix}
              (W-B) s\\theta \\\\ -(W-B) c\\theta s\\phi \\\\ -(W-B) c\\theta c\\phi \\\\
              -(y_g W - y_b B) c\\theta c\\phi + (z_g W - z_b B) c\\theta s\\phi \\\\
              (z_g W - z_b B) s\\theta + (x_g W - x_b B) c\\theta c\\phi \\\\
              -(x_g W - x_b B) c\\theta s\\phi - (y_g W - y_b B) s\\theta
            \\end{bmatrix}

        Parameters
        ----------
        eta : casadi.SX or casadi.MX or array_like, shape (6,) or (6, 1)
        """
        return restoring_expr(_as_column(eta, "eta"), self.W, self.B, self.r_g, self.r_b)

    def n_expr(self, nu, eta):
        """n(nu, eta) = C_RB(nu) nu - tau_hull(nu) - tau_cf(nu) + g(eta), shape (6, 1).

        Parameters
        ----------
        nu, eta : casadi.SX or casadi.MX or array_like, shape (6,) or (6, 1)
            Symbols of either kind (or numbers, giving a DM).
        """
        nu = _as_column(nu, "nu")
        eta = _as_column(eta, "eta")
        return (
            ca.mtimes(self.C_RB_expr(nu), nu)
            - self.hull_expr(nu)
            - self.crossflow_expr(nu)
            + self.restoring_expr(eta)
        )

    @cached_property
    def n_function(self) -> ca.Function:
        """``casadi.Function`` "n": (nu (6x1), eta (6x1)) -> n (6x1), SX inside, built once."""
        nu = ca.SX.sym(f"nu_{self._tag}", 6)
        eta = ca.SX.sym(f"eta_{self._tag}", 6)
        return ca.Function("n", [nu, eta], [self.n_expr(nu, eta)], ["nu", "eta"], ["n"])

    @cached_property
    def _C_RB_function(self) -> ca.Function:
        nu = ca.SX.sym(f"nu_C_{self._tag}", 6)
        return ca.Function("C_RB", [nu], [self.C_RB_expr(nu)], ["nu"], ["C_RB"])

    # ------------------------------------------------------------------ numeric evaluation
    def n(self, nu, eta) -> np.ndarray:
        """Evaluate n(nu, eta) numerically.

        Parameters
        ----------
        nu : array_like, shape (6,)
            Body velocities [u, v, w, p, q, r], m/s and rad/s.
        eta : array_like, shape (6,)
            Pose [x, y, z, phi, theta, psi], m and rad.

        Returns
        -------
        ndarray, shape (6,)
            Forces (N) and moments (N m).

        Raises
        ------
        ConfigError
            An argument has the wrong shape or a non-finite entry (the message names it).
        """
        a = self._vec6(nu, "nu", "Vehicle.n")
        b = self._vec6(eta, "eta", "Vehicle.n")
        return np.asarray(self.n_function(ca.DM(a), ca.DM(b)), dtype=float).reshape(6)

    def C_RB(self, nu) -> np.ndarray:
        """Evaluate C_RB(nu), ndarray (6, 6), for array_like ``nu`` of shape (6,)."""
        a = self._vec6(nu, "nu", "Vehicle.C_RB")
        return np.asarray(self._C_RB_function(ca.DM(a)), dtype=float)

    def summary(self) -> dict:
        """Plain dict for display and JSON.

        Keys: ``name``, ``model_form``, ``mass`` (kg), ``L`` (m), ``M_eigenvalues`` (list of 6),
        ``m_low``, ``m_high``, ``n_hull_terms``, ``n_stations``, ``has_matrices``, ``source``
        (the first source) and ``sources`` (all).
        """
        return {
            "name": self.name,
            "model_form": self.model_form,
            "mass": self.mass,
            "L": self.L,
            "M_eigenvalues": [float(x) for x in self.M_eigenvalues],
            "m_low": self.m_low,
            "m_high": self.m_high,
            "n_hull_terms": len(self.hull_terms),
            "n_stations": self.n_stations,
            "has_matrices": self.has_matrices,
            "source": self.sources[0] if self.sources else "",
            "sources": list(self.sources),
        }

    def __repr__(self) -> str:
        return (
            f"Vehicle(name={self.name!r}, model_form={self.model_form!r}, mass={self.mass:.6g}, "
            f"hull_terms={len(self.hull_terms)})"
        )
