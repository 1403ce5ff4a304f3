"""Region of attraction by Monte Carlo: converged fraction against the radius s of Theorem 2.

The radius
----------
A run's radius is the quantity the paper's set-S test of (35d) states the region of attraction
of Theorem 2 in (docs/check-gains.md, ``35d_set_S``; check-gains decides on the V(0) test,
whose sublevel set contains every start this s puts inside):
``s = ||y(0)|| sqrt(2 max(m_high/2, 1) / min(1, m_low))`` with ``y = [z; sqrt(P); sqrt(Q)]``,
``z = [e1; e2; r]`` (18), ``P(0) = beta_min sum|e2_i(0)| - e2(0)^T (N_d(0) + N_B(0))`` (37)
and the bound ``Q(0) <= alpha_max / 2 ((sqrt(W_B) + ||W_hat(0)||_F)^2 / lambda_min(Gamma1) +
(sqrt(V_B) + ||V_hat(0)||_F)^2 / lambda_min(Gamma2))`` (38), from the one Function that
check-gains' :func:`auvsym.verify.conditions.initial_y` evaluates too
(:meth:`auvsym.analysis.proof.RiseAnalysis.initial_function`, with ``max(P(0), 0)``). So the
runs and the certified radius ``rho^-1(2 sqrt(lambda1 k_s))`` sit on one axis.

Initial states
--------------
Run ``k`` at radius index ``i`` draws a direction ``u`` uniformly on the unit sphere of R^12
from ``numpy.random.default_rng([seed, i, k])`` (reproducible from (seed, i, k) alone) and
sets ``e1(0) = c u[:6]``, ``e2(0) = c u[6:]``; the scale c >= 0 is found by bisection so that
``s = radius``. The state is ``eta(0) = eta_d(0) - e1(0)``, ``nu(0) = nu_d(0) - e2(0)`` with
``nu_d(0) = J(eta(0))^-1 (k1 e1(0) + eta_d_dot(0))``; r(0), P(0), Q(0) follow from that state
and the configured weights. Q(0) and r(0) make ``s > 0`` even at zero error: a radius below
``s_floor`` (s at e1(0) = e2(0) = 0) gets no runs and a note.

Convergence
-----------
A run converges when it reaches the horizon, stays in the operating region (max ||z(t)|| <=
region.R_op on the output grid) and its final-window max |e1_i| is below
``simulation.e1_threshold`` (:meth:`auvsym.sim.montecarlo.RunStats.converged`).

Per radius: runs, converged, the fraction and its one-sided 95 % Clopper-Pearson lower bound.
For a certified config (check-gains verdict holds and is certain) every run that starts inside
the certified radius is a prediction of Theorem 2 in continuous mode: it gets a full diagnostic
run checked by :func:`auvsym.sim.validate.validate`, and any failure is a *contradiction*. In
sampled mode the certificate does not cover the runs (Theorem 2 is about the continuous law;
check-gains' ``sampled`` section is a necessary condition only): a run inside the certified
radius that does not converge is *outside the certificate (sampled at R Hz)*, counted and
named, not a contradiction (``auvsym roa`` exits 6).

The per-process memo :func:`radius_map_for` keeps one :class:`RadiusMap` per (config hash,
trajectory, compile) in the process's memo (:mod:`auvsym.sim.memo`), as the kernels.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from scipy.special import betaincinv

from auvsym.errors import ConfigError
from auvsym.layout import DOF_NAMES, VELOCITY_NAMES
from auvsym.sim.memo import memoized
from auvsym.sim.montecarlo import (
    Engine,
    KernelSettings,
    ProblemSource,
    kernel_for,
    problem_for,
)
from auvsym.sim.simulator import BufferedCall

if TYPE_CHECKING:
    from auvsym.verify.record import CheckRecord

__all__ = [
    "RADIUS_FACTORS",
    "ROA_FILES",
    "RadiusMap",
    "ScaledState",
    "radius_map_for",
    "direction",
    "clopper_pearson_lower",
    "default_radii",
    "certified_radius",
    "problem_with_initial_state",
    "run_at_radius",
    "run_roa",
    "write_outputs",
    "to_json",
    "json_value",
]

#: Default radii, as multiples of the certified radius (or of the config's own s).
RADIUS_FACTORS = (0.25, 0.5, 1 / math.sqrt(2), 1.0, math.sqrt(2), 2.0, 4.0)
#: Files ``auvsym roa`` writes.
ROA_FILES = ("roa.json", "roa.csv", "runs.csv", "roa.png")
#: Scan of the scale c (0, then geometric) before the bisection.
_SCAN = np.r_[0.0, np.geomspace(1e-9, 1e4, 53)]
#: The largest scale searched.
C_MAX = float(_SCAN[-1])
_DOF = DOF_NAMES
_VEL = VELOCITY_NAMES


# ---------------------------------------------------------------------- statistics
def clopper_pearson_lower(k: int, n: int, confidence: float = 0.95) -> float | None:
    """One-sided Clopper-Pearson lower confidence bound of a binomial proportion.

    The p0 at which observing ``k`` or more successes out of ``n`` has probability exactly
    ``1 - confidence``: the ``1 - confidence`` quantile of Beta(k, n - k + 1); 0 for k = 0;
    None for n = 0 (no runs).
    """
    if n <= 0:
        return None
    if not 0 <= k <= n:
        raise ValueError(f"clopper_pearson_lower: need 0 <= k <= n; received k={k}, n={n}")
    if k == 0:
        return 0.0
    return float(betaincinv(k, n - k + 1, 1.0 - confidence))


def default_radii(center: float) -> list[float]:
    """:data:`RADIUS_FACTORS` times ``center`` (the certified radius, else the config's own
    s). Radii below the smallest reachable s are kept: they are reported with no runs."""
    if not (center > 0 and math.isfinite(center)):
        raise ConfigError(f"roa: cannot choose default radii around s = {center}; give "
                          f"--radii")
    return [float(center * f) for f in RADIUS_FACTORS]


def certified_radius(check: CheckRecord | None) -> tuple[float | None, float | None]:
    """(certified radius or None, the radius check-gains computed whatever its verdict).

    Certified: ``choices.region_of_attraction_radius`` when the verdict holds and is certain.
    """
    if check is None:
        return None, None
    raw = check.choice("region_of_attraction_radius")
    try:
        r = None if raw is None else float(raw)
    except (TypeError, ValueError):
        r = None
    if check.certified and r is not None and r > 0:
        return r, r
    return None, r


# ---------------------------------------------------------------------- radius map
@dataclass(frozen=True)
class ScaledState:
    """An initial state at a requested radius.

    Attributes
    ----------
    scale : float
        c with e1(0) = c u[:6], e2(0) = c u[6:].
    s : float
        The radius the state has.
    e1, e2, eta0, nu0 : ndarray (6,)
    pitch_ok : bool
        |cos(theta(0))| >= region.cos_min.
    """

    scale: float
    s: float
    e1: np.ndarray
    e2: np.ndarray
    eta0: np.ndarray
    nu0: np.ndarray
    pitch_ok: bool


class RadiusMap:
    """s(c u) for a direction u and gains g, compiled once (``mc_radius``), and the bisection
    that finds the scale c reaching a radius.

    Parameters
    ----------
    problem : Problem
        A ``rise_nn`` problem (Theorem 2's y(0) is defined for it).
    index : int
        Trajectory.
    compile : bool
        Compiled C (else CasADi's virtual machine).
    """

    def __init__(self, problem: Any, index: int = 0, compile: bool = True):
        from auvsym._casadi import compile_cache as codegen

        if problem.analysis is None:
            raise ConfigError(f"roa: the radius of Theorem 2 is defined for the `rise_nn` "
                              f"controller; controller.type is `{problem.controller.name}`")
        self.problem = problem
        self.index = index
        self.cos_min = float(problem.cos_min)
        eig = np.linalg.eigvalsh(np.asarray(problem.vehicle.M, float))
        self.m_low, self.m_high = float(eig.min()), float(eig.max())
        self.factor = math.sqrt(2 * max(self.m_high / 2, 1.0) / min(1.0, self.m_low))
        lib = codegen.compile_functions([self._function()], "auvsym_mc_radius", compile=compile)
        self._f = lib["mc_radius"]
        self._maps: dict[int, BufferedCall] = {}

    def _function(self) -> ca.Function:
        """``mc_radius``: (c, u, g) -> (s, eta0, nu0, cos_theta): the initial state with errors
        c u = [e1(0); e2(0)] and its s = factor ||y(0)|| from the problem's proof quantities
        (:meth:`~auvsym.analysis.proof.RiseAnalysis.initial_function`, with beta_min and
        alpha_max as check-gains takes them)."""
        from auvsym.control.rise_nn import GAINS
        from auvsym.model import kinematics as kin

        pb = self.problem
        an = pb.require_analysis("roa")
        loop = pb.closed_loop(self.index)
        traj = pb.trajectories[self.index]
        tp = np.asarray(traj.nominal_vector, float).reshape(-1)
        jet0 = ca.DM(np.asarray(traj.jet_function(0.0, tp), float))
        c = ca.SX.sym("c")
        u = ca.SX.sym("u", 12)
        g = ca.SX.sym("g", GAINS.size)
        k1, alpha, beta = (GAINS.get(g, n) for n in ("k1", "alpha", "beta"))
        e1, e2 = c * u[0:6], c * u[6:12]
        eta0 = jet0[:, 0] - e1
        nu0 = ca.mtimes(kin.J_inv_function()(eta0), k1 * e1 + jet0[:, 1]) - e2
        q_coef = an.q0_coefficients()[0]
        out = an.initial_function(loop, self.index)(
            eta0=eta0, nu0=nu0, g=g, beta=ca.mmin(beta) * ca.DM.ones(6),
            alpha_q=ca.mmax(alpha), q_coef=q_coef)
        return ca.Function("mc_radius", [c, u, g],
                           [self.factor * out["y0_norm"], eta0, nu0, ca.cos(eta0[4])],
                           ["c", "u", "g"], ["s", "eta0", "nu0", "cos_theta"])

    def evaluate(self, c, u, g) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """s (non-finite as inf), eta0 (n, 6), nu0 (n, 6), cos(theta0) at the scales ``c``
        (n,) along ``u``: one call of the compiled function mapped over the n scales (through
        preallocated buffers, one per n)."""
        c = np.atleast_1d(np.asarray(c, float))
        n = c.size
        F = self._maps.get(n)
        if F is None:
            F = self._maps[n] = BufferedCall(self._f.map("mc_radius_map", "serial", n, [1, 2],
                                                      []))
        out = F(c=c, u=u, g=g)
        s = np.where(np.isfinite(out["s"]), out["s"], np.inf)
        return s, out["eta0"].reshape(n, 6).copy(), out["nu0"].reshape(n, 6).copy(), \
            out["cos_theta"].copy()

    def s_of_errors(self, e1, e2, g) -> float:
        """s of the state with initial errors (e1, e2) (c = 1 along u = [e1; e2])."""
        return float(self.evaluate([1.0], np.r_[np.ravel(e1), np.ravel(e2)], g)[0][0])

    def s_floor(self, g) -> float:
        """s at zero initial error (Q(0) and r(0) alone)."""
        return float(self.evaluate([0.0], np.zeros(12), g)[0][0])

    def scale_to(self, radius: float, u, g, rtol: float = 1e-12) -> ScaledState | None:
        """The state at ``radius`` along the unit direction ``u``: the first crossing of s(c)
        = radius on c >= 0, bracketed by a geometric scan of c (:data:`_SCAN`) and solved in
        the bracket by the Illinois variant of regula falsi (a bisection that uses the slope;
        it keeps the bracket) to ``|s - radius| <= rtol radius``. None when radius < s(0) or
        when s stays below radius for every c <= :data:`C_MAX`."""
        u = np.asarray(u, float).reshape(12)
        s, *_ = self.evaluate(_SCAN, u, g)
        if radius < s[0]:
            return None
        above = np.nonzero(s >= radius)[0]
        if above.size == 0:
            return None
        k = int(above[0])
        if k == 0:
            c = 0.0
        else:
            lo, hi = float(_SCAN[k - 1]), float(_SCAN[k])
            f_lo, f_hi = s[k - 1] - radius, s[k] - radius
            c, side = hi, 0
            for _ in range(100):
                if math.isfinite(f_hi) and f_hi > f_lo:
                    c = hi - f_hi * (hi - lo) / (f_hi - f_lo)
                    if not lo < c < hi:
                        c = 0.5 * (lo + hi)
                else:  # s is infinite at hi (the pitch singularity): bisect
                    c = 0.5 * (lo + hi)
                f = float(self.evaluate([c], u, g)[0][0]) - radius
                if abs(f) <= rtol * radius or hi - lo <= 1e-15 * hi:
                    break
                if f >= 0:
                    hi, f_hi = c, f
                    if side == 1:
                        f_lo *= 0.5
                    side = 1
                else:
                    lo, f_lo = c, f
                    if side == -1:
                        f_hi *= 0.5
                    side = -1
        sv, eta0, nu0, cth = self.evaluate([c], u, g)
        return ScaledState(scale=float(c), s=float(sv[0]), e1=c * u[:6], e2=c * u[6:],
                           eta0=eta0[0], nu0=nu0[0], pitch_ok=bool(abs(cth[0]) >= self.cos_min))


def radius_map_for(source: ProblemSource, index: int = 0, compile: bool = True) -> RadiusMap:
    """The process's :class:`RadiusMap` for (config, trajectory, compile), built once
    (:mod:`auvsym.sim.memo`)."""
    return memoized("radius map", (source.key, index, compile),
                    lambda: RadiusMap(problem_for(source), index, compile))


def direction(seed: int, radius_index: int, run_index: int) -> np.ndarray:
    """The unit direction of run ``run_index`` at radius index ``radius_index``: normal
    deviates of ``default_rng([seed, radius_index, run_index])``, normalised (uniform on the
    sphere)."""
    rng = np.random.default_rng([int(seed), int(radius_index), int(run_index)])
    v = rng.standard_normal(12)
    return v / np.linalg.norm(v)


# ---------------------------------------------------------------------- tasks
def _roa_task(ctx: tuple, item: tuple) -> dict:
    """One Monte Carlo run (an engine task body): item (radius index, run index, radius)."""
    source, settings, seed, gains = ctx
    ri, k, radius = item
    return run_at_radius(source, settings, seed, ri, k, radius, gains)


def run_at_radius(source: ProblemSource, settings: KernelSettings, seed: int, ri: int, k: int,
                  radius: float, gains=None, direction_index: int | None = None) -> dict:
    """Run ``k`` of radius index ``ri`` (on a worker): the direction from (seed,
    ``direction_index`` (default ``ri``), k), scaled to ``radius`` for the gains vector
    ``gains`` (None: the configured gains), simulated by the process's kernel."""
    kernel = kernel_for(source, settings)
    rmap = radius_map_for(source, settings.index, settings.compile)
    g = kernel.problem.gain_vector if gains is None else np.asarray(gains, float)
    u = direction(seed, ri if direction_index is None else direction_index, k)
    row: dict[str, Any] = {"radius_index": ri, "run_index": k, "radius": radius, "seed": seed}
    st = rmap.scale_to(radius, u, g)
    if st is None:
        return {**row, "reached": False,
                "note": f"s(c u) stays below the radius for every c <= {C_MAX:g}"}
    row.update(reached=True, s=st.s, scale=st.scale, e1_0=st.e1.tolist(), e2_0=st.e2.tolist(),
               eta0=st.eta0.tolist(), nu0=st.nu0.tolist())
    if not st.pitch_ok:
        return {**row, "success": False, "converged": False, "max_z": math.inf,
                "final_e1_max": math.inf, "final_e1": [math.inf] * 6, "rms_e1_norm": math.inf,
                "rms_e1": [math.inf] * 6, "e1_end": [math.nan] * 6, "t_end": 0.0,
                "method": "-", "seconds": 0.0,
                "message": "the initial pitch is at the Euler singularity (|cos(theta)| < "
                           "region.cos_min)"}
    res = kernel.run(st.eta0, st.nu0, _gains_dict(gains))
    d = res.to_dict()
    d["converged"] = res.converged(kernel.R_op, settings.e1_threshold)
    return {**row, **d}


def _gains_dict(gains) -> dict | None:
    if gains is None:
        return None
    from auvsym.control.rise_nn import GAIN_NAMES, GAINS

    g = np.asarray(gains, float)
    return {n: GAINS.get(g, n) for n in GAIN_NAMES}


def problem_with_initial_state(problem: Any, eta0, nu0) -> Any:
    """A copy of ``problem`` whose config starts at (eta0, nu0) (:meth:`Problem.replace
    <auvsym.problem.Problem.replace>`: everything symbolic is shared; x(0) and e2(0) come from
    the initial state when used)."""
    return problem.replace(initial_state={"eta": [float(v) for v in np.ravel(eta0)],
                                          "nu": [float(v) for v in np.ravel(nu0)]})


def theorem_task(ctx: tuple, item: tuple) -> dict:
    """A full diagnostic run from (eta0, nu0) checked by :func:`auvsym.sim.validate.validate`
    against check-gains' result (an engine task body). ``failures``: the run's failed
    predictions (validate's); ``success`` False when the integrator did not finish (then
    nothing is checked: the run proves nothing about the theorem)."""
    from auvsym.sim import outputs, validate
    from auvsym.sim.integrate import simulate

    source, settings, check, check_source = ctx
    eta0, nu0 = item
    pb = problem_with_initial_state(problem_for(source), eta0, nu0)
    s = settings
    res = simulate(pb, s.index, mode=s.mode, integrator="cvodes", method=s.method, rtol=s.rtol,
                   atol=s.atol, rate=s.rate, horizon=s.horizon, output_dt=s.output_dt,
                   compile=s.compile, substeps=s.substeps, max_num_steps=s.max_num_steps)
    if not res.success:
        return {"success": False, "message": f"the full run did not reach the horizon: "
                                             f"{res.message}", "failures": [],
                "outcome": "integrator failed", "warnings": [], "rows": []}
    series = outputs.time_series(res)
    table = validate.validate(res, series, check, check_source=check_source,
                              e1_threshold=s.e1_threshold, final_window=s.final_window)
    return {"success": True, "message": "", "failures": list(table["failures"]),
            "outcome": table["outcome"], "warnings": table["warnings"], "rows": table["rows"]}


# ---------------------------------------------------------------------- study
def run_roa(source: ProblemSource, engine: Engine, settings: KernelSettings, *, samples: int,
            radii: list[float] | None = None, seed: int = 0, check: CheckRecord | None = None,
            check_source: str = "", batch: int | None = None) -> dict:
    """The Monte Carlo region-of-attraction study (module docstring).

    Parameters
    ----------
    source : ProblemSource
    engine : Engine
        Entered (``with Engine(...) as engine``).
    settings : KernelSettings
    samples : int
        Runs per radius.
    radii : list of float, optional
        Default :func:`default_radii` around the certified radius, else the config's own s.
    seed : int
    check : CheckRecord, optional
        check-gains' result (its JSON); gives the certified radius and the bounds the
        theorem checks compare with.
    check_source : str
        Where ``check`` came from.
    batch : int, optional
        Runs per task.

    Returns
    -------
    dict
        ``roa.json``'s content (:func:`write_outputs`) and ``runs``, one dict per run.
    """
    if samples < 1:
        raise ConfigError(f"--samples: expected a positive number; received {samples}")
    pb = problem_for(source)
    rmap = radius_map_for(source, settings.index, settings.compile)
    g = pb.gain_vector
    s_floor = rmap.s_floor(g)
    ie = pb.initial_errors(settings.index)
    s_config = rmap.s_of_errors(ie["e1"], ie["e2"], g)
    cert, raw = certified_radius(check)
    if radii is None:
        radii = default_radii(cert if cert is not None else s_config)
    radii = [float(r) for r in radii]
    for r in radii:
        if not (r > 0 and math.isfinite(r)):
            raise ConfigError(f"--radii: every radius must be positive and finite; received {r}")
    items = [(ri, k, r) for ri, r in enumerate(radii) if r >= s_floor for k in range(samples)]
    fn = functools.partial(_roa_task, (source, settings, int(seed), None))
    mapped = engine.map(fn, items, batch=batch, label="roa")
    runs = [r for r in mapped.results if r is not None]
    failed = [{**f.to_dict(), "items": [list(items[i]) for i in f.items]}
              for f in mapped.failures]
    table = _table(radii, runs, s_floor, mapped, items, settings.e1_threshold)
    contradictions, unresolved, unsettled, n_checked = _contradictions(
        source, engine, settings, runs, cert, check, check_source, failed)
    outside, sampled = _outside_certificate(pb, settings, runs, cert, check)
    for row in table:
        n_out = sum(1 for d in outside if d["radius"] == row["radius"])
        row["outside_certificate"] = n_out
        if n_out:
            row["note"] = "; ".join(x for x in (row["note"], f"{n_out} run(s) inside the "
                                                f"certified radius did not converge: "
                                                f"{outside_label(settings)}") if x)
    return {
        "certified_radius": cert,
        "uncertified_radius": None if cert is not None else raw,
        "uncertified_radius_note": (None if cert is not None or raw is None else
                                    "check-gains' rho^-1(2 sqrt(lambda1 k_s)) for the configured "
                                    "gains: NOT certified (the verdict fails or is not certain)"),
        "check_source": check_source,
        "check_verdict": None if check is None else {"verdict": check.verdict,
                                                     "certain": check.certain},
        "s_config": s_config,
        "s_floor": s_floor,
        "scheduler": engine.describe(),
        "radii": table,
        "failed_tasks": failed,
        "contradictions": contradictions,
        "unresolved": unresolved,
        "unsettled": unsettled,
        "outside_certificate": outside,
        "outside_certificate_label": outside_label(settings) if sampled else None,
        "sampled_condition": sampled,
        "theorem_checked_runs": n_checked,
        "theorem_checks_note": (
            "no certified radius: Theorem 2 predicts nothing for these runs" if cert is None
            else "no check-gains result" if check is None
            else f"{outside_label(settings)}: Theorem 2 certifies the continuous law only, and "
                 f"check-gains' condition of the sampled loop is necessary, not sufficient "
                 f"(it {'holds' if sampled and sampled['holds'] else 'FAILS'} at "
                 f"{settings.rate:g} Hz); a run inside the certified radius that does not "
                 f"converge is counted under `outside_certificate`, not a contradiction"
            if settings.mode != "continuous" else
            "every run with s <= the certified radius: the fast kernel (inside the region) and "
            "a full diagnostic run checked by sim/validate.py; a run inside the region that has "
            "not converged by the horizon is listed under `unsettled`, no contradiction "
            "(Theorem 2 gives e1 -> 0 with no rate)"),
        "settings": {
            "samples": samples, "seed": int(seed), "trajectory": settings.index,
            "mode": settings.mode,
            "integrator": "cvodes" if settings.mode == "continuous" else "zoh-rk4",
            "method": settings.method or "adams (bdf if adams fails)",
            "rtol": settings.rtol, "atol": settings.atol, "horizon": settings.horizon,
            "output_dt": settings.output_dt, "rate": settings.rate,
            "R_op": float(pb.region.R_op), "e1_threshold": settings.e1_threshold,
            "final_window": settings.final_window, "compiled": settings.compile,
            "radius_factor": rmap.factor,
            "radius": "s = ||y(0)|| sqrt(2 max(m_high/2, 1) / min(1, m_low)), y = [z; sqrt(P); "
                      "sqrt(Q)] as check-gains' 35d_set_S (the paper's set-S test)",
            "convergence": "finished, max ||z|| <= region.R_op and final-window max |e1_i| < "
                           "simulation.e1_threshold",
            "direction": "unit vector of R^12 from numpy.random.default_rng([seed, radius "
                         "index, run index]).standard_normal(12)",
        },
        "tasks": mapped.tasks,
        "seconds": mapped.seconds,
        "runs_per_second": (len(items) / mapped.seconds) if mapped.seconds > 0 else None,
        "runs": sorted(runs, key=lambda d: (d["radius_index"], d["run_index"])),
    }


def _table(radii, runs, s_floor, mapped, items, thr: float) -> list[dict]:
    """One row per radius. ``tracked``: runs that finished with the final-window max |e1_i|
    below the threshold, whether or not they stayed in the operating region (the region
    rule is what separates it from ``converged``)."""
    lost: dict[int, int] = {}
    for f in mapped.failures:
        for i in f.items:
            lost[items[i][0]] = lost.get(items[i][0], 0) + 1
    rows = []
    for ri, r in enumerate(radii):
        mine = [d for d in runs if d["radius_index"] == ri and d.get("reached")]
        unreached = sum(1 for d in runs if d["radius_index"] == ri and not d.get("reached"))
        n = len(mine)
        k = sum(1 for d in mine if d["converged"])
        notes = []
        if r < s_floor:
            notes.append(f"below the smallest reachable s = {s_floor:.6g} (zero initial error: "
                         f"Q(0) and r(0) alone); no runs")
        if unreached:
            notes.append(f"{unreached} direction(s) never reach this s (c <= {C_MAX:g})")
        if lost.get(ri):
            notes.append(f"{lost[ri]} run(s) lost to failed tasks")
        worst = max((d["final_e1_max"] for d in mine), default=None)
        tracked = sum(1 for d in mine if d["success"] and d["final_e1_max"] < thr)
        rows.append({"radius": r, "runs": n, "converged": k,
                     "fraction": (k / n) if n else None,
                     "lower95": clopper_pearson_lower(k, n),
                     "worst_final_e1": worst, "tracked": tracked, "note": "; ".join(notes)})
    return rows


def _contradictions(source, engine, settings, runs, cert, check, check_source, failed):
    """Theorem 2's predictions for the runs inside the certified radius (none without one).

    A contradiction is a run that the integrator finished but that left the operating region
    (fast kernel; the certificate keeps z inside it), or a failed prediction of its full
    diagnostic run (:func:`theorem_task`). A run that stayed inside but has not converged by
    the horizon is none: Theorem 2 gives e1 -> 0 with no rate (it is listed as *unsettled*).
    A run the integrator could not finish (in either) proves nothing about the theorem: it is
    listed as *unresolved* instead. Only in continuous mode: Theorem 2 is about the continuous
    law; a sampled-data run is that law discretised, and its failure at a given rate is no
    contradiction.

    Returns
    -------
    (contradictions, unresolved, unsettled, number of runs inside)
    """
    if cert is None or check is None or settings.mode != "continuous":
        return [], [], [], 0
    inside = [d for d in runs if d.get("reached") and d["s"] <= cert * (1 + 1e-12)]
    out, unresolved, unsettled = [], [], []
    R_op = problem_for(source).region.R_op
    for d in inside:
        if not d["success"]:
            unresolved.append(_contradiction(d, [f"the integrator did not finish the run: "
                                                 f"{d.get('message', '')}"], "kernel"))
        elif not d["converged"]:
            state = (f"max ||z|| {d['max_z']:.4g} (R_op {R_op:g}), final max |e1| "
                     f"{d['final_e1_max']:.4g} (threshold {settings.e1_threshold:g})")
            if d["max_z"] > R_op:
                out.append(_contradiction(d, [f"left the operating region (fast kernel): "
                                              f"{state}"], "kernel"))
            else:
                unsettled.append(_contradiction(d, [f"not converged by the horizon, inside "
                                                    f"the region (no contradiction: Theorem 2 "
                                                    f"gives no rate): {state}"], "kernel"))
    check_runs = [d for d in inside if d["success"]]
    if check_runs:
        fn = functools.partial(theorem_task, (source, settings, check, check_source))
        mapped = engine.map(fn, [(d["eta0"], d["nu0"]) for d in check_runs], batch=1,
                            label="theorem")
        for d, res in zip(check_runs, mapped.results, strict=True):
            if res is None:
                continue
            if not res["success"]:
                unresolved.append(_contradiction(d, [res["message"]], "validate"))
            elif res["failures"]:
                out.append(_contradiction(d, res["failures"], "validate"))
        failed += [{**f.to_dict(), "items": [["theorem", check_runs[i]["radius_index"],
                                              check_runs[i]["run_index"]] for i in f.items]}
                   for f in mapped.failures]
    return out, unresolved, unsettled, len(inside)


def outside_label(settings: KernelSettings) -> str:
    """"outside the certificate (sampled at R Hz)"."""
    return f"outside the certificate (sampled at {settings.rate:g} Hz)"


def _outside_certificate(pb, settings, runs, cert, check) -> tuple[list[dict], dict | None]:
    """The runs inside the certified radius that did not converge in a mode the certificate
    does not cover (sampled), and the sampled loop's necessary condition at the rate
    (check-gains' ``sampled`` section when it is for this rate, else computed)."""
    if cert is None or check is None or settings.mode == "continuous":
        return [], None
    from auvsym.verify.sampled import sampled_condition

    sec = check.sampled
    if not (isinstance(sec, Mapping) and sec.get("rate") is not None
            and math.isclose(float(sec["rate"]), float(settings.rate), rel_tol=1e-12)):
        sec = sampled_condition(pb, settings.rate)
    sampled = {k: sec.get(k) for k in ("rate", "dt", "fast_mode", "limit", "holds", "margin",
                                       "rate_needed", "method")}
    out = []
    for d in runs:
        if d.get("reached") and d["s"] <= cert * (1 + 1e-12) and not d["converged"]:
            why = (f"did not converge: {d.get('message') or ''}".rstrip(": ")
                   if not d.get("success") else
                   f"did not converge: max ||z|| {d['max_z']:.4g} (R_op {pb.region.R_op:g}), "
                   f"final max |e1| {d['final_e1_max']:.4g} (threshold "
                   f"{settings.e1_threshold:g})")
            out.append(_contradiction(d, [why], "kernel"))
    return out, sampled


def _contradiction(d: dict, reasons: list[str], by: str) -> dict:
    return {"radius": d["radius"], "radius_index": d["radius_index"],
            "run_index": d["run_index"], "seed": d["seed"], "s": d["s"], "e1_0": d["e1_0"],
            "e2_0": d["e2_0"], "eta0": d["eta0"], "nu0": d["nu0"], "reasons": reasons,
            "found_by": by}


# ---------------------------------------------------------------------- outputs
def json_value(x):
    """JSON-ready: numpy scalars and arrays as Python, inf / nan as strings."""
    if x is None:
        return None
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else ("inf" if x > 0 else ("-inf" if x < 0 else "nan"))
    if isinstance(x, dict):
        return {k: json_value(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [json_value(v) for v in x]
    return x


def to_json(result: dict) -> str:
    """``roa.json``: the result without the per-run list (that is ``runs.csv``), infinite
    values as the strings "inf" / "-inf" (as check-gains' JSON)."""
    body = {k: v for k, v in result.items() if k != "runs"}
    return json.dumps(json_value(body), indent=2) + "\n"


_TABLE_KEYS = ("radius", "runs", "converged", "fraction", "lower95", "worst_final_e1",
               "tracked", "outside_certificate", "note")


def _fmt_cell(v):
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else ("-inf" if v < 0
                                                                      else "nan"))
    return v


def _csv_text(rows: list[dict], keys) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        w.writerow(["" if r.get(k) is None else _fmt_cell(r.get(k)) for k in keys])
    return buf.getvalue()


def runs_rows(result: dict) -> tuple[list[str], list[dict]]:
    """The columns and rows of ``runs.csv``: one row per run."""
    keys = ["radius", "radius_index", "run_index", "seed", "s", "reached", "converged",
            "success", "final_e1_max", "max_z", "rms_e1_norm", "t_end"]
    keys += [f"e1_0_{n}" for n in _DOF] + [f"e2_0_{n}" for n in _VEL]
    keys += [f"final_e1_{n}" for n in _DOF] + ["method", "message"]
    rows = []
    for d in result["runs"]:
        row = {k: d.get(k) for k in keys}
        for name, names in (("e1_0", _DOF), ("e2_0", _VEL), ("final_e1", _DOF)):
            vals = d.get(name) or [None] * 6
            for n, v in zip(names, vals, strict=True):
                row[f"{name}_{n}"] = v
        rows.append(row)
    return keys, rows


def write_outputs(folder: Path, result: dict) -> list[Path]:
    """Write roa.json, roa.csv, runs.csv and roa.png into ``folder`` (a staging folder)."""
    folder = Path(folder)
    (folder / "roa.json").write_text(to_json(result), encoding="utf-8")
    (folder / "roa.csv").write_text(_csv_text(result["radii"], _TABLE_KEYS), encoding="utf-8")
    keys, rows = runs_rows(result)
    (folder / "runs.csv").write_text(_csv_text(rows, keys), encoding="utf-8")
    plot(folder / "roa.png", result)
    return [folder / n for n in ROA_FILES]


def plot(path: Path, result: dict) -> None:
    """Converged fraction against the radius with the lower95 band; the certified radius (if
    any) and the smallest reachable s as vertical lines."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    rows = [r for r in result["radii"] if r["runs"]]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    if rows:
        x = np.array([r["radius"] for r in rows])
        f = np.array([r["fraction"] for r in rows])
        lo = np.array([r["lower95"] for r in rows])
        ax.fill_between(x, lo, f, color="C0", alpha=0.25,
                        label="one-sided 95 % Clopper-Pearson lower bound")
        ax.plot(x, f, "o-", color="C0", label="converged fraction")
    empty = [r["radius"] for r in result["radii"] if not r["runs"]]
    if empty:
        ax.plot(empty, [0.0] * len(empty), "x", color="0.5", label="no runs (unreachable)")
    cert = result.get("certified_radius")
    if cert is not None:
        ax.axvline(cert, color="C2", lw=2, label=f"certified radius {cert:.4g}")
    floor = result.get("s_floor")
    if floor is not None and math.isfinite(floor):
        ax.axvline(floor, color="0.4", ls=":", label=f"smallest reachable s {floor:.4g}")
    ax.set_xscale("log")
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("radius s = ||y(0)|| sqrt(2 max(m_high/2, 1) / min(1, m_low))")
    ax.set_ylabel("converged fraction")
    ax.set_title(f"Monte Carlo region of attraction ({result['settings']['samples']} runs per "
                 f"radius)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
