"""What Theorem 2 needs: bounds zeta1..zeta5, rho, Jbar; the conditions (35); reports.

Entry point: :func:`check_gains` (what ``auvsym check-gains`` runs).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass

import numpy as np

from .bounds import BoundSettings, estimate_bounds
from .conditions import SUGGEST_MARGIN, Verdict, check
from .figures import Bounds, Figure

__all__ = ["check_gains", "CheckResult", "estimate_bounds", "check", "Bounds", "Figure",
           "Verdict", "BoundSettings"]


@dataclass
class CheckResult:
    """The outcome of ``auvsym check-gains``: bounds, verdict, suggested gains."""

    bounds: Bounds
    verdict: Verdict
    suggested: dict
    seconds: float
    config_path: str = ""

    @property
    def holds(self) -> bool:
        return self.verdict.holds

    def to_dict(self) -> dict:
        from auvsym import __version__

        v = self.verdict.to_dict()
        return {
            "auvsym_version": __version__,
            "config": self.config_path,
            "verdict": v["verdict"],
            "certain": v["certain"],
            "decided_on": v["decided_on"],
            "bounds": self.bounds.to_dict(),
            "conditions": v["conditions"],
            "per_axis": v["per_axis"],
            "choices": v["choices"],
            "y0": v["y0"],
            "suggested": self.suggested,
            "assumptions": self.bounds.assumptions,
            "notes": v["notes"],
            "settings": self.bounds.settings,
            "seconds": self.seconds,
        }


def _with_gains(problem, alpha: float, beta: float):
    p2 = copy.copy(problem)
    p2.gains = {**problem.gains, "alpha": np.full(6, alpha), "beta": np.full(6, beta)}
    return p2


def check_gains(problem, *, samples: int | None = None, seed: int | None = None,
                multistart: int | None = None, decide_on: str = "euclidean",
                certify: bool = True, suggest: bool = True, progress=None) -> CheckResult:
    """Estimate the bounds, check (35) and suggest gains that satisfy it.

    The suggested alpha and beta are scalars; the bounds that depend on the gains (zeta1 and
    zeta3 through a nu-dependent disturbance, rho through S_dot) are re-estimated at them, and
    the suggested k_s is the one (35d) needs there, times the margin.
    """
    t0 = time.perf_counter()
    est = problem.config.estimation
    settings = BoundSettings(samples=samples or est.samples,
                             seed=est.seed if seed is None else seed,
                             multistart=est.multistart if multistart is None else multistart,
                             certify=certify, progress=progress)
    bounds = estimate_bounds(problem, settings)
    verdict = check(problem, bounds, decide_on)
    suggested = dict(verdict.suggested)
    if suggest:
        a = suggested["alpha"]
        p2 = _with_gains(problem, a, suggested["beta"])
        b2 = estimate_bounds(p2, settings, reuse=bounds)
        f = b2.figures
        beta = SUGGEST_MARGIN * (f["zeta1"].value + f["zeta2"].value +
                                 (f["zeta3"].value + f["zeta4"].value) / a)
        p2 = _with_gains(problem, a, beta)
        v2 = check(p2, b2, decide_on)
        need = v2.conditions[-1].rhs
        suggested.update(beta=beta, k_s=SUGGEST_MARGIN * need if math.isfinite(need) else None,
                         k_s_note=v2.conditions[-1].note,
                         R_op_needed=v2.choices["s_required"])
    return CheckResult(bounds, verdict, suggested, time.perf_counter() - t0)

