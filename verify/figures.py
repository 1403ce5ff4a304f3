"""The typed results of verify: one :class:`Figure` per bounded quantity, and :class:`Bounds`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Figure", "Bounds", "METHODS", "json_number"]

#: How a figure was obtained. ``exact``: computed in closed form from exact data (eigenvalues);
#: ``bound``: a certified upper bound of the sup (closed form or interval arithmetic);
#: ``estimate``: the largest value found by sampling and local maximisation (a lower bound of
#: the sup).
METHODS = ("exact", "bound", "estimate")


def json_number(x):
    """A float for JSON: inf and -inf become the strings "inf" / "-inf" (JSON has none)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf")


@dataclass(frozen=True)
class Figure:
    """A bounded quantity of Theorem 2 and how it was obtained.

    Attributes
    ----------
    name : str
    value : float
        The figure the conditions use: the certified ``bound`` when there is one, else the
        ``estimate``.
    method : {"exact", "bound", "estimate"}
        The method of ``value``.
    estimate : float or None
        Largest value found (a lower bound of the true sup), with ``where`` it was found.
    bound : float or None
        Certified upper bound, with ``bound_method`` (``closed form: ...`` or
        ``interval arithmetic: ...``).
    components : ndarray (6,) or None
        Componentwise figures (the per-axis conditions): bound where certified, else estimate.
    dominant : str
        Which term dominates, so a user sees which knob moves it.
    """

    name: str
    value: float
    method: str
    estimate: float | None = None
    bound: float | None = None
    bound_method: str = ""
    where: dict = field(default_factory=dict)
    components: np.ndarray | None = None
    components_method: str = ""
    dominant: str = ""
    note: str = ""

    @classmethod
    def combine(cls, name, estimate=None, bound=None, bound_method="", where=None,
                components_est=None, components_bound=None, dominant="", note=""):
        """Value = bound when available (certified), else the estimate."""
        if bound is not None and math.isfinite(bound):
            value, method = float(bound), "bound"
        elif estimate is not None:
            value, method = float(estimate), "estimate"
        else:
            value, method = math.inf, "bound"
        if components_bound is not None and np.all(np.isfinite(components_bound)):
            comp, cm = np.asarray(components_bound, float), "bound"
        elif components_est is not None:
            comp, cm = np.asarray(components_est, float), "estimate"
        else:
            comp, cm = None, ""
        return cls(name, value, method, estimate, bound, bound_method, where or {}, comp, cm,
                   dominant, note)

    @property
    def gap(self) -> float | None:
        """The ratio of the two ends (>= 1) when both exist: how far the truth may be from each.

        For a sup it is bound / estimate; for delta (a certified *lower* bound beside an
        estimate from above) it is estimate / bound."""
        if self.bound is None or self.estimate is None or min(self.bound, self.estimate) <= 0:
            return None
        return max(self.bound, self.estimate) / min(self.bound, self.estimate)

    def to_dict(self) -> dict:
        return {
            "value": json_number(self.value), "method": self.method,
            "estimate": json_number(self.estimate),
            "bound": json_number(self.bound), "bound_method": self.bound_method,
            "gap": json_number(self.gap), "where": self.where,
            "components": None if self.components is None else
            [json_number(v) for v in self.components],
            "components_method": self.components_method,
            "dominant": self.dominant, "note": self.note,
        }


@dataclass
class Bounds:
    """Every figure Theorem 2 needs, for one problem and one set of gains."""

    figures: dict[str, Figure]
    rho_s: np.ndarray
    rho_estimate: np.ndarray
    rho_bound: np.ndarray | None
    trajectory_sups: dict
    assumptions: list[str]
    settings: dict
    seconds: float = 0.0

    def __getitem__(self, name: str) -> Figure:
        return self.figures[name]

    def rho(self, s: float) -> float:
        """rho(s): nondecreasing; the certified curve if there is one, else the estimate.

        Linear interpolation between grid points would not be sound for a nondecreasing
        function's sup, so the value at the next grid point up is returned; beyond the
        operating radius it is inf (nothing is known there).
        """
        curve = self.rho_curve
        i = int(np.searchsorted(self.rho_s, s - 1e-15 * max(1.0, s)))
        return float(curve[i]) if i < len(curve) else math.inf

    @property
    def rho_curve(self) -> np.ndarray:
        if self.rho_bound is not None and np.all(np.isfinite(self.rho_bound)):
            return self.rho_bound
        return self.rho_estimate

    @property
    def rho_method(self) -> str:
        if self.rho_bound is not None and np.all(np.isfinite(self.rho_bound)):
            return "bound"
        return "estimate"

    def to_dict(self) -> dict:
        d = {k: f.to_dict() for k, f in self.figures.items()}
        d["rho"] = {
            "s": self.rho_s.tolist(), "value": [json_number(v) for v in self.rho_curve],
            "method": self.rho_method, "estimate": [json_number(v) for v in self.rho_estimate],
            "bound": None if self.rho_bound is None else [json_number(v) for v in self.rho_bound],
            "note": "rho(s) >= sup ||N_tilde|| / ||z|| over ||z|| <= s, made nondecreasing; "
                    "between grid points the value at the next point up is used",
        }
        d["trajectory"] = self.trajectory_sups
        return d
