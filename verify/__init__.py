"""What Theorem 2 needs: bounds zeta1..zeta5, rho, Jbar; the conditions (35); reports.

Entry point: :func:`check_gains` (what ``auvsym check-gains`` runs). The figures are the specs
of a :class:`~auvsym.verify.registry.Registry` (:mod:`.registry`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvsym.verify.actuation import actuator_feasibility
from auvsym.verify.bounds import BoundSettings
from auvsym.verify.conditions import SUGGEST_MARGIN, Verdict, check
from auvsym.verify.figures import Bounds, Curve, Figure
from auvsym.verify.record import RECORD_VERSION, CheckRecord
from auvsym.verify.registry import (
    DEFAULT_REGISTRY,
    BoundSpec,
    Labelled,
    Progress,
    ProgressEvents,
    Registry,
    Stage,
    Validation,
    estimate_bounds,
)
from auvsym.verify.sampled import sampled_condition
from auvsym.verify.sampling import Evaluator

__all__ = ["check_gains", "CheckResult", "estimate_bounds", "check", "Bounds", "Figure",
           "Curve", "Verdict", "BoundSettings", "BoundSpec", "Stage", "Validation", "Registry",
           "DEFAULT_REGISTRY", "Progress", "Evaluator", "SUGGESTED", "with_gains"]

#: Appended to the labels of the stages run again at the suggested gains.
SUGGESTED = " (suggested gains)"


@dataclass
class CheckResult:
    """The outcome of ``auvsym check-gains``: bounds, verdict, suggested gains, and the
    registry the bounds come from (the reports iterate it)."""

    bounds: Bounds
    verdict: Verdict
    suggested: dict
    seconds: float
    registry: Registry = DEFAULT_REGISTRY
    config_path: str = ""
    #: actuator feasibility (:mod:`.actuation`), reported beside the conditions, never one
    actuation: dict | None = None
    #: the sampled loop's necessary condition at simulation.rate (:mod:`.sampled`), beside the
    #: conditions, never one (Theorem 2 is about continuous time)
    sampled: dict | None = None

    @property
    def holds(self) -> bool:
        """Every condition (35) holds."""
        return self.verdict.holds

    def record(self) -> CheckRecord:
        """The result as the simulation layer reads it (what ``--check-json`` gives)."""
        return CheckRecord.from_json(self.to_dict(), "check-gains result")

    def to_dict(self) -> dict:
        from auvsym import __version__

        v = self.verdict.to_dict()
        return {
            "record_version": RECORD_VERSION,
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
            "actuation": self.actuation,
            "sampled": self.sampled,
            "settings": self.bounds.settings,
            "seconds": self.seconds,
        }


def with_gains(problem: Any, **gains: np.ndarray) -> Any:
    """``problem`` with the named gains (k1, ks, alpha, beta) replaced
    (:meth:`auvsym.problem.Problem.with_gains`)."""
    return problem.with_gains(**gains)


def _with_gains(problem: Any, alpha: float, beta: float) -> Any:
    return with_gains(problem, alpha=np.full(6, alpha), beta=np.full(6, beta))


def check_gains(problem: Any, *, samples: int | None = None, seed: int | None = None,
                multistart: int | None = None, decide_on: str = "euclidean",
                certify: bool = True, suggest: bool = True, compile: bool = True,
                progress: ProgressEvents | None = None,
                registry: Registry | None = None) -> CheckResult:
    """Estimate the bounds, check (35) and suggest gains that satisfy it.

    The suggested alpha and beta are scalars; the bounds that depend on the gains (zeta1 and
    zeta3 through a nu-dependent disturbance, rho through S_dot) are re-estimated at them, and
    the suggested k_s is the one (35d) needs there, times the margin.

    ``compile``: evaluate the sampled functions as compiled C (else CasADi's virtual machine);
    it belongs to this call only (one :class:`~auvsym.verify.sampling.Evaluator` per check).
    ``progress``: stage events (:class:`~auvsym.verify.registry.Progress`); ``registry``: the
    figures to compute (default :data:`~auvsym.verify.registry.DEFAULT_REGISTRY`).
    """
    t0 = time.perf_counter()
    registry = DEFAULT_REGISTRY if registry is None else registry
    progress = Progress() if progress is None else progress
    est = problem.estimation
    settings = BoundSettings(samples=samples or est.samples,
                             seed=est.seed if seed is None else seed,
                             multistart=est.multistart if multistart is None else multistart,
                             certify=certify, compile=compile)
    evaluator = Evaluator(settings.compile)
    again = registry.plan(problem, reuse=True) if suggest else ()
    progress.plan([s.name for s in registry.plan(problem)] + [s.name + SUGGESTED for s in again])
    bounds = estimate_bounds(problem, settings, progress=progress, registry=registry,
                             evaluator=evaluator)
    verdict = check(problem, bounds, decide_on)
    suggested = dict(verdict.suggested)
    if suggest and verdict.holds and verdict.certain:
        # nothing to suggest: the configured gains are certified (gains that need a larger
        # k_s, as the rule below would give, would not be better)
        suggested.update(alpha=None, beta=None, ks=None, held=True,
                         note="the configured gains hold for certain: no other gains are "
                              "suggested")
        for s in again:  # the planned stages, reported as not needed
            label = f"{s.name}{SUGGESTED}: not needed, the configured gains hold"
            progress.begin(label)
            progress.end(label)
    elif suggest:
        a = suggested["alpha"]
        p2 = _with_gains(problem, a, suggested["beta"])
        b2 = estimate_bounds(p2, settings, reuse=bounds, progress=Labelled(progress, SUGGESTED),
                             registry=registry, evaluator=evaluator)
        f = b2.figures
        beta = SUGGEST_MARGIN * (f["zeta1"].value + f["zeta2"].value +
                                 (f["zeta3"].value + f["zeta4"].value) / a)
        p2 = _with_gains(problem, a, beta)
        v2 = check(p2, b2, decide_on)
        c_d = next(c for c in v2.conditions if c.id == "35d_V0")  # the (35d) decided on
        need = c_d.rhs
        suggested.update(beta=beta, ks=SUGGEST_MARGIN * need if math.isfinite(need) else None,
                         ks_note=c_d.note,
                         R_op_needed=v2.choices["s_required"])
        suggested.update(_region_admits_35d(v2.choices, b2))
    # reported beside the conditions (a necessary condition on the thrusters), not one of them
    actuation = actuator_feasibility(problem, samples=settings.samples, seed=settings.seed,
                                     evaluator=evaluator).to_dict()
    return CheckResult(bounds, verdict, suggested, time.perf_counter() - t0, registry,
                       actuation=actuation, sampled=sampled_condition(problem))


def _region_admits_35d(choices: dict, bounds: Bounds) -> dict:
    """Whether any gains can meet (35d) (its V(0) test, the one decided on) inside the
    admissible operating region: y(0) needs a region of radius at least
    ``s_required_lower_bound`` whatever the gains (certified), and
    the pitch singularity bounds R_op by ``R_op_limit``. When the first exceeds the second,
    the advice "raise region.R_op" cannot be followed, and ``k_s_note`` says so plainly."""
    s_low, limit = choices["s_required_lower_bound_any_gains"], choices["R_op_limit"]
    out: dict = {"s_required_lower_bound": s_low, "R_op_limit": limit,
                 "region_admits_35d": None if limit is None else bool(s_low <= limit)}
    if limit is not None and s_low > limit:
        zeta5 = bounds["zeta5"]
        z5 = zeta5.estimate if zeta5.estimate is not None else zeta5.value
        out["ks_note"] = (
            f"(35d) cannot be met inside the admissible region, whatever the gains: y(0) "
            f"needs a region of radius at least {s_low:.4g} (a certified lower bound; "
            f"{choices['s_required']:.4g} at the suggested gains), but region.R_op must stay "
            f"below {limit:.4g} (the pitch singularity: acos(region.cos_min) - sup|theta_d|). "
            f"The lower bound is sqrt(V / lambda_U1), lambda_U1 = min(1, m_low) / 2 = "
            f"{choices['lambda_U1']:.4g}, with V = ||e1(0)||^2 / 2 + Q(0) <= V(y(0), 0), Q(0) "
            f"at alpha = zeta5 >= {z5:.4g}, the least alpha (35c) allows. Start closer to the "
            f"trajectory or shrink the weight balls W_B, V_B")
    return out
