"""Theorem 2's predictions against a run (docs/formulation.md sections 6-7).

Along the run, on the output grid:

* every check-gains figure that carries a validation hook (``bounds.<key>.validation``: the
  simulated signal, the statistic and the row label, as data: this module has no list of
  figures and does not import ``auvsym.verify``), e.g. realized ``sup ||N_d||`` against zeta1,
  ``||N_B_dot|| - zeta5 ||e2||`` against zeta4, ``||N_tilde|| / (rho(||z||) ||z||)`` against 1.
  Statistics: ``sup_norm``, ``sup_norm_minus`` (params figure, signal), ``sup_ratio_to_curve``
  (params argument). A realized value above an *estimate* means the estimate (a lower bound of
  the sup found by sampling) was wrong; above a *bound* it means a bug. Either is reported
  loudly;
* the operating region check-gains assumed: ``||z|| <= R_op``, the largest ``||r_dot||`` (reported),
  ``|cos(theta)| >= cos_min``, the weight balls;
* ``P(t) = P(0) - int_0^t L >= 0`` (37) and ``V(t)`` of (39) non-increasing, with ideal weights
  from an offline least-squares fit of f_d (V = V_hat(0), W by linear least squares of
  ``W^T sigma(V^T gamma_d) = f_d`` along the run's desired trajectory) and ``beta2`` from
  check-gains' choices. L is taken in the form of Patre et al. 2008,
  ``L = r^T (N_B1 + N_d - beta1 sgn(e2)) + e2_dot^T N_B2 - beta2 ||e2||^2``: the paper prints
  the last two signs flipped, which does not cancel the ``e2_dot^T N_B2`` term of V_dot. These
  are predictions only when the conditions (35) hold; otherwise they are reported for
  information;
* e1 -> 0: the largest ``|e1_i|`` over the final window (the last 10 % of the horizon) against a
  threshold (docs/simulate.md explains the default).

Without check-gains results (None) the comparisons that need them are marked "n/a" and say so.

The outcome (:func:`judge`, docs/simulate.md "Outcome"): ``failed`` when a prediction failed
(a contradiction), ``did not track`` when the run diverged, left the region or ended above the
threshold with no certificate behind it, ``outside the certificate`` when check-gains certifies
the loop but not this run of it (the sampled controller, an ocean current, a saturated
thruster), else ``held``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from functools import partial
from typing import TYPE_CHECKING

import numpy as np
from scipy.integrate import cumulative_trapezoid

from auvsym.analysis import proof
from auvsym.analysis.ideal_weights import fit_output_layer, gammas, logistic

if TYPE_CHECKING:
    from auvsym.verify.record import CheckRecord

__all__ = ["E1_THRESHOLD", "FINAL_WINDOW", "OUTCOMES", "DID_NOT_TRACK", "OUTSIDE", "validate",
           "judge", "not_tracking", "sampled_status", "ideal_weights"]

#: Default e1 -> 0 threshold on max |e1_i| over the final window [m or rad] (docs/simulate.md).
E1_THRESHOLD = 1e-3
#: Fraction of the horizon that forms the final window.
FINAL_WINDOW = 0.1
#: Relative tolerance of the V(t) non-increase check (of max V on the run).
V_RTOL = 1e-3


def ideal_weights(problem, jet):
    """Ideal weights (W, V) for the P and V checks: V = V_hat(0), W by least squares
    (:func:`auvsym.analysis.ideal_weights.fit_output_layer`).

    Parameters
    ----------
    problem : Problem
    jet : ndarray, shape (N, 6, 5)
        Desired jet along the run.

    Returns
    -------
    W : ndarray (N2 + 1, 6), V : ndarray (19, N2), residual_rms : float
    """
    fit = fit_output_layer(problem, jet)
    return fit.W, fit.V, fit.residual_rms


def _row(check, realized, predicted, holds, note, predicted_by_theorem=True, method=None):
    return {"check": check, "realized": None if realized is None else float(realized),
            "predicted": None if predicted is None else float(predicted), "holds": holds,
            "predicted_by_theorem": predicted_by_theorem, "note": note, "method": method}


def _against(check, realized, fig, label, warnings, region_ok: bool = True):
    """Compare a realized sup with a check-gains figure {value, method, estimate, bound}.

    Outside the region (``region_ok`` False) the figures do not apply: a realized value above
    one is listed as not applicable (``applies`` False), never as a violated bound."""
    if fig is None:
        return _row(check, realized, None, None, "n/a: no check-gains figure")
    value, method = fig.get("value"), fig.get("method", "estimate")
    if value is None:
        return _row(check, realized, None, None, f"n/a: {label} has no value")
    holds = bool(realized <= value)
    note = f"{label} ({method})"
    if not holds and not region_ok:
        row = _row(check, realized, value, holds,
                   f"not applicable: realized {realized:.4g} > {label} ({method}) "
                   f"{value:.4g}, but the run left the region the figure holds on",
                   method=method)
        return {**row, "applies": False}
    if not holds:
        if method == "estimate":
            note = f"ESTIMATE WRONG: realized {realized:.4g} > {label} estimate {value:.4g}"
        else:
            note = f"BOUND VIOLATED (a bug): realized {realized:.4g} > {label} bound {value:.4g}"
        warnings.append(note)
    est = fig.get("estimate")
    if holds and method == "bound" and isinstance(est, (int, float)) and realized > est:
        # inside the certified bound, but above what the sampler found: its estimate was low
        note = (f"{label} (bound); ESTIMATE WRONG: realized {realized:.4g} > estimate "
                f"{est:.4g} (the sampler missed larger values)")
        warnings.append(note)
    return _row(check, realized, value, holds, note, method=method)


def _rho_at(rho: dict, s):
    """rho(s) from check-gains' table, stepped up (the next tabulated s at or above)."""
    ss = np.asarray(rho["s"], float)
    vv = np.asarray(rho["value"], float)
    idx = np.searchsorted(ss, s, side="left")
    out = np.where(idx < ss.size, vv[np.minimum(idx, ss.size - 1)], np.inf)
    return out


def _norms(a: np.ndarray) -> np.ndarray:
    """||a(t)|| per sample (a 1-D series already is one)."""
    return np.abs(a) if a.ndim == 1 else np.linalg.norm(a, axis=1)


def _domain_end(t_domain) -> float | None:
    """The last time a figure holds for: T of "[0, T]" (the smallest T of a joint domain
    "[0, T1] and [0, T2]"), None for "t >= 0" or an older JSON without t_domain."""
    if not t_domain or t_domain == "t >= 0":
        return None
    ends = re.findall(r"\[0, ([^\]]+)\]", str(t_domain))
    try:
        return min(float(e) for e in ends) if ends else None
    except ValueError:
        return None


def _hook_row(key: str, fig: dict, bounds: Mapping, series: dict, warnings: list[str],
              inside: np.ndarray | None = None) -> dict:
    """The row of one figure from its validation hook (``auvsym.verify.registry.Validation``
    as data: signal, statistic, label, params).

    ``inside``: per output sample, whether the run was in the operating region (and in the
    figure's time domain) there (None: everywhere). A figure bounds its function over the
    region, so the samples inside are compared with it; when only samples outside the region
    exceed it, the row is not applicable (never a violated bound)."""
    hook = fig["validation"]
    label, signal = hook.get("label") or key, hook.get("signal")
    statistic, params = hook.get("statistic"), hook.get("params") or {}
    missing = [s for s in (signal, params.get("signal"), params.get("argument"))
               if s is not None and s not in series]
    if missing:
        return _row(label, None, None, None, f"n/a: the run has no signal {', '.join(missing)}")
    if statistic == "sup_norm":
        values, against = _norms(series[signal]), fig
    elif statistic == "sup_norm_minus":
        other = (bounds.get(params.get("figure")) or {}).get("value")
        if other is None:
            return _row(label, _norms(series[signal]).max(), None, None,
                        f"n/a: no {params.get('figure')} (realized: sup ||{signal}||)")
        values = _norms(series[signal]) - other * _norms(series[params["signal"]])
        against = fig
    elif statistic == "sup_ratio_to_curve":
        if not fig.get("s"):
            return _row(label, None, None, None, f"n/a: no {key} table")
        a = _norms(series[params["argument"]])
        mask = a > 0
        values = np.zeros_like(a)
        values[mask] = _norms(series[signal])[mask] / (_rho_at(fig, a[mask]) * a[mask])
        against = {"value": 1.0, "method": fig.get("method", "estimate")}
    else:
        return _row(label, None, None, None, f"n/a: unknown statistic {statistic!r}")
    realized = float(values.max())
    if inside is None or inside.all():
        return _against(label, realized, against, key, warnings)
    value = against.get("value")
    if value is None or realized <= value or not inside.any():
        return _against(label, realized, against, key, warnings, region_ok=bool(inside.all()))
    realized_in = float(values[inside].max())
    if realized_in > value:  # above the figure while still inside the region
        row = _against(label, realized_in, against, key, warnings)
        row["note"] += " (at samples inside the region; the run left it later)"
        return row
    return _against(label, realized, against, key, warnings, region_ok=False)


def validate(result, series: dict, check: CheckRecord | None, *, check_source: str = "",
             e1_threshold: float = E1_THRESHOLD, final_window: float = FINAL_WINDOW) -> dict:
    """The theorem table of a run.

    Parameters
    ----------
    result : SimResult
    series : dict
        From :func:`auvsym.sim.outputs.time_series`.
    check : CheckRecord or None
        check-gains' result (``CheckResult.record()``, what
        ``auvsym.cli.check.run_check_gains`` returns, or ``CheckRecord.from_json`` of its
        JSON); None skips what needs it.
    check_source : str
        Where ``check`` came from, or why it is missing (shown in the table).
    e1_threshold, final_window : float

    Returns
    -------
    dict
        ``rows`` (list of {check, realized, predicted, holds (True/False/None),
        predicted_by_theorem, note}), ``warnings``, ``verdict``, ``check_source``,
        ``ideal_weight_fit_rms``.
    """
    cl = result.closed_loop
    prob = cl.problem
    reg = prob.region
    t = series["t"]
    warnings: list[str] = []
    rows = []
    bounds = check.bounds if check is not None else {}
    verdict = check.verdict if check is not None else None
    # Theorem 2 predicts P >= 0 and V non-increasing only when (35) holds for certain and the
    # run is the system the proof is about: no ocean current (outside tau_d's model) and the
    # commanded tau applied (no thruster saturated or scaled)
    outside: list[str] = []
    plant = prob.plant
    if getattr(plant, "current", None) is not None:
        outside.append("the run has an ocean current, which the analysis does not model")
    if "u_command" in series and plant.thrusters is not None:
        uc = series["u_command"]
        T = plant.thrusters
        if np.any((uc < T.u_min - 1e-12) | (uc > T.u_max + 1e-12)):
            outside.append("a thruster saturated, so the applied tau is not the commanded one")
    certain = check is not None and check.certain
    certified = verdict == "holds" and certain
    sampled = sampled_status(result, check) if result.mode == "sampled" else None
    if sampled is not None:
        outside.append(sampled["reason"])
    theorem_applies = certified and not outside
    if verdict == "holds" and not certain:
        outside.append("the check-gains verdict `holds` is not certain (it rests on estimates)")
    nrm = lambda a: np.linalg.norm(a, axis=1)  # noqa: E731
    zn = series["z_norm"]

    # operating region (config, no check-gains needed); first, since the figures apply only
    # inside it
    region = [_row("max ||z|| <= R_op", zn.max(), reg.R_op, bool(zn.max() <= reg.R_op),
                   "operating region (config region.R_op)")]
    rd = nrm(series["r_dot"]).max()
    region.append(_row("max ||r_dot|| (no assumed bound)", rd, None, None,
                       "reported only: check-gains takes r_dot from the closed-loop equation "
                       "(docs/derivation.md D11)", False))
    cmin = np.abs(np.cos(series["eta"][:, 4])).min()
    region.append(_row("min |cos(theta)| >= cos_min", cmin, reg.cos_min,
                       bool(cmin >= reg.cos_min), "Euler singularity guard", True))
    c = prob.controller
    for name, key, ball in (("W_hat", "W_norm", c.W_B), ("V_hat", "V_norm", c.V_B)):
        m2 = float(series[key].max() ** 2)
        region.append(_row(f"max ||{name}||_F^2 <= {name[0]}_B", m2, ball,
                           bool(m2 <= ball * (1 + 1e-9)), "projection ball (Property 3)"))
    region_ok = all(r["holds"] is not False for r in region)
    # per sample: inside the region the figures are computed on
    inside = (zn <= reg.R_op) & \
        (np.abs(np.cos(series["eta"][:, 4])) >= reg.cos_min) & \
        (series["W_norm"] ** 2 <= c.W_B * (1 + 1e-9)) & \
        (series["V_norm"] ** 2 <= c.V_B * (1 + 1e-9))

    # every check-gains figure that carries a validation hook, in the result's order
    hooked = [(k, f) for k, f in bounds.items() if isinstance(f, dict) and f.get("validation")]
    for key, fig in hooked:
        # a figure over [0, T] only (its t_domain) says nothing about the run after T
        end = _domain_end(fig.get("t_domain"))
        mask = None if region_ok else inside
        if end is not None and float(series["t"][-1]) > end:
            mask = (series["t"] <= end) & (np.ones_like(zn, dtype=bool) if mask is None
                                            else mask)
        rows.append({**_hook_row(key, fig, bounds, series, warnings, mask), "kind": "bound"})
    if check is None or not hooked:
        why = (f"no check-gains results ({check_source or 'none'})" if check is None else
               "the check-gains results carry no validation hooks (bounds.<figure>.validation; "
               "an older JSON? run check-gains again)")
        rows.append({**_row("realized sups <= check-gains' figures (zeta, rho)", None, None,
                            None, f"n/a: {why}"), "kind": "bound"})
        if check is not None:
            warnings.append(why)
    for r in region:
        r["kind"] = "region"
        r["predicted_by_theorem"] = theorem_applies
        if r["holds"] is False:
            warnings.append(f"the run left the region check-gains assumed: {r['check']} "
                            f"(realized {r['realized']:.4g}, limit {r['predicted']:.4g})")
    rows += region

    # P(t) >= 0 and V(t) non-increasing
    fit_rms = None
    beta2 = check.choice("beta2") if check is not None else None
    if beta2 is None:
        for name in ("P(t) = P(0) - int L >= 0", "V(t) of (39) non-increasing"):
            why = check_source or "none"
            rows.append({**_row(name, None, None, None,
                                f"n/a: needs beta2 from check-gains ({why})"), "kind": "lyapunov"})
    else:
        P, V, fit_rms, quad_err = _lyapunov(prob, cl, series, float(beta2))
        tag = "" if theorem_applies else (
            f" (no prediction: {'; '.join(outside)})" if outside and verdict == "holds"
            else " (no prediction: conditions (35) fail)")
        # where e2 slides along 0 faster than the output grid, the integrals of the sign
        # term (int beta alpha |e2|) and of the other e2 terms are not resolved by any rule on
        # the grid: the samples of |e2| are not its mean over a step. P and V are then only
        # estimated, and a rise of V is no contradiction of the certificate
        e2s = np.sign(series["e2"])
        switching = float(np.mean(np.any(e2s[1:] != e2s[:-1], axis=1))) if t.size > 1 else 0.0
        lyap_predicts = theorem_applies and switching <= SWITCHING_RESOLVED
        if theorem_applies and not lyap_predicts:
            tag = (f" (no prediction: e2 changes sign between output samples at "
                   f"{100 * switching:.3g} % of the steps, so the sign term's integral is not "
                   f"resolved on the output grid; a finer --output-dt resolves it)")
        quad = (f"; int L by the trapezoid rule on the output grid, error estimated at "
                f"{quad_err:.3g} (against every second point), allowed twice over")
        rows.append(_row("P(t) = P(0) - int L >= 0", P.min(), -2 * quad_err,
                         bool(P.min() >= -2 * quad_err),
                         f"min P; P(0) = {P[0]:.4g} with the per-axis beta (check-gains' y(0) "
                         f"takes the proof's scalar beta1 = min beta){quad}{tag}",
                         lyap_predicts))
        rise = float(np.max(V - np.minimum.accumulate(V)))
        tol = V_RTOL * float(np.max(np.abs(V))) + 2 * quad_err
        rows.append(_row("V(t) of (39) non-increasing", rise, tol, bool(rise <= tol),
                         f"largest rise of V; V(0) = {V[0]:.4g}, tol = {V_RTOL:g} max|V| + "
                         f"2 x the quadrature error {quad_err:.3g}{tag}", lyap_predicts))
        for r in rows[-2:]:
            r["kind"] = "lyapunov"
        if theorem_applies:
            for r in rows[-2:]:
                if r["holds"] is False:
                    warnings.append(f"the conditions hold but {r['check']} failed along the run")

    # e1 -> 0
    horizon = float(t[-1]) if t.size else 0.0
    win = t >= (1.0 - final_window) * horizon
    e1max = float(np.abs(series["e1"][win]).max()) if win.any() else float("nan")
    # Theorem 2 gives e1 -> 0 as t -> infinity with no rate: no finite horizon and threshold
    # is a prediction of it, so this row never makes a contradiction
    rows.append(_row(f"e1 -> 0: max |e1_i| over t >= {(1 - final_window) * horizon:.4g} s",
                     e1max, e1_threshold, bool(e1max <= e1_threshold),
                     "final window; threshold from docs/simulate.md" + (
                         "; Theorem 2 gives e1 -> 0 with no rate, so above the threshold the "
                         "run has not converged yet: no contradiction" if theorem_applies
                         else ""), False))
    rows[-1]["kind"] = "convergence"
    if check is None:
        warnings.append(f"no check-gains results ({check_source}): the zeta/rho comparisons "
                        "and the P/V checks were skipped")
    for why in outside:
        warnings.append(f"Theorem 2's predictions do not apply to this run: {why}")
    outcome, failures, unchecked = judge(rows, theorem_applies)
    untracked = not_tracking(rows)
    if theorem_applies:
        # under the certificate the region rows are predictions (judged above); e1 above the
        # threshold at the end only means the run has not converged yet
        unsettled = [r for r in rows if r.get("kind") == "convergence" and r["holds"] is False]
        for r in unsettled:
            warnings.append(f"e1 is above the threshold at the end of the run "
                            f"({_fmt_row(r)}): Theorem 2 predicts e1 -> 0 with no rate; "
                            f"simulate longer")
        untracked = [u for u in untracked if u not in {_fmt_row(r) for r in unsettled}]
    if outcome != "failed" and untracked:
        outcome = OUTSIDE if certified and outside else DID_NOT_TRACK
    return {"rows": rows, "warnings": warnings, "verdict": verdict,
            "outcome": outcome, "failures": failures, "not_applicable": unchecked,
            "not_tracking": untracked, "outside_certificate": outside if certified else [],
            "sampled": sampled, "check_source": check_source, "ideal_weight_fit_rms": fit_rms,
            "e1_threshold": e1_threshold, "final_window": final_window}


#: The run did not track and no certificate is behind it (docs/simulate.md, "Outcome").
DID_NOT_TRACK = "did not track"
#: The run did not track; check-gains certifies the loop, but not this run of it (sampled
#: mode, an ocean current, a saturated thruster).
OUTSIDE = "outside the certificate"
#: Every outcome a theorem table can have; ``simulate`` adds "not checked" and "integrator
#: failed".
OUTCOMES = ("held", "failed", DID_NOT_TRACK, OUTSIDE)


def _fmt_row(r: dict) -> str:
    got = "n/a" if r["realized"] is None else f"{r['realized']:.4g}"
    lim = "n/a" if r["predicted"] is None else f"{r['predicted']:.4g}"
    return f"{r['check']} (realized {got}, limit {lim})"


def not_tracking(rows: list[dict]) -> list[str]:
    """The convergence and region rows that did not hold (the run did not track)."""
    return [_fmt_row(r) for r in rows
            if r["holds"] is False and r.get("kind") in ("convergence", "region")]


def sampled_status(result, check: CheckRecord | None) -> dict:
    """The sampled run against the sampled loop's necessary condition (check-gains' section
    ``sampled`` when it was computed at the run's rate, else computed here): ``rate``,
    ``holds``, ``fast_mode``, ``limit``, ``source`` and ``reason`` (why the continuous
    certificate does not cover the run)."""
    rate = float(result.options.get("rate"))
    sec = check.sampled if check is not None else None
    source = "check-gains"
    if not (isinstance(sec, Mapping) and sec.get("rate") is not None
            and math.isclose(float(sec["rate"]), rate, rel_tol=1e-12)):
        from auvsym.verify.sampled import sampled_condition

        sec = sampled_condition(result.closed_loop.problem, rate)
        source = f"computed at {rate:g} Hz"
    holds = bool(sec["holds"])
    cond = (f"its necessary condition holds (fast mode {sec['fast_mode']:.4g} < "
            f"{float(sec['limit']):.4g}), which certifies nothing" if holds else
            f"its necessary condition FAILS (fast mode lambda_max dt = {sec['fast_mode']:.4g} "
            f">= {float(sec['limit']):.4g}): the sampled loop diverges near the trajectory")
    return {"rate": rate, "holds": holds, "fast_mode": sec["fast_mode"], "limit": sec["limit"],
            "source": source,
            "reason": f"sampled at {rate:g} Hz: Theorem 2 certifies the continuous law only; "
                      f"{cond}"}


def judge(rows: list[dict], theorem_applies: bool) -> tuple[str, list[str], list[str]]:
    """The run's contradictions of what was predicted: ``("held" | "failed", failures, n/a)``.

    A row that did not hold is a *failed prediction* (a contradiction: a bug or an unsound
    certificate) when:

    * ``region``: the run left the operating region or broke an assumption check-gains'
      figures are computed on (R_op, cos_min, the weight balls), when a certificate covers the
      run (``theorem_applies``: check-gains holds for certain, continuous mode, no ocean
      current, no thruster saturated). Otherwise such a run *did not track*
      (:func:`not_tracking`), which is no contradiction. ``convergence`` (e1 above the
      threshold over the final window) is never a failed prediction: Theorem 2 gives e1 -> 0
      with no rate. Without a certificate it means the run did not track; under one, that it
      has not converged yet (a warning);
    * ``bound``: a realized value exceeded a *certified* figure (method ``bound`` or
      ``exact``) at samples inside the region: a contradiction between the bounds and the run,
      whatever the verdict and the mode (a figure bounds a function over the region). Above an
      *estimate* it is only a warning (an estimate is a lower bound of the sup). Exceeded only
      outside the region, the row does not apply (``applies`` False) and is listed as not
      applicable;
    * ``lyapunov``: P(t) < 0 or V(t) rising, when a certificate covers the run; otherwise
      Theorem 2 predicts neither.
    """
    failures: list[str] = []
    unchecked: list[str] = []
    for r in rows:
        if r["holds"] is not False:
            continue
        kind = r.get("kind")
        if kind in ("convergence", "region", "lyapunov"):
            # a row may predict less than the run's certificate covers (P, V unresolved)
            if theorem_applies and r.get("predicted_by_theorem", True):
                failures.append(_fmt_row(r))
        elif kind == "bound":
            if r.get("method") in ("bound", "exact"):
                (unchecked if r.get("applies") is False else failures).append(_fmt_row(r))
    return ("failed" if failures else "held"), failures, unchecked


#: The P(t) and V(t) rows are predictions only when e2 changes sign between consecutive
#: output samples at no more than this fraction of the steps (else the sign term's integral
#: is not resolved on the output grid).
SWITCHING_RESOLVED = 0.01


def _lyapunov(prob, cl, series, beta2: float):
    """P(t) (37) and V(t) (39) along the run; ideal weights from :func:`ideal_weights`."""
    t = series["t"]
    X = series["x"]
    c = prob.controller
    jet = cl.trajectory.evaluate(t, cl.param_layout.get(cl.p, "trajectory"))
    Wi, Vi, fit_rms = ideal_weights(prob, jet)
    gam, gam_dot = gammas(jet)
    Wh = cl.state_layout.get(X, "controller.W_hat")
    Vh = cl.state_layout.get(X, "controller.V_hat")
    gains = prob.gains
    beta1, alpha = gains["beta"], gains["alpha"]
    e1, e2, r = series["e1"], series["e2"], series["r"]
    N_d, N_B = series["N_d"], series["N_B"]
    Wt, Vt = Wi[None] - Wh, Vi[None] - Vh
    s = logistic(np.einsum("nij,ni->nj", Vh, gam))
    dsig = s * (1 - s)  # (n, N2): sigma' = [0; diag(dsig)]

    def wsv(Wm, Vm):
        """W^T sigma' V^T gamma_d_dot for per-sample (or shared) W, V."""
        v = np.einsum("nij,ni->nj", np.broadcast_to(Vm, Vh.shape), gam_dot) * dsig
        return np.einsum("nij,nj->ni", np.broadcast_to(Wm, Wh.shape)[:, 1:, :].transpose(0, 2, 1),
                         v)

    N_B1 = -wsv(Wi[None], Vh) - wsv(Wh, Vt)
    N_B2 = wsv(Wh, Vt) + wsv(Wt, Vh)
    # L = r^T (N_B1 + N_d) + e2_dot^T N_B2 - beta2 ||e2||^2 - sum_i beta_i r_i sgn(e2_i). r and
    # e2_dot chatter with the sign term, faster than any output grid resolves, so every term
    # that multiplies them is integrated by parts, on e2 (absolutely continuous, its samples
    # exact): with r = e2_dot + alpha e2,
    #   int r^T X = [e2^T X]_0^t - int e2^T X_dot + int (alpha e2)^T X   (X = N_B1 + N_d),
    #   int e2_dot^T Y = [e2^T Y]_0^t - int e2^T Y_dot                     (Y = N_B2),
    #   int beta_i r_i sgn(e2_i) = beta_i (|e2_i(t)| - |e2_i(0)|) + int beta_i alpha_i |e2_i|
    # (d|e2_i|/dt = sgn(e2_i) e2_dot_i a.e.). X and Y are smooth along the run (the weights,
    # the trajectory and N_d are), their derivatives taken on the grid (second order), so every
    # integrand left is continuous and the trapezoid rule on the output grid converges.
    X, Y = N_B1 + N_d, N_B2
    abs_e2 = np.abs(e2)

    def integral_of_L(idx):
        tt, ee, xx, yy, aa = t[idx], e2[idx], X[idx], Y[idx], abs_e2[idx]
        xd = np.gradient(xx, tt, axis=0) if tt.size > 1 else np.zeros_like(xx)
        yd = np.gradient(yy, tt, axis=0) if tt.size > 1 else np.zeros_like(yy)
        ct = partial(cumulative_trapezoid, x=tt, initial=0.0)
        r_x = np.sum(ee * xx, 1) - ee[0] @ xx[0] - ct(np.sum(ee * xd, 1)) + \
            ct(np.sum(alpha * ee * xx, 1))
        e2d_y = np.sum(ee * yy, 1) - ee[0] @ yy[0] - ct(np.sum(ee * yd, 1))
        sign = np.sum(beta1 * (aa - aa[0]), 1) + ct(np.sum(beta1 * alpha * aa, 1))
        return r_x + e2d_y - beta2 * ct(np.sum(ee**2, 1)) - sign

    P0 = proof.p0(beta1, e2[0], N_d[0] + N_B[0])
    P = P0 - integral_of_L(slice(None))
    # the quadrature's error, estimated by the same rule on every second output point
    h2 = slice(0, None, 2)
    P_2h = P0 - integral_of_L(h2)
    quad_err = float(np.max(np.abs(P[h2] - P_2h))) if t.size > 2 else 0.0
    G1i = np.linalg.inv(c.Gamma1)
    G2i = np.linalg.inv(c.Gamma2)
    Q = 0.5 * float(np.min(alpha)) * (np.einsum("nij,ik,nkj->n", Wt, G1i, Wt)
                                      + np.einsum("nij,ik,nkj->n", Vt, G2i, Vt))
    M = np.asarray(prob.vehicle.M, float)
    V = 0.5 * np.sum(e1**2, 1) + 0.5 * np.sum(e2**2, 1) + 0.5 * np.einsum("ni,ij,nj->n", r, M, r) \
        + P + Q
    return P, V, fit_rms, quad_err
