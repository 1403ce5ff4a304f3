"""rho(s) of Theorem 2 (docs/formulation.md section 6, docs/check-gains.md "rho"): the
nondecreasing function with ||N_tilde(z)|| <= rho(||z||) ||z||, z = [e1; e2; r], over
||z|| <= s, the trajectory set and the weight balls.

Its estimate (:func:`estimate_rho`: sampling and local maximisation, a lower bound of the sup)
and its certified bound (:func:`rho_curve`: the weight-free part h(z) = S_dot + e2 through the
mean value theorem and interval enclosures of dh/dz, plus the update-law constant c_u ||e2||).
The shared machinery (the function builder, the blocks, the interval certifier) is
:mod:`.bounds`'s; this module imports from it, never the reverse.
"""

from __future__ import annotations

import math
from typing import NamedTuple, cast

import casadi as ca
import numpy as np
from auvsym.verify.bounds import (
    GAINS_SIZE,
    BoundContext,
    _Builder,
    _certify,
    _gains_block,
    _kappa,
    _weight_blocks,
    _z_syms,
)
from auvsym.verify.figures import Curve
from auvsym.verify.sampling import (
    Block,
    Domain,
    _split,
    chunk_for,
    local_max,
    local_objective,
    local_problem,
    sample_domain,
)

from auvsym.control import network as nn
from auvsym.control.rise_nn import gain_vector

__all__ = ["RhoEstimate", "RHO_NOTE", "estimate_rho", "RhoBoundParts", "update_law_constant",
           "update_law_coefficient", "CENTRED_MAX_INSTRUCTIONS", "rho_curve", "report_rho",
           "through_s_dot"]


class RhoEstimate(NamedTuple):
    """rho on its grid (made nondecreasing) and the dominant term at the largest radius."""

    s: np.ndarray
    values: np.ndarray
    dominant: str


RHO_NOTE = ("rho(s) >= sup ||N_tilde|| / ||z|| over ||z|| <= s, made nondecreasing; between "
            "grid points the value at the next point up is used")


def estimate_rho(ctx: BoundContext, _shared: None) -> RhoEstimate:
    """rho(s) on a grid up to R_op: estimates of sup ||N_tilde|| / ||z|| (nondecreasing).

    One sampling pass serves every grid point: z is drawn with its radius uniform in
    [0, R_op] (so the small balls are populated too), and the sample with ||z|| <= s_j
    count for rho(s_j); then local maximisation inside each ball from its best samples.
    """
    problem, settings, gains = ctx.problem, ctx.settings, ctx.gains
    R = problem.region.R_op
    es = problem.error_system
    c = problem.controller
    s_grid = R * np.linspace(1.0 / settings.rho_points, 1.0, settings.rho_points)
    vals = np.zeros_like(s_grid)
    dominant = ""
    rng = np.random.default_rng(settings.seed + 41)
    for traj in problem.trajectories:
        b = _Builder(problem, traj)
        z = _z_syms()
        W = ca.SX.sym("W", c.n_W)
        V = ca.SX.sym("V", c.n_V)
        Wm, Vm = ca.reshape(W, *c.W_shape), ca.reshape(V, *c.V_shape)
        g = ca.SX.sym("gains", GAINS_SIZE)
        Nt = es.N_tilde_function(z[0:6], z[6:12], z[12:18], Wm, Vm, b.jet, g)
        ratio = Nt / ca.sqrt(ca.sumsqr(z) + 1e-300)
        F = b.fn("rho", [z, W, V, g], ratio)
        blocks = [*b.time_blocks(), Block.ball("z", 18, R), *_weight_blocks(problem),
                  _gains_block(ctx)]
        n = settings.samples
        # the map and the local objective (the same for every ball radius) side by side
        ctx.evaluator.prepare([(F, chunk_for(n))],
                              [local_objective(F, Domain(tuple(blocks)))]
                              if settings.multistart > 0 else [])
        cols = sample_domain(Domain(tuple(blocks)), n, rng)
        d = rng.normal(size=(18, n))
        d /= np.linalg.norm(d, axis=0)
        rad = R * np.maximum(rng.random(n), 1e-3)
        cols[2] = d * rad
        Y = ctx.evaluator.evaluate(F, cols)
        nrm = np.sqrt(np.sum(Y**2, axis=0))
        nrm = np.where(np.isfinite(nrm), nrm, -np.inf)
        per_start = max(1, settings.multistart // max(1, len(s_grid) // 2))
        for j, s in enumerate(s_grid):
            inside = np.flatnonzero(rad <= s)
            if inside.size == 0:
                continue
            best = inside[np.argsort(nrm[inside])[::-1][:per_start]]
            dom_j = Domain((*blocks[:2], Block.ball("z", 18, s), *blocks[3:]))
            cand = float(nrm[best[0]])
            arg = [col[:, best[0]] for col in cols]
            if settings.multistart > 0:
                objf = local_problem(F, dom_j, evaluator=ctx.evaluator)
                for i in best:
                    x = local_max(objf, dom_j, [col[:, i] for col in cols])
                    pt = _split(x, dom_j)
                    v = float(np.linalg.norm(np.asarray(F(*pt))))
                    if np.isfinite(v) and v > cand:
                        cand, arg = v, pt
            if cand > vals[j]:
                vals[j] = cand
                if j == len(s_grid) - 1:
                    dominant = _rho_dominant(problem, traj, gains, arg, cand)
    return RhoEstimate(s_grid, np.maximum.accumulate(vals), dominant)


def _rho_dominant(problem, traj, gains, arg, cand: float) -> str:
    es = problem.error_system
    zz = np.asarray(arg[2]).ravel()
    jet = np.asarray(traj.jet_function(float(np.asarray(arg[0]).ravel()[0]),
                                       np.asarray(arg[1]).ravel()))
    Sd = es.S_function(zz[0:6], zz[6:12], zz[12:18], jet, gain_vector(gains))[1]
    sd = float(np.linalg.norm(np.asarray(Sd))) / max(cast(float, np.linalg.norm(zz)), 1e-300)
    return ("S_dot (terms like M k1^2 e1 and M k1 J r): ||S_dot||/||z|| = "
            f"{sd:.3g} of {cand:.3g}" if sd >= 0.5 * cand else
            "the update-law terms W_hat_dot^T sigma, W_hat^T sigma' "
            f"V_hat_dot^T gamma_d (||S_dot||/||z|| = {sd:.3g} of "
            f"{cand:.3g})")


class RhoBoundParts(NamedTuple):
    """One trajectory's certified pieces of rho(s): the Lipschitz constants of the weight-free
    part h(z) = S_dot + e2 on the grid (None where interval arithmetic gave none) and the
    constant of the update-law terms (None when the sups it needs are not certified)."""

    trajectory: str
    lipschitz: list[float | None]
    update_law: float | None
    how: str


def update_law_constant(problem, g1: float, g01: float) -> float:
    """c_u with ||W_hat_dot^T sigma + W_hat^T sigma' V_hat_dot^T gamma_d|| <= c_u ||e2|| on
    the weight balls (docs/check-gains.md, "rho"), given sup ||gamma_d_dot|| = ``g1`` and
    sup ||gamma_d|| ||gamma_d_dot|| = ``g01`` (at the same t).

    ||proj(Y)||_F <= kappa ||Y||_F (an oblique projector), ||sigma'||_2 <= 1/4,
    ||sigma||_2 <= sqrt(N2 + 1) (logistic values in (0, 1), bias 1), ||A||_2 <= ||A||_F:

    - ||W_hat_dot^T sigma|| <= kappa1 lambda1 (1/4) sqrt(V_B) g1 sqrt(N2 + 1) ||e2||;
    - ||W_hat^T sigma' V_hat_dot^T gamma_d|| <= sqrt(W_B) (1/4) kappa2 lambda2 (1/4)
      sqrt(W_B) g1 g0 ||e2||.
    """
    c = problem.controller
    k1, l1 = _kappa(c.Gamma1)
    k2, l2 = _kappa(c.Gamma2)
    return update_law_coefficient(k1 * l1, k2 * l2, c.W_B, c.V_B, c.W_shape[0] - 1, g1, g01)


def update_law_coefficient(kl1: float, kl2: float, W_B: float, V_B: float, n2: int,
                           g1: float, g01: float) -> float:
    """c_u of :func:`update_law_constant` from its pieces, ``kl_i`` = kappa_i
    lambda_max(Gamma_i) (linear in them: the design search uses that)."""
    d1 = nn.LOGISTIC_D1_MAX
    return kl1 * d1 * math.sqrt(V_B) * math.sqrt(n2 + 1) * g1 + kl2 * d1 * d1 * W_B * g01


def _rho_parts(ctx: BoundContext, traj, s_grid) -> RhoBoundParts:
    """Certified pieces of rho on one trajectory: interval enclosures of dh/dz over the box
    [-s, s]^18 (which holds the ball ||z|| <= s), branch and bound over t and p; the sups of
    ||gamma_d_dot|| and ||gamma_d|| ||gamma_d_dot|| by interval arithmetic too."""
    problem, settings = ctx.problem, ctx.settings
    es = problem.error_system
    g = ca.DM(gain_vector(ctx.gains))
    b = _Builder(problem, traj)
    z = _z_syms()
    S_dot = es.S_function(z[0:6], z[6:12], z[12:18], b.jet, g)[1]
    h = S_dot + z[6:12]
    Jh = ca.jacobian(h, z)
    G = b.fn("dh_dz", [z], ca.vec(Jh))
    balls = [[*b.time_blocks(), Block.ball("z", 18, float(s))] for s in s_grid]
    lips = _certified_matrix_norms(G, balls, (6, 18))
    lips = _centered_lipschitz(b, z, Jh, G, balls, s_grid, lips)
    gd, gdd = nn.gamma_d(b.jet), nn.gamma_d_dot(b.jet)
    tb = b.time_blocks()
    g1 = _certify(b.fn("gamma_d_dot", [], gdd), tb, settings, components=False).upper
    g01 = _certify(b.fn("g0g1", [], ca.norm_2(gd) * ca.norm_2(gdd)), tb, settings,
                   components=False).upper
    cu = None if g1 is None or g01 is None else update_law_constant(problem, g1, g01)
    how = ("||h(z)|| <= sup ||dh/dz||_2 ||z|| (mean value; h = S_dot + e2, h(0) = 0; "
           "interval enclosure of dh/dz over [-s, s]^18 and 64 pieces of [0, T], the "
           "parameter box whole; ||A||_2 <= ||M||_2 for |A| <= M) plus the update-law terms "
           "<= c_u ||e2|| (closed form through kappa, lambda_max(Gamma), the radii and the "
           "certified sups of ||gamma_d_dot|| and ||gamma_d|| ||gamma_d_dot||)")
    return RhoBoundParts(traj.name, lips, cu, how)


def _certified_matrix_norms(F, block_sets, shape, pieces: int = 64,
                            stack: tuple[int, int] | None = None) -> list[float | None]:
    """Certified sups of ||A||_2, A = reshape(F(blocks), shape), over each set of blocks in
    ``block_sets`` (the same structure, other boxes), in one vectorised interval evaluation.

    Each box is cut into ``pieces`` sub-boxes that split the first block (time) evenly and
    cover it; on each, the entry magnitudes are bounded by M (|A| <= M entrywise), so
    ||A||_2 <= || |A| ||_2 <= ||M||_2 (the spectral norm is monotone on nonnegative matrices).
    ||M||_2 is computed by numpy's SVD, backward stable with a relative error of a few n eps,
    and rounded up by a relative 1e-10 to cover it. None for a set whose enclosure is not
    finite; all None when interval arithmetic does not support the function.

    ``stack = (m, n)``: A is a stack of ``shape[1]`` matrices H_k of shape (m, n) (column k of
    A is vec(H_k)) and the figure is sqrt(sum_k ||H_k||_2^2) instead of ||A||_2.
    """
    from auvsym.verify.interval import IntervalFunction

    blocks0 = block_sets[0]
    Ls, Hs = [], []
    for blocks in block_sets:
        boxes = [bl.box() for bl in blocks]
        lo = np.concatenate([bx[0] for bx in boxes])
        hi = np.concatenate([bx[1] for bx in boxes])
        L = np.repeat(lo[:, None], pieces, axis=1)
        H = np.repeat(hi[:, None], pieces, axis=1)
        edges = np.linspace(lo[0], hi[0], pieces + 1)
        edges[-1] = hi[0]
        L[0], H[0] = edges[:-1], edges[1:]
        Ls.append(L)
        Hs.append(H)
    x = ca.SX.sym("x", Ls[0].shape[0])
    args, j = [], 0
    for bl in blocks0:
        args.append(x[j : j + bl.size])
        j += bl.size
    G = ca.Function("G", [x], [F(*args)])
    try:
        olo, ohi = IntervalFunction(G).evaluate([np.hstack(Ls)], [np.hstack(Hs)])
    except (NotImplementedError, ValueError):
        return [None] * len(block_sets)
    mag = np.maximum(np.abs(olo[0]), np.abs(ohi[0]))  # (nnz, pieces * sets)
    rows = np.asarray(G.sparsity_out(0).row())  # structural nonzeros of vec(A), column-major
    out: list[float | None] = []
    for k in range(len(block_sets)):
        part = mag[:, k * pieces:(k + 1) * pieces]
        if not np.all(np.isfinite(part)):
            out.append(None)
            continue
        full = np.zeros((shape[0] * shape[1], pieces))
        full[rows] = part
        worst = 0.0
        for i in range(pieces):
            A = full[:, i].reshape(shape, order="F")
            if stack is None:
                worst = max(worst, float(np.linalg.norm(A, 2)))
            else:
                worst = max(worst, math.sqrt(sum(
                    float(np.linalg.norm(A[:, k].reshape(stack, order="F"), 2)) ** 2
                    for k in range(shape[1]))))
        out.append(worst * (1 + 1e-10) + 1e-300)
    return out


#: Above this size of the second derivative's SX graph the centred form of rho is not tried.
CENTRED_MAX_INSTRUCTIONS = 120_000


def _centered_lipschitz(b, z, Jh, G, balls, s_grid, direct: list[float | None]
                        ) -> list[float | None]:
    """The smaller of the direct enclosure of sup ||dh/dz|| over the ball and a centred form.

    Centred form (the mean value theorem applied to dh/dz along the segment from 0):
    dh/dz(z) = dh/dz(0) + sum_k H_k(xi) z_k with H_k = d(dh/dz)/dz_k, and by Cauchy-Schwarz
    ||sum_k H_k z_k||_2 <= sqrt(sum_k ||H_k||_2^2) ||z||, so on ||z|| <= s

        sup ||dh/dz|| <= sup_t ||dh/dz(0)||_2 + s sup_box sqrt(sum_k ||H_k||_2^2).

    Both are certified; the centred one is tight at small s (its first term is the exact
    linearisation, enclosed over t only). It is tried at the smallest radius first and kept
    for the whole grid only where it is the smaller; it is skipped when the second derivative
    has more than :data:`CENTRED_MAX_INSTRUCTIONS` SX instructions (the paper's vehicle: about
    1.9e5, and its 11-station cross-flow makes the centred form no tighter there).
    """
    GH = b.fn("d2h_dz2", [z], ca.vec(ca.jacobian(ca.vec(Jh), z)))
    if GH.n_instructions() > CENTRED_MAX_INSTRUCTIONS:
        return direct
    zero = [[*b.time_blocks(), Block.fixed("z", np.zeros(18))]]
    d0 = _certified_matrix_norms(G, zero, (6, 18), pieces=256)[0]
    if d0 is None:
        return direct

    def centred(k_sets):
        hs = _certified_matrix_norms(GH, [balls[k] for k in k_sets], (108, 18),
                                     pieces=16, stack=(6, 18))
        return [None if hv is None else _up_sum(d0, float(s_grid[k]) * hv)
                for k, hv in zip(k_sets, hs, strict=True)]

    first = centred([0])[0]
    if first is None or (direct[0] is not None and first >= direct[0]):
        return direct
    cen = [first, *centred(list(range(1, len(s_grid))))]
    return [c if d is None else d if c is None else min(c, d)
            for c, d in zip(cen, direct, strict=True)]


def _up_sum(a: float, b: float) -> float:
    """a + b rounded up (one rounding: a relative 2 eps suffices)."""
    return (a + b) * (1 + 4 * np.finfo(float).eps)


def rho_curve(ctx: BoundContext, _shared: None, est: RhoEstimate) -> Curve:
    """rho(s) certified on the estimate's grid: over the trajectory set the largest of the
    trajectories' bounds, L(s) + c_u, made nondecreasing; no bound (None) when one
    trajectory has none or certification was not asked for."""
    if not ctx.settings.certify:
        return Curve("rho", est.s, est.values, None, dominant=est.dominant,
                     note=f"{RHO_NOTE}; bound not requested (--no-certify)")
    parts = [_rho_parts(ctx, traj, est.s) for traj in ctx.problem.trajectories]
    per_traj = []
    missing = []
    for pt in parts:
        if pt.update_law is None or any(v is None or not math.isfinite(v)
                                        for v in pt.lipschitz):
            missing.append(pt.trajectory)
            continue
        per_traj.append(np.asarray(pt.lipschitz, float) + pt.update_law)
    note = RHO_NOTE
    if missing:
        note += ("; not certified: interval arithmetic gave no finite bound on trajectory " +
                 ", ".join(f"`{m}`" for m in missing))
        return Curve("rho", est.s, est.values, None, dominant=est.dominant, note=note)
    bound = np.maximum.accumulate(np.maximum.reduce(per_traj))
    # the estimate is attained: a bound below it would be a bug of the first order
    if np.any(est.values > bound * (1 + 1e-9)):
        raise RuntimeError(f"rho: certified bound {bound} below the attained estimate "
                           f"{est.values} (a bug: please report it)")
    lip = max(max(cast(float, v) for v in pt.lipschitz) for pt in parts)
    cu = max(cast(float, pt.update_law) for pt in parts)
    note += (f"; bound: {parts[0].how}; at s = R_op: sup ||dh/dz|| <= {lip:.4g}, "
             f"c_u = {cu:.4g}")
    return Curve("rho", est.s, est.values, bound, dominant=est.dominant, note=note)


def report_rho(ctx: BoundContext, _shared: None, figures: dict) -> dict:
    return {"rho_dominant": figures["rho"].dominant}


def through_s_dot(problem) -> bool:
    """rho depends on the gains through S_dot, whatever the problem."""
    return True
