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

from auvsym.control import network as nn
from auvsym.control.rise_nn import gain_vector
from auvsym.verify import lift
from auvsym.verify import taylor as tm
from auvsym.verify.bounds import (
    GAINS_SIZE,
    BoundContext,
    Builder,
    gains_block,
    joint_domain,
    kappa,
    lift_blocks,
    set_horizon,
    weight_blocks,
    z_syms,
)
from auvsym.verify.figures import Curve
from auvsym.verify.interval_norms import (
    TIME_PIECES,
    interval_matrix_norm,
    norm_up,
    piecewise_matrix_norms,
    round_up,
)
from auvsym.verify.sampling import (
    Block,
    Domain,
    chunk_for,
    local_max,
    local_objective,
    local_problem,
    sample_domain,
    split_point,
)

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


#: Times (evenly over the sampled window) at which dh/dz(0) seeds the structured starts of
#: :func:`estimate_rho`, besides the times of the best samples.
SEED_TIMES = 24
#: Fractions of a ball's radius at which the structured starts are placed.
SEED_FRACTIONS = (1.0, 0.6, 0.3)
#: Right-singular vectors of each seed Jacobian that give starts.
SEED_VECTORS = 2


def _structured_starts(ctx: BoundContext, b, F, cols, nrm, rad, s_grid, rng
                       ) -> list[list[np.ndarray]]:
    """Per ball radius s_j, candidate points (columns like ``cols``) where ||N_tilde|| /
    ||z|| is likely large: z = +- f s v for the top right-singular vectors v of dh/dz (h =
    S_dot + e2, the weight-free part) at z = 0 and at z = s v_1 (a step of the power
    iteration inside the ball), at the times and parameters of :data:`SEED_TIMES` even times
    and of the best samples, for the fractions :data:`SEED_FRACTIONS`; the weights those of
    the ball's best sample. Every point lies in the ball and the weight balls (as sampled)."""
    es = ctx.problem.error_system
    z = z_syms()
    g = ca.DM(gain_vector(ctx.gains))
    h = es.S_function(z[0:6], z[6:12], z[12:18], b.jet, g)[1] + z[6:12]
    J = b.fn("dh_dz_seed", [z], ca.jacobian(h, z))
    t_lo, t_hi = float(np.min(cols[0])), float(np.max(cols[0]))
    top = np.argsort(nrm)[::-1][:8]
    n_even = SEED_TIMES
    ts = np.concatenate([np.linspace(t_lo, t_hi, n_even), cols[0][0, top]])
    pick = np.concatenate([rng.integers(0, cols[1].shape[1], n_even), top])
    ps = cols[1][:, pick]
    k = ts.size

    def top_vectors(Zs):
        Jm = J.map(k)
        out = np.asarray(Jm(ts[None, :], ps, Zs))  # (6, 18 k)
        vs = []
        for i in range(k):
            Ji = out[:, 18 * i:18 * (i + 1)]
            if not np.all(np.isfinite(Ji)):
                vs.append(np.zeros((18, SEED_VECTORS)))
                continue
            vs.append(np.linalg.svd(Ji)[2][:SEED_VECTORS].T)
        return np.stack(vs)  # (k, 18, SEED_VECTORS)

    v0 = top_vectors(np.zeros((18, k)))
    per_ball: list[list[np.ndarray]] = []
    for s in s_grid:
        inside = np.flatnonzero(rad <= s)
        if inside.size == 0:
            per_ball.append([])
            continue
        w_best = inside[int(np.argmax(nrm[inside]))]
        v1 = top_vectors(s * v0[:, :, 0].T)
        dirs = np.concatenate([v0, v1], axis=2)  # (k, 18, 2 SEED_VECTORS)
        zs, idx = [], []
        for f in SEED_FRACTIONS:
            for sign in (1.0, -1.0):
                for j in range(dirs.shape[2]):
                    d = dirs[:, :, j].T  # (18, k)
                    nd = np.maximum(np.linalg.norm(d, axis=0), 1e-300)
                    zs.append(sign * f * s * (1 - 1e-12) * d / nd)
                    idx.append(np.arange(k))
        Z = np.hstack(zs)
        ii = np.concatenate(idx)
        m = Z.shape[1]
        cand = [ts[None, ii], ps[:, ii], Z,
                *[np.repeat(c[:, w_best:w_best + 1], m, axis=1) for c in cols[3:]]]
        per_ball.append(cand)
    return per_ball


def estimate_rho(ctx: BoundContext, _shared: None) -> RhoEstimate:
    """rho(s) on a grid up to R_op: estimates of sup ||N_tilde|| / ||z|| (nondecreasing).

    One sampling pass serves every grid point: z is drawn with its radius uniform in
    [0, R_op] (so the small balls are populated too), and the sample with ||z|| <= s_j
    count for rho(s_j). Structured candidates join them (:func:`_structured_starts`: the
    top singular directions of dh/dz, at the ball's radius and fractions of it); then local
    maximisation inside each ball from its best samples and its best structured candidates.
    Every value is attained: N_tilde evaluated at a point of the ball and the weight balls.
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
        b = Builder(problem, traj)
        z = z_syms()
        W = ca.SX.sym("W", c.n_W)
        V = ca.SX.sym("V", c.n_V)
        Wm, Vm = ca.reshape(W, *c.W_shape), ca.reshape(V, *c.V_shape)
        g = ca.SX.sym("gains", GAINS_SIZE)
        Nt = es.N_tilde_function(z[0:6], z[6:12], z[12:18], Wm, Vm, b.jet, g)
        ratio = Nt / ca.sqrt(ca.sumsqr(z) + 1e-300)
        F = b.fn("rho", [z, W, V, g], ratio)
        blocks = [*b.time_blocks(), Block.ball("z", 18, R), *weight_blocks(problem),
                  gains_block(ctx)]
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
        seeded = (_structured_starts(ctx, b, F, cols, nrm, rad, s_grid, rng)
                  if settings.multistart > 0 else [[] for _ in s_grid])
        for j, s in enumerate(s_grid):
            inside = np.flatnonzero(rad <= s)
            if inside.size == 0:
                continue
            best = inside[np.argsort(nrm[inside])[::-1][:per_start]]
            dom_j = Domain((*blocks[:2], Block.ball("z", 18, s), *blocks[3:]))
            cand = float(nrm[best[0]])
            arg = [col[:, best[0]] for col in cols]
            starts = [[col[:, i] for col in cols] for i in best]
            if seeded[j]:
                Ys = ctx.evaluator.evaluate(F, seeded[j])
                ns = np.sqrt(np.sum(Ys**2, axis=0))
                ns = np.where(np.isfinite(ns), ns, -np.inf)
                order = np.argsort(ns)[::-1]
                if ns[order[0]] > cand:
                    cand = float(ns[order[0]])
                    arg = [col[:, order[0]] for col in seeded[j]]
                # the best few, from distinct seeds (time, parameter) where possible
                chosen: list[int] = []
                seen: set[float] = set()
                for i in order:
                    key = float(seeded[j][0][0, i])
                    if key in seen or not np.isfinite(ns[i]):
                        continue
                    seen.add(key)
                    chosen.append(int(i))
                    if len(chosen) >= SEED_STARTS:
                        break
                starts += [[col[:, i] for col in seeded[j]] for i in chosen]
            if settings.multistart > 0:
                objf = local_problem(F, dom_j, evaluator=ctx.evaluator)
                for st in starts:
                    x = local_max(objf, dom_j, st)
                    pt = split_point(x, dom_j)
                    v = float(np.linalg.norm(np.asarray(F(*pt))))
                    if np.isfinite(v) and v > cand:
                        cand, arg = v, pt
            if cand > vals[j]:
                vals[j] = cand
                if j == len(s_grid) - 1:
                    dominant = _rho_dominant(problem, traj, gains, arg, cand)
    return RhoEstimate(s_grid, np.maximum.accumulate(vals), dominant)


#: Local maximisations per ball started from the structured candidates.
SEED_STARTS = 4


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
    """One trajectory's certified pieces of rho(s): the bounds L(s) of ||h(z)|| / ||z|| for the
    weight-free part h(z) = S_dot + e2 on the grid (None where interval arithmetic gave none)
    and the constant of the update-law terms (None when the sups it needs are not
    certified)."""

    trajectory: str
    lipschitz: list[float | None]
    update_law: float | None
    how: str
    t_domain: str = ""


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
    k1, l1 = kappa(c.Gamma1)
    k2, l2 = kappa(c.Gamma2)
    return update_law_coefficient(k1 * l1, k2 * l2, c.W_B, c.V_B, c.W_shape[0] - 1, g1, g01)


def update_law_coefficient(kl1: float, kl2: float, W_B: float, V_B: float, n2: int,
                           g1: float, g01: float) -> float:
    """c_u of :func:`update_law_constant` from its pieces, ``kl_i`` = kappa_i
    lambda_max(Gamma_i) (linear in them: the design search uses that)."""
    d1 = nn.LOGISTIC_D1_MAX
    return kl1 * d1 * math.sqrt(V_B) * math.sqrt(n2 + 1) * g1 + kl2 * d1 * d1 * W_B * g01


def _rho_parts(ctx: BoundContext, traj, s_grid) -> RhoBoundParts:
    """Certified pieces of rho on one trajectory: L(s) >= sup ||h(z)|| / ||z|| over the ball
    by :func:`_h_ratio_bounds`, and the update-law constant c_u, whose sups of
    ||gamma_d_dot|| and ||gamma_d|| ||gamma_d_dot|| come from interval arithmetic too."""
    problem, settings = ctx.problem, ctx.settings
    es = problem.error_system
    g = ca.DM(gain_vector(ctx.gains))
    b = Builder(problem, traj)
    z = z_syms()
    S_dot = es.S_function(z[0:6], z[6:12], z[12:18], b.jet, g)[1]
    h = S_dot + z[6:12]
    # every t >= 0 when h's sinusoids of t lift to angles (then every derivative of h in z
    # lifts too: each enclosure below refuses to fall back to [0, T] on its own)
    all_time = lift.lifts(b.fn("h", [z], h), 0)
    lips, how_h = _h_ratio_bounds(b, z, h, s_grid, all_time)
    gd, gdd = nn.gamma_d(b.jet), nn.gamma_d_dot(b.jet)
    tb = b.time_blocks()
    c1 = b.certify(b.fn("gamma_d_dot", [], gdd), tb, settings, components=False)
    c01 = b.certify(b.fn("g0g1", [], ca.norm_2(gd) * ca.norm_2(gdd)), tb, settings,
                    components=False)
    g1, g01 = c1.upper, c01.upper
    cu = None if g1 is None or g01 is None else update_law_constant(problem, g1, g01)
    t_domain = joint_domain([lift.ALL_TIME if all_time else lift.horizon_domain(traj.horizon),
                             c1.t_domain, c01.t_domain])
    how = (f"{how_h}; plus the update-law terms <= c_u ||e2|| (closed form through kappa, "
           "lambda_max(Gamma), the radii and the certified sups of ||gamma_d_dot|| and "
           "||gamma_d|| ||gamma_d_dot||)")
    return RhoBoundParts(traj.name, lips, cu, how, t_domain)



#: The blocks of z = [e1; e2; r] (the second-order form bounds its terms block by block).
_Z_BLOCKS = (slice(0, 6), slice(6, 12), slice(12, 18))

#: SX operations of which every composition is C-infinity wherever its interval enclosure is
#: finite (a pole, the edge of a domain, gives an infinite enclosure of some derivative).
#: A graph with any other operation (fabs, sign, fmin, if_else, comparisons, ...) may have
#: a derivative that jumps, which AD differentiates as if it did not: the second-order form
#: is not used on it.
_SMOOTH_OPS = frozenset(
    getattr(ca, f"OP_{n}") for n in (
        "CONST", "INPUT", "OUTPUT", "PARAMETER", "ADD", "SUB", "MUL", "DIV", "NEG", "SQ",
        "TWICE", "INV", "SIN", "COS", "TAN", "EXP", "LOG", "SQRT", "POW", "CONSTPOW", "TANH",
        "SINH", "COSH", "ATAN", "ASIN", "ACOS", "ERF", "ATAN2", "EXPM1", "LOG1P", "ASINH",
        "ACOSH", "ATANH")
    if hasattr(ca, f"OP_{n}"))


def is_smooth(F: ca.Function) -> bool:
    """True when the SX Function uses only the operations of :data:`_SMOOTH_OPS`."""
    return all(F.instruction_id(k) in _SMOOTH_OPS for k in range(F.n_instructions()))


#: Radii of the balls the enclosures are taken over: the grid's and this many equal steps up
#: to its largest radius (the radial integrals of :func:`_h_ratio_bounds` sum over them).
RADIAL_STEPS = 48
#: The same for the second derivative (a larger graph, so fewer radii).
RADIAL_STEPS_SECOND = 12


def _radial_weights(radii: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray, int]:
    """The partition tau_j = radii_j / s of [0, 1] (radii_j <= s, the last one s) and its
    weights: int dtau and int (1 - tau) dtau over [tau_(j-1), tau_j]. Returns them and how
    many radii they use (the first ones)."""
    n = int(np.searchsorted(radii, s * (1 + 1e-12), side="right"))
    if n == 0 or radii[n - 1] < s:
        raise ValueError(f"rho: the radius {s} is not among the radii of the enclosures")
    tau = radii[:n] / s
    tau[-1] = 1.0
    prev = np.concatenate([[0.0], tau[:-1]])
    w1 = tau - prev
    w2 = w1 * (1.0 - 0.5 * (tau + prev))  # int (1 - tau) dtau, without cancellation
    return w1, w2, n


def _h_ratio_bounds(b, z, h, s_grid, all_time: bool = False
                    ) -> tuple[list[float | None], str]:
    """Certified L(s) >= sup ||h(z)|| / ||z|| over ||z|| <= s, t and p, for each s of the grid,
    with h(0) = 0 (h = S_dot + e2). Both forms below are evaluated on each of
    :data:`TIME_PIECES` pieces of the time block (t is the same along a segment from 0 to z),
    the parameter box whole, and the smaller is kept per piece; L(s) is the largest over the
    pieces. With 0 = tau_0 < tau_1 < ... < tau_n = 1 and r_j >= tau_j s the radii of
    balls over which the derivatives are enclosed (the box [-r_j, r_j]^18 holds the ball):

    - Mean value along the segment: h(z) = int_0^1 dh/dz(tau z) z dtau, and tau z lies in the
      ball of radius tau_j s for tau <= tau_j, so ||h(z)|| / ||z|| <= sum_j (tau_j -
      tau_(j-1)) L1(r_j) with L1(r) >= sup ||dh/dz||_2 over the ball of radius r: the
      smaller of the enclosures over the box [-r, r]^18 and over the 18 boxes of
      :func:`_cover_norms` (at :data:`COVER_STEPS` radii; a radius between uses the next
      one up).
    - Second order (only when h is smooth, :func:`is_smooth`, linear in r, and the graph is
      small, :data:`CENTRED_MAX_INSTRUCTIONS`): h(z) = A0 z + int_0^1 (1 - tau) d2h(tau z)[z,
      z] dtau with A0 = dh/dz(0), so ||h(z)|| / ||z|| <= ||A0||_2 + s sum_j int_(tau_(j-1))^
      (tau_j) (1 - tau) dtau lambda(r_j), where ||d2h(xi)[z, z]|| <= lambda(r) ||z||^2 on the
      ball of radius r: the smaller of two bounds, block by block (e1, e2, r: ||d2h_ab[x,
      y]|| <= c_ab ||x|| ||y|| with c_ab >= ||mat(d2h_ab)||_2, mat: 6 x (n_a n_b), since
      ||x (x) y|| = ||x|| ||y||; d2h_rr = 0; then lambda_max of the symmetric 3 x 3 matrix
      of the c_ab), and row by row (|z^T H_i z| <= ||H_i||_2 ||z||^2 for the Hessian H_i of
      h_i, so sqrt(sum_i ||H_i||_2^2)). A0 is enclosed over time only.

    Per piece also the ball Taylor models of h (:func:`_taylor_bounds`) and the attitude
    split (:func:`_split_bounds`: h = f(theta) + g(theta, y), theta the attitude errors).

    Every matrix norm is bounded by :func:`interval_matrix_norm` of an interval enclosure.
    ``all_time``: every enclosure over every t >= 0, the time block lifted to angles
    (:func:`piecewise_matrix_norms`); else over the time block as it is.
    """
    s_grid = np.asarray(s_grid, float)
    smax = float(np.max(s_grid))
    radii = np.unique(np.concatenate([s_grid, smax * np.arange(1, RADIAL_STEPS + 1)
                                      / RADIAL_STEPS]))
    # boxes a little wider than the radii: tau z stays inside whatever the rounding of tau_j
    balls = [[*b.time_blocks(), Block.ball("z", 18, float(r) * (1 + 1e-12))] for r in radii]
    Jh = ca.jacobian(h, z)
    G = b.fn("dh_dz", [z], ca.vec(Jh))
    enc = piecewise_matrix_norms(G, balls, [(6, 18, None)], all_time=all_time)
    L1 = [None if e is None else e[0] for e in enc]
    # a tighter cover of the ball at fewer radii: at most one |z_i| exceeds r / sqrt(2), so
    # the ball lies in the union over i of the boxes with |z_i| <= r and every other
    # |z_j| <= r / sqrt(2); a ball of radius r_j lies in the cover of any radius >= r_j
    radii_c = np.unique(np.concatenate([s_grid, smax * np.arange(1, COVER_STEPS + 1)
                                        / COVER_STEPS]))
    cover = _cover_norms(G, b.time_blocks(), radii_c, all_time)
    for j, r in enumerate(radii):
        k = int(np.searchsorted(radii_c, r))  # the first cover radius >= r
        ck = cover[k] if k < len(radii_c) else None
        if ck is not None:
            d = L1[j]
            L1[j] = ck if d is None else np.minimum(d, ck)
    second = None
    if is_smooth(G):
        radii2 = np.unique(np.concatenate([s_grid, smax * np.arange(
            1, RADIAL_STEPS_SECOND + 1) / RADIAL_STEPS_SECOND]))
        second = _second_order(b, z, Jh, radii2, all_time)
    # the forms are combined piece by piece only where their pieces are the same sets: over
    # [0, T] always (they split t); for all t >= 0 they split the first lifted angle of
    # each form's own function, which must be the one of h's lift (the Taylor models' and
    # the split's reference); a form whose first angle differs is taken at its largest
    # value over the pieces (sound for every piece)
    ref = _first_angle(b.fn("h_taylor", [z], h), all_time)
    g_same = ref is not None and _first_angle(G, all_time) == ref
    h_same = g_same and (second is None or second[2] == ref)
    bests: list[np.ndarray | None] = []
    for s in s_grid:
        w1, _, n = _radial_weights(radii, float(s))
        if any(v is None for v in L1[:n]):
            first = None
        else:
            first = _aligned(round_up(np.einsum("j,jp->p", w1, np.array(L1[:n]))), g_same)
        best = first
        if second is not None:
            a0, lam2, _ = second
            _, w2, n2 = _radial_weights(radii2, float(s))
            if all(v is not None for v in lam2[:n2]):
                lam = np.einsum("j,jp->p", w2, np.array(lam2[:n2]))
                so = _aligned(round_up(a0 + round_up(float(s) * lam)), h_same)
                best = so if best is None else np.minimum(best, so)
        bests.append(best)
    split = _split_bounds(b, z, h, s_grid, all_time, existing=bests)
    if split is not None:  # the second-order model below stops where it no longer wins
        bests = [sp if bt is None else np.minimum(bt, sp) for bt, sp in zip(bests, split,
                                                                              strict=True)]
    taylor = _taylor_bounds(b, z, h, s_grid, all_time, existing=bests)
    out: list[float | None] = []
    for j_s, best in enumerate(bests):
        if taylor is not None:  # inf on the pieces where the model was refused
            tb = taylor[j_s]
            best = tb if best is None else np.minimum(best, tb)
        out.append(None if best is None or not np.all(np.isfinite(best))
                   else float(np.max(best)) * (1 + 1e-10))
    how = ("||h(z)|| / ||z|| (h = S_dot + e2, h(0) = 0) by the mean value theorem along the "
           "segment from 0 to z, sum_j (tau_j - tau_(j-1)) sup ||dh/dz||_2 over the balls of "
           f"radius tau_j s ({RADIAL_STEPS} radial steps up to R_op), dh/dz enclosed over "
           "[-r, r]^18 and over a cover of the ball by 18 boxes (one |z_i| <= r, the others "
           f"<= r / sqrt 2), {TIME_PIECES} pieces of the time block, the parameter box whole; "
           "||A||_2 <= min(||M||_2, ||A_mid||_2 + ||A_rad||_2) for |A| <= M, |A - A_mid| <= "
           "A_rad")
    if second is not None:
        how += ("; per piece the smaller of that and the second-order form ||dh/dz(0)||_2 + "
                "s sum_j int (1 - tau) dtau lambda(tau_j s), lambda bounding the second "
                "derivative of h block by block (e1, e2, r; h is linear in r) and row by row")
    if split is not None:
        how += ("; per piece also the attitude split: h = f(theta) + g(theta, y) with theta "
                "the attitude errors e1[3:6], f(theta) = h(theta, 0) by its ball Taylor "
                "models, g by second-order ball Taylor models in y alone over cells (time "
                "ranges times boxes of theta, refined where the bound is largest), "
                "||h|| / ||z|| <= sqrt(L_f^2 + G^2)")
    if taylor is not None:
        how += ("; per piece also the ball Taylor models of h (verify/taylor.py: every node of "
                "h's graph as c + a^T z + q, |q| <= Q ||z||^2 on the ball ||z|| <= s, or as c + "
                "a^T z + z^T B z + r, |r| <= R ||z||^3; sign(u) * w * u rewritten as w * |u|), "
                "||h(z)|| / ||z|| <= ||[A]||_2 + s ||Q||_2, or <= min(||[A]||_2 + s N_B, the "
                "joint norm of [A, s M]) + s^2 ||R||_2")
    return out, how


def _taylor_bounds(b, z, h, s_grid, all_time: bool = False, pieces: int = TIME_PIECES,
                   existing: list[np.ndarray | None] | None = None
                   ) -> list[np.ndarray] | None:
    """Per s of the grid, per time piece, a bound of sup ||h(z)|| / ||z|| over the ball of
    radius s by the ball Taylor model of h (:mod:`.taylor`, :func:`.taylor.ratio_bounds`):
    inf on the pieces where the model was refused; None when it does not apply at all (an
    operation without a rule, or ``all_time`` and h does not lift). The pieces are those of
    :func:`piecewise_matrix_norms` (the first coordinate of the time block, or of the
    lifted angles with ``all_time``). Both models are evaluated: the first-order one
    (:class:`.taylor.BallTaylor`) at every radius, the second-order one
    (:class:`.taylor.SecondOrderTaylor`, costlier) radius by radius upwards until it no
    longer beats ``existing`` (the other bounds, per radius and piece, None where there are
    none) at the next radius on any piece (a shortcut only: every value kept is a bound).
    Both rest on h(0, w) = 0 for every w (S(0) = 0 for every jet, so also for the jets of
    the lifted angles): the models carry c(w) = h(0, w) exactly, so h(z, w) = a^T z + ...
    with no constant term, whatever the width of the enclosure [c]."""
    dense = _dense_input(b, b.fn("h_taylor", [z], h), 18, all_time)
    if dense is None:
        return None
    G, n_w, lo, hi = dense
    try:
        model = tm.BallTaylor(G, slice(n_w, n_w + 18))
    except (NotImplementedError, ValueError, RuntimeError):
        return None
    L, H = _time_pieces(lo, hi, pieces)
    k = len(s_grid)
    # the radii a little above the grid's (as for the other enclosures)
    radii = np.repeat(np.asarray(s_grid, float) * (1 + 1e-12), pieces)
    enc = model.evaluate(np.tile(L, k), np.tile(H, k), radii)
    bound = tm.ratio_bounds(enc, radii, interval_matrix_norm)
    out = [bound[i * pieces:(i + 1) * pieces] for i in range(k)]
    # the second-order model, one radius at a time (its B is n x n per column)
    second = tm.SecondOrderTaylor(G, slice(n_w, n_w + 18))
    for i in np.argsort(s_grid):
        r_i = radii[i * pieces:(i + 1) * pieces]
        enc2 = second.evaluate(L, H, r_i)
        b2 = tm.second_order_ratio_bounds(enc2, r_i, interval_matrix_norm)
        out[i] = np.minimum(out[i], b2)
        up = [j for j in range(k) if s_grid[j] > s_grid[i]]
        if existing is not None and up:
            nxt = existing[min(up, key=lambda j: s_grid[j])]
            if nxt is not None and not np.any(b2 < nxt):
                break
    return out


def _dense_input(b, F, n_z: int, all_time: bool):
    """F(t, p, v) (v in R^n_z) as a Function of one dense input x = [w; v] for the Taylor
    models, w the time block (or, with ``all_time``, the angles its sinusoids lift to) and
    the parameters: (G, len(w), lo, hi) with [lo, hi] the box of x (zeros for v); None when
    ``all_time`` and F does not lift."""
    blocks = [*b.time_blocks(), Block.ball("v", n_z, 1.0)]
    if all_time:
        lifted, first, _split, domain, _factor = lift_blocks(F, blocks)
        if domain != lift.ALL_TIME:
            return None
        if first and first[0].name == "angles":
            F = lifted
            blocks = [first[0], *blocks[1:]]
    x = ca.SX.sym("x", sum(bl.size for bl in blocks))
    args, j = [], 0
    for bl in blocks:
        args.append(x[j : j + bl.size])
        j += bl.size
    G = ca.Function("G", [x], [F(*args)])
    boxes = [bl.box() for bl in blocks[:-1]]
    lo = np.concatenate([bx[0] for bx in boxes] + [np.zeros(n_z)])
    hi = np.concatenate([bx[1] for bx in boxes] + [np.zeros(n_z)])
    return G, j - n_z, lo, hi


def _time_pieces(lo, hi, pieces: int):
    """``pieces`` columns of the box [lo, hi] that split its first coordinate evenly and
    cover it (the pieces of :func:`piecewise_matrix_norms`)."""
    L = np.repeat(lo[:, None], pieces, axis=1)
    H = np.repeat(hi[:, None], pieces, axis=1)
    edges = np.linspace(lo[0], hi[0], pieces + 1)
    edges[0], edges[-1] = lo[0], hi[0]
    L[0], H[0] = edges[:-1], edges[1:]
    return L, H


#: The coordinates of z split off by :func:`_split_bounds`: the attitude errors e1[3:6], the
#: only ones h is not polynomial in (they enter through J(eta), eta = eta_d - e1; with them
#: at 0 the remainder of the second-order model nearly vanishes). Any choice would be sound.
SPLIT_COORDS = (3, 4, 5)
#: Boxes per split coordinate of the initial cover of [-s, s]^3 in :func:`_split_bounds`,
#: and of the cheaper cover that decides whether to refine at all.
SPLIT_GRID = 5
SPLIT_PROBE = 3
#: Rounds of refinement of :func:`_split_bounds` per radius, and the cells refined per round.
SPLIT_ROUNDS = 3
SPLIT_REFINE = 8
#: No refinement at a radius where the first cover's bound is above this many times the
#: other bounds (:func:`_split_bounds`).
SPLIT_SKIP = 1.25


def _dist2_down(lo, hi) -> float:
    """The squared distance from 0 to the box [lo, hi], rounded down (a sum of three
    squares: a relative 1e-12 covers its roundings)."""
    return float(np.sum(np.maximum(0.0, np.maximum(lo, -hi)) ** 2)) * (1 - 1e-12)


def _split_bounds(b, z, h, s_grid, all_time: bool = False, pieces: int = TIME_PIECES,
                  existing: list[np.ndarray | None] | None = None
                  ) -> list[np.ndarray] | None:
    """Per s of the grid, per time piece, a bound of sup ||h(z)|| / ||z|| over the ball of
    radius s with the attitude errors theta = z[SPLIT_COORDS] split off (y the other 15
    coordinates): h(z) = f(theta) + g(theta, y), f(theta) = h(theta, 0), g = h - f, so
    that f(0) = 0 and g(theta, 0) = 0 for every theta (exactly, as real functions).

    - ||f(theta)|| <= L_f ||theta|| on each time piece: the ball Taylor models of f on the
      3-ball of radius s (||theta|| <= ||z||), the smaller of the first- and second-order
      ratio bounds;
    - cells: a time range (consecutive pieces, the exact union of their boxes) times a box
      Theta of theta. For theta in Theta, ||y|| <= s_c = sqrt(s^2 - d^2) with d the distance
      from 0 to Theta, and ||g(theta, y)|| <= G_c ||y|| by the second-order ball Taylor model
      of g in y alone (the ball of radius s_c), theta an interval input in Theta like time:
      where g is not polynomial, theta is confined to a small box and the remainders (of the
      order of the rotations' third derivatives times the velocity terms) shrink with it;
    - so on a piece of the cell's time range ||h|| / ||z|| <= (L_f ||theta|| + G_c ||y||) /
      sqrt(||theta||^2 + ||y||^2) <= sqrt(L_f^2 + G_c^2) (Cauchy-Schwarz), and the bound
      of a piece is the largest over the cells whose time range holds it.

    The cells start as the whole time block times the SPLIT_GRID^3 boxes of [-s, s]^3 (which
    holds every theta of the ball; the boxes that certainly miss the ball are left out);
    then, SPLIT_ROUNDS times, each of the SPLIT_REFINE cells of largest bound is replaced by
    two halves, along time or along its box's longest edge, whichever pair has the smaller
    larger bound (both pairs cover the cell: the choice only affects tightness). Where the
    cover by SPLIT_PROBE^3 boxes is above SPLIT_SKIP times the largest of ``existing`` (the
    other bounds per radius and piece) that cover is kept as it is (a shortcut only).

    f and g are lifted together; when that lift's first angle (the one the pieces split) is
    not the one of h's own lift (:func:`_taylor_bounds`), its pieces are not the other
    bounds' pieces and each piece gets the largest bound over the pieces.
    inf where a model was refused, None when the models do not apply (as
    :func:`_taylor_bounds`)."""
    th = list(SPLIT_COORDS)
    ys = [i for i in range(18) if i not in th]
    # v = [theta; y]: z_i = v[order.index(i)]
    order = th + ys
    v = ca.SX.sym("v", 18)
    z_of_v = ca.vertcat(*[v[order.index(i)] for i in range(18)])
    h_v = ca.substitute(h, z, z_of_v)
    f_v = ca.substitute(h_v, v[3:18], ca.SX.zeros(15))
    # g and f in one Function, so that they are lifted to the same angles (their pieces
    # are combined below)
    F_split = b.fn("h_split", [v], ca.vertcat(h_v - f_v, f_v))
    dense = _dense_input(b, F_split, 18, all_time)
    if dense is None:
        return None
    same_pieces = True
    if all_time:
        mine = lift.lift_time(F_split, 0).groups
        theirs = lift.lift_time(b.fn("h_taylor", [z], h), 0).groups
        same_pieces = (bool(mine) and bool(theirs) and mine[0].base is not None
                       and mine[0].base == theirs[0].base)
    G, nw, lo, hi = dense
    x = ca.SX.sym("x", G.nnz_in(0))
    gx = G(x)
    try:
        # g: the ball is y, theta an interval input; f: the ball is theta (y is 0 in lo, hi)
        g2 = tm.SecondOrderTaylor(ca.Function("g", [x], [gx[0:6]]), slice(nw + 3, nw + 18))
        Gf = ca.Function("f", [x], [gx[6:12]])
        f1 = tm.BallTaylor(Gf, slice(nw, nw + 3))
        f2 = tm.SecondOrderTaylor(Gf, slice(nw, nw + 3))
    except (NotImplementedError, ValueError, RuntimeError):
        return None
    Lp, Hp = _time_pieces(lo, hi, pieces)
    n = SPLIT_GRID
    out: list[np.ndarray] = []
    for s in np.asarray(s_grid, float):
        r = float(s) * (1 + 1e-12)  # a little above the radius, as the other enclosures
        rf = np.full(pieces, r)
        lf = np.minimum(tm.ratio_bounds(f1.evaluate(Lp, Hp, rf), rf, interval_matrix_norm),
                        tm.second_order_ratio_bounds(f2.evaluate(Lp, Hp, rf), rf,
                                                     interval_matrix_norm))

        def evaluate(cells, r=r):
            """G_c of each cell (t0, t1, blo, bhi): pieces t0 .. t1 - 1, theta in the box."""
            cl = np.stack([Lp[:, c[0]] for c in cells], axis=1)
            ch = np.stack([Hp[:, c[1] - 1] for c in cells], axis=1)
            sy = np.empty(len(cells))
            for k, (_t0, _t1, blo, bhi) in enumerate(cells):
                cl[nw:nw + 3, k], ch[nw:nw + 3, k] = blo, bhi
                sy[k] = math.sqrt(max(r * r - _dist2_down(blo, bhi), 0.0)) * (1 + 1e-12)
            return tm.second_order_ratio_bounds(g2.evaluate(cl, ch, sy), sy,
                                                interval_matrix_norm)

        def value(cell, g, lf=lf):
            return math.hypot(float(np.max(lf[cell[0]:cell[1]])), float(g))

        def cover(m, r=r):
            """The m^3 boxes of [-r, r]^3 that may meet the ball, over the whole time."""
            edges = np.linspace(-r, r, m + 1)
            edges[0], edges[-1] = -r, r
            cells = []
            for idx in np.ndindex(*(m,) * 3):
                blo = np.array([edges[i] for i in idx])
                bhi = np.array([edges[i + 1] for i in idx])
                if _dist2_down(blo, bhi) < r * r:
                    cells.append((0, pieces, blo, bhi))  # else certainly no point of the ball
            return cells

        rounds = SPLIT_ROUNDS
        ex = None if existing is None else existing[len(out)]
        cells = []
        if ex is not None and np.all(np.isfinite(ex)):
            cells = cover(SPLIT_PROBE)
            gs = list(evaluate(cells))
            first = max(value(c, g) for c, g in zip(cells, gs, strict=True))
            if first > SPLIT_SKIP * float(np.max(ex)):
                rounds = 0
        if rounds or not cells:
            cells = cover(n)
            gs = list(evaluate(cells))
        for _ in range(rounds):
            vals = [value(c, g) for c, g in zip(cells, gs, strict=True)]
            if not np.all(np.isfinite(vals)):
                break
            worst = list(np.argsort(vals)[::-1][:SPLIT_REFINE])
            kids = []
            for i in worst:
                t0, t1, blo, bhi = cells[i]
                tm_ = (t0 + t1) // 2
                j = int(np.argmax(bhi - blo))
                mid = 0.5 * (blo[j] + bhi[j])
                bhi_a, blo_b = bhi.copy(), blo.copy()
                bhi_a[j], blo_b[j] = mid, mid
                by_t = ([(t0, tm_, blo, bhi), (tm_, t1, blo, bhi)] if t1 - t0 > 1 else [])
                by_th = [(t0, t1, blo, bhi_a), (t0, t1, blo_b, bhi)]
                # a half of the box that certainly misses the ball is dropped
                by_th = [c for c in by_th if _dist2_down(c[2], c[3]) < r * r]
                kids.append((by_t, by_th))
            flat = [c for by_t, by_th in kids for c in by_t + by_th]
            gk = list(evaluate(flat))
            k = 0
            new_cells, new_gs = [], []
            for by_t, by_th in kids:
                gt, gh = gk[k:k + len(by_t)], gk[k + len(by_t):k + len(by_t) + len(by_th)]
                k += len(by_t) + len(by_th)
                mt = max((value(c, g) for c, g in zip(by_t, gt, strict=True)), default=np.inf)
                mh = max((value(c, g) for c, g in zip(by_th, gh, strict=True)), default=0.0)
                pick, pg = (by_t, gt) if mt < mh else (by_th, gh)
                new_cells += pick
                new_gs += pg
            keep = [i for i in range(len(cells)) if i not in set(worst)]
            cells = [cells[i] for i in keep] + new_cells
            gs = [gs[i] for i in keep] + new_gs
        per_piece = np.zeros(pieces)
        for (t0, t1, _blo, _bhi), g in zip(cells, gs, strict=True):
            per_piece[t0:t1] = np.maximum(per_piece[t0:t1], g)
        # two squares, a sum and a sqrt: a relative 1e-12 covers their roundings; per piece
        # only when the pieces are the other bounds' (same_pieces), else the largest
        bound = np.sqrt(lf * lf + per_piece * per_piece) * (1 + 1e-12)
        out.append(bound if same_pieces else np.full(pieces, np.max(bound)))
    return out


#: Radii at which the ball is also covered by the 18 boxes of :func:`_cover_norms`.
COVER_STEPS = 12


def _cover_norms(G, time_blocks, radii, all_time: bool = False) -> list[np.ndarray | None]:
    """Per radius r and time piece, a certified sup of ||dh/dz||_2 over the ball of radius r
    through the cover of the ball by 18 boxes: the i-th has |z_i| <= r and |z_j| <= r /
    sqrt(2) for j != i (two coordinates above r / sqrt(2) would put z outside the ball).
    The largest of the 18 bounds; None where one is not finite."""
    sets = []
    for r in radii:
        for i in range(18):
            hi = np.full(18, float(r) / math.sqrt(2.0) * (1 + 1e-12))
            hi[i] = float(r) * (1 + 1e-12)
            sets.append([*time_blocks, Block.interval("z", -hi, hi)])
    enc = piecewise_matrix_norms(G, sets, [(6, 18, None)], all_time=all_time)
    out: list[np.ndarray | None] = []
    for j in range(len(radii)):
        part = enc[18 * j:18 * (j + 1)]
        out.append(None if any(e is None for e in part)
                   else np.max([cast(list, e)[0] for e in part], axis=0))
    return out


def _first_angle(F: ca.Function, all_time: bool) -> object:
    """What the pieces of a form built on F split: "t" over [0, T]; for every t >= 0 the
    base frequency of the first angle F's sinusoids lift to, or None when it has none (the
    forms' pieces then cannot be matched)."""
    if not all_time:
        return "t"
    groups = lift.lift_time(F, 0).groups
    return groups[0].base if groups and groups[0].base is not None else None


def _aligned(per_piece: np.ndarray, same: bool) -> np.ndarray:
    """``per_piece`` where its pieces are the reference's, else its largest value on every
    piece (a bound of each piece whatever the partition)."""
    return per_piece if same else np.full_like(per_piece, np.max(per_piece))


def _second_order(b, z, Jh, radii, all_time: bool = False
                  ) -> tuple[np.ndarray, list[np.ndarray | None], object] | None:
    """Per time piece, sup ||dh/dz(0)||_2 and, per radius, lambda(r) (see
    :func:`_h_ratio_bounds`), and the first angle the second derivative's pieces split
    (:func:`_first_angle`); None when h is not linear in r or the second derivative's graph
    is over :data:`CENTRED_MAX_INSTRUCTIONS`."""
    w = z[0:12]
    if ca.depends_on(ca.vec(ca.jacobian(ca.vec(Jh), z[12:18])), z[12:18]):
        return None  # h not linear in r: the blocks below would miss d2h/dr dr
    # d2h/dz_k dw_l for every column k of dh/dz: row i + 6 k, column l (h is linear in r,
    # so d2h/dr dr = 0 and the derivatives along w hold every second derivative)
    GH = b.fn("d2h_dz_dw", [z], ca.vec(ca.jacobian(ca.vec(Jh), w)))
    if GH.n_instructions() > CENTRED_MAX_INSTRUCTIONS:
        return None
    G = b.fn("dh_dz", [z], ca.vec(Jh))
    sub = 4  # A0 is cheap: enclosed over 4 sub-pieces of each piece
    zero = [[*b.time_blocks(), Block.fixed("z", np.zeros(18))]]
    a0 = piecewise_matrix_norms(G, zero, [(6, 18, None)], pieces=TIME_PIECES * sub,
                                 all_time=all_time)[0]
    if a0 is None:
        return None
    a0_piece = a0[0].reshape(TIME_PIECES, sub).max(axis=1)
    # (1) block by block: (a, b) with a the block of the column k of dh/dz and b the block
    # of w_l; (r, e1), (r, e2) stand for both orders (d2h is symmetric)
    pairs = [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)]
    specs = []
    for a, bb in pairs:
        rows = [i + 6 * k + 108 * l for l in range(*_Z_BLOCKS[bb].indices(18))
                for k in range(*_Z_BLOCKS[a].indices(18)) for i in range(6)]
        specs.append((6, 36, np.asarray(rows)))
    # (2) row by row: the Hessian of h_i (18 x 18, d2h/dr dr = 0)
    for i in range(6):
        rows = [i + 6 * k + 108 * l if l < 12 else
                (i + 6 * l + 108 * k if k < 12 else -1)
                for l in range(18) for k in range(18)]
        specs.append((18, 18, np.asarray(rows)))
    balls = [[*b.time_blocks(), Block.ball("z", 18, float(r) * (1 + 1e-12))] for r in radii]
    blocks = piecewise_matrix_norms(GH, balls, specs, all_time=all_time)
    lams: list[np.ndarray | None] = []
    for cb in blocks:
        if cb is None:
            lams.append(None)
            continue
        c = {p: cb[j] for j, p in enumerate(pairs)}  # each (pieces,)
        off = round_up(0.5 * (c[0, 1] + c[1, 0]))
        nil = np.zeros(TIME_PIECES)
        C = np.stack([np.stack([c[0, 0], off, c[2, 0]], axis=-1),
                      np.stack([off, c[1, 1], c[2, 1]], axis=-1),
                      np.stack([c[2, 0], c[2, 1], nil], axis=-1)], axis=-2)
        # a nonnegative symmetric matrix: lambda_max = ||C||_2 (rounded up); the row bound
        # has 12 roundings (squares, sums, sqrt) of at most eps / 2 each: a relative 1e-12
        # covers them
        sq = np.sum([cb[j] ** 2 for j in range(len(pairs), len(specs))], axis=0)
        rowwise = np.sqrt(sq) * (1 + 1e-12)
        lams.append(np.minimum(norm_up(C), rowwise))
    return a0_piece, lams, _first_angle(GH, all_time)


#: Above this size of the second derivative's SX graph the second-order form of rho is not
#: tried.
CENTRED_MAX_INSTRUCTIONS = 120_000


def rho_curve(ctx: BoundContext, _shared: None, est: RhoEstimate) -> Curve:
    """rho(s) certified on the estimate's grid: over the trajectory set the largest of the
    trajectories' bounds, L(s) + c_u, made nondecreasing; no bound (None) when one
    trajectory has none or certification was not asked for."""
    if not ctx.settings.certify:
        return Curve("rho", est.s, est.values, None, dominant=est.dominant,
                     note=f"{RHO_NOTE}; bound not requested (--no-certify)",
                     t_domain=set_horizon(ctx.problem))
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
        return Curve("rho", est.s, est.values, None, dominant=est.dominant, note=note,
                     t_domain=set_horizon(ctx.problem))
    bound = np.maximum.accumulate(np.maximum.reduce(per_traj))
    # the estimate is attained: a bound below it would be a bug of the first order
    if np.any(est.values > bound * (1 + 1e-9)):
        raise RuntimeError(f"rho: certified bound {bound} below the attained estimate "
                           f"{est.values} (a bug: please report it)")
    lip = max(max(cast(float, v) for v in pt.lipschitz) for pt in parts)
    cu = max(cast(float, pt.update_law) for pt in parts)
    ratio = bound / np.maximum(est.values, 1e-300)
    note += (f"; bound: {parts[0].how}; at s = R_op: L = {lip:.4g} (the bound of "
             f"||h(z)|| / ||z||), c_u = {cu:.4g}; certified / estimate per s: " +
             ", ".join(f"x{r:.3g}" for r in ratio))
    return Curve("rho", est.s, est.values, bound, dominant=est.dominant, note=note,
                 t_domain=joint_domain([pt.t_domain for pt in parts]))


def report_rho(ctx: BoundContext, _shared: None, figures: dict) -> dict:
    return {"rho_dominant": figures["rho"].dominant}


def through_s_dot(problem) -> bool:
    """rho depends on the gains through S_dot, whatever the problem."""
    return True
