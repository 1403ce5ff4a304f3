"""Perturbed copies of a vehicle model: the plant of a model-error study.

A perturbation is drawn on the vehicle's *file data* (its parameters, with their units and
sources) and the vehicle is rebuilt through the registry of model forms, so the perturbed
vehicle is checked exactly as a file would be and nothing downstream needs to know the form.

What is perturbed (relative half-widths ``a_m = mass``, ``a_d = damping`` of
:class:`ModelErrorSpec`; every factor is ``1 + d`` with ``d`` uniform in ``[-a, a]``, drawn
from ``numpy``'s ``default_rng(seed)`` in the order below):

1. ``d_m``: the rigid-body mass. Weight and buoyancy are scaled with it (the vehicle's trim is
   unchanged: a model error in inertia, not a ballast error);
2. ``d_I``: the inertia tensor about the body origin (all its entries);
3. ``d_A``: the added-mass matrix (all its entries, so it stays symmetric);
4. ``d_d,i`` for i = X, Y, Z, K, M, N: every damping term of that row of the equations of
   motion (six independent factors).

The rules per model form (:func:`register_perturbation` adds one):

``derivatives``
    W and B by ``1 + d_m``; Ix, Iy, Iz, Ixy, Iyz, Ixz by ``1 + d_I``; every added-mass
    derivative by ``1 + d_A``; every hull term of row i by ``1 + d_d,i`` (a term that takes its
    value from a constant gets the scaled value written in); the cross-flow drag coefficients
    Cdy (sway and yaw strips) by ``1 + d_d,Y`` and Cdz (heave and pitch strips) by
    ``1 + d_d,Z``.
``fossen``
    mass and displaced volume by ``1 + d_m``; inertia by ``1 + d_I``; added mass by ``1 + d_A``;
    linear and quadratic damping of DOF i by ``1 + d_d,i``.

The perturbed M must stay symmetric positive definite (:func:`perturbed_vehicle` checks it).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auvsym.errors import ConfigError, ModelError, UsageError
from auvsym.layout import WRENCH_NAMES

__all__ = ["ModelErrorSpec", "Perturbation", "PerturbedVehicle", "parse_model_error",
           "draw", "perturb_data", "perturbed_vehicle", "vehicle_data", "register_perturbation",
           "SPEC_KEYS"]

#: Keys of a model-error SPEC and what each scales.
SPEC_KEYS = {"mass": "rigid-body mass (with weight and buoyancy), inertia, added mass",
             "damping": "damping terms, one factor per row X Y Z K M N"}

_ROWS = WRENCH_NAMES


@dataclass(frozen=True)
class ModelErrorSpec:
    """Relative half-widths of the uniform perturbations (0.2 is +-20 %)."""

    mass: float = 0.0
    damping: float = 0.0

    def to_dict(self) -> dict:
        return {"mass": self.mass, "damping": self.damping}

    def __str__(self) -> str:
        return f"mass=+-{self.mass:g}, damping=+-{self.damping:g}"


def parse_model_error(text: str, option: str = "--model-error") -> ModelErrorSpec:
    """``"mass=0.2,damping=0.3"`` -> :class:`ModelErrorSpec`; an unknown key or a value outside
    [0, 1) is a :class:`~auvsym.errors.UsageError` naming it."""
    values: dict[str, float] = {}
    items = [item.strip() for item in str(text).split(",") if item.strip()]
    if not items:
        raise UsageError(f"{option}: empty; expected KEY=VALUE pairs such as "
                         f"mass=0.2,damping=0.3 (keys: {', '.join(SPEC_KEYS)})")
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep:
            raise UsageError(f"{option}: `{item}` is not KEY=VALUE; expected e.g. mass=0.2")
        if key not in SPEC_KEYS:
            raise UsageError(f"{option}: unknown key `{key}`; expected one of "
                             f"{', '.join(SPEC_KEYS)}")
        if key in values:
            raise UsageError(f"{option}: key `{key}` given twice")
        try:
            value = float(raw)
        except ValueError:
            raise UsageError(f"{option}: `{key}` expects a number; received {raw.strip()!r}"
                             ) from None
        if not (np.isfinite(value) and 0.0 <= value < 1.0):
            raise UsageError(f"{option}: `{key}` is a relative half-width in [0, 1); received "
                             f"{raw.strip()}")
        values[key] = value
    return ModelErrorSpec(**values)


@dataclass(frozen=True)
class Perturbation:
    """The drawn factors ``1 + d`` (see the module docstring)."""

    seed: int
    mass: float
    inertia: float
    added_mass: float
    damping: tuple[float, ...]

    def to_dict(self) -> dict:
        return {"seed": self.seed, "mass": self.mass, "inertia": self.inertia,
                "added_mass": self.added_mass, "damping": dict(zip(_ROWS, self.damping,
                                                                   strict=True))}


def draw(spec: ModelErrorSpec, seed: int) -> Perturbation:
    """The factors of plant ``seed``: ``default_rng(seed)``, in the module docstring's order."""
    rng = np.random.default_rng(int(seed))
    am, ad = float(spec.mass), float(spec.damping)
    m, inertia, added = (1.0 + rng.uniform(-am, am) for _ in range(3))
    damping = tuple(float(1.0 + d) for d in rng.uniform(-ad, ad, 6))
    return Perturbation(int(seed), float(m), float(inertia), float(added), damping)


# ------------------------------------------------------------------------------ form rules
_Rule = Callable[[dict, Perturbation, str], None]
_RULES: dict[str, _Rule] = {}


def register_perturbation(form: str, rule: _Rule) -> None:
    """Register ``rule(data, perturbation, where)`` (edits the mapping in place) for ``form``."""
    _RULES[form] = rule


def _scale(entry: dict, factor: float) -> None:
    entry["value"] = (np.asarray(entry["value"], float) * factor).tolist()
    if np.ndim(entry["value"]) == 0:
        entry["value"] = float(entry["value"])


def _derivatives(data: dict, p: Perturbation, where: str) -> None:
    consts = data["constants"]
    for key in ("W", "B"):
        _scale(consts[key], p.mass)
    for key in ("Ix", "Iy", "Iz", "Ixy", "Iyz", "Ixz"):
        _scale(consts[key], p.inertia)
    for d in data["added_mass"]["derivatives"]:
        d["value"] = float(d["value"]) * p.added_mass
    row_factor = dict(zip(_ROWS, p.damping, strict=True))
    for term in data["hull_terms"]["terms"]:
        f = row_factor[term["row"]]
        if term.get("value") is not None:
            term["value"] = float(term["value"]) * f
        else:
            name = term.pop("constant")
            term["value"] = float(consts[name]["value"]) * f
    _scale(consts["Cdy"], row_factor["Y"])
    _scale(consts["Cdz"], row_factor["Z"])


def _fossen(data: dict, p: Perturbation, where: str) -> None:
    _scale(data["mass"], p.mass)
    _scale(data["volume"], p.mass)
    _scale(data["inertia"], p.inertia)
    _scale(data["added_mass"], p.added_mass)
    for kind in ("linear", "quadratic"):
        entry = data["damping"][kind]
        entry["value"] = (np.asarray(entry["value"], float) * np.asarray(p.damping)).tolist()


register_perturbation("derivatives", _derivatives)
register_perturbation("fossen", _fossen)


def perturb_data(data: dict, p: Perturbation, where: str = "vehicle") -> dict:
    """A perturbed deep copy of a vehicle file's mapping (the input is not changed)."""
    form = data.get("model_form")
    rule = _RULES.get(form) if isinstance(form, str) else None
    if rule is None:
        raise ConfigError(f"{where}: model form `{form}` has no model-error rule; forms with "
                          f"one: {', '.join(sorted(_RULES))}")
    out = copy.deepcopy(data)
    try:
        rule(out, p, where)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: cannot perturb the `{form}` data: missing or malformed "
                          f"entry {exc}") from None
    return out


def vehicle_data(name_or_path: Any, base_dir: str = ".") -> tuple[dict, str]:
    """The parsed file mapping of a vehicle (a :class:`~auvsym.model.vehicles.VehicleLocation`,
    or a built-in name or file path located by :func:`auvsym.model.vehicles.locate`), and its
    name."""
    from auvsym.config.schema import load_yaml
    from auvsym.model.vehicles import VehicleLocation, locate, vehicle_text

    loc = name_or_path if isinstance(name_or_path, VehicleLocation) else \
        locate(name_or_path, base_dir)
    where = loc.where
    data = load_yaml(vehicle_text(loc), where)
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of keys (model_form, name, ...)")
    return data, where


@dataclass
class PerturbedVehicle:
    """A perturbed vehicle, its factors and the eigenvalues of its M."""

    vehicle: Any
    perturbation: Perturbation
    M_eigenvalues: list[float] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {**self.perturbation.to_dict(), "M_eigenvalues": self.M_eigenvalues}


def perturbed_vehicle(name_or_path: Any, spec: ModelErrorSpec, seed: int) -> PerturbedVehicle:
    """Plant ``seed`` of a model-error study: the vehicle rebuilt from perturbed data.

    Raises
    ------
    ModelError
        The perturbed M is not symmetric positive definite.
    """
    from auvsym.model.vehicles import vehicle_from_mapping

    data, where = vehicle_data(name_or_path)
    p = draw(spec, seed)
    label = f"{where} (perturbed, seed {seed})"
    vehicle = vehicle_from_mapping(perturb_data(data, p, label), label)
    M = np.asarray(vehicle.M, float)
    eig = np.linalg.eigvalsh(0.5 * (M + M.T))
    if not (np.allclose(M, M.T, rtol=1e-12, atol=1e-12 * np.abs(M).max()) and eig.min() > 0):
        raise ModelError(f"{label}: the perturbed M is not symmetric positive definite "
                         f"(smallest eigenvalue {eig.min():.6g}); reduce the perturbation")
    return PerturbedVehicle(vehicle, p, eig.tolist())
