"""The ``fossen`` vehicle model form: Fossen's matrix model from masses, inertias, added-mass and
damping magnitudes, centres of gravity and buoyancy (and, optionally, thrusters).

References are to T. I. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*,
2nd ed., Wiley 2021: section 3.3 (rigid-body kinetics), 4.1 (restoring forces), 6.3
(added mass and its Coriolis matrix), 10.3 (ocean currents). The equation of motion is

.. math::

    M \\dot\\nu + C(\\nu)\\nu + D(\\nu)\\nu + g(\\eta) = \\tau, \\qquad
    n(\\nu, \\eta) = C(\\nu)\\nu + D(\\nu)\\nu + g(\\eta),

with, in body axes (NED, origin CO):

- ``M = M_RB + M_A``; ``M_RB = [[m I3, -m S(r_g)], [m S(r_g), I_o]]`` with ``I_o`` the inertia
  about CO; ``M_A`` symmetric, from the file's non-negative added-mass *magnitudes*
  (``M_A = diag(a)``, i.e. ``a = -[Xudot, Yvdot, Zwdot, Kpdot, Mqdot, Nrdot]``), or a full
  symmetric positive semidefinite 6x6 matrix.
- ``C = C_RB + C_A``, each from its mass matrix by the skew-symmetric parametrisation
  ``C(nu) = [[0, -S(M11 nu1 + M12 nu2)], [-S(M11 nu1 + M12 nu2), -S(M21 nu1 + M22 nu2)]]``,
  so that ``C = -C^T`` and ``nu^T C(nu) nu = 0``.
- ``D(nu) = diag(d_l) + diag(d_q * |nu|)`` from non-negative linear and quadratic damping
  magnitudes, so ``nu^T D(nu) nu >= 0``. ``|nu|`` is ``fabs`` in CasADi, whose derivative
  (sign) is discontinuous at nu_i = 0: D(nu) itself is not differentiable there (CasADi
  gives d|x|/dx = sign(0) = 0 at x = 0). The product D(nu) nu is C^1 (its
  Jacobian ``diag(d_l + 2 d_q |nu|)`` is continuous) but not C^2: anything that takes second
  derivatives of n, or assumes a Lipschitz Jacobian's derivative, must allow for the jump.
- ``g(eta)`` from ``W = m g``, ``B = rho g V``, ``r_g``, ``r_b`` in ZYX Euler angles
  (section 4.1): ``g(0) = [0, 0, -(W - B), ..]`` on the left-hand side, so a net buoyancy
  (B > W) pushes towards -z (up).

For a current, :meth:`FossenVehicle.n_relative_expr` gives
``C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta)`` with ``nu_r = nu - nu_c`` (section 10.3).
Note for the plant: with ``M_A nu_r_dot`` instead of ``M_A nu_dot``, a current constant in NED
has ``nu_c_dot = [-S(omega) v_c^b; 0]`` in body axes, so
``M nu_dot = tau - n_relative + M_A nu_c_dot``.

A file::

    model_form: fossen
    name: ...
    description: ...
    sources: [{key: ..., citation: ...}]
    mass:    {value: 13.5,   unit: kg,      source: key, note: ...}
    gravity: {value: 9.82,   unit: m/s^2,   source: key}
    density: {value: 1000.0, unit: kg/m^3,  source: key}
    volume:  {value: 0.0134, unit: m^3,     source: key}       # displaced volume, B = rho g V
    r_g:     {value: [0, 0, 0],     unit: m, source: key}
    r_b:     {value: [0, 0, -0.01], unit: m, source: key}
    inertia: {value: [Ix, Iy, Iz] | 3x3 I_o, unit: kg m^2, source: key}
    added_mass:                                          # magnitudes, >= 0 on the diagonal
      value: [6 numbers] | 6x6 matrix
      unit: [kg, kg, kg, kg m^2, kg m^2, kg m^2]        # (a 6x6 matrix: "kg, kg m, kg m^2")
      source: key
    damping:
      linear:    {value: [6], unit: [N s/m x3, N m s/rad x3], source: key}
      quadratic: {value: [6], unit: [N s^2/m^2 x3, N m s^2/rad^2 x3], source: key}
    thrusters:                                           # optional: without it tau is direct
      geometry_source: key
      limits_source: key
      units: {position: m, limits: N, time_constant: s}
      supply_voltage: {value: 16.0, unit: V, source: key}
      entries:
        - {name: T1, position: [x, y, z], direction: [dx, dy, dz], limits: [u_min, u_max],
           time_constant: 0.1}                           # time_constant optional (s)

Directions are normalised on load (write ``[1, -1, 0]`` for (1, -1, 0)/sqrt 2). The allocation
matrix is computed from the geometry (:mod:`auvsym.model.actuation`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import casadi as ca
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from auvsym.errors import ConfigError
from auvsym.model.actuation import ThrusterSet
from auvsym.model.vehicles.common import (
    Number,
    VehicleForm,
    as_column,
    build_named,
    check_source,
    readonly,
    restoring_expr,
    skew,
)
from auvsym.model.vehicles.registry import register_vehicle_form

__all__ = [
    "FossenFile",
    "FossenData",
    "FossenVehicle",
    "build",
    "UNITS",
    "coriolis_from_mass_expr",
]

#: The unit each quantity of the file must carry (exact strings).
UNITS: dict[str, Any] = {
    "mass": "kg",
    "gravity": "m/s^2",
    "density": "kg/m^3",
    "volume": "m^3",
    "r_g": "m",
    "r_b": "m",
    "inertia": "kg m^2",
    "added_mass": ["kg", "kg", "kg", "kg m^2", "kg m^2", "kg m^2"],
    "added_mass_matrix": "kg, kg m, kg m^2",
    "damping.linear": ["N s/m"] * 3 + ["N m s/rad"] * 3,
    "damping.quadratic": ["N s^2/m^2"] * 3 + ["N m s^2/rad^2"] * 3,
    "supply_voltage": "V",
}


# ---------------------------------------------------------------------------------- schema



class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SourceEntry(_Model):
    key: str = Field(description="short identifier used by `source:` fields")
    citation: str


class Scalar(_Model):
    value: Number
    unit: str
    source: str
    note: str | None = None


class Vector3(_Model):
    value: tuple[Number, Number, Number]
    unit: str
    source: str
    note: str | None = None


class InertiaEntry(_Model):
    value: list[Number] | list[list[Number]] = Field(
        description="[Ix, Iy, Iz] or the 3x3 inertia tensor I_o about the body origin")
    unit: str
    source: str
    note: str | None = None


class AddedMassEntry(_Model):
    value: list[Number] | list[list[Number]] = Field(
        description="6 non-negative magnitudes (M_A = diag) or the symmetric 6x6 M_A")
    unit: list[str] | str
    source: str
    note: str | None = None


class SixVector(_Model):
    value: list[Number]
    unit: list[str]
    source: str
    note: str | None = None


class DampingSection(_Model):
    linear: SixVector = Field(description="d_l >= 0: D_l = diag(d_l)")
    quadratic: SixVector = Field(description="d_q >= 0: D_n(nu) = diag(d_q * |nu|)")
    note: str | None = None


class ThrusterUnits(_Model):
    position: Literal["m"]
    limits: Literal["N"]
    time_constant: Literal["s"] = "s"


class ThrusterEntry(_Model):
    name: str
    position: tuple[Number, Number, Number] = Field(description="r, m, body frame (NED)")
    direction: tuple[Number, Number, Number] = Field(description="d (normalised on load)")
    limits: tuple[Number, Number] = Field(description="[u_min, u_max], N")
    time_constant: Number | None = Field(default=None, description="first-order lag, s")
    note: str | None = None


class ThrustersSection(_Model):
    geometry_source: str
    limits_source: str
    time_constant_source: str | None = None
    units: ThrusterUnits
    supply_voltage: Scalar
    entries: list[ThrusterEntry]
    note: str | None = None


class FossenFile(_Model):
    """A vehicle file of model form ``fossen`` (see the module docstring)."""

    model_form: Literal["fossen"]
    name: str
    description: str
    sources: list[SourceEntry]
    mass: Scalar
    gravity: Scalar
    density: Scalar
    volume: Scalar
    r_g: Vector3
    r_b: Vector3
    inertia: InertiaEntry
    added_mass: AddedMassEntry
    damping: DampingSection
    thrusters: ThrustersSection | None = None


# ---------------------------------------------------------------------------------- data
@dataclass(frozen=True, eq=False)
class FossenData:
    """The validated numbers of a ``fossen``-form vehicle (SI units)."""

    name: str
    description: str
    mass: float
    gravity: float
    density: float
    volume: float
    r_g: np.ndarray
    r_b: np.ndarray
    inertia: np.ndarray
    added_mass: np.ndarray
    damping_linear: np.ndarray
    damping_quadratic: np.ndarray
    thrusters: ThrusterSet | None = None
    sources: tuple[str, ...] = field(default_factory=tuple)
    model_form: str = "fossen"


def _check_unit(where: str, path: str, got, expected) -> None:
    norm = ([u.strip() for u in got] if isinstance(got, list) else str(got).strip())
    if norm != expected:
        raise ConfigError(f"{where}: {path}: expected `{expected}`; received `{got}`")


def _finite(where: str, path: str, a) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}: {path}: not finite: {arr.tolist()}")
    return arr


def _to_data(where: str, f: FossenFile) -> FossenData:
    known = [s.key for s in f.sources]
    dup = sorted({k for k in known if known.count(k) > 1})
    if dup:
        raise ConfigError(f"{where}: sources: duplicate key(s) {', '.join(dup)}")

    scalars = {}
    for key in ("mass", "gravity", "density", "volume"):
        entry = getattr(f, key)
        _check_unit(where, f"{key}.unit", entry.unit, UNITS[key])
        check_source(where, f"{key}.source", entry.source, known)
        value = float(_finite(where, f"{key}.value", entry.value))
        if value <= 0:
            raise ConfigError(f"{where}: {key}.value: expected a positive number; received "
                              f"{value}")
        scalars[key] = value
    centres = {}
    for key in ("r_g", "r_b"):
        vec = getattr(f, key)
        _check_unit(where, f"{key}.unit", vec.unit, UNITS[key])
        check_source(where, f"{key}.source", vec.source, known)
        centres[key] = _finite(where, f"{key}.value", vec.value)

    # inertia about the body origin
    ie = f.inertia
    _check_unit(where, "inertia.unit", ie.unit, UNITS["inertia"])
    check_source(where, "inertia.source", ie.source, known)
    I_raw = _finite(where, "inertia.value", ie.value)
    if I_raw.shape == (3,):
        I_o = np.diag(I_raw)
    elif I_raw.shape == (3, 3):
        I_o = I_raw
    else:
        raise ConfigError(f"{where}: inertia.value: expected [Ix, Iy, Iz] or a 3x3 matrix; "
                          f"received shape {I_raw.shape}")
    if not np.allclose(I_o, I_o.T, rtol=1e-12, atol=0.0):
        raise ConfigError(f"{where}: inertia.value: the inertia tensor must be symmetric")
    if np.linalg.eigvalsh(I_o).min() <= 0:
        raise ConfigError(f"{where}: inertia.value: the inertia tensor must be positive "
                          f"definite; eigenvalues {np.linalg.eigvalsh(I_o).tolist()}")

    # added mass (magnitudes)
    am = f.added_mass
    check_source(where, "added_mass.source", am.source, known)
    A_raw = _finite(where, "added_mass.value", am.value)
    if A_raw.shape == (6,):
        _check_unit(where, "added_mass.unit", am.unit, UNITS["added_mass"])
        if np.any(A_raw < 0):
            raise ConfigError(
                f"{where}: added_mass.value: expected non-negative magnitudes (M_A = diag(value),"
                f" i.e. value = -[Xudot, Yvdot, Zwdot, Kpdot, Mqdot, Nrdot]); received "
                f"{A_raw.tolist()}"
            )
        M_A = np.diag(A_raw)
    elif A_raw.shape == (6, 6):
        _check_unit(where, "added_mass.unit", am.unit, UNITS["added_mass_matrix"])
        scale = max(float(np.max(np.abs(A_raw))), 1e-300)
        if float(np.max(np.abs(A_raw - A_raw.T))) > 1e-12 * scale:
            raise ConfigError(f"{where}: added_mass.value: the 6x6 added-mass matrix must be "
                              f"symmetric")
        M_A = 0.5 * (A_raw + A_raw.T)
        eig = np.linalg.eigvalsh(M_A)
        if np.any(np.diag(M_A) < 0) or eig.min() < -1e-12 * scale:
            raise ConfigError(
                f"{where}: added_mass.value: expected a positive semidefinite M_A (Fossen's sign:"
                f" M_A = -[[Xudot, ...]]); eigenvalues {eig.tolist()}"
            )
    else:
        raise ConfigError(f"{where}: added_mass.value: expected 6 magnitudes or a 6x6 matrix; "
                          f"received shape {A_raw.shape}")

    # damping (magnitudes)
    damp = {}
    for key in ("linear", "quadratic"):
        entry = getattr(f.damping, key)
        path = f"damping.{key}"
        _check_unit(where, f"{path}.unit", entry.unit, UNITS[path])
        check_source(where, f"{path}.source", entry.source, known)
        vec = _finite(where, f"{path}.value", entry.value)
        if vec.shape != (6,):
            raise ConfigError(f"{where}: {path}.value: expected 6 numbers; received "
                              f"{len(entry.value)}")
        if np.any(vec < 0):
            raise ConfigError(
                f"{where}: {path}.value: expected non-negative magnitudes (the form applies "
                f"D(nu) = diag(d_l) + diag(d_q |nu|) on the left-hand side); received "
                f"{vec.tolist()}"
            )
        damp[key] = vec

    thrusters = _thrusters(where, f.thrusters, known) if f.thrusters is not None else None
    return FossenData(
        name=f.name,
        description=" ".join(f.description.split()),
        mass=scalars["mass"],
        gravity=scalars["gravity"],
        density=scalars["density"],
        volume=scalars["volume"],
        r_g=readonly(centres["r_g"]),
        r_b=readonly(centres["r_b"]),
        inertia=readonly(I_o),
        added_mass=readonly(M_A),
        damping_linear=readonly(damp["linear"]),
        damping_quadratic=readonly(damp["quadratic"]),
        thrusters=thrusters,
        sources=tuple(f"{s.key}: {' '.join(s.citation.split())}" for s in f.sources),
    )


def _thrusters(where: str, t: ThrustersSection, known: list[str]) -> ThrusterSet:
    for key in ("geometry_source", "limits_source", "time_constant_source"):
        check_source(where, f"thrusters.{key}", getattr(t, key), known)
    _check_unit(where, "thrusters.supply_voltage.unit", t.supply_voltage.unit,
                UNITS["supply_voltage"])
    check_source(where, "thrusters.supply_voltage.source", t.supply_voltage.source, known)
    if not t.entries:
        raise ConfigError(f"{where}: thrusters.entries: expected at least one thruster")
    names: list[str] = []
    pos: list[np.ndarray] = []
    dirs: list[np.ndarray] = []
    lo: list[float] = []
    hi: list[float] = []
    tc: list[float] = []
    for i, e in enumerate(t.entries):
        path = f"thrusters.entries[{i}]"
        if e.name in names:
            raise ConfigError(f"{where}: {path}.name: `{e.name}` is already given at "
                              f"thrusters.entries[{names.index(e.name)}]")
        r = _finite(where, f"{path}.position", e.position)
        d = _finite(where, f"{path}.direction", e.direction)
        norm = float(np.linalg.norm(d))
        if norm < 1e-12:
            raise ConfigError(f"{where}: {path}.direction: expected a nonzero vector; received "
                              f"{d.tolist()}")
        a, b = (float(x) for x in _finite(where, f"{path}.limits", e.limits))
        if not a < b:
            raise ConfigError(f"{where}: {path}.limits: expected [u_min, u_max] with u_min < "
                              f"u_max; received [{a}, {b}]")
        T = 0.0 if e.time_constant is None else float(e.time_constant)
        if not (math.isfinite(T) and T >= 0):
            raise ConfigError(f"{where}: {path}.time_constant: expected a number >= 0 (s); "
                              f"received {e.time_constant}")
        names.append(e.name)
        pos.append(r)
        dirs.append(d / norm)
        lo.append(a)
        hi.append(b)
        tc.append(T)
    V = float(t.supply_voltage.value)
    if not (math.isfinite(V) and V > 0):
        raise ConfigError(f"{where}: thrusters.supply_voltage.value: expected a positive number;"
                          f" received {V}")
    return ThrusterSet(names=tuple(names), positions=np.array(pos), directions=np.array(dirs),
                       u_min=np.array(lo), u_max=np.array(hi), time_constants=np.array(tc),
                       supply_voltage=V)


# ---------------------------------------------------------------------------------- model
def _as_column(x, name: str):
    return as_column(x, name, "FossenVehicle")


def coriolis_from_mass_expr(M: np.ndarray, nu):
    """The skew-symmetric Coriolis-centripetal matrix of a symmetric 6x6 mass matrix, (6, 6).

    With ``M = [[M11, M12], [M21, M22]]``, ``a = M11 nu1 + M12 nu2``, ``b = M21 nu1 + M22 nu2``:
    ``C(nu) = [[0, -S(a)], [-S(a), -S(b)]]`` (Fossen 2021, sections 3.3 and 6.3).
    """
    nu = _as_column(nu, "nu")
    nu1, nu2 = nu[0:3], nu[3:6]
    a = ca.mtimes(ca.DM(M[0:3, 0:3]), nu1) + ca.mtimes(ca.DM(M[0:3, 3:6]), nu2)
    b = ca.mtimes(ca.DM(M[3:6, 0:3]), nu1) + ca.mtimes(ca.DM(M[3:6, 3:6]), nu2)
    Sa, Sb = skew(a), skew(b)
    Z = ca.DM.zeros(3, 3)
    return ca.vertcat(ca.horzcat(Z, -Sa), ca.horzcat(-Sa, -Sb))


class FossenVehicle(VehicleForm):
    """A vehicle of the ``fossen`` form (satisfies
    :class:`~auvsym.model.vehicles.registry.VehicleModel`, ``has_matrices = True``).

    Attributes
    ----------
    name, description : str
    sources : tuple of str
    mass, W, B : float
        m (kg), weight m g (N), buoyancy rho g V (N).
    gravity, density, volume : float
    r_g, r_b : ndarray (3,)
    I_o : ndarray (3, 3)
    M_RB, M_A, M : ndarray (6, 6)
        Read-only; M symmetric positive definite.
    m_low, m_high : float
        Extreme eigenvalues of M.
    d_linear, d_quadratic : ndarray (6,)
    thrusters : ThrusterSet or None
    allocation_matrix : ndarray (6, n) or None

    Every ``*_expr`` method takes CasADi symbols (SX or MX) or numbers; ``C``, ``C_RB``,
    ``C_A``, ``D``, ``g``, ``n``, ``n_relative`` evaluate numerically (ndarray), and the
    ``*_function`` properties are the CasADi Functions (built once, SX inside).
    """

    model_form = "fossen"
    has_matrices = True

    def __init__(self, data: FossenData):
        self._take_identity(data)
        self.mass = float(data.mass)
        self.gravity = float(data.gravity)
        self.density = float(data.density)
        self.volume = float(data.volume)
        self.W = self.mass * self.gravity
        self.B = self.density * self.gravity * self.volume
        self.r_g = readonly(data.r_g)
        self.r_b = readonly(data.r_b)
        self.I_o = readonly(data.inertia)
        self.d_linear = readonly(data.damping_linear)
        self.d_quadratic = readonly(data.damping_quadratic)
        self.M_RB = readonly(self._rigid_body_mass())
        self.M_A = readonly(data.added_mass)
        self._set_mass_matrix(self.M_RB + self.M_A)
        self.thrusters: ThrusterSet | None = data.thrusters
        self.allocation_matrix: np.ndarray | None = (
            None if data.thrusters is None else data.thrusters.allocation_matrix)

    def _rigid_body_mass(self) -> np.ndarray:
        """M_RB = [[m I3, -m S(r_g)], [m S(r_g), I_o]] about CO (Fossen 2021, section 3.3)."""
        m = self.mass
        x, y, z = (float(v) for v in self.r_g)
        S = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
        return np.block([[m * np.eye(3), -m * S], [m * S, self.I_o]])

    # ------------------------------------------------------------------ expressions
    def C_RB_expr(self, nu):
        """Rigid-body Coriolis-centripetal matrix C_RB(nu) (6, 6) from M_RB."""
        return coriolis_from_mass_expr(self.M_RB, nu)

    def C_A_expr(self, nu):
        """Added-mass Coriolis-centripetal matrix C_A(nu) (6, 6) from M_A (Munk moment
        included)."""
        return coriolis_from_mass_expr(self.M_A, nu)

    def C_expr(self, nu):
        """C(nu) = C_RB(nu) + C_A(nu), (6, 6), skew-symmetric."""
        return coriolis_from_mass_expr(self.M, nu)

    def D_expr(self, nu):
        """D(nu) = diag(d_l) + diag(d_q * |nu|), (6, 6); ``fabs`` (kink at nu_i = 0)."""
        nu = _as_column(nu, "nu")
        return ca.diag(ca.DM(self.d_linear) + ca.DM(self.d_quadratic) * ca.fabs(nu))

    def g_expr(self, eta):
        """Restoring forces g(eta) (6, 1), ZYX Euler angles (Fossen 2021, section 4.1)::

            [ (W-B) s(th), -(W-B) c(th) s(ph), -(W-B) c(th) c(ph),
              -(yg W - yb B) c(th) c(ph) + (zg W - zb B) c(th) s(ph),
               (zg W - zb B) s(th) + (xg W - xb B) c(th) c(ph),
              -(xg W - xb B) c(th) s(ph) - (yg W - yb B) s(th) ]
        """
        return restoring_expr(_as_column(eta, "eta"), self.W, self.B, self.r_g, self.r_b)

    def n_expr(self, nu, eta):
        """n(nu, eta) = C(nu) nu + D(nu) nu + g(eta), (6, 1)."""
        nu = _as_column(nu, "nu")
        eta = _as_column(eta, "eta")
        return (ca.mtimes(self.C_expr(nu), nu) + ca.mtimes(self.D_expr(nu), nu)
                + self.g_expr(eta))

    def n_relative_expr(self, nu, nu_r, eta):
        """C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta), (6, 1), for the relative
        velocity nu_r = nu - nu_c (ocean current; Fossen 2021, section 10.3).

        With nu_r = nu it equals :meth:`n_expr`. The plant must pair it with M_A nu_r_dot
        (see the module docstring).
        """
        nu = _as_column(nu, "nu")
        nu_r = _as_column(nu_r, "nu_r")
        eta = _as_column(eta, "eta")
        return (ca.mtimes(self.C_RB_expr(nu), nu) + ca.mtimes(self.C_A_expr(nu_r), nu_r)
                + ca.mtimes(self.D_expr(nu_r), nu_r) + self.g_expr(eta))

    # ------------------------------------------------------------------ functions
    def _fn(self, name: str, build, args: tuple[str, ...]) -> ca.Function:
        syms = [ca.SX.sym(f"{a}_{name}_{self._tag}", 6) for a in args]
        return ca.Function(name, syms, [build(*syms)], list(args), [name])

    @cached_property
    def n_function(self) -> ca.Function:
        """``casadi.Function`` "n": (nu, eta) -> n, each (6, 1)."""
        return self._fn("n", self.n_expr, ("nu", "eta"))

    @cached_property
    def n_relative_function(self) -> ca.Function:
        """``casadi.Function`` "n_relative": (nu, nu_r, eta) -> (6, 1)."""
        return self._fn("n_relative", self.n_relative_expr, ("nu", "nu_r", "eta"))

    @cached_property
    def C_function(self) -> ca.Function:
        return self._fn("C", self.C_expr, ("nu",))

    @cached_property
    def C_RB_function(self) -> ca.Function:
        return self._fn("C_RB", self.C_RB_expr, ("nu",))

    @cached_property
    def C_A_function(self) -> ca.Function:
        return self._fn("C_A", self.C_A_expr, ("nu",))

    @cached_property
    def D_function(self) -> ca.Function:
        return self._fn("D", self.D_expr, ("nu",))

    @cached_property
    def g_function(self) -> ca.Function:
        return self._fn("g", self.g_expr, ("eta",))

    # ------------------------------------------------------------------ numeric
    def _eval(self, fn: ca.Function, where: str, **args) -> np.ndarray:
        vals = [ca.DM(self._vec6(v, k, where)) for k, v in args.items()]
        return np.asarray(fn(*vals), dtype=float)

    def C(self, nu) -> np.ndarray:
        """C(nu), ndarray (6, 6)."""
        return self._eval(self.C_function, "FossenVehicle.C", nu=nu)

    def C_RB(self, nu) -> np.ndarray:
        """C_RB(nu), ndarray (6, 6)."""
        return self._eval(self.C_RB_function, "FossenVehicle.C_RB", nu=nu)

    def C_A(self, nu) -> np.ndarray:
        """C_A(nu), ndarray (6, 6)."""
        return self._eval(self.C_A_function, "FossenVehicle.C_A", nu=nu)

    def D(self, nu) -> np.ndarray:
        """D(nu), ndarray (6, 6)."""
        return self._eval(self.D_function, "FossenVehicle.D", nu=nu)

    def g(self, eta) -> np.ndarray:
        """g(eta), ndarray (6,)."""
        return self._eval(self.g_function, "FossenVehicle.g", eta=eta).reshape(6)

    def n(self, nu, eta) -> np.ndarray:
        """n(nu, eta), ndarray (6,): forces (N) and moments (N m)."""
        return self._eval(self.n_function, "FossenVehicle.n", nu=nu, eta=eta).reshape(6)

    def n_relative(self, nu, nu_r, eta) -> np.ndarray:
        """C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta), ndarray (6,)."""
        return self._eval(self.n_relative_function, "FossenVehicle.n_relative", nu=nu,
                          nu_r=nu_r, eta=eta).reshape(6)

    def summary(self) -> dict:
        """Plain dict for display and JSON."""
        out: dict[str, Any] = {
            "name": self.name,
            "model_form": self.model_form,
            "mass": self.mass,
            "W": self.W,
            "B": self.B,
            "M_eigenvalues": [float(x) for x in self.M_eigenvalues],
            "m_low": self.m_low,
            "m_high": self.m_high,
            "has_matrices": self.has_matrices,
            "n_thrusters": 0 if self.thrusters is None else self.thrusters.n,
            "source": self.sources[0] if self.sources else "",
            "sources": list(self.sources),
        }
        if self.allocation_matrix is not None:
            sv = np.linalg.svd(self.allocation_matrix, compute_uv=False)
            out["allocation_rank"] = int(np.linalg.matrix_rank(self.allocation_matrix))
            out["allocation_condition"] = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
        return out

    def __repr__(self) -> str:
        n = 0 if self.thrusters is None else self.thrusters.n
        return (f"FossenVehicle(name={self.name!r}, mass={self.mass:.6g}, thrusters={n})")


def build(parsed: FossenFile, where: str) -> FossenVehicle:
    """A :class:`FossenVehicle` from a validated file; errors name ``where``."""
    return build_named(where, FossenVehicle, _to_data(where, parsed))


register_vehicle_form("fossen", FossenFile, build)
