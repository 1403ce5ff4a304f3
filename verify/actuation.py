"""Actuator feasibility: can the thrusters produce the wrench the trajectory set needs?

Reported by ``auvsym check-gains`` beside the conditions of Theorem 2, never one of them: it
changes no figure and not the verdict. For a vehicle with thrusters
(:func:`auvsym.model.actuation.thrusters_of` not None; tau = B u with u_min <= u <= u_max):

- **attainable**: the set ``{B u : u_min <= u <= u_max}`` is a zonotope; its exact range along
  body axis i is its support function, ``max_i = sum_j max(B_ij u_min_j, B_ij u_max_j)`` and
  ``min_i = sum_j min(B_ij u_min_j, B_ij u_max_j)`` (:func:`attainable_range`).
- **needed**: the feedforward ``f_d + tau_d(t, nu_star)`` along the desired trajectories,
  f_d = M nu_star_dot + n(nu_star, eta_d) (14) and the disturbance at the desired velocity
  nu_star = J(eta_d)^-1 eta_d_dot: what tau must equal when the vehicle is on the trajectory
  (M nu_dot + n + tau_d = tau). Sampled over t in [0, T] and the parameter box of every
  trajectory, then maximised locally per axis and sign: the per-axis sups are **estimates**
  (attained, lower bounds of the true sups).
- **per axis**: ``margin_i = min(max_i - sup needed_i, inf needed_i - min_i)`` (N or N m) and
  ``margin_ratio_i = 1 - max(sup needed_i / max_i, inf needed_i / min_i)``, the unused fraction
  of the attainable extent on the tighter side (negative: out of range).
- **as whole vectors**: the per-axis ranges are necessary, not sufficient (the axes share the
  thrusters). Every sampled wrench is screened by the minimum-norm allocation
  ``u = B^T (B B^T)^-1 tau`` (within the limits: attainable, and it is the least-effort exact
  allocation); the per-axis extremes, the wrenches that fail the screen (worst first) and the
  most demanding of the others, up to ``qp_samples``, are solved by the box-constrained QP
  (:func:`auvsym.model.actuation.allocate_qp`). ``worst_residual`` is the largest
  ``||B u - tau||`` of an unattainable wrench (0 when all are attainable), ``max_utilisation``
  the largest ``u_j / limit_j`` of the least-effort allocations.

This is a **necessary** condition only: the controller's feedback adds to the feedforward, so a
feasible feedforward does not make the commanded tau feasible. A simulated run's commanded
thrust (``auvsym simulate``'s summary ``thrusters``) is the check along a run.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from auvsym.errors import ModelError
from auvsym.layout import WRENCH_NAMES
from auvsym.model import actuation as act
from auvsym.verify.sampling import Evaluator

__all__ = ["WRENCH_AXES", "Feasibility", "attainable_range", "utilisation",
           "needed_wrench_function", "actuator_feasibility"]

#: The body-frame wrench axes (forces N, moments N m).
WRENCH_AXES = WRENCH_NAMES
_UNITS = ("N", "N", "N", "N m", "N m", "N m")

NO_THRUSTERS = "tau is applied directly; no thruster limits"
NOTE = ("a necessary condition only: the feedforward f_d + tau_d along the desired trajectories "
        "(tau_d at the desired velocity nu_star = J(eta_d)^-1 eta_d_dot); the controller's "
        "feedback adds to it, so the commanded tau of a run can exceed it; a simulated run's "
        "commanded thrust (`auvsym simulate`'s summary `thrusters`) is the check along a run")


# ---------------------------------------------------------------------------- the thrust box
def attainable_range(B, u_min, u_max) -> tuple[np.ndarray, np.ndarray]:
    """The exact per-axis range of the zonotope ``{B u : u_min <= u <= u_max}``: its support
    function along +e_i and -e_i, ``(min (6,), max (6,))``."""
    B = np.asarray(B, dtype=float)
    lo = B * np.asarray(u_min, dtype=float)[None, :]
    hi = B * np.asarray(u_max, dtype=float)[None, :]
    return np.minimum(lo, hi).sum(axis=1), np.maximum(lo, hi).sum(axis=1)


def utilisation(u, u_min, u_max) -> np.ndarray:
    """Per thruster ``u_j / u_max_j`` (u_j > 0) or ``u_j / u_min_j`` (u_j < 0): the fraction
    of the limit on the side used; u of shape (n,) or (n, k)."""
    u = np.asarray(u, dtype=float)
    shape = (-1,) + (1,) * (u.ndim - 1)
    lo = np.asarray(u_min, dtype=float).reshape(shape)
    hi = np.asarray(u_max, dtype=float).reshape(shape)
    lim = np.where(u >= 0, hi, lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(u == 0, 0.0, u / lim)
    return np.where(np.isfinite(r), r, np.inf)


# ---------------------------------------------------------------------------- the wrench needed
def needed_wrench_function(problem: Any, traj: Any) -> ca.Function:
    """``(t, p) -> f_d + tau_d(t, nu_star)`` (6, 1) for one trajectory: the wrench that keeps
    the vehicle on it (``problem.error_system.f_d_function`` on the trajectory's jet and
    ``problem.plant.tau_d`` at the desired velocity)."""
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", traj.n_parameters)
    f_d, _, _, nu_star = problem.error_system.f_d_function(traj.jet_expr(t, p))
    return ca.Function("tau_needed", [t, p], [f_d + problem.plant.tau_d(t, nu_star)])


@dataclass
class _Samples:
    tau: np.ndarray  # (6, N)
    t: np.ndarray  # (N,)
    p: list[np.ndarray]  # N parameter vectors
    traj: list[str]  # N trajectory names
    extremes: list[int] = field(default_factory=list)  # indices of the polished per-axis optima
    non_finite: int = 0  # samples where the wrench was not finite (left out, as 0)


def _sample(problem: Any, samples: int, seed: int, evaluator: Evaluator) -> _Samples:
    rng = np.random.default_rng(seed)
    taus, ts, ps, names, extremes = [], [], [], [], []
    base = bad = 0
    for traj in problem.trajectories:
        F = needed_wrench_function(problem, traj)
        T, n_p = float(traj.horizon), traj.n_parameters
        box = traj.box if n_p else np.zeros((0, 2))
        n = max(int(samples), 2)
        if n_p == 0:
            t = np.linspace(0.0, T, n)
            P = np.zeros((0, n))
        else:  # half a grid in t at the nominal parameters, half uniform over t and the box
            k = n // 2
            t = np.concatenate([np.linspace(0.0, T, k), rng.uniform(0.0, T, n - k)])
            P = np.concatenate([np.repeat(traj.nominal_vector[:, None], k, axis=1),
                                box[:, 0:1] + (box[:, 1:2] - box[:, 0:1]) *
                                rng.random((n_p, n - k))], axis=1)
        Y = evaluator.evaluate(F, [t[None, :], P])
        finite = np.all(np.isfinite(Y), axis=0)
        bad += int(np.sum(~finite))
        Y = np.where(finite[None, :], Y, 0.0)
        # local polish of every axis' maximum and minimum (L-BFGS-B on [t; p] in the box)
        x = ca.SX.sym("x", 1 + n_p)
        y = F(x[0], x[1:])
        G = ca.Function("tau_needed_jac", [x], [y, ca.jacobian(y, x)])
        bounds = [(0.0, T), *((float(a), float(b)) for a, b in box)]
        extra_t, extra_p, extra_y = [], [], []
        for i in range(6):
            for s in (1.0, -1.0):
                j = int(np.argmax(s * Y[i]))
                x0 = np.concatenate([[t[j]], P[:, j]])
                xs = _polish(G, i, s, x0, bounds)
                ys = np.asarray(G(xs)[0]).ravel()
                if np.all(np.isfinite(ys)) and s * ys[i] >= s * Y[i, j]:
                    extra_t.append(xs[0])
                    extra_p.append(xs[1:])
                    extra_y.append(ys)
                else:
                    extra_t.append(t[j])
                    extra_p.append(P[:, j])
                    extra_y.append(Y[:, j])
        taus += [Y, np.array(extra_y).T]
        ts += [t, np.array(extra_t)]
        ps += [P[:, j] for j in range(n)] + extra_p
        names += [traj.name] * (n + len(extra_t))
        extremes += list(range(base + n, base + n + len(extra_t)))
        base += n + len(extra_t)
    return _Samples(np.concatenate(taus, axis=1), np.concatenate(ts), ps, names, extremes, bad)


def _polish(G: ca.Function, i: int, s: float, x0: np.ndarray, bounds) -> np.ndarray:
    def fun(x):
        y, J = G(x)
        return -s * float(y[i]), -s * np.asarray(J[i, :]).ravel()

    try:
        res = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": 50})
        x = np.asarray(res.x, dtype=float)
        return x if np.all(np.isfinite(x)) else x0
    except (ValueError, RuntimeError, ArithmeticError):
        return x0


# ---------------------------------------------------------------------------- the result
def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _list(a) -> list | None:
    return None if a is None else [_num(v) for v in np.asarray(a, float)]


@dataclass(frozen=True)
class Feasibility:
    """The outcome of :func:`actuator_feasibility` (see the module docstring); ``to_dict`` is
    the ``actuation`` entry of the check-gains JSON."""

    has_thrusters: bool
    verdict: str  # "feasible" | "infeasible" | "not applicable"
    message: str
    note: str
    attainable_min: np.ndarray | None = None
    attainable_max: np.ndarray | None = None
    needed_min: np.ndarray | None = None
    needed_max: np.ndarray | None = None
    needed_sup: np.ndarray | None = None
    needed_where: tuple[dict, ...] = ()
    margin: np.ndarray | None = None
    margin_ratio: np.ndarray | None = None
    attainable_as_vectors: bool | None = None
    worst_residual: float | None = None
    max_utilisation: float | None = None
    where: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    thrusters: tuple[str, ...] = ()
    seconds: float = 0.0

    @property
    def feasible(self) -> bool | None:
        """True / False with thrusters, None without."""
        return None if not self.has_thrusters else self.verdict == "feasible"

    def to_dict(self) -> dict:
        return {
            "has_thrusters": self.has_thrusters,
            "verdict": self.verdict,
            "message": self.message,
            "axes": list(WRENCH_AXES),
            "units": list(_UNITS),
            "thrusters": list(self.thrusters),
            "attainable": None if self.attainable_min is None else
            {"min": _list(self.attainable_min), "max": _list(self.attainable_max),
             "method": "exact (support function of the thrust box's image)"},
            "needed_min": _list(self.needed_min),
            "needed_max": _list(self.needed_max),
            "needed_sup": _list(self.needed_sup),
            "needed_method": None if not self.has_thrusters else
            "estimate (sampled f_d + tau_d(t, nu_star) over t and the parameter boxes of every "
            "trajectory, polished per axis: a lower bound of the sup)",
            "needed_where": list(self.needed_where),
            "margin": _list(self.margin),
            "margin_ratio": _list(self.margin_ratio),
            "attainable_as_vectors": self.attainable_as_vectors,
            "worst_residual": self.worst_residual,
            "max_utilisation": self.max_utilisation,
            "where": self.where,
            "counts": self.counts,
            "note": self.note,
            "seconds": self.seconds,
        }


def _point(s: _Samples, j: int) -> dict:
    return {"trajectory": s.traj[j], "t": float(s.t[j]),
            "p": [float(v) for v in np.asarray(s.p[j]).ravel()]}


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def actuator_feasibility(problem: Any, *, samples: int = 2000, seed: int = 0,
                         qp_samples: int = 300, evaluator: Evaluator | None = None,
                         compile: bool = False) -> Feasibility:
    """Whether the thrusters can produce the feedforward wrench of the trajectory set.

    ``samples``: per trajectory (a grid in t, half of it at random parameters when the
    trajectory has any); ``qp_samples``: how many of the sampled wrenches the box-constrained QP
    solves (the rest are screened by the minimum-norm allocation); ``evaluator``: how sampled
    functions are evaluated (default a new one following ``compile``).
    """
    t0 = time.perf_counter()
    T = act.thrusters_of(problem.vehicle)
    if T is None:
        return Feasibility(False, "not applicable", NO_THRUSTERS, NO_THRUSTERS,
                           seconds=time.perf_counter() - t0)
    evaluator = Evaluator(compile) if evaluator is None else evaluator
    B = np.asarray(T.allocation_matrix, float)
    u_lo, u_hi = np.asarray(T.u_min, float), np.asarray(T.u_max, float)
    a_lo, a_hi = attainable_range(B, u_lo, u_hi)
    s = _sample(problem, samples, seed, evaluator)
    tau = s.tau
    n_min, n_max = tau.min(axis=1), tau.max(axis=1)
    j_min, j_max = tau.argmin(axis=1), tau.argmax(axis=1)
    sup = np.maximum(np.abs(n_min), np.abs(n_max))
    sup_where = tuple({**_point(s, int(j_max[i] if abs(n_max[i]) >= abs(n_min[i])
                                       else j_min[i])), "axis": WRENCH_AXES[i]}
                      for i in range(6))
    margin = np.minimum(a_hi - n_max, n_min - a_lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        r_hi = np.where(n_max > 0, np.where(a_hi > 0, n_max / a_hi, np.inf), 0.0)
        r_lo = np.where(n_min < 0, np.where(a_lo < 0, n_min / a_lo, np.inf), 0.0)
    ratio = 1.0 - np.maximum(r_hi, r_lo)

    # ---- whole vectors: minimum-norm screen of every sample, the QP on the hardest
    N = tau.shape[1]
    try:
        U = act.weighted_pseudo_inverse(B) @ tau
        util_pinv = utilisation(U, u_lo, u_hi).max(axis=0)
    except ModelError:  # rank < 6: no exact minimum-norm allocation; the QP decides
        U, util_pinv = None, np.full(N, np.inf)
    screened = util_pinv <= 1.0 + 1e-12
    order: list[int] = list(dict.fromkeys(s.extremes))
    failing = np.flatnonzero(~screened)
    order += [int(j) for j in failing[np.argsort(-util_pinv[failing], kind="stable")]]
    order += [int(j) for j in np.argsort(-util_pinv, kind="stable")]
    qp_set = list(dict.fromkeys(order))[:max(int(qp_samples), len(set(s.extremes)))]
    util = np.where(screened, util_pinv, np.nan)
    residual = np.zeros(N)
    attained = screened.copy()
    res_axis = np.zeros(N, dtype=int)
    solver_failures = 0
    for j in qp_set:
        r = act.allocate_qp(B, tau[:, j], u_lo, u_hi)
        solver_failures += 0 if r.success else 1
        util[j] = float(utilisation(np.asarray(r.u), u_lo, u_hi).max())
        attained[j] = r.attained
        residual[j] = 0.0 if r.attained else r.residual
        if not r.attained:
            err = np.abs(np.asarray(r.tau) - tau[:, j]) / np.maximum(a_hi - a_lo, 1e-300)
            res_axis[j] = int(np.argmax(err))
    checked = screened.copy()
    checked[qp_set] = True
    unchecked = int(np.sum(~checked))
    as_vectors = bool(np.all(attained[checked]))
    worst = int(np.argmax(np.where(checked, residual, -1.0)))
    util_checked = np.where(checked & np.isfinite(util), util, -np.inf)
    j_u = int(np.argmax(util_checked))
    max_util = float(util_checked[j_u])
    counts = {"sampled": N, "per_axis_extremes": len(set(s.extremes)),
              "screened_by_minimum_norm": int(np.sum(screened)), "qp_solved": len(qp_set),
              "qp_solver_failures": solver_failures, "unchecked": unchecked,
              "non_finite": s.non_finite}

    # ---- verdict
    units = dict(zip(WRENCH_AXES, _UNITS, strict=True))
    if np.any(margin < 0):
        i = int(np.argmin(ratio))
        side_hi = a_hi[i] - n_max[i] <= n_min[i] - a_lo[i]
        j = int(j_max[i] if side_hi else j_min[i])
        ax = WRENCH_AXES[i]
        where = {**_point(s, j), "axis": ax, "reason": "per-axis range",
                 "tau_needed": [float(v) for v in tau[:, j]], "residual": float(residual[j])}
        message = (f"infeasible: the needed {ax} = {_fmt(tau[i, j])} {units[ax]} at t = "
                   f"{s.t[j]:.4g} s on trajectory `{s.traj[j]}` is outside the attainable "
                   f"range [{_fmt(a_lo[i])}, {_fmt(a_hi[i])}] {units[ax]}")
        verdict = "infeasible"
    elif not as_vectors:
        j = worst
        ax = WRENCH_AXES[res_axis[j]]
        where = {**_point(s, j), "axis": ax, "reason": "as a vector",
                 "tau_needed": [float(v) for v in tau[:, j]], "residual": float(residual[j])}
        message = (f"infeasible: the needed wrench at t = {s.t[j]:.4g} s on trajectory "
                   f"`{s.traj[j]}` is not attainable as a whole (least-squares residual "
                   f"{_fmt(residual[j])}, mostly on {ax}), although every axis alone is "
                   f"within its range")
        verdict = "infeasible"
    else:
        u_j = (act.allocate_qp(B, tau[:, j_u], u_lo, u_hi).u if j_u in qp_set or U is None
               else U[:, j_u])
        k = int(np.argmax(utilisation(np.asarray(u_j), u_lo, u_hi)))
        where = {**_point(s, j_u), "thruster": T.names[k], "reason": "largest utilisation",
                 "tau_needed": [float(v) for v in tau[:, j_u]], "utilisation": max_util}
        message = (f"feasible: every sampled needed wrench is attainable within the thrust "
                   f"limits (largest thruster utilisation {max_util:.3g}, {T.names[k]} at "
                   f"t = {s.t[j_u]:.4g} s on trajectory `{s.traj[j_u]}`)")
        verdict = "feasible"
        bad = s.non_finite
        if unchecked or bad:
            # a wrench that was never solved, or one that was not finite, may be unattainable:
            # the whole-vector answer is open, whatever the solved ones say
            why = []
            if unchecked:
                why.append(f"{unchecked} sampled wrenches outside the minimum-norm screen were "
                           f"not solved (raise qp_samples)")
            if bad:
                why.append(f"{bad} sampled wrenches were not finite")
            message = (f"undetermined: every solved wrench is attainable, but "
                       f"{'; '.join(why)}")
            verdict = "undetermined"
            as_vectors = False
    note = NOTE
    if getattr(problem.plant, "current", None) is not None:
        note += "; the ocean current (disturbance.current) is not in the needed wrench"
    return Feasibility(
        True, verdict, message, note, attainable_min=a_lo, attainable_max=a_hi,
        needed_min=n_min, needed_max=n_max, needed_sup=sup, needed_where=sup_where,
        margin=margin, margin_ratio=ratio, attainable_as_vectors=as_vectors,
        worst_residual=float(residual[worst]) if not as_vectors else 0.0,
        max_utilisation=_num(max_util), where=where, counts=counts,
        thrusters=tuple(T.names), seconds=time.perf_counter() - t0)
