"""The figures of the trajectory set: m_low and m_high (exact), the sups of the desired jet
and of gamma_d's derivatives, Jbar and delta (the kinematic Jacobian over the region) and the
pitch's closest approach to the Euler singularity."""

from __future__ import annotations

import math
from typing import NamedTuple, cast

import casadi as ca
import numpy as np

from auvsym.control import network as nn
from auvsym.errors import SingularityError
from auvsym.model import kinematics as kin
from auvsym.verify import lift
from auvsym.verify.bounds.core import (
    AXES,
    BoundContext,
    Builder,
    Member,
    horizon_of,
    joint_domain,
    over_set,
)
from auvsym.verify.figures import Figure
from auvsym.verify.sampling import (
    Block,
    Domain,
    chunk_for,
    estimate_figure,
    estimate_window,
    local_objective,
    sample_domain,
)


# ---------------------------------------------------------------------- exact: m_low, m_high
def mass_eigenvalues(ctx: BoundContext) -> np.ndarray:
    """Shared by m_low and m_high: the eigenvalues of M (Property 1)."""
    return np.linalg.eigvalsh(ctx.problem.vehicle.M)


def m_low(ctx: BoundContext, eig: np.ndarray, _estimate: None) -> Figure:
    return Figure("m_low", float(eig.min()), "exact", note="lambda_min(M), Property 1",
                  t_domain=lift.ALL_TIME)


def m_high(ctx: BoundContext, eig: np.ndarray, _estimate: None) -> Figure:
    return Figure("m_high", float(eig.max()), "exact", note="lambda_max(M), Property 1",
                  t_domain=lift.ALL_TIME)


# ---------------------------------------------------------------------- the trajectory set
class TrajectorySups(NamedTuple):
    """sup ||eta_d^(k)||, k = 0..4, and of gamma_d, gamma_d_dot, gamma_d_ddot (all trajs);
    the components of each trajectory that grow without bound."""

    eta_d: dict[str, Figure]
    gamma_d: dict[str, Figure]
    growing: dict[str, list[dict]]


def trajectory_sups(ctx: BoundContext) -> TrajectorySups:
    """The shared result of the trajectory stage (zeta2, zeta4, zeta5 use it): each sup over
    the set by :func:`over_set` of the trajectories' estimates and certified bounds."""
    problem, settings = ctx.problem, ctx.settings
    eta_d: dict[str, Figure] = {}
    gamma_d: dict[str, Figure] = {}
    growing: dict[str, list[dict]] = {}
    members: dict[str, list[Member]] = {}
    for traj in problem.trajectories:
        b = Builder(problem, traj)
        jet = b.jet
        series = {f"eta_d^({k})": jet[:, k] for k in range(5)}
        series["gamma_d"] = nn.gamma_d(jet)
        series["gamma_d_dot"] = nn.gamma_d_dot(jet)
        series["gamma_d_ddot"] = nn.gamma_d_ddot(jet)
        fns = {name: b.fn(name, [], ex) for name, ex in series.items()}
        blocks = b.time_blocks()
        # every map and local objective of this trajectory, compiled side by side
        dom = Domain(tuple(blocks))
        ctx.evaluator.prepare([(F, chunk_for(settings.samples)) for F in fns.values()],
                              [local_objective(F, dom) for F in fns.values()]
                              if settings.multistart > 0 and dom.free else [])
        for salt, (name, F) in enumerate(fns.items()):
            est = estimate_figure(ctx, F, blocks, 100 + salt,
                                  multistart=min(settings.multistart, 3))
            cert = b.certify(F, blocks, settings)
            members.setdefault(name, []).append(
                Member(traj.name, est.value, cert.upper, cert.method, est.where,
                       est.components, t_domain=cert.t_domain or horizon_of(traj)))
        growing[traj.name] = [
            {"component": AXES[i], "order": k} for i, k in traj.growing_components()]
    for name, ms in members.items():
        (gamma_d if name.startswith("gamma") else eta_d)[name] = over_set(name, ms)
    return TrajectorySups(eta_d, gamma_d, growing)


def report_trajectory_sups(ctx: BoundContext, sups: TrajectorySups, _figures: dict) -> dict:
    return {"eta_d": {k: f.to_dict() for k, f in sups.eta_d.items()},
            "gamma_d": {k: f.to_dict() for k, f in sups.gamma_d.items()},
            "growing": sups.growing}


# ---------------------------------------------------------------------- Jbar and delta
class JacobianSups(NamedTuple):
    """Shared by Jbar and delta: the largest ||J||_2, ||J^-1||_2 found (and where) and their
    certified bounds over the region and every trajectory (None when one trajectory has none),
    the pitch range (``theta_max``, certified when ``theta_certified``), the largest desired
    pitch found and the largest operating radius the pitch leaves (``R_op_limit``)."""

    estimate_J: float
    estimate_J_inv: float
    bound_J: float | None
    bound_J_inv: float | None
    bound_method: str
    where: dict
    theta_max: float
    where_J_inv: dict = {}
    theta_certified: bool = True
    theta_d_max: float = 0.0
    R_op_limit: float = math.inf
    note: str = ""
    t_domain: str = lift.ALL_TIME


def jacobian_sups(ctx: BoundContext) -> JacobianSups:
    """sup ||J||_2 and ||J^-1||_2 over the region, estimated and certified; raises
    SingularityError when the region reaches the Euler singularity."""
    problem, settings = ctx.problem, ctx.settings
    R = problem.region.R_op
    cos_min = problem.cos_min
    est_J, est_Ji = 0.0, 0.0
    where: dict = {}
    where_Ji: dict = {}
    theta_hi, theta_cert, theta_d = 0.0, True, 0.0
    certified: list[tuple[float, float]] = []
    uncertified: list[str] = []
    domains: list[str] = []
    how = ("interval arithmetic, branch and bound over t (its sinusoids lifted to angles where "
           "t_domain is t >= 0), p; ||J||_2 = max(1, ||J2||_2) <= max(1, min(||J2||_F, "
           "sqrt(||J2||_1 ||J2||_inf)))")
    for ti, traj in enumerate(problem.trajectories):
        b = Builder(problem, traj)
        e1 = ca.SX.sym("e1", 6)
        eta = b.jet[:, 0] - e1
        blocks = [*b.time_blocks(), Block.ball("e1", 6, R)]
        # pitch range first: the singularity must be outside the region
        Fth = b.fn("theta", [e1], eta[4])
        th_est = estimate_figure(ctx, Fth, blocks, 7, multistart=2)
        th_c = b.certify(Fth, blocks, settings)
        th_b = th_c.upper
        domains.append(th_c.t_domain)
        theta_cert = theta_cert and th_b is not None
        theta_hi = max(theta_hi, th_b if th_b is not None else th_est.value)
        # the desired pitch alone (an estimate: a lower bound of sup |theta_d|, so that the
        # radius it leaves, acos(cos_min) - sup |theta_d|, is an upper bound of what the
        # singularity check admits)
        Ftd = b.fn("theta_d", [], b.jet[4, 0])
        theta_d = max(theta_d, estimate_figure(ctx, Ftd, b.time_blocks(), 9, multistart=2).value)
        if math.cos(min(theta_hi, math.pi / 2)) < cos_min:
            raise SingularityError(
                f"region.R_op: the operating region reaches |theta| = {theta_hi:.4g} rad "
                f"({math.degrees(theta_hi):.2f} deg) on trajectory `{traj.name}`, within the "
                f"Euler singularity (|cos(theta)| < region.cos_min = {cos_min:g}); Jbar and "
                f"every bound through J are infinite there: reduce region.R_op or keep the "
                f"desired pitch away from +-90 deg")
        FJ = b.fn("J", [e1], ca.vec(kin.J_function()(eta)))
        FJi = b.fn("Ji", [e1], ca.vec(kin.J_inv_function()(eta)))
        # estimate: exact 2-norms at samples (not the Frobenius norms the bound uses)
        rng = np.random.default_rng(settings.seed + 11 + ti)
        cols = sample_domain(Domain(tuple(estimate_window(FJ, blocks))),
                             min(settings.samples, 20000), rng)
        n = cols[0].shape[1]
        Jv = np.asarray(FJ.map(n)(*cols)).T.reshape(n, 6, 6, order="F")
        Jiv = np.asarray(FJi.map(n)(*cols)).T.reshape(n, 6, 6, order="F")
        nJ = np.linalg.norm(Jv, 2, axis=(1, 2))
        nJi = np.linalg.norm(Jiv, 2, axis=(1, 2))

        def at(i: int, traj=traj, cols=cols) -> dict:
            return {"trajectory": traj.name, "t": float(cols[0][0, i]),
                    "e1": cols[2][:, i].tolist()}

        if nJ.max() > est_J:
            i = int(np.argmax(nJ))
            est_J, where = float(nJ[i]), at(i)
        if nJi.max() > est_Ji:
            i = int(np.argmax(nJi))
            est_Ji, where_Ji = float(nJi[i]), at(i)
        # certified: ||blkdiag(J1, J2)||_2 = max(1, ||J2||_2) (J1 orthogonal), and
        # ||A||_2 <= min(||A||_F, sqrt(||A||_1 ||A||_inf)); the same for J^-1 with J2^-1
        bJ, dJ = _certified_2norm(kin.J2_expr(eta), b, e1, blocks, settings)
        bJi, dJi = _certified_2norm(kin.J2_inv_expr(eta), b, e1, blocks, settings)
        domains += [dJ, dJi]
        if bJ is not None and bJi is not None:
            certified.append((max(1.0, bJ), max(1.0, bJi)))
        else:
            uncertified.append(traj.name)
    # over the set: the max of the trajectories' bounds, or none if one trajectory has none
    if uncertified:
        bound_J, bound_Ji, how = None, None, ""
        note = ("not certified: no bound on trajectory " +
                ", ".join(f"`{n}`" for n in uncertified))
    else:
        bound_J = max(x[0] for x in certified)
        bound_Ji = max(x[1] for x in certified)
        note = ""
    limit = math.acos(cos_min) - theta_d
    return JacobianSups(est_J, est_Ji, bound_J, bound_Ji, how, where, theta_hi, where_Ji,
                        theta_cert, theta_d, limit, note, joint_domain(domains))


def jbar(ctx: BoundContext, js: JacobianSups, _estimate: None) -> Figure:
    """Jbar = sup max(||J||_2, ||J^-1||_2) over the region."""
    # bound_J and bound_J_inv are None together
    bound = None if js.bound_J is None else max(js.bound_J, cast(float, js.bound_J_inv))
    by_J = js.estimate_J >= js.estimate_J_inv
    note = "J1 is orthogonal, so Jbar >= 1 always"
    return Figure.combine("Jbar", estimate=max(js.estimate_J, js.estimate_J_inv), bound=bound,
                          bound_method=js.bound_method,
                          where=js.where if by_J else js.where_J_inv,
                          dominant="||J|| (1/cos(theta) in J2)" if by_J else "||J^-1||",
                          note=f"{note}; {js.note}" if js.note else note,
                          t_domain=js.t_domain)


def delta(ctx: BoundContext, js: JacobianSups, _estimate: None) -> Figure:
    """delta = min singular value of J = 1 / sup ||J^-1||_2 (a certified lower bound)."""
    est_Ji, bJi = js.estimate_J_inv, js.bound_J_inv
    if bJi:
        return Figure("delta", 1.0 / bJi, "bound", estimate=1.0 / est_Ji, bound=1.0 / bJi,
                      bound_method="1 / (certified sup ||J^-1||): a certified LOWER bound",
                      note="Remark 1: sigma_min(J) >= delta on the region",
                      t_domain=js.t_domain)
    note = "1 / (largest ||J^-1|| found): an upper bound of the true delta"
    return Figure("delta", 1.0 / est_Ji, "estimate", estimate=1.0 / est_Ji,
                  note=f"{note}; {js.note}" if js.note else note, t_domain=js.t_domain)


def report_pitch(ctx: BoundContext, js: JacobianSups, _figures: dict) -> dict:
    """``bounds.trajectory.pitch``: the pitch range on the region and the largest operating
    radius the Euler singularity leaves (what the (35d) advice compares with)."""
    cos_min = ctx.problem.cos_min
    return {"pitch": {
        "theta_max": js.theta_max,
        "theta_max_method": "bound" if js.theta_certified else "estimate",
        "t_domain": js.t_domain,
        "theta_d_max": js.theta_d_max, "theta_d_max_method": "estimate",
        "cos_min": cos_min, "R_op_limit": js.R_op_limit,
        "note": "R_op_limit = acos(cos_min) - sup|theta_d| (sup|theta_d| estimated: a lower "
                "bound, so R_op_limit is an upper bound of the radius the singularity check "
                "admits: |e1| <= R_op widens the pitch by R_op)"}}


def _certified_2norm(A, b, e1, blocks, settings) -> tuple[float | None, str]:
    """Certified sup of an upper bound of ||A||_2 over the blocks (or None), and the times it
    holds for (the narrower of the two routes' when they differ: both are sound)."""
    absA = ca.fabs(A)
    f_1inf = ca.sqrt(ca.mmax(ca.sum2(absA)) * ca.mmax(ca.sum1(absA)))
    out = []
    for name, ex in (("A_1inf", f_1inf), ("A_F", ca.vec(A))):
        c = b.certify(b.fn(name, [e1], ex), blocks, settings, components=False)
        if c.upper is not None:
            out.append((c.upper, c.t_domain))
    if not out:
        return None, lift.horizon_domain(b.traj.horizon)
    # a route that holds for every t is preferred: the min with a [0, T] route holds on [0, T]
    always = [v for v, d in out if d == lift.ALL_TIME]
    if always:
        return min(always), lift.ALL_TIME
    return min(v for v, _ in out), joint_domain([d for _, d in out])
