"""zeta1 and zeta3: sup ||N_d|| and sup ||N_d_dot|| over the region, with r_dot from the
closed-loop equation where tau_d depends on nu (docs/derivation.md D11)."""

from __future__ import annotations

from typing import NamedTuple, cast

import casadi as ca
import numpy as np

from auvsym.verify import lift
from auvsym.verify.bounds import core
from auvsym.verify.bounds.core import (
    GAINS_SIZE,
    BoundContext,
    Builder,
    Member,
    gains_block,
    over_set,
    z_syms,
)
from auvsym.verify.bounds.n_b import weight_blocks
from auvsym.verify.figures import Figure
from auvsym.verify.sampling import (
    Block,
    SupEstimate,
    estimate_figure,
)


# ---------------------------------------------------------------------- zeta1, zeta3: N_d
class NdTrajectory(NamedTuple):
    """One trajectory's estimate of zeta1 or zeta3, with what its certifier needs: the
    function, its domain and ||f_d^(order+1)|| at the argmax."""

    estimate: SupEstimate
    F: ca.Function
    blocks: list[Block]
    trajectory: str
    f_d_norm: float
    frequencies: tuple[float, ...] = ()


def closed_loop_r_dot(problem, t, z, W, V, jet, g):
    """r_dot from the closed-loop equation (docs/derivation.md D12):
    M r_dot = N_d + N_tilde + N_B - e2 - (k_s + 1) r - beta sgn(e2), with the weights (W, V)
    as they are at the state (in their projection balls). sgn(e2) is CasADi's sign: 0 at 0,
    and its interval enclosure over a box that meets e2_i = 0 is [-1, 1], which holds the
    Filippov set of the sign term there."""
    es = problem.error_system
    c = problem.controller
    e1, e2, r = z[0:6], z[6:12], z[12:18]
    Wm, Vm = ca.reshape(W, *c.W_shape), ca.reshape(V, *c.V_shape)
    ks, beta = g[6:12], g[18:24]
    N_d = es.N_d_function(t, e1, e2, r, ca.SX.zeros(6), jet, g)[0]
    N_t = es.N_tilde_function(e1, e2, r, Wm, Vm, jet, g)
    N_B = es.N_B_function(Wm, Vm, jet, e2)[0]
    rhs = N_d + N_t + N_B - e2 - (ks + 1) * r - beta * ca.sign(e2)
    return ca.mtimes(es.M_inv, rhs)


def r_dot_needed(problem) -> bool:
    """Whether N_d_dot depends on r_dot: only through a disturbance that depends on nu."""
    return through_disturbance(problem)


def estimate_n_d(ctx: BoundContext, _shared: None, *, name: str, order: int,
                 salt: int) -> list[NdTrajectory]:
    """zeta1 (order 0: N_d, which does not involve r_dot) and zeta3 (order 1: N_d_dot):
    sampled over each trajectory x the ball ||z|| <= R_op.

    N_d_dot involves r_dot only through a disturbance that depends on nu (tau_d_ddot needs
    nu_ddot). There r_dot is not a free variable bounded by assumption: it is the closed-loop
    value :func:`closed_loop_r_dot` at the state, so zeta3 is a sup over the state (z, the
    weights in their balls) and depends on k_s and beta (docs/derivation.md D12)."""
    problem = ctx.problem
    R = problem.region.R_op
    es = problem.error_system
    c = problem.controller
    out = []
    for traj in problem.trajectories:
        b = Builder(problem, traj)
        z = z_syms()
        rd = ca.SX.sym("r_dot", 6)
        g = ca.SX.sym("gains", GAINS_SIZE)  # an input, not a constant: see gains_block
        outs = es.N_d_function(b.t, z[0:6], z[6:12], z[12:18], rd, b.jet, g)
        fd = es.f_d_function(b.jet)[1 + order]
        ex = outs[order]
        if order == 1 and ca.depends_on(ex, rd):
            W, V = ca.SX.sym("W", c.n_W), ca.SX.sym("V", c.n_V)
            ex = ca.substitute(ex, rd, closed_loop_r_dot(problem, b.t, z, W, V, b.jet, g))
            F = b.fn(name, [z, W, V, g], ex)
            blocks = [*b.time_blocks(), Block.ball("z", 18, R), *weight_blocks(problem),
                      gains_block(ctx)]
        else:
            ex = ca.substitute(ex, rd, ca.SX.zeros(6))
            F = b.fn(name, [z, g], ex)
            blocks = [*b.time_blocks(), Block.ball("z", 18, R), gains_block(ctx)]
        est = estimate_figure(ctx, F, blocks, salt)
        # dominant term at the argmax: the trajectory part f_d^(k) or the disturbance part
        Ffd = ca.Function("fd", [b.t, b.p], [fd])
        fdv = float(np.linalg.norm(np.asarray(Ffd(est.where["t"], est.where["p"]))))
        out.append(NdTrajectory(est, F, blocks, traj.name, fdv, tuple(b.frequencies)))
    return out


def certify_n_d(ctx: BoundContext, _shared: None, per_traj: list[NdTrajectory], *,
                name: str, order: int) -> Figure:
    """Interval arithmetic over t, p on every trajectory; the figure over the set by
    :func:`over_set` (the max of the bounds, none if one trajectory has none)."""
    members = []
    for nt in per_traj:
        est = nt.estimate
        # through the module, so that a test can withhold the certifier in one place
        cert = core.certify(nt.F, nt.blocks, ctx.settings,
                            split_frequencies=list(nt.frequencies))
        where = {"t": est.where["t"][0], "p": est.where["p"],
                 "z_norm": float(np.linalg.norm(est.where["z"]))}
        members.append(Member(nt.trajectory, est.value, cert.upper, cert.method, where,
                              est.components, cert.components,
                              cert.t_domain or lift.horizon_domain(
                                  cast(np.ndarray, nt.blocks[0].hi)[0])))
    best = max(per_traj, key=lambda nt: nt.estimate.value)
    value, fdv = best.estimate.value, best.f_d_norm
    k = "" if order == 0 else "d"
    dom = (f"f_d_{k}dot (trajectory part, {fdv:.3g} at the argmax)" if fdv >= 0.5 * value
           else f"tau_d_{k}dot (disturbance part; f_d_{k}dot is {fdv:.3g} at the argmax)")
    return over_set(name, members, dominant=dom)


def through_disturbance(problem) -> bool:
    """zeta1 and zeta3 depend on the gains only through a nu-dependent disturbance."""
    return bool(problem.disturbance.depends_on_nu)
