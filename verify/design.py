"""``auvsym design``: search the choices Theorem 2 leaves free for a config that check-gains
certifies, or show that none exists (docs/theorem-in-practice.md).

The searched choices: k1 (one value for the six axes), alpha (a scalar: the proof's
cancellation through Q needs one), beta, the proof's beta2 and k_B, k_s, Gamma1 = gamma1 I,
Gamma2 = gamma2 I, the radii W_B, V_B and the operating radius R_op up to the pitch limit. The
vehicle, the trajectory set, the disturbance, the initial state and the initial weights are the
config's and are not changed.

Two answers, both results:

* **no certified config exists**, proved by a certified lower bound: (35d) is decided on
  V(y(0), 0) < lambda_U1 R^2 (check-gains' ``35d_V0``, docs/derivation.md D13), that is on
  ``s_req = sqrt(V(y(0), 0) / lambda_U1)``, lambda_U1 = min(1, m_low) / 2; whatever the gains,
  V(y(0), 0) >= ||e1(0)||^2 / 2 + ||e2(0)||^2 / 2 + r(0)^T M r(0) / 2 (P(0) and Q(0) are not
  negative), with e1(0) fixed by the initial state, ||e2(0)|| at its least over every k1 >= 0
  (e2(0) = J(eta(0))^-1 (k1 e1(0) + eta_d_dot(0)) - nu(0) is affine in k1: a nonnegative
  least-squares problem) and r(0)^T M r(0) at its least over one k1 >= 0 and one alpha >= 0
  (r(0) = e2_dot(0) + alpha e2(0) is affine in (k1, alpha, alpha k1): relaxed to three
  independent nonnegative coefficients, again nonnegative least squares). (35d) needs
  s_req <= R_op, and R_op must stay below
  ``R_op_limit = acos(cos_min) - sup|theta_d|`` (the pitch singularity; sup|theta_d| sampled, a
  lower bound, so the limit is an upper bound). When the lower bound reaches the limit, no
  choice works: ``blocking = "35d"``, ``exhaustive = True``.
* otherwise a **search** (a grid over k1 and lambda1, for each a fixed-point iteration on R_op
  and alpha with the certified figures of the candidate; gamma1, gamma2 from a grid through the
  closed forms; beta and k_s the least the conditions allow, with margins), and the best
  candidate is written and checked by the real :func:`auvsym.verify.check_gains`: the config is
  reported as found only when that check says ``holds`` and ``certain``. When no candidate is
  certified, the answer is "none found in the searched space" (``exhaustive = False``), naming
  the condition that blocked the best candidate.

The radii: every figure (zeta2, zeta4, zeta5, the update-law part of rho) and the bound of Q(0)
grow with W_B and V_B, so the least radii are best. They cannot go below what Property 3 needs:
ideal weights W, V inside the balls. auvsym takes V = V_hat(0) and W by least squares of the
NN's output layer on f_d over the trajectory set (the same convention as the simulation's P and
V checks, :func:`auvsym.sim.validate.ideal_weights`), reports the residual eps, and keeps the
balls around them and around the initial estimates (1 % margin). The proof itself needs only
*some* ideal weights in the balls (they cancel from N_d = f_d_dot + tau_d_dot and N_B, and eps
is part of f_d), so this floor is a choice that keeps the network meaningful, not a necessity.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auvsym.analysis import proof
from auvsym.config.schema import rise_section
from auvsym.model import kinematics as kin
from auvsym.verify.bounds import BoundSettings, zeta5_terms
from auvsym.verify.conditions import REPORTED_ONLY, initial_y
from auvsym.verify.registry import estimate_bounds
from auvsym.verify.rho import update_law_coefficient, update_law_constant

__all__ = ["DesignResult", "design", "s_required_lower_bound", "fit_ideal_weights"]

#: Relative margins: the written gains exceed what the conditions need by these factors.
MARGIN = 0.05
#: The region is chosen this much larger than the s_req it must contain.
REGION_MARGIN = 0.15
K1_GRID = (0.25, 0.5, 1.0, 2.0, 4.0)
LAMBDA1_FRACTIONS = (0.1, 0.3, 0.6, 0.9)
GAMMA_GRID = tuple(10.0 ** k for k in np.arange(-4.0, 6.01, 0.5))


@dataclass
class DesignResult:
    """The answer of :func:`design`; ``to_dict`` is the ``--json`` content."""

    feasible: bool
    exhaustive: bool
    blocking: str | None = None
    lower_bound: float | None = None
    limit: float | None = None
    message: str = ""
    chosen: dict | None = None
    config: dict | None = None
    check: Any = None
    ideal_weights: dict = field(default_factory=dict)
    factor: float = math.nan
    lambda_U1: float = math.nan
    candidates: list[dict] = field(default_factory=list)
    searched: dict = field(default_factory=dict)
    seconds: float = 0.0

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"feasible": self.feasible, "exhaustive": self.exhaustive,
                               "message": self.message, "factor": self.factor,
                               "lambda_U1": self.lambda_U1,
                               "ideal_weights": self.ideal_weights, "searched": self.searched,
                               "candidates": self.candidates, "seconds": self.seconds}
        if self.feasible:
            out["chosen"] = self.chosen
            out["check"] = None if self.check is None else {
                "verdict": self.check["verdict"], "certain": self.check["certain"],
                "conditions": self.check["conditions"]}
        else:
            out.update(blocking=self.blocking, lower_bound=self.lower_bound, limit=self.limit,
                       best_candidate=self.chosen)
        return out


# ---------------------------------------------------------------------- gain-free facts
def region_factor(problem) -> float:
    """sqrt(2 max(m_high/2, 1) / min(1, m_low)): the paper's set-S test (check-gains'
    ``35d_set_S``, reported only) needs ||y(0)|| times this below R (exact)."""
    ev = np.linalg.eigvalsh(problem.vehicle.M)
    return math.sqrt(2 * max(ev.max() / 2, 1.0) / min(1.0, ev.min()))


def lambda_u1(problem) -> float:
    """lambda_U1 = min(1, m_low) / 2 (U1(y) = lambda_U1 ||y||^2 <= V): the V(0) test
    (``35d_V0``, decided on) needs sqrt(V(y(0), 0) / lambda_U1) below R (exact)."""
    return min(1.0, float(np.linalg.eigvalsh(problem.vehicle.M).min())) / 2


def _e2_least(problem, index: int) -> tuple[np.ndarray, float, np.ndarray]:
    """e1(0), the least ||e2(0)|| over k1 >= 0 (6 entries) and the minimiser."""
    from scipy.optimize import nnls

    traj = problem.trajectories[index]
    jet = np.asarray(traj.jet_function(0.0, traj.nominal_vector))
    eta0, nu0 = problem.eta0, problem.nu0
    e1 = jet[:, 0] - eta0
    Ji = np.asarray(kin.J_inv_function()(eta0))
    A = Ji @ np.diag(e1)
    c = Ji @ jet[:, 1] - nu0
    k1, res = nnls(A, -c)
    return e1, float(res), k1


def pitch_limit(problem, n_times: int = 20001, n_params: int = 16, seed: int = 0) -> float:
    """acos(cos_min) - max |theta_d| sampled over t and the parameter boxes (an upper bound
    of the operating radius the pitch singularity admits)."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for traj in problem.trajectories:
        ts = np.linspace(0.0, traj.horizon, n_times)
        params = [traj.nominal_vector]
        if traj.n_parameters:
            lo, hi = traj.box[:, 0], traj.box[:, 1]
            params += [lo + (hi - lo) * rng.random(traj.n_parameters) for _ in range(n_params)]
        F = traj.jet_function.map(n_times)
        for p in params:
            jet = np.asarray(F(ts, np.repeat(np.reshape(p, (-1, 1)), n_times, axis=1)))
            worst = max(worst, float(np.max(np.abs(jet[4, ::5]))))
    return math.acos(problem.cos_min) - worst


def _r_least_M(problem, index: int) -> tuple[float, str]:
    """A lower bound of r(0)^T M r(0) over one k1 >= 0 and one alpha >= 0 for the six axes (the
    searched space), and how it was obtained.

    r(0) = e2_dot(0) + alpha e2(0) with e2(0) = u + k1 w and e2_dot(0) = p + k1 q affine in
    k1 (tau(0) = f_d_hat(0) does not depend on the gains, mu(0) = 0): r(0) = p + k1 q +
    alpha u + (alpha k1) w. Taking c = (k1, alpha, alpha k1) as three independent nonnegative
    numbers only enlarges the set, so min over c >= 0 of ||L^T (p + [q u w] c)||^2 (M = L L^T,
    a nonnegative least-squares problem) is a lower bound. The affine pieces are read off
    :meth:`Problem.initial_errors` at k1 = 0 and 1 and checked at k1 = 2; if the check fails
    the bound is 0 (always valid)."""
    from scipy.optimize import nnls

    def pieces(k1: float, alpha: float):
        ie = problem.with_gains(k1=np.full(6, k1), alpha=np.full(6, alpha)).initial_errors(index)
        return ie["e2"], ie["r"] - alpha * ie["e2"]

    (u, p), (e2_1, ed_1), (e2_2, ed_2) = (pieces(k, 1.0) for k in (0.0, 1.0, 2.0))
    w, q = e2_1 - u, ed_1 - p
    scale = 1.0 + max(np.abs(np.concatenate([u, p, w, q])).max(), 0.0)
    if not (np.allclose(u + 2 * w, e2_2, rtol=1e-9, atol=1e-12 * scale) and
            np.allclose(p + 2 * q, ed_2, rtol=1e-9, atol=1e-12 * scale)):
        return 0.0, "0 (r(0) is not affine in k1 here)"
    L = np.linalg.cholesky(np.asarray(problem.vehicle.M, dtype=float))
    C = L.T @ np.column_stack([q, u, w])
    _, res = nnls(C, -(L.T @ p))
    # the residual norm, less a rounding allowance, squared
    low = max(float(res) - 1e-12 * (1.0 + float(np.linalg.norm(L.T @ p))), 0.0) ** 2
    return low, "min over (k1, alpha, alpha k1) >= 0 of r(0)^T M r(0) (nonnegative least squares)"


def s_required_lower_bound(problem) -> tuple[float, list[dict]]:
    """A certified lower bound of s_req = sqrt(V(y(0), 0) / lambda_U1) over the searched gains
    (any radii and region), and the per-trajectory pieces: V(y(0), 0) >= ||e1(0)||^2 / 2 +
    ||e2(0)||^2 / 2 + r(0)^T M r(0) / 2 (P(0) and Q(0) are not negative), with the least
    ||e2(0)|| over every k1 >= 0 (6 entries) and the least r(0)^T M r(0) over one k1 >= 0 and
    one alpha >= 0 (:func:`_r_least_M`), each minimised on its own."""
    lam_U1 = lambda_u1(problem)
    rows = []
    for i, traj in enumerate(problem.trajectories):
        e1, e2min, k1 = _e2_least(problem, i)
        rMr, how = _r_least_M(problem, i)
        e1n = float(np.linalg.norm(e1))
        V_low = 0.5 * e1n**2 + 0.5 * e2min**2 + 0.5 * rMr
        rows.append({"trajectory": traj.name, "e1_norm": e1n,
                     "e2_least_norm": e2min, "k1_at_least": k1.tolist(),
                     "rMr_least": rMr, "rMr_method": how, "V0_lower_bound": V_low,
                     "lower_bound": math.sqrt(V_low / lam_U1)})
    return max(r["lower_bound"] for r in rows), rows


def fit_ideal_weights(problem, n_times: int = 2001) -> dict:
    """Ideal weights for Property 3 (:func:`auvsym.analysis.ideal_weights.fit_output_layer`)
    fitted on f_d sampled over every trajectory (t grid, nominal parameters); the residual eps
    reported."""
    from auvsym.analysis.ideal_weights import fit_output_layer

    parts = []
    for traj in problem.trajectories:
        ts = np.linspace(0.0, traj.horizon, n_times)
        F = traj.jet_function.map(n_times)
        jets = np.asarray(F(ts, np.repeat(np.reshape(traj.nominal_vector, (-1, 1)), n_times,
                                          axis=1)))  # (6, 5 n): column j*5 + k
        parts.append(jets.reshape(6, n_times, 5).transpose(1, 0, 2))
    fit = fit_output_layer(problem, np.concatenate(parts))
    return {"W": fit.W, "V": fit.V, "W_norm2": float(np.sum(fit.W**2)),
            "V_norm2": float(np.sum(fit.V**2)), "eps_rms": fit.residual_rms,
            "eps_max": float(np.max(np.abs(fit.residual))),
            "f_d_rms": float(np.sqrt(np.mean(fit.f_d**2))),
            "method": "V = V_hat(0); W by least squares on f_d over the trajectory set "
                      f"({n_times} times per trajectory, nominal parameters)"}


# ---------------------------------------------------------------------- candidates
def _variant(data: dict, *, k1: float, alpha: float, beta: float, ks: float, g1: float,
             g2: float, W_B: float, V_B: float, R_op: float) -> dict:
    out = copy.deepcopy(data)
    gains = rise_section(out, "gains")
    gains.clear()
    gains.update(k1=float(k1), ks=float(ks), alpha=float(alpha), beta=float(beta))
    rise_section(out, "network").update(Gamma1=float(g1), Gamma2=float(g2), W_B=float(W_B),
                                        V_B=float(V_B))
    reg = dict(out.get("region") or {})
    reg["R_op"] = float(R_op)
    out["region"] = reg
    return out


def _build(data: dict, base_dir: Path):
    from auvsym.config import schema
    from auvsym.problem import Problem

    return Problem(schema.from_dict(data, base_dir=base_dir, source="design candidate"))


def _closed_form_pieces(problem, bounds) -> dict:
    """The sups the closed forms need (certified values)."""
    gam = bounds.trajectory_sups["gamma_d"]
    c = problem.controller
    return {"g0": gam["gamma_d"]["value"], "g1": gam["gamma_d_dot"]["value"],
            "g2": gam["gamma_d_ddot"]["value"], "W_B": c.W_B, "V_B": c.V_B}


def _zeta5_coefficients(cf: dict) -> tuple[float, float]:
    """zeta5 = a1 gamma1 + a2 gamma2 for Gamma_i = gamma_i I (kappa = 1)."""
    args = (cf["W_B"], cf["V_B"], cf["g0"], cf["g1"])
    return sum(zeta5_terms(1.0, 0.0, *args)), sum(zeta5_terms(0.0, 1.0, *args))


def _evaluate(problem, bounds, *, k1: float, lam: float, R: float, lam_U1: float,
              W0: float, V0: float) -> dict | None:
    """The best (gamma1, gamma2) and the gains they imply for one (k1, lambda1, R_op) and the
    certified figures of the current candidate; None when no gamma pair keeps s_req inside."""
    fig = bounds.figures
    jbar = fig["Jbar"].value
    z1, z2, z3, z4 = (fig[k].value for k in ("zeta1", "zeta2", "zeta3", "zeta4"))
    curve = bounds.curves["rho"]
    if not curve.certified or any(fig[k].method != "bound" for k in ("zeta1", "zeta2", "zeta3",
                                                                    "zeta4", "zeta5", "Jbar")):
        return None
    c = problem.controller
    cf = _closed_form_pieces(problem, bounds)
    a1, a2 = _zeta5_coefficients(cf)
    # rho's bound is L(s) + c_u at the candidate's Gammas: separate L
    g01 = cf["g0"] * cf["g1"]
    cu_now = update_law_constant(problem, cf["g1"], g01)
    L = np.maximum(np.asarray(curve.bound) - cu_now, 0.0)
    k_B = k1 - lam
    ie = problem.initial_errors(0)
    e2 = ie["e2"]
    e2_dot = ie["r"] - problem.gains["alpha"] * e2
    best = None
    for g1 in GAMMA_GRID:
        for g2 in GAMMA_GRID:
            zeta5 = a1 * g1 + a2 * g2
            beta2 = zeta5 * (1 + 1e-6) + 1e-12
            alpha = (1 + MARGIN) * (beta2 + jbar**2 / (4 * k_B) + lam)
            beta = (1 + MARGIN) * (z1 + z2 + (z3 + z4) / alpha)
            v0 = _V0(problem, bounds, e2, e2_dot, ie["e1"], alpha, beta, g1, g2, W0, V0)
            s_req = math.sqrt(v0 / lam_U1)
            if s_req > R / (1 + REGION_MARGIN):
                continue
            i = int(np.searchsorted(curve.s, s_req - 1e-15))
            if i >= len(curve.s):
                continue
            nn_scale = update_law_constant_scalar(problem, cf, g1, g2)
            rho = L[i] + nn_scale
            ks = (1 + MARGIN) * rho**2 / (4 * lam)
            cand = {"k1": k1, "lambda1": lam, "k_B": k_B, "alpha": alpha, "beta": beta,
                    "beta2": beta2, "ks": ks, "Gamma1": g1, "Gamma2": g2, "W_B": c.W_B,
                    "V_B": c.V_B, "R_op": R, "s_required": s_req, "V0": v0,
                    "rho_at_s_required": rho}
            if best is None or ks < best["ks"]:
                best = cand
    return best


def update_law_constant_scalar(problem, cf: dict, g1: float, g2: float) -> float:
    """c_u (:func:`~auvsym.verify.rho.update_law_coefficient`) for Gamma_i = gamma_i I."""
    return update_law_coefficient(g1, g2, cf["W_B"], cf["V_B"],
                                  problem.controller.W_shape[0] - 1, cf["g1"],
                                  cf["g0"] * cf["g1"])


def _V0(problem, bounds, e2, e2_dot, e1, alpha, beta, g1, g2, W0, V0) -> float:
    """V(y(0), 0) as (35d) computes it (``V0`` of verify.conditions.initial_y), for other
    alpha, beta and Gammas: e1^T e1 / 2 + e2^T e2 / 2 + r^T M r / 2 + P(0) + Q(0) with
    r(0) = e2_dot(0) + alpha e2(0), P(0) with beta, Q(0) with alpha and the Gammas."""
    c = problem.controller
    r = proof.filtered(e2_dot, e2, alpha)
    M = np.asarray(problem.vehicle.M, dtype=float)
    kinetic = 0.5 * float(e1 @ e1) + 0.5 * float(e2 @ e2) + 0.5 * float(r @ (M @ r))
    # P(0) is affine in beta: its beta part (37) at N = 0 plus P(0) at beta = 0 (-e2^T N(0))
    base = initial_y(problem, bounds, 0.0, 0.0)
    P0 = proof.p0(beta, e2, np.zeros(6)) + base["P0"]
    Q0 = alpha / 2 * proof.q0_coefficient(c.W_B, c.V_B, W0, V0, g1, g2)
    return kinetic + max(P0, 0.0) + Q0


def design(config_path: str | Path, *, samples: int = 2000, seed: int = 0,
           k1_grid: tuple[float, ...] = K1_GRID,
           lambda_fractions: tuple[float, ...] = LAMBDA1_FRACTIONS, iterations: int = 4,
           verify_samples: int | None = None, progress=None) -> DesignResult:
    """Search for a certified config (module docstring). ``progress``: a callable taking one
    line of text, or None."""
    from auvsym.config import schema
    from auvsym.errors import AuvsymError, UsageError
    from auvsym.problem import build_problem
    from auvsym.verify import check_gains

    if not all(0 < f < 1 for f in lambda_fractions):
        raise UsageError("--lambda1-fractions: each fraction must lie in (0, 1) (k_B = k1 - "
                         "lambda1 must stay positive)")
    t0 = time.perf_counter()
    say = progress or (lambda _msg: None)
    path = Path(config_path)
    data = schema.load_yaml(schema.read_text(path), str(path))
    base_dir = path.resolve().parent
    problem = build_problem(path)
    problem.require_analysis("design")
    factor = region_factor(problem)
    lam_U1 = lambda_u1(problem)
    lb, rows = s_required_lower_bound(problem)
    limit = pitch_limit(problem, seed=seed)
    res = DesignResult(False, False, factor=factor, lambda_U1=lam_U1)
    res.searched = {"k1": list(k1_grid), "lambda1_fractions": list(lambda_fractions),
                    "gamma_grid": [float(g) for g in GAMMA_GRID], "iterations": iterations,
                    "margins": {"gains": MARGIN, "region": REGION_MARGIN},
                    "s_required_lower_bound": lb, "lower_bound_pieces": rows,
                    "R_op_limit": limit}
    if lb >= limit:
        res.exhaustive, res.blocking, res.lower_bound, res.limit = True, "35d_V0", lb, limit
        res.message = (
            f"no certified config exists: (35d) needs s_req = sqrt(V(y(0), 0) / lambda_U1) "
            f"<= R_op (lambda_U1 = {lam_U1:.4g}), and whatever the gains s_req >= {lb:.4g} "
            f"(V(y(0), 0) >= (||e1(0)||^2 + ||e2(0)||^2 + r(0)^T M r(0)) / 2 with the least "
            f"||e2(0)|| over every k1 >= 0 and the least r(0)^T M r(0) over every k1, alpha >= "
            f"0 taken one value for the six axes, as the search does; a certified lower "
            f"bound), while R_op must stay "
            f"below {limit:.4g} (the pitch singularity: acos(cos_min) - sup|theta_d|); start "
            f"closer to the trajectory")
        res.seconds = time.perf_counter() - t0
        return res
    iw = fit_ideal_weights(problem)
    W0 = float(np.linalg.norm(problem.W_hat0))
    V0 = float(np.linalg.norm(problem.V_hat0))
    W_B = 1.01 * max(iw["W_norm2"], W0**2, 1e-12)
    V_B = 1.01 * max(iw["V_norm2"], V0**2, 1e-12)
    res.ideal_weights = {k: v for k, v in iw.items() if k not in ("W", "V")}
    res.ideal_weights.update(W_B=W_B, V_B=V_B)
    settings = BoundSettings(samples=samples, seed=seed, multistart=0, compile=False)
    cands: list[dict] = []
    for k1 in k1_grid:
        for frac in lambda_fractions:
            # lambda1 = min(k_A, ., 1) <= 1 and k_A = k1 - k_B < k1: a fraction of min(k1, 1)
            lam = frac * min(k1, 1.0)
            R = min(float(problem.region.R_op), 0.97 * limit)
            alpha, g1, g2 = 1.0 + k1, 1.0, 1.0
            best = None
            for it in range(iterations):
                vdata = _variant(data, k1=k1, alpha=alpha, beta=1.0, ks=1.0, g1=g1, g2=g2,
                                 W_B=W_B, V_B=V_B, R_op=R)
                try:
                    vp = _build(vdata, base_dir)
                    bounds = estimate_bounds(vp, settings)
                except Exception as exc:  # noqa: BLE001 -- a candidate that cannot be bounded
                    say(f"  k1 = {k1:g}, lambda1 = {lam:.3g}, R_op = {R:.4g}: {exc}")
                    break
                ev = _evaluate(vp, bounds, k1=k1, lam=lam, R=R, lam_U1=lam_U1, W0=W0,
                               V0=V0)
                if ev is None:
                    # no gamma pair fits: shrink nothing more; try a larger region once
                    if R >= 0.97 * limit * 0.999:
                        break
                    R = 0.97 * limit
                    continue
                best = ev
                alpha, g1, g2 = ev["alpha"], ev["Gamma1"], ev["Gamma2"]
                R_new = min(0.97 * limit, (1 + REGION_MARGIN) ** 2 * ev["s_required"])
                if abs(R_new - R) <= 0.02 * R and it > 0:
                    break
                R = R_new
            say(f"  k1 = {k1:g}, lambda1 = {lam:.3g}: " +
                ("no candidate" if best is None else
                 f"k_s = {best['ks']:.4g} at R_op = {best['R_op']:.4g}, s_req = "
                 f"{best['s_required']:.4g}"))
            if best is not None:
                cands.append(best)
    cands.sort(key=lambda cd: cd["ks"])
    res.candidates = cands[:10]
    for cand in cands[:3]:
        vdata = _variant(data, k1=cand["k1"], alpha=cand["alpha"], beta=cand["beta"],
                         ks=cand["ks"], g1=cand["Gamma1"], g2=cand["Gamma2"], W_B=W_B,
                         V_B=V_B, R_op=cand["R_op"])
        say(f"  checking k_s = {cand['ks']:.4g} with check-gains")
        try:
            vp = _build(vdata, base_dir)
            out = check_gains(vp, samples=verify_samples, seed=seed).to_dict()
        except AuvsymError as exc:  # e.g. the certified pitch range reaches cos_min
            cand["check"] = {"verdict": "error", "certain": False, "failing": [],
                             "error": str(exc)}
            continue
        if out["verdict"] == "holds" and out["certain"]:
            res.feasible, res.chosen, res.config, res.check = True, cand, vdata, out
            res.chosen["region_of_attraction_radius"] = out["choices"][
                "region_of_attraction_radius"]
            res.message = (f"found: check-gains certifies it (holds, certain) with k_s = "
                           f"{cand['ks']:.4g}")
            break
        failing = [c for c in out["conditions"]
                   if not c["holds"] and c["id"] not in REPORTED_ONLY]
        cand["check"] = {"verdict": out["verdict"], "certain": out["certain"],
                         "failing": [c["id"] for c in failing]}
    if not res.feasible:
        best = cands[0] if cands else None
        res.chosen = best
        if best is None:
            res.blocking = "35d_V0"
            res.message = ("none found in the searched space: no candidate kept s_req inside "
                           "a region the pitch singularity admits with certified figures")
            res.lower_bound, res.limit = lb, limit
        else:
            chk = best.get("check", {})
            res.blocking = (chk.get("failing") or ["35d_V0"])[0]
            res.lower_bound, res.limit = best["s_required"], best["R_op"]
            res.message = (f"none found in the searched space (not a proof: the search is a "
                           f"grid): the best candidate fails {res.blocking} in check-gains")
    res.seconds = time.perf_counter() - t0
    return res
