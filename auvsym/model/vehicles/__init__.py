"""Vehicles: the protocol, the registry of model forms, the built-in vehicles and the loader.

:func:`load_vehicle` takes a built-in name (:func:`list_builtin_vehicles`, e.g. ``nps_auv``) or
a path to a YAML file and returns a vehicle of the form its ``model_form`` key names. Every form
registers through :func:`~auvsym.model.vehicles.registry.register_vehicle_form` (its file
schema and its builder): ``derivatives`` (coefficient sums, :mod:`.coefficients`) and
``linear`` (M, D matrices, :mod:`.linear`). A vehicle satisfies
:class:`~auvsym.model.vehicles.registry.VehicleModel`.

Loading is strict: safe YAML only (duplicate keys refused), then the form's pydantic schema,
then the form's own checks. Every error is a :class:`~auvsym.errors.ConfigError` (or
:class:`~auvsym.errors.ModelError` for M) whose message starts with the file and the key path,
e.g. ``nps_auv.yaml: hull_terms.terms[3].factors[1]: unknown velocity `x`; expected ...``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from auvsym.config.errors import format_validation_error, suggest
from auvsym.config.schema import load_yaml
from auvsym.errors import ConfigError
from auvsym.model.vehicles import coefficients_file, fossen, linear  # noqa: F401 (the forms)
from auvsym.model.vehicles.coefficients_file import DerivativesFile
from auvsym.model.vehicles.registry import (
    VehicleForm,
    VehicleModel,
    form_names,
    register_vehicle_form,
    vehicle_form,
)

__all__ = [
    "locate",
    "VehicleLocation",
    "vehicle_text",
    "load_vehicle",
    "list_builtin_vehicles",
    "vehicle_from_mapping",
    "DerivativesFile",
    "VehicleModel",
    "VehicleForm",
    "register_vehicle_form",
    "vehicle_form",
    "form_names",
]


# ---------------------------------------------------------------------------------- loading
def vehicle_from_mapping(data: Any, where: str = "vehicle") -> VehicleModel:
    """Build a vehicle of the mapping's registered ``model_form`` from a parsed mapping.

    Parameters
    ----------
    data : dict
        The content of a vehicle file.
    where : str
        Prefix of every error message (a file name, or a config key path).

    Raises
    ------
    ConfigError
        The mapping does not follow the schema of its model form (message names the key path).
    ModelError
        M = M_RB + M_A is not symmetric positive definite.
    """
    if not isinstance(data, dict):
        raise ConfigError(
            f"{where}: expected a mapping of keys (model_form, name, ...); received "
            f"{type(data).__name__}"
        )
    if "model_form" not in data:
        raise ConfigError(
            f"{where}: (top level): missing required key `model_form`; expected one of "
            f"{', '.join(form_names())}"
        )
    form = data["model_form"]
    spec = vehicle_form(form if isinstance(form, str) else repr(form), where)
    try:
        parsed = spec.schema.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, where, spec.schema)) from None
    return spec.build(parsed, where)


def _builtin_dir():
    return resources.files(__name__) / "data"


def list_builtin_vehicles() -> list[str]:
    """Names of the built-in vehicles (the ``*.yaml`` files of this package), sorted."""
    return sorted(
        p.name.removesuffix(".yaml") for p in _builtin_dir().iterdir() if p.name.endswith(".yaml")
    )


@dataclass(frozen=True)
class VehicleLocation:
    """Where a vehicle reference points: a built-in vehicle (``builtin``, its name) or a file
    (``path``); ``where`` names it in messages (``nps_auv.yaml`` or the path)."""

    builtin: str | None
    path: Path | None

    @property
    def where(self) -> str:
        return f"{self.builtin}.yaml" if self.builtin is not None else str(self.path)

    def read_bytes(self) -> bytes:
        if self.builtin is not None:
            return (_builtin_dir() / f"{self.builtin}.yaml").read_bytes()
        assert self.path is not None
        return self.path.read_bytes()


def locate(ref: str | os.PathLike, base_dir: str | os.PathLike = ".") -> VehicleLocation:
    """The one rule for where a vehicle reference (a config's ``vehicle:``, a command's
    argument) points: a built-in name (:func:`list_builtin_vehicles`) is the built-in vehicle,
    and wins over a file of the same name (write ``./nps_auv`` for the file); anything else is
    a file path, relative to ``base_dir`` (the config's folder) unless absolute.

    Raises
    ------
    ConfigError
        Neither a built-in name nor an existing file (the message lists the built-ins and the
        closest name).
    """
    builtins = list_builtin_vehicles()
    if isinstance(ref, str) and ref in builtins:
        return VehicleLocation(ref, None)
    path = Path(ref)
    if not path.is_absolute():
        path = Path(base_dir) / path
    if not path.is_file():
        raise ConfigError(
            f"vehicle `{ref}`: not a built-in vehicle "
            f"({', '.join(builtins)}){suggest(str(ref), builtins)} and no such file"
            + ("" if str(base_dir) in ("", ".") else f" (looked for {path})")
        )
    return VehicleLocation(None, path)


def vehicle_text(location: VehicleLocation) -> str:
    """The text of a located vehicle file (ConfigError naming it when it cannot be read)."""
    try:
        return location.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{location.where}: cannot read the file: {exc}") from None


def load_vehicle(name_or_path: str | os.PathLike | VehicleLocation,
                 base_dir: str | os.PathLike = ".") -> VehicleModel:
    """Load a vehicle by built-in name (e.g. ``"nps_auv"``) or from a YAML file path
    (:func:`locate`: relative paths from ``base_dir``).

    Parameters
    ----------
    name_or_path : str, path-like or VehicleLocation
        A name from :func:`list_builtin_vehicles`, or the path of a vehicle YAML file (a
        built-in name wins over a file of the same name: write ``./nps_auv`` for the file), or
        what :func:`locate` returned.
    base_dir : str or path-like
        The folder relative paths start from (a config's folder).

    Returns
    -------
    VehicleModel

    Raises
    ------
    ConfigError
        Unknown name / missing file, invalid YAML, or a file that fails validation; the message
        names the file and the key path.
    ModelError
        M = M_RB + M_A is not symmetric positive definite.
    """
    loc = name_or_path if isinstance(name_or_path, VehicleLocation) else \
        locate(name_or_path, base_dir)
    where = loc.where
    text = vehicle_text(loc)
    # the config's strict reader: safe YAML, duplicate keys refused, one-line errors
    data = load_yaml(text, where)
    return vehicle_from_mapping(data, where)
