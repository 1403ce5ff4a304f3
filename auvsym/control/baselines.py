"""What the baseline controllers of ``auvsym compare`` share (rise, pid, computed_torque,
smc): the validation of a controller's ``settings`` (:func:`validated_settings`,
:func:`vector6`) and the rule every baseline's default gains come from (:func:`linear_part`,
docs/compare.md "Gains": the linear feedback inside the RISE law of the config's gains).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from pydantic import BaseModel, ValidationError

from auvsym.config.errors import format_validation_error
from auvsym.errors import ConfigError
from auvsym.layout import per_axis

__all__ = ["LinearPart", "linear_part", "validated_settings", "vector6"]

_S = TypeVar("_S", bound=BaseModel)

def validated_settings(schema: type[_S], settings) -> _S:
    """A controller's ``settings`` mapping validated by ``schema``; a ConfigError naming the
    key (``controller.settings.<key>``)."""
    try:
        return schema.model_validate(dict(settings))
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, "controller.settings")) from None


def vector6(value: Any, key: str, *, positive: bool = True) -> np.ndarray:
    """A number or 6 numbers as a finite (6,) array (positive unless ``positive`` is False)."""
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.size not in (1, 6) or not np.all(np.isfinite(a)):
        raise ConfigError(f"controller.settings.{key}: expected one finite number or 6; "
                          f"received {value!r}")
    if positive and np.any(a <= 0):
        raise ConfigError(f"controller.settings.{key}: must be positive; received {value!r}")
    return per_axis(a)


@dataclass(frozen=True)
class LinearPart:
    """The linear feedback inside the RISE law, per DOF (6-vectors).

    Without the sign term and with J = I, (19)-(20) read
    ``tau = kd e1_dot + kp e1 + ki int e1`` (up to the constant ``-(k_s + 1) e2(0)``) with
    ``kd = k_s + 1``, ``kp = (k_s + 1)(k1 + alpha)``, ``ki = (k_s + 1) alpha k1``
    (substitute ``e2 = e1_dot + k1 e1`` and ``int e2 = e1 + k1 int e1``). ``k1`` and ``alpha``
    are kept for the rules that place poles rather than match forces.
    """

    kd: np.ndarray
    kp: np.ndarray
    ki: np.ndarray
    k1: np.ndarray
    alpha: np.ndarray


def linear_part(gains: Mapping[str, np.ndarray]) -> LinearPart:
    """:class:`LinearPart` of the RISE gains ``gains`` (k1, ks, alpha as 6-vectors)."""
    k1, ks, alpha = (per_axis(gains[k]) for k in
                     ("k1", "ks", "alpha"))
    kd = ks + 1.0
    return LinearPart(kd=kd, kp=kd * (k1 + alpha), ki=kd * alpha * k1, k1=k1.copy(),
                      alpha=alpha.copy())
