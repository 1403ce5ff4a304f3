"""The conditions (35) of Theorem 2, the k_B split, the region of attraction, suggested gains.

docs/formulation.md section 7. Scalar theorem, vector gains (docs/formulation.md section 5): the
conditions use the smallest element of k1, k_s, alpha, beta; per-axis versions of (35a) are
reported beside them. (35c) is decided in its corrected form ``alpha > beta2 + Jbar^2 / (4 k_B)``;
the printed form with the minus sign is reported too (docs/derivation.md, D6). (35d) is decided
on V(y(0), 0) < lambda_U1 R^2 (``35d_V0``, the sublevel-set argument, docs/derivation.md D13);
the paper's set-S test U2(y(0)) < lambda_U1 R^2 (``35d_set_S``) is reported beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

from auvsym.layout import DOF_NAMES
from auvsym.verify.figures import ALL_TIME
from auvsym.verify.figures import json_number as _num

__all__ = ["Condition", "Verdict", "check", "best_split", "lambda1_max", "initial_y",
           "SUGGEST_MARGIN", "DECIDING", "REPORTED_ONLY"]

#: Suggested gains exceed the required values by this factor.
SUGGEST_MARGIN = 1.05
#: beta2 is chosen this much above zeta5 (35b asks for strict inequality).
BETA2_MARGIN = 1.0 + 1e-6
#: The conditions the verdict is decided on; (35d) is decided on the V(0) test.
DECIDING = ("35a", "35b", "35c", "35d_V0")
#: Reported beside them, never decided on: (35c) as printed, (35d) as the paper's set-S test.
REPORTED_ONLY = ("35c_printed", "35d_set_S")


@dataclass(frozen=True)
class Condition:
    """One condition: ``lhs > rhs``; ``certain`` says whether the verdict cannot change with
    the true sups (holds on certified bounds, or fails already on estimates)."""

    id: str
    text: str
    lhs: float
    rhs: float
    holds: bool
    certain: bool
    basis: str
    note: str = ""
    #: the region test of (35d) in its own terms (value against lambda_U1 R^2), else None
    region: dict | None = None

    @property
    def margin(self) -> float:
        return self.lhs - self.rhs

    def to_dict(self) -> dict:
        return {"id": self.id, "text": self.text, "lhs": _num(self.lhs), "rhs": _num(self.rhs),
                "margin": _num(self.margin), "holds": bool(self.holds),
                "certain": bool(self.certain), "basis": self.basis, "note": self.note,
                "decides": self.id in DECIDING,
                "region": None if self.region is None else
                {k: _num(v) if isinstance(v, float) else v for k, v in self.region.items()}}


@dataclass
class Verdict:
    conditions: list[Condition]
    per_axis: list[dict]
    choices: dict
    suggested: dict
    y0: dict
    notes: list[str] = field(default_factory=list)
    decide_on: str = "euclidean"

    @property
    def holds(self) -> bool:
        ids = set(DECIDING)
        ok = all(c.holds for c in self.conditions if c.id in ids)
        if self.decide_on == "componentwise":
            ok = all(c.holds for c in self.conditions if c.id in ids - {"35a"}) and \
                all(a["holds"] for a in self.per_axis)
        return ok

    @property
    def certain(self) -> bool:
        ids = set(DECIDING)
        relevant = [c for c in self.conditions if c.id in ids]
        if self.holds:
            return all(c.certain for c in relevant)
        return any((not c.holds) and c.certain for c in relevant)

    def to_dict(self) -> dict:
        return {"conditions": [c.to_dict() for c in self.conditions],
                "per_axis": self.per_axis, "choices": self.choices,
                "suggested": self.suggested, "y0": self.y0, "notes": self.notes,
                "verdict": "holds" if self.holds else "fails", "certain": self.certain,
                "decided_on": self.decide_on}


def lambda1(k1_min: float, alpha: float, beta2: float, jbar: float, k_B: float) -> float:
    """lambda1 = min{k_A, alpha - beta2 - Jbar^2/(4 k_B), 1}, k_A = k1 - k_B (44)."""
    return min(k1_min - k_B, alpha - beta2 - jbar**2 / (4 * k_B), 1.0)


def best_split(k1_min: float, alpha: float, beta2: float, jbar: float) -> tuple[float, float]:
    """k_B in (0, k1_min) maximising lambda1; returns (k_B, lambda1)."""
    f = lambda kb: -lambda1(k1_min, alpha, beta2, jbar, kb)  # noqa: E731
    res = minimize_scalar(f, bounds=(1e-9 * k1_min, k1_min * (1 - 1e-9)), method="bounded",
                          options={"xatol": 1e-12 * k1_min})
    grid = np.linspace(1e-6, 1 - 1e-6, 2001) * k1_min
    vals = [-f(k) for k in grid]
    i = int(np.argmax(vals))
    kb = float(res.x) if -res.fun >= vals[i] else float(grid[i])
    return kb, lambda1(k1_min, alpha, beta2, jbar, kb)


def lambda1_max(k1_min: float, alpha: float, beta2: float, jbar: float) -> float:
    """The largest lambda1 over k_B in (0, k1_min), in closed form (the optimum of
    :func:`best_split`): the increasing and the decreasing term of (44) meet at
    k_B = ((k1 - c) + sqrt((k1 - c)^2 + Jbar^2)) / 2, c = alpha - beta2, where both are
    (k1 + c - sqrt((k1 - c)^2 + Jbar^2)) / 2; capped at 1."""
    c = alpha - beta2
    return min(0.5 * (k1_min + c - math.sqrt((k1_min - c) ** 2 + jbar**2)), 1.0)


def initial_y(problem, bounds, beta_min: float, alpha_q: float, index: int = 0,
              alpha_low: float | None = None) -> dict:
    """||y(0)||, y = [z; sqrt(P); sqrt(Q)] (36), with P(0) (37) and a bound on Q(0) (38), for
    trajectory ``index``. Also a lower bound of the worst case of Q(0) over the ideal weights
    (``Q0_lower_bound``: lambda_max(Gamma) in place of lambda_min, ``alpha_low``, default
    ``alpha_q``, in place of ``alpha_q``) and the ||y(0)|| made of it (``y0_lower_bound``).

    ``V0``: V(y(0), 0) = e1^T e1 / 2 + e2^T e2 / 2 + r^T M r / 2 + P(0) + Q(0) (39) with the
    same P(0) (negative values taken as 0, as in ||y(0)||) and the bound of Q(0): an upper bound
    of V(y(0), 0); ``V0_lower_bound`` the same with ``Q0_lower_bound``."""
    an = problem.require_analysis("y(0)")
    traj = problem.trajectories[index]
    q_coef, q_coef_low = an.q0_coefficients()
    problem.e2_0(index)  # the pitch of the initial state, checked with its message
    args = (problem.closed_loop(index), index, problem.eta0, problem.nu0, problem.gain_vector,
            beta_min)
    v = an.initial_values(*args, alpha_q, q_coef)
    low = an.initial_values(*args, alpha_q if alpha_low is None else alpha_low, q_coef_low)
    P0, Q0, z0, y0 = v["P0"], v["Q0"], v["z_norm"], v["y0_norm"]
    Q0_low = low["Q0"]
    e1 = v["e1"]
    V0_low = low["V0"]
    return {"trajectory": traj.name, "z0_norm": z0, "P0": float(P0), "Q0_bound": float(Q0),
            "y0_norm": y0, "P0_negative": bool(P0 < 0),
            "Q0_lower_bound": float(Q0_low),
            "y0_lower_bound": math.sqrt(z0**2 + max(P0, 0.0) + Q0_low),
            "e1_norm": float(np.linalg.norm(e1)),
            "V0": v["V0"],
            "V0_lower_bound": V0_low,
            "note": "Q(0) bounded with ||W~||_F <= sqrt(W_B) + ||W_hat(0)||_F, "
                    "||V~||_F <= sqrt(V_B) + ||V_hat(0)||_F and the largest alpha"}


def _cond(id_, text, lhs, rhs, figs, note="", rhs_estimate=None):
    """A condition ``lhs > rhs`` whose rhs is made of ``figs`` (Figures).

    ``certain``: a pass is certain when every figure is certified (bound or exact) for every
    t >= 0 (:attr:`~auvsym.verify.figures.Figure.certified`: a bound over [0, T] only is not
    enough, Theorem 2 is a statement about all t >= 0); a failure
    is certain when the condition fails already with ``rhs_estimate`` (the rhs made of the
    estimates, lower bounds of the true sups), since the true rhs can only be larger.
    """
    holds = bool(lhs > rhs)
    if holds:
        certain = all(fg.certified for fg in figs)
    else:
        certain = rhs_estimate is not None and not (lhs > rhs_estimate)
    basis = ", ".join(sorted(f"{fg.name}: {fg.method}" + (
        "" if fg.t_domain == ALL_TIME else f" on t in {fg.t_domain} only") for fg in figs)) \
        or "gains only"
    return Condition(id_, text, float(lhs), float(rhs), holds, certain, basis, note)


def check(problem, bounds, decide_on: str = "euclidean") -> Verdict:
    """Evaluate (35a)-(35d) for the problem's gains with ``bounds``; suggest gains."""
    gains = problem.gains
    f = bounds.figures
    k1m, ksm = float(gains["k1"].min()), float(gains["ks"].min())
    am, bm = float(gains["alpha"].min()), float(gains["beta"].min())
    z1, z2, z3, z4, z5 = (f[k] for k in ("zeta1", "zeta2", "zeta3", "zeta4", "zeta5"))
    jb = f["Jbar"]

    def est(fig):
        return fig.estimate if fig.estimate is not None else fig.value

    notes = []
    vec_alpha = not np.all(gains["alpha"] == gains["alpha"][0])
    if vec_alpha:
        notes.append("alpha is a vector: the proof's cancellation of the update-law terms "
                     "through Q (38) uses a scalar alpha, so this verdict rests on alpha_min and "
                     "is not covered by the proof as written (docs/formulation.md section 5)")
    for name in ("k1", "ks", "beta"):
        if not np.all(gains[name] == gains[name][0]):
            notes.append(f"{name} is a vector: the conditions use its smallest element "
                         f"({float(gains[name].min()):g}), sound for a diagonal gain")
    # (35a)
    rhs_a = z1.value + z2.value + (z3.value + z4.value) / am
    c_a = _cond("35a", "beta_min > zeta1 + zeta2 + (zeta3 + zeta4) / alpha_min", bm, rhs_a,
                [z1, z2, z3, z4],
                rhs_estimate=est(z1) + est(z2) + (est(z3) + est(z4)) / am)
    # (35b): a choice: beta2 just above zeta5
    beta2 = z5.value * BETA2_MARGIN
    # certain only when zeta5 is a certified bound for every t >= 0: above an estimate, or a
    # bound over [0, T] only (a zeta5 that grows with T), beta2 may still be below the true sup
    c_b = Condition("35b", "beta2 > zeta5 (beta2 is ours to choose)", beta2, z5.value, True,
                    z5.certified, f"zeta5: {z5.method}" + (
                        "" if z5.t_domain == ALL_TIME else f" on t in {z5.t_domain} only"),
                    f"beta2 chosen as zeta5 * {BETA2_MARGIN}")
    # (35c) corrected, at the k_B that maximises lambda1
    kB, lam1 = best_split(k1m, am, beta2, jb.value)
    lenient = jb.value**2 / (4 * k1m)
    if lam1 > 0:
        rhs_c, note_c = beta2 + jb.value**2 / (4 * kB), f"at k_B = {kB:.6g}"
    else:
        rhs_c = beta2 + lenient
        note_c = (f"fails for every k_B in (0, min k1 = {k1m:g}): even k_B -> min k1 needs "
                  f"alpha > beta2 + Jbar^2 / (4 min k1) = {rhs_c:.6g}")
    c_c = _cond("35c", "alpha_min > beta2 + Jbar^2 / (4 k_B)  (corrected sign)", am, rhs_c,
                [z5, jb], note_c, rhs_estimate=est(z5) + est(jb) ** 2 / (4 * k1m))
    if not c_c.holds and am <= 1.0 / (4 * k1m):
        c_c = Condition(c_c.id, c_c.text, c_c.lhs, c_c.rhs, False, True,
                        c_c.basis + "; certain without estimates: Jbar >= 1 (J1 orthogonal) and "
                        "k_B < min k1", c_c.note)
    kb_p = kB if lam1 > 0 else k1m / 2
    c_cp = Condition("35c_printed", "alpha_min > beta2 - Jbar^2 / (4 k_B)  (as printed; "
                     "reported, not decided on)", am, z5.value * BETA2_MARGIN -
                     jb.value**2 / (4 * kb_p), bool(am > beta2 - jb.value**2 / (4 * kb_p)),
                     False, f"zeta5: {z5.method}, Jbar: {jb.method}",
                     f"at k_B = {kb_p:.6g}; the printed sign would allow lambda1 <= 0")
    # (35d): region of attraction; y(0) of every trajectory (the worst one counts). Two
    # tests of the same region R = rho^-1(2 sqrt(lambda1 k_s)): the paper's set S,
    # U2(y(0)) < lambda_U1 R^2, and the sublevel set of V, V(y(0), 0) < lambda_U1 R^2 (D13);
    # the verdict uses the second. Both are k_s > rho(s)^2 / (4 lambda1) at their own s.
    alpha_q = float(gains["alpha"].max())
    z5e, jbe = est(z5), est(jb)
    y0s = [initial_y(problem, bounds, bm, alpha_q, i, alpha_low=am)
           for i in range(len(problem.trajectories))]
    y0 = max(y0s, key=lambda d: d["y0_norm"])
    m_low, m_high = f["m_low"].value, f["m_high"].value
    lam_U1 = min(1.0, m_low) / 2
    u2_coef = max(m_high / 2, 1.0)
    factor = math.sqrt(2 * max(m_high / 2, 1.0) / min(1.0, m_low))
    R_op = problem.region.R_op
    pitch = bounds.trajectory_sups.get("pitch") or {}
    limit = pitch.get("R_op_limit")
    # the requirement made of the estimates (lower bounds of the true sups: zeta5 and Jbar
    # give the largest lambda1 any valid beta2, k_B allow, rho its estimate at the lower bound
    # of s, y(0) its lower bound): failing it, (35d) fails whatever the true sups
    lam1_est = lambda1_max(k1m, am, z5e, jbe) * (1 + 1e-12)
    certified_inputs = bounds.curves["rho"].certified_all_time and \
        all(x.certified for x in (z5, jb, f["m_low"], f["m_high"]))
    # radius of the region of attraction for the configured k_s
    roa = _rho_inverse(bounds, 2 * math.sqrt(max(lam1, 0.0) * ksm)) if lam1 > 0 else 0.0
    common = dict(ksm=ksm, lam1=lam1, lam1_est=lam1_est, R_op=R_op, limit=limit,
                  bounds=bounds, certified_inputs=certified_inputs, roa=roa, lam_U1=lam_U1)
    # the paper's test (unchanged): s = ||y(0)|| factor, U2(y(0)) = max(m_high/2, 1) ||y(0)||^2
    s_req_S = y0["y0_norm"] * factor
    s_low_S = max(d["y0_lower_bound"] for d in y0s) * factor
    s_low_any_S = factor * max(
        math.sqrt(d["e1_norm"] ** 2 + d["Q0_lower_bound"] * z5e / am) for d in y0s)
    c_dS = _region_condition(
        "35d_set_S", "k_s_min > rho(s_req)^2 / (4 lambda1), s_req = sqrt(U2(y(0)) / "
        "lambda_U1)  (paper's set S; reported, not decided on)",
        quantity="U2(y(0))", value=u2_coef * y0["y0_norm"] ** 2, s_req=s_req_S,
        s_low=s_low_S, s_expr="||y(0)|| sqrt(2 max(m_high/2, 1) / min(1, m_low))",
        basis=f"rho: {bounds.rho_method}, y(0): P(0) exact, Q(0) bound",
        trajectory=y0["trajectory"], **common)
    # the sublevel-set test: s = sqrt(V(y(0), 0) / lambda_U1)
    yV = max(y0s, key=lambda d: d["V0"])
    V0 = yV["V0"]
    s_req_V = math.sqrt(V0 / lam_U1)
    s_low_V = math.sqrt(max(d["V0_lower_bound"] for d in y0s) / lam_U1)
    # for any gains that can meet (35c): V(y(0), 0) >= ||e1(0)||^2 / 2 + Q(0) at alpha = zeta5
    s_low_any_V = max(math.sqrt((0.5 * d["e1_norm"] ** 2 + d["Q0_lower_bound"] * z5e / am)
                                / lam_U1) for d in y0s)
    c_dV = _region_condition(
        "35d_V0", "k_s_min > rho(s_req)^2 / (4 lambda1), s_req = sqrt(V(y(0), 0) / "
        "lambda_U1)  (y(0) in the sublevel set {V < lambda_U1 R^2})",
        quantity="V(y(0), 0)", value=V0, s_req=s_req_V, s_low=s_low_V,
        s_expr="sqrt(V(y(0), 0) / lambda_U1)",
        basis=f"rho: {bounds.rho_method}, V(y(0), 0): e1, e2, r, M and P(0) exact, Q(0) "
              "bound", trajectory=yV["trajectory"], **common)
    per_axis = _per_axis(gains, f)
    # s_required and its lower bounds: the deciding (V(0)) test's; the set-S ones beside
    choices = {"k_B": kB, "k_A": k1m - kB, "beta2": beta2, "lambda1": lam1,
               "region_of_attraction_radius": roa, "s_required": s_req_V,
               "region_radius_factor": factor, "lambda_U1": lam_U1,
               "s_required_lower_bound": s_low_V,
               "s_required_lower_bound_any_gains": s_low_any_V,
               "s_required_set_S": s_req_S, "s_required_lower_bound_set_S": s_low_S,
               "s_required_lower_bound_any_gains_set_S": s_low_any_S, "R_op_limit": limit,
               "lambda1_estimate": lam1_est}
    suggested = _suggest(problem, bounds, k1m, jb.value, beta2)
    y0 = dict(y0, V0=V0, V0_lower_bound=yV["V0_lower_bound"], V0_trajectory=yV["trajectory"],
              U2=u2_coef * y0["y0_norm"] ** 2)
    return Verdict([c_a, c_b, c_c, c_cp, c_dV, c_dS], per_axis, choices, suggested, y0, notes,
                   decide_on)


def _region_condition(id_, text, *, quantity, value, s_req, s_low, s_expr, basis, trajectory,
                      ksm, lam1, lam1_est, R_op, limit, bounds, certified_inputs, roa,
                      lam_U1) -> Condition:
    """One region test of (35d): ``value < lambda_U1 R^2`` with R = rho^-1(2 sqrt(lambda1
    k_s)), read as k_s_min > rho(s_req)^2 / (4 lambda1) at s_req = sqrt(value / lambda_U1).
    ``s_low`` is a certified lower bound of ``s_req`` (the worst case of Q(0) over the ideal
    weights bounded from below); ``certified_inputs`` says whether rho, zeta5, Jbar, m_low and
    m_high are all certified (a pass is then certain)."""
    if lam1 <= 0:
        ks_need, note = math.inf, "lambda1 <= 0: no k_s gives a region of attraction"
    elif s_req > R_op * (1 + 1e-12):
        ks_need = math.inf
        head = (f"y(0) needs rho^-1(2 sqrt(lambda1 k_s)) > {s_req:.4g} = {s_expr}, beyond the "
                f"operating region R_op = {R_op:g} where rho is known")
        if limit is not None and s_low > limit:
            note = (f"{head}, and beyond every admissible region: (35d) cannot be met "
                    f"inside the admissible region with these gains (y(0) needs a radius of "
                    f"at least {s_low:.4g}, a certified lower bound, while region.R_op must "
                    f"stay below {limit:.4g}, the pitch singularity); start closer to the "
                    f"trajectory")
        else:
            room = "" if limit is None else \
                f"; the pitch singularity admits R_op up to {limit:.4g}"
            note = (f"{head}: raise region.R_op to at least {s_req:.4g} (every bound then "
                    f"grows{room}) or start closer to the trajectory")
    else:
        rho_req = bounds.rho(s_req)
        ks_need = rho_req**2 / (4 * lam1)
        note = (f"rho({s_req:.4g}) = {rho_req:.4g} ({bounds.rho_method}); region of "
                f"attraction radius rho^-1(2 sqrt(lambda1 k_s)) must exceed {s_req:.4g}")
    if lam1_est <= 0 or s_low > R_op * (1 + 1e-12):
        need_est = math.inf
    else:
        need_est = _curve_estimate_at(bounds.curves["rho"], s_low) ** 2 / (4 * lam1_est)
    holds = bool(ksm > ks_need)
    if holds:
        certain = certified_inputs
    else:
        certain = not (ksm > need_est)
        if not certain:
            note += ("; not certain: it fails on the bounds, not on the estimates "
                     f"(k_s_min > {need_est:.4g} there)")
    bound_R2 = lam_U1 * roa**2
    region = {"quantity": quantity, "value": float(value), "lambda_U1": lam_U1,
              "R": roa, "lambda_U1_R2": bound_R2, "margin": bound_R2 - float(value),
              "s_required": s_req, "s_required_lower_bound": s_low, "k_s_needed": ks_need,
              "k_s_needed_estimate": need_est, "holds": holds, "certain": bool(certain),
              "trajectory": trajectory}
    return Condition(id_, text, ksm, ks_need, holds, certain=bool(certain), basis=basis,
                     note=note, region=region)


def _curve_estimate_at(curve, s: float) -> float:
    """The estimate curve as :meth:`Curve.at` reads a curve: the value at the next grid point
    up (inf beyond the last)."""
    i = int(np.searchsorted(curve.s, s - 1e-15 * max(1.0, s)))
    return float(curve.estimate[i]) if i < len(curve.estimate) else math.inf


def _rho_inverse(bounds, c: float) -> float:
    """rho^-1(c) = sup{s <= R_op : rho(s) <= c} on the grid (0 if rho(s_1) > c)."""
    ok = bounds.rho_s[bounds.rho_curve <= c]
    return float(ok.max()) if ok.size else 0.0


def _per_axis(gains, f) -> list[dict]:
    """beta_i > zeta1_i + zeta2_i + (zeta3_i + zeta4_i) / alpha_i (componentwise, Xian 2004)."""
    out: list[dict] = []
    comps = [f[k].components for k in ("zeta1", "zeta2", "zeta3", "zeta4")]
    if any(c is None for c in comps):
        return out
    for i, ax in enumerate(DOF_NAMES):
        rhs = comps[0][i] + comps[1][i] + (comps[2][i] + comps[3][i]) / gains["alpha"][i]
        out.append({"axis": ax, "beta": float(gains["beta"][i]), "rhs": _num(rhs),
                    "holds": bool(gains["beta"][i] > rhs),
                    "methods": [f[k].components_method for k in
                                ("zeta1", "zeta2", "zeta3", "zeta4")]})
    return out


def _suggest(problem, bounds, k1m, jbar, beta2) -> dict:
    """Gains that satisfy (35) with the same bounds, SUGGEST_MARGIN above the requirement."""
    f = bounds.figures
    kB = k1m / 2
    lam_target = min(k1m - kB, 1.0)
    alpha_inf = beta2 + jbar**2 / (4 * k1m)
    alpha = SUGGEST_MARGIN * (beta2 + jbar**2 / (4 * kB) + lam_target)
    beta = SUGGEST_MARGIN * (f["zeta1"].value + f["zeta2"].value +
                             (f["zeta3"].value + f["zeta4"].value) / alpha)
    return {"alpha": alpha, "beta": beta, "k_B": kB, "lambda1": lam_target,
            "alpha_infimum": alpha_inf, "margin": SUGGEST_MARGIN,
            "note": "alpha makes lambda1 = min(min k1 / 2, 1) at k_B = min k1 / 2; alpha_infimum "
                    "is the limit k_B -> min k1 (lambda1 -> 0); k_s is computed by "
                    "check_gains at the suggested alpha, beta"}
