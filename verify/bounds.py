"""The bounds of Theorem 2 over the trajectory set and the operating region
(docs/formulation.md section 6).

For each figure: an *estimate* (sampling + local maximisation, :mod:`.sampling`: a lower bound
of the sup) and, where one is available, a certified *bound* (closed forms through the weight
radii and the logistic's derivative bounds, or interval arithmetic with branch and bound over
time and trajectory parameters, :mod:`.interval`, :mod:`.branch_and_bound`). See
docs/check-gains.md for every figure.

This module holds the mathematics only: the stages' shared computations, the estimators and
the certifiers (closed forms or interval arithmetic) of every figure. Which figures there are,
in which order and which stage computes them is :mod:`.registry`'s, and so is
:func:`~auvsym.verify.registry.estimate_bounds`, the loop that runs them.

Domains (docs/formulation.md section 6): t in [0, T] and the trajectory parameters in their box,
for every trajectory of the set; z = [e1; e2; r] in the ball ||z|| <= R_op; ||r_dot|| <= r_dot_max
(an assumption, needed by tau_d_ddot); ||W_hat||_F^2 <= W_B, ||V_hat||_F^2 <= V_B.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple, cast

import casadi as ca
import numpy as np

from auvsym.control import network as nn
from auvsym.control.rise_nn import GAINS, gain_vector
from auvsym.model import kinematics as kin
from auvsym.verify import lift
from auvsym.verify.figures import Figure
from auvsym.verify.sampling import (
    Block,
    Domain,
    Evaluator,
    SupEstimate,
    chunk_for,
    estimate_sup,
    local_objective,
    sample_domain,
)

__all__ = ["BoundSettings", "BoundContext", "Certified", "Member", "over_set", "TrajectorySups",
           "JacobianSups", "NdTrajectory", "NBClosedForms", "BestEstimate"]

_AXES = ("x", "y", "z", "phi", "theta", "psi")

#: Names of the stages whose shared results other stages and the assumptions read.
TRAJECTORY_STAGE = "trajectory sups"
JACOBIAN_STAGE = "Jbar, delta"


@dataclass(frozen=True)
class BoundSettings:
    """Sampling effort, what to certify and how to evaluate (``compile``: compiled C through
    the compile cache, else CasADi's virtual machine; it changes the speed, not the figures,
    and is not reported among the settings)."""

    samples: int = 20000
    seed: int = 0
    multistart: int = 8
    rho_points: int = 6
    certify: bool = True
    interval_boxes: int = 1024
    compile: bool = True

    def __post_init__(self) -> None:
        for f in fields(self):
            kind = bool if f.type in ("bool", bool) else int
            object.__setattr__(self, f.name, kind(getattr(self, f.name)))

    def to_dict(self) -> dict:
        return {"samples": self.samples, "seed": self.seed, "multistart": self.multistart,
                "rho_points": self.rho_points, "certify": self.certify,
                "interval_boxes": self.interval_boxes}


@dataclass
class BoundContext:
    """What every stage, estimator and certifier receives: the problem, the gains the figures
    are computed at, the settings, the run's :class:`~auvsym.verify.sampling.Evaluator`, and
    the shared results of the stages run so far (by stage name)."""

    problem: Any
    gains: dict
    settings: BoundSettings
    evaluator: Evaluator
    shared: dict[str, Any] = field(default_factory=dict)


class Certified(NamedTuple):
    """A certified sup of ``||F||`` (None when not available) and per-component maxima, and
    the times it holds for (``t_domain``: :data:`~auvsym.verify.lift.ALL_TIME` when the
    sinusoids of t were lifted to angles, else the sampled horizon [0, T])."""

    upper: float | None
    components: np.ndarray | None
    method: str
    t_domain: str = ""


# ---------------------------------------------------------------------- function builders
class _Builder:
    """CasADi Functions of (t, p, ...) for one trajectory, inputs in Domain block order."""

    def __init__(self, problem, traj):
        self.problem = problem
        self.es = problem.error_system
        self.traj = traj
        self.t = ca.SX.sym("t")
        self.p = ca.SX.sym("p", traj.n_parameters)
        self.jet = traj.jet_expr(self.t, self.p)
        self._frequencies: list[float] | None = None

    def time_blocks(self):
        tr = self.traj
        return [Block.interval("t", 0.0, tr.horizon),
                Block.interval("p", tr.box[:, 0] if tr.n_parameters else [],
                               tr.box[:, 1] if tr.n_parameters else [])]

    @property
    def frequencies(self) -> list[float]:
        """The frequencies of the sinusoids of t in this trajectory's jet (their angles are
        the ones a branch and bound bisects)."""
        if self._frequencies is None:
            jet_fn = ca.Function("jet", [self.t, self.p], [self.jet])
            self._frequencies = [f for g in lift.lift_time(jet_fn, 0).groups
                                 for f in g.frequencies]
        return self._frequencies

    def certify(self, F, blocks, settings: BoundSettings, **kw) -> Certified:
        """:func:`_certify` with this trajectory's angles the ones bisected."""
        return _certify(F, blocks, settings, split_frequencies=self.frequencies, **kw)

    def fn(self, name, extra_syms, out):
        safe = "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")
        while "__" in safe:
            safe = safe.replace("__", "_")
        return ca.Function(safe or "f", [self.t, self.p, *extra_syms], [out])


def _horizon(traj) -> str:
    return lift.horizon_domain(traj.horizon)


def _set_horizon(problem) -> str:
    """[0, T] over the trajectory set (the horizons that are sampled)."""
    return joint_domain([_horizon(tr) for tr in problem.trajectories])


#: Size of the gain vector [k1, ks, alpha, beta] (auvsym.control.rise_nn.GAINS).
GAINS_SIZE = GAINS.size


def _gains_block(ctx: BoundContext) -> Block:
    """The gains as a fixed input of the sampled functions. As an input rather than a constant
    folded into the graph, a function is the same for every set of gains, so the compiled
    library of the first pass serves the suggested-gains pass (and every design candidate)."""
    return Block.fixed("gains", np.asarray(gain_vector(ctx.gains), float).ravel())


def _z_syms():
    return ca.SX.sym("z", 18)


#: The sampled window of an all-time figure's estimate is at most this many horizons long.
ESTIMATE_WINDOW_MAX = 50.0


def estimate_window(F, blocks) -> list[Block]:
    """The blocks an estimate samples: for a figure that holds for every t >= 0 (F lifts to
    angles, :func:`~auvsym.verify.lift.orbit_period`), time over [0, max(T, period)] (at most
    :data:`ESTIMATE_WINDOW_MAX` T), so that the estimate sees the values the trajectory takes
    after its horizon; otherwise the blocks as they are ([0, T], the figure's own domain).
    Every sampled time is a time of the run, so the estimate stays a lower bound of the sup."""
    if not blocks or blocks[0].name != "t":
        return list(blocks)
    T = float(cast(np.ndarray, blocks[0].hi)[0])
    period = lift.orbit_period(F, 0)
    if period is None or period <= T:
        return list(blocks)
    return [Block.interval("t", 0.0, min(period, ESTIMATE_WINDOW_MAX * T)), *blocks[1:]]


def _est(ctx: BoundContext, F, blocks, salt, **kw) -> SupEstimate:
    st = ctx.settings
    kw.setdefault("multistart", st.multistart)
    return estimate_sup(F, Domain(tuple(estimate_window(F, blocks))), samples=st.samples,
                        seed=st.seed + salt, evaluator=ctx.evaluator, **kw)


#: An all-time bound bisects angles that stand for up to ``period / T`` horizons of time: its
#: box budget grows with that ratio, up to this factor.
LIFTED_BOX_FACTOR_MAX = 16


def lift_blocks(F, blocks, split_frequencies: list[float] | None = None
                ) -> tuple[Any, list[Block], tuple[int, ...] | None, str, int]:
    """F and its blocks for every t >= 0 when the first block is time and F's sinusoids of t
    lift to angles (:func:`~auvsym.verify.lift.lift_time`): (lifted F, blocks with the angle
    block in place of t, the angles worth splitting, ``t >= 0``); otherwise F and its blocks
    unchanged, None and the horizon's domain [0, T] (or ``t >= 0`` when no block is time).
    ``split_frequencies``: the frequencies whose angles are worth bisecting (the desired
    trajectory's, :attr:`_Builder.frequencies`); the others (a disturbance's noise) enter as
    whole circles, where a sum of independent sinusoids already attains its interval bound.
    The last entry is the factor for the box budget (the split angles' period over T)."""
    if not blocks or blocks[0].name != "t":
        return F, list(blocks), None, lift.ALL_TIME, 1
    T = float(cast(np.ndarray, blocks[0].hi)[0])
    lifted = lift.lift_time(F, 0, split_frequencies)
    if not lifted.all_time:
        return F, list(blocks), None, lift.horizon_domain(T), 1
    k = lifted.n_angles
    angles = Block.interval("angles", np.zeros(k), np.full(k, 2 * math.pi))
    bases = [lifted.groups[i].base for i in lifted.split if lifted.groups[i].base]
    factor = 1
    if bases and T > 0:
        factor = int(min(LIFTED_BOX_FACTOR_MAX,
                         max(1, math.ceil(2 * math.pi / min(cast(list[float], bases)) / T))))
    return lifted.function, [angles, *blocks[1:]], lifted.split, lift.ALL_TIME, factor


def _certify(F, blocks, settings: BoundSettings, split_names=("t", "p"),
             components=True, split_frequencies: list[float] | None = None) -> Certified:
    """Certified sup of ||F|| and per-component maxima by interval B&B (or None and why not),
    over every t >= 0 where the sinusoids of t lift to angles (:func:`lift_blocks`), else over
    the blocks' [0, T]."""
    sampled = (lift.horizon_domain(float(cast(np.ndarray, blocks[0].hi)[0]))
               if blocks and blocks[0].name == "t" else lift.ALL_TIME)
    if not settings.certify:
        return Certified(None, None, "not requested (--no-certify)", sampled)
    from auvsym.verify import branch_and_bound as bb
    F, blocks, angle_split, t_domain, factor = lift_blocks(F, blocks, split_frequencies)
    los, his, split, k = [], [], [], 0
    for b in blocks:
        lo, hi = b.box()
        los.append(lo)
        his.append(hi)
        if b.name == "angles" and angle_split is not None:
            split += [k + i for i in angle_split]
        elif b.name in split_names:
            split += list(range(k, k + b.size))
        k += b.size
    x = ca.SX.sym("x", k)
    args, j = [], 0
    for b in blocks:
        args.append(x[j : j + b.size])
        j += b.size
    G = ca.Function("G", [x], [F(*args)])
    lo, hi = np.concatenate(los), np.concatenate(his)
    try:
        res = bb.maximize_norm(G, lo, hi, split=split,
                               max_boxes=settings.interval_boxes * factor)
    except (NotImplementedError, ValueError) as exc:
        return Certified(None, None, f"interval arithmetic failed: {exc}", sampled)
    comp = _component_bound(G, lo, hi, split) if components else None
    upper = float(res.upper)
    over = [n for n in split_names if n != "t"]
    over = (["the angles of t (every t >= 0)"] if angle_split is not None else ["t"]) + over
    msg = (f"interval arithmetic, branch and bound over {', '.join(over)} "
           f"({res.boxes_evaluated} boxes{'' if res.converged else ', not converged'})")
    return Certified(upper, comp, msg, t_domain)


def _component_bound(G, lo, hi, split, pieces: int = 64):
    """Per-component sup |G_i|, certified: one vectorised interval evaluation over ``pieces``
    sub-boxes that split the first split dimension (time) evenly and cover the whole box."""
    try:
        d = split[0] if split else None
        K = pieces if d is not None and hi[d] > lo[d] else 1
        los = np.repeat(lo[:, None], K, axis=1)
        his = np.repeat(hi[:, None], K, axis=1)
        if K > 1:
            edges = np.linspace(lo[d], hi[d], K + 1)
            edges[-1] = hi[d]
            los[d], his[d] = edges[:-1], edges[1:]
        from auvsym.verify.interval import IntervalFunction

        f = IntervalFunction(G)
        olo, ohi = f.evaluate([los], [his])
        mag = np.maximum(np.abs(olo[0]), np.abs(ohi[0]))
        comp = np.max(mag, axis=1)
        return np.where(np.isnan(comp), np.inf, comp)
    except (NotImplementedError, ValueError):
        return None


# ---------------------------------------------------------------------- over the trajectory set
class Member(NamedTuple):
    """One trajectory's part of a figure over the trajectory set: its estimate (attained: a
    lower bound of its sup) and where, its certified bound (None: none), per-component
    figures (None: none)."""

    trajectory: str
    estimate: float
    bound: float | None
    bound_method: str
    where: dict
    components_est: np.ndarray | None = None
    components_bound: np.ndarray | None = None
    t_domain: str = ""


def _elementwise_max(arrays: list[np.ndarray | None], *, all_needed: bool) -> np.ndarray | None:
    have = [np.asarray(a, float) for a in arrays if a is not None]
    if not have or (all_needed and len(have) < len(arrays)):
        return None
    return np.maximum.reduce(have)


def over_set(name: str, members: list[Member], *, dominant: str = "", note: str = "") -> Figure:
    """A figure over a set of trajectories: the sup over the set is the max of the members'.

    The estimate is the largest of the members' estimates (each attained, so still a lower
    bound) and ``where`` names the trajectory it was found on. The bound is the largest of the
    members' bounds, or None (estimate only, not certified) if one member lacks one: a member
    whose maximum the sampling misses may well hold the sup, so no member's bound can be
    dropped because another has the larger estimate. Per component the same rule.
    """
    if not members:
        raise ValueError(f"{name}: a figure over an empty trajectory set")
    best = max(members, key=lambda m: m.estimate)  # the first of equal estimates
    missing = [m for m in members if m.bound is None]
    bound = None if missing else max(cast(float, m.bound) for m in members)
    methods = list(dict.fromkeys(m.bound_method for m in members))
    if missing:
        how = "; ".join(f"`{m.trajectory}`: {m.bound_method or 'no bound'}" for m in missing)
        note = f"{note}; not certified: no bound on trajectory {how}".lstrip("; ")
        bound_method = ""
    elif len(methods) == 1:
        bound_method = methods[0]
    else:
        bound_method = "; ".join(f"`{m.trajectory}`: {m.bound_method}" for m in members)
    return Figure.combine(
        name, estimate=best.estimate, bound=bound, bound_method=bound_method,
        where={"trajectory": best.trajectory, **best.where},
        components_est=_elementwise_max([m.components_est for m in members], all_needed=False),
        components_bound=_elementwise_max([m.components_bound for m in members],
                                          all_needed=True),
        dominant=dominant, note=note,
        t_domain=joint_domain([m.t_domain for m in members]))


def joint_domain(domains: list[str]) -> str:
    """The time domain of a figure made of parts: every t >= 0 when every part holds for
    all t, else the parts' horizons (those that are not all-time)."""
    rest = list(dict.fromkeys(d for d in domains if d != lift.ALL_TIME))
    if not rest:
        return lift.ALL_TIME
    return rest[0] if len(rest) == 1 else " and ".join(rest)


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
        b = _Builder(problem, traj)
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
            est = _est(ctx, F, blocks, 100 + salt, multistart=min(settings.multistart, 3))
            cert = b.certify(F, blocks, settings)
            members.setdefault(name, []).append(
                Member(traj.name, est.value, cert.upper, cert.method, est.where,
                       est.components, t_domain=cert.t_domain or _horizon(traj)))
        growing[traj.name] = [
            {"component": _AXES[i], "order": k} for i, k in traj.growing_components()]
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
        b = _Builder(problem, traj)
        e1 = ca.SX.sym("e1", 6)
        eta = b.jet[:, 0] - e1
        blocks = [*b.time_blocks(), Block.ball("e1", 6, R)]
        # pitch range first: the singularity must be outside the region
        Fth = b.fn("theta", [e1], eta[4])
        th_est = _est(ctx, Fth, blocks, 7, multistart=2)
        th_c = b.certify(Fth, blocks, settings)
        th_b = th_c.upper
        domains.append(th_c.t_domain)
        theta_cert = theta_cert and th_b is not None
        theta_hi = max(theta_hi, th_b if th_b is not None else th_est.value)
        # the desired pitch alone (an estimate: a lower bound of sup |theta_d|, so that the
        # radius it leaves, acos(cos_min) - sup |theta_d|, is an upper bound of what the
        # singularity check admits)
        Ftd = b.fn("theta_d", [], b.jet[4, 0])
        theta_d = max(theta_d, _est(ctx, Ftd, b.time_blocks(), 9, multistart=2).value)
        if math.cos(min(theta_hi, math.pi / 2)) < cos_min:
            from auvsym.errors import SingularityError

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
        b = _Builder(problem, traj)
        z = _z_syms()
        rd = ca.SX.sym("r_dot", 6)
        g = ca.SX.sym("gains", GAINS_SIZE)  # an input, not a constant: see _gains_block
        outs = es.N_d_function(b.t, z[0:6], z[6:12], z[12:18], rd, b.jet, g)
        fd = es.f_d_function(b.jet)[1 + order]
        ex = outs[order]
        if order == 1 and ca.depends_on(ex, rd):
            W, V = ca.SX.sym("W", c.n_W), ca.SX.sym("V", c.n_V)
            ex = ca.substitute(ex, rd, closed_loop_r_dot(problem, b.t, z, W, V, b.jet, g))
            F = b.fn(name, [z, W, V, g], ex)
            blocks = [*b.time_blocks(), Block.ball("z", 18, R), *_weight_blocks(problem),
                      _gains_block(ctx)]
        else:
            ex = ca.substitute(ex, rd, ca.SX.zeros(6))
            F = b.fn(name, [z, g], ex)
            blocks = [*b.time_blocks(), Block.ball("z", 18, R), _gains_block(ctx)]
        est = _est(ctx, F, blocks, salt)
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
        cert = _certify(nt.F, nt.blocks, ctx.settings, split_frequencies=list(nt.frequencies))
        where = {"t": est.where["t"][0], "p": est.where["p"],
                 "z_norm": float(np.linalg.norm(est.where["z"]))}
        members.append(Member(nt.trajectory, est.value, cert.upper, cert.method, where,
                              est.components, cert.components,
                              cert.t_domain or lift.horizon_domain(nt.blocks[0].hi[0])))
    best = max(per_traj, key=lambda nt: nt.estimate.value)
    value, fdv = best.estimate.value, best.f_d_norm
    k = "" if order == 0 else "d"
    dom = (f"f_d_{k}dot (trajectory part, {fdv:.3g} at the argmax)" if fdv >= 0.5 * value
           else f"tau_d_{k}dot (disturbance part; f_d_{k}dot is {fdv:.3g} at the argmax)")
    return over_set(name, members, dominant=dom)


def through_disturbance(problem) -> bool:
    """zeta1 and zeta3 depend on the gains only through a nu-dependent disturbance."""
    return bool(problem.disturbance.depends_on_nu)


# ---------------------------------------------------------------------- zeta2, zeta4, zeta5: N_B
def _weight_blocks(problem):
    c = problem.controller
    return [Block.ball("W_hat", c.n_W, math.sqrt(c.W_B)), Block.ball("V_hat", c.n_V,
                                                                      math.sqrt(c.V_B))]


def _kappa(G):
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
    from auvsym.verify import weight_sups

    maps, objs = [], []
    for traj in ctx.problem.trajectories:
        b = _Builder(ctx.problem, traj)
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
    k1, l1 = _kappa(c.Gamma1)
    k2, l2 = _kappa(c.Gamma2)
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
    from auvsym.verify import weight_sups

    return [BestEstimate(weight_sups.estimate(ctx, _Builder(ctx.problem, traj), name, salt),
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
    comp = _elementwise_max([be.estimate.components for be in per_traj], all_needed=False)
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


# ---------------------------------------------------------------------- assumptions
def assumptions(problem, shared: dict[str, Any],
                settings: BoundSettings | None = None) -> list[str]:
    """What the verdict rests on, with the pitch range and the growing trajectory components
    the Jacobian and trajectory stages found (left out when a registry has no such stage),
    and, when interval arithmetic was asked for (``settings.certify``), the accuracy it
    assumes of the library functions."""
    reg = problem.region
    out = [f"operating region: ||z|| <= R_op = {reg.R_op:g} (z = [e1; e2; r]) for all t"]
    out.append("r_dot: zeta3 uses the closed-loop r_dot at each state of the region (M r_dot = "
               "N_d + N_tilde + N_B - e2 - (k_s + 1) r - beta sgn(e2)), no assumed bound"
               if r_dot_needed(problem) else
               "r_dot: not needed (tau_d does not depend on nu, so N_d_dot does not involve it)")
    js: JacobianSups | None = shared.get(JACOBIAN_STAGE)
    if js is not None:
        out.append(f"|theta| <= {js.theta_max:.4g} rad on the region (|cos(theta)| >= "
                   f"{reg.cos_min:g})" + ("" if js.theta_certified else
                                          " (the largest |theta| found: NOT certified)"))
    out += [
        f"weights: ||W_hat||_F^2 <= W_B = {problem.controller.W_B:g}, "
        f"||V_hat||_F^2 <= V_B = {problem.controller.V_B:g} (projection); the ideal weights "
        f"lie in the same balls (Property 3)",
        "disturbance: tau_d = [" + ", ".join(problem.disturbance.tau_d_text) + "]",
    ]
    if not problem.disturbance.assumption2_holds:
        out.append("Assumption 2 FAILS: tau_d has no bounded derivatives "
                   "(sample-and-hold noise); zeta1 and zeta3 take the noise derivative "
                   "as 0 almost everywhere and are not valid bounds")
    sups: TrajectorySups | None = shared.get(TRAJECTORY_STAGE)
    for tname, items in (sups.growing if sups is not None else {}).items():
        if items:
            comps = ", ".join(f"{d['component']}" + (f"^({d['order']})" if d["order"] else "")
                              for d in items)
            out.append(
                f"trajectory `{tname}`: {comps} not certified bounded in t: eta_d leaves every "
                f"compact set, so the NN input is not compact (universal approximation (15) is "
                f"assumed on a non-compact set); the figures that depend on these components "
                f"are sups over [0, T] only (their t_domain says so)")
    if settings is not None and settings.certify:
        from auvsym.verify.interval import LIBRARY_ASSUMPTION

        out.append(LIBRARY_ASSUMPTION)
    return out
