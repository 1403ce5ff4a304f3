"""The typed results of verify: a :class:`Figure` per bounded quantity, a :class:`Curve` per
bounded function of a radius (rho), and :class:`Bounds`, all of them for one problem."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import cast

import numpy as np

__all__ = ["Figure", "Curve", "Bounds", "METHODS", "ALL_TIME", "json_number"]

#: The t_domain of a figure that holds for every t >= 0 (auvsym.verify.lift uses the same).
ALL_TIME = "t >= 0"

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
    t_domain : str
        The times the figure holds for: :data:`ALL_TIME` (``"t >= 0"``, as Theorem 2 needs),
        or ``"[0, T]"`` (the trajectories' sampled horizon) when time could not be enclosed for
        all t (a part growing without bound, or no certified bound: an estimate samples
        [0, T]); empty when not stated, which no certain verdict accepts.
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
    t_domain: str = ""

    @property
    def certified(self) -> bool:
        """A certified (or exact) value that holds for every t >= 0: what a ``certain``
        verdict may rest on."""
        return self.method in ("bound", "exact") and self.t_domain == ALL_TIME

    @classmethod
    def combine(cls, name, estimate=None, bound=None, bound_method="", where=None,
                components_est=None, components_bound=None, dominant="", note="",
                t_domain=""):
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
                   dominant, note, t_domain)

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
            "dominant": self.dominant, "note": self.note, "t_domain": self.t_domain,
        }


@dataclass(frozen=True)
class Curve:
    """A bounded function of a radius on a grid (rho(s)) and how it was obtained.

    ``value`` is the certified ``bound`` curve when there is one (every point finite), else
    the ``estimate``; both are nondecreasing. Between grid points the value at the next point
    up is used (:meth:`at`).
    """

    name: str
    s: np.ndarray
    estimate: np.ndarray
    bound: np.ndarray | None = None
    dominant: str = ""
    note: str = ""
    t_domain: str = ""

    @property
    def certified(self) -> bool:
        """A finite certified bound at every grid point (over :attr:`t_domain`)."""
        return self.bound is not None and bool(np.all(np.isfinite(self.bound)))

    @property
    def certified_all_time(self) -> bool:
        """Certified, and for every t >= 0: what a ``certain`` verdict may rest on."""
        return self.certified and self.t_domain == ALL_TIME

    @property
    def value(self) -> np.ndarray:
        return cast(np.ndarray, self.bound) if self.certified else self.estimate

    @property
    def method(self) -> str:
        return "bound" if self.certified else "estimate"

    def at(self, s: float) -> float:
        """The curve at ``s``: nondecreasing, so linear interpolation between grid points would
        not be sound for a sup; the value at the next grid point up is returned, and beyond the
        last point it is inf (nothing is known there)."""
        curve = self.value
        i = int(np.searchsorted(self.s, s - 1e-15 * max(1.0, s)))
        return float(curve[i]) if i < len(curve) else math.inf

    def to_dict(self) -> dict:
        return {
            "s": self.s.tolist(), "value": [json_number(v) for v in self.value],
            "method": self.method, "estimate": [json_number(v) for v in self.estimate],
            "bound": None if self.bound is None else [json_number(v) for v in self.bound],
            "ratio": None if self.bound is None else [
                json_number(b / e) if e > 0 else None
                for b, e in zip(self.bound, self.estimate, strict=True)],
            "note": self.note, "dominant": self.dominant, "t_domain": self.t_domain,
        }


@dataclass
class Bounds:
    """Every figure Theorem 2 needs, for one problem and one set of gains.

    ``figures`` and ``curves`` are in the order of the registry that computed them
    (:mod:`auvsym.verify.registry`); ``validation`` holds each one's validation hook as data
    (or None), ``trajectory_sups`` what the stages report beside the figures (JSON-ready).
    """

    figures: dict[str, Figure]
    curves: dict[str, Curve]
    trajectory_sups: dict
    assumptions: list[str]
    settings: dict
    seconds: float = 0.0
    validation: dict[str, dict | None] = field(default_factory=dict)

    def __getitem__(self, name: str) -> Figure:
        return self.figures[name]

    def rho(self, s: float) -> float:
        """rho(s): nondecreasing; the certified curve if there is one, else the estimate
        (see :meth:`Curve.at`; inf beyond the operating radius)."""
        return self.curves["rho"].at(s)

    @property
    def rho_s(self) -> np.ndarray:
        return self.curves["rho"].s

    @property
    def rho_estimate(self) -> np.ndarray:
        return self.curves["rho"].estimate

    @property
    def rho_bound(self) -> np.ndarray | None:
        return self.curves["rho"].bound

    @property
    def rho_curve(self) -> np.ndarray:
        return self.curves["rho"].value

    @property
    def rho_method(self) -> str:
        return self.curves["rho"].method

    def to_dict(self) -> dict:
        every: dict[str, Figure | Curve] = {**self.figures, **self.curves}
        d = {k: f.to_dict() for k, f in every.items()}
        for k, entry in d.items():
            if k in self.validation:
                entry["validation"] = self.validation[k]
        d["trajectory"] = self.trajectory_sups
        return d
