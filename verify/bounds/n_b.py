"""zeta2, zeta4, zeta5: the N_B figures, their closed forms through the weight radii and the
logistic's derivative bounds, and their estimates (:mod:`.weight_sups`)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from auvsym.control import network as nn
from auvsym.verify.bounds import weight_sups
from auvsym.verify.bounds.core import (
    TRAJECTORY_STAGE,
    BoundContext,
    Builder,
    elementwise_max,
    joint_domain,
)
from auvsym.verify.bounds.trajectory import TrajectorySups
from auvsym.verify.figures import Figure
from auvsym.verify.sampling import (
    Block,
    Domain,
    SupEstimate,
    chunk_for,
    local_objective,
)


# ---------------------------------------------------------------------- zeta2, zeta4, zeta5: N_B
def weight_blocks(problem):
    c = problem.controller
    return [Block.ball("W_hat", c.n_W, math.sqrt(c.W_B)), Block.ball("V_hat", c.n_V,
                                                                      math.sqrt(c.V_B))]


def kappa(G):
    ev = np.linalg.eigvalsh(G)
    return float(ev.max() / ev.min()), float(ev.max())


class NBClosedForms(NamedTuple):
    """Shared by zeta2, zeta4, zeta5: their closed-form bounds (docs/check-gains.md), whether
    they are certified (the trajectory sups they use are), and each one's dominant term."""

    values: dict[str, float]
    certified: bool
    method: str
    dominant: dict[str, str]
    note: dict[str, str]
    t_domain: dict[str, str]


def _prepare_weight_sups(ctx: BoundContext) -> None:
    """Compile the sampled maps and local objectives of zeta2, zeta4, zeta5 on every
    trajectory side by side, before their estimators ask for them one after the other."""
    maps, objs = [], []
    for traj in ctx.problem.trajectories:
        b = Builder(ctx.problem, traj)
        for name in weight_sups.ZETA_NAMES:
            F, blocks = weight_sups.nn_function(ctx.problem, b, name)
            maps.append((F, chunk_for(ctx.settings.samples)))
            if ctx.settings.multistart > 0:
                objs.append(local_objective(F, Domain(tuple(blocks))))
    ctx.evaluator.prepare(maps, objs)


def zeta5_terms(kl1: float, kl2: float, W_B: float, V_B: float, g0: float,
                g1: float) -> tuple[float, float, float]:
    """The three terms of zeta5's closed form (docs/check-gains.md), with ``kl_i`` =
    kappa_i lambda_max(Gamma_i): the W_hat update, the V_hat update, sigma' moving with V_hat.
    Linear in kl1 and kl2 (the design search uses that)."""
    d1, d2 = nn.LOGISTIC_D1_MAX, nn.LOGISTIC_D2_MAX
    return (kl1 * d1**2 * V_B * g1**2, kl2 * d1**2 * W_B * g1**2,
            kl2 * d2 * d1 * W_B * math.sqrt(V_B) * g1**2 * g0)


def n_b_closed_forms(ctx: BoundContext) -> NBClosedForms:
    """zeta2 (N_B), zeta4 + zeta5 ||e2|| (N_B_dot): closed forms through the weight radii,
    the logistic's derivative bounds and the trajectory stage's sups of gamma_d^(k)."""
    problem = ctx.problem
    _prepare_weight_sups(ctx)
    sups: TrajectorySups = ctx.shared[TRAJECTORY_STAGE]
    c = problem.controller
    sW, sV = math.sqrt(c.W_B), math.sqrt(c.V_B)
    g0 = sups.gamma_d["gamma_d"].value
    g1 = sups.gamma_d["gamma_d_dot"].value
    g2 = sups.gamma_d["gamma_d_ddot"].value
    d1, d2 = nn.LOGISTIC_D1_MAX, nn.LOGISTIC_D2_MAX
    k1, l1 = kappa(c.Gamma1)
    k2, l2 = kappa(c.Gamma2)
    certified = all(sups.gamma_d[k].method == "bound"
                    for k in ("gamma_d", "gamma_d_dot", "gamma_d_ddot"))
    how_g = "sups of ||gamma_d^(k)|| certified" if certified else \
        "sups of ||gamma_d^(k)|| are estimates, so this is NOT certified"
    b2 = d1 * sW * sV * g1
    t4a = d1 * sW * sV * g2
    t4b = d2 * sW * c.V_B * g1**2
    b4 = t4a + t4b
    t5a, t5b, t5c = zeta5_terms(k1 * l1, k2 * l2, c.W_B, c.V_B, g0, g1)
    b5 = t5a + t5b + t5c
    dom4 = "sqrt(W_B) sqrt(V_B) sup||gamma_d_ddot|| / 4" if t4a >= t4b else \
        "sqrt(W_B) V_B sup||gamma_d_dot||^2 / (6 sqrt 3)"
    terms5 = {"Gamma1 V_B sup||gamma_d_dot||^2 / 16 (W_hat update)": t5a,
              "Gamma2 W_B sup||gamma_d_dot||^2 / 16 (V_hat update)": t5b,
              "Gamma2 W_B sqrt(V_B) sup||gamma_d_dot||^2 sup||gamma_d|| s''/4 "
              "(sigma' moving with V_hat)": t5c}
    dominant = {"zeta2": "sqrt(W_B V_B): closed form 1/4 sqrt(W_B V_B) sup||gamma_d_dot||",
                "zeta4": dom4, "zeta5": max(terms5, key=terms5.__getitem__)}
    note = {"zeta5": "grows linearly with Gamma1 and Gamma2" +
            ("" if k1 == 1 and k2 == 1 else "; the projection factor lambda_max/lambda_min "
             "of Gamma is included")}
    dom = {k: sups.gamma_d[k].t_domain for k in ("gamma_d", "gamma_d_dot", "gamma_d_ddot")}
    t_domain = {"zeta2": dom["gamma_d_dot"],
                "zeta4": joint_domain([dom["gamma_d_dot"], dom["gamma_d_ddot"]]),
                "zeta5": joint_domain([dom["gamma_d"], dom["gamma_d_dot"]])}
    return NBClosedForms({"zeta2": b2, "zeta4": b4, "zeta5": b5}, certified,
                         f"closed form ({how_g})", dominant, note, t_domain)


def report_closed_forms(ctx: BoundContext, cf: NBClosedForms, _figures: dict) -> dict:
    return {"closed_forms": dict(cf.values)}


class BestEstimate(NamedTuple):
    """One trajectory's estimate and the trajectory it was found on."""

    estimate: SupEstimate
    trajectory: str


def estimate_n_b(ctx: BoundContext, _cf: NBClosedForms, *, name: str,
                 salt: int) -> list[BestEstimate]:
    """Sampled sup over each trajectory x the weight balls: zeta2 ||N_B||, zeta4 ||N_B_dot||
    at e2 = 0, zeta5 ||N_B_dot(e2) - N_B_dot(0)|| over ||e2|| <= 1 (:mod:`.weight_sups`)."""
    return [BestEstimate(weight_sups.estimate(ctx, Builder(ctx.problem, traj), name, salt),
                         traj.name) for traj in ctx.problem.trajectories]


def certify_n_b(ctx: BoundContext, cf: NBClosedForms, per_traj: list[BestEstimate], *,
                name: str) -> Figure:
    """The closed form (certified when the trajectory sups over the set are: it then bounds
    every trajectory's sup); every component is at most the norm, so the closed form bounds
    every component too. The estimate is the largest over the trajectories."""
    best = max(per_traj, key=lambda be: be.estimate.value)
    est = best.estimate
    closed_form = cf.values[name]
    note = cf.note.get(name, "")
    if not cf.certified:
        note = f"{note}; closed form {closed_form:.4g} uses estimated sups".lstrip("; ")
    comp = elementwise_max([be.estimate.components for be in per_traj], all_needed=False)
    return Figure.combine(name, estimate=est.value,
                          bound=closed_form if cf.certified else None,
                          bound_method=cf.method if cf.certified else "",
                          where={"trajectory": best.trajectory, "t": est.where["t"][0],
                                 "p": est.where["p"],
                                 "W_hat_norm": float(np.linalg.norm(est.where["W_hat"])),
                                 "V_hat_norm": float(np.linalg.norm(est.where["V_hat"]))},
                          components_est=comp,
                          components_bound=np.full(6, closed_form) if cf.certified else None,
                          dominant=cf.dominant[name], note=note, t_domain=cf.t_domain[name])
