"""The shared machinery of the bounds (docs/formulation.md section 6): the settings and the
context every figure is computed in, the per-trajectory function builder, the lift of time to
angles for all t >= 0, the interval certifier (branch and bound), and the reduction of
per-trajectory figures over the trajectory set.

Domains: t in [0, T] (or every t >= 0 where time lifts to angles) and the trajectory
parameters in their box, for every trajectory of the set; z = [e1; e2; r] in the ball ||z|| <=
R_op; ||W_hat||_F^2 <= W_B, ||V_hat||_F^2 <= V_B.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple, cast

import casadi as ca
import numpy as np

from auvsym.control.rise_nn import GAINS, gain_vector
from auvsym.layout import DOF_NAMES
from auvsym.verify import branch_and_bound as bb
from auvsym.verify import lift
from auvsym.verify.figures import Figure
from auvsym.verify.interval import IntervalFunction
from auvsym.verify.sampling import (
    Block,
    Evaluator,
)

__all__ = ["BoundSettings", "BoundContext", "Certified", "Builder", "Member", "over_set",
           "certify", "gains_block", "joint_domain", "lift_blocks", "set_horizon", "z_syms",
           "elementwise_max", "horizon_of", "GAINS_SIZE", "AXES", "TRAJECTORY_STAGE",
           "JACOBIAN_STAGE"]

AXES = DOF_NAMES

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
class Builder:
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
        """:func:`certify` with this trajectory's angles the ones bisected."""
        return certify(F, blocks, settings, split_frequencies=self.frequencies, **kw)

    def fn(self, name, extra_syms, out):
        safe = "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")
        while "__" in safe:
            safe = safe.replace("__", "_")
        return ca.Function(safe or "f", [self.t, self.p, *extra_syms], [out])


def horizon_of(traj) -> str:
    return lift.horizon_domain(traj.horizon)


def set_horizon(problem) -> str:
    """[0, T] over the trajectory set (the horizons that are sampled)."""
    return joint_domain([horizon_of(tr) for tr in problem.trajectories])


#: Size of the gain vector [k1, ks, alpha, beta] (auvsym.control.rise_nn.GAINS).
GAINS_SIZE = GAINS.size


def gains_block(ctx: BoundContext) -> Block:
    """The gains as a fixed input of the sampled functions. As an input rather than a constant
    folded into the graph, a function is the same for every set of gains, so the compiled
    library of the first pass serves the suggested-gains pass (and every design candidate)."""
    return Block.fixed("gains", np.asarray(gain_vector(ctx.gains), float).ravel())


def z_syms():
    return ca.SX.sym("z", 18)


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
    trajectory's, :attr:`Builder.frequencies`); the others (a disturbance's noise) enter as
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


def certify(F, blocks, settings: BoundSettings, split_names=("t", "p"),
             components=True, split_frequencies: list[float] | None = None) -> Certified:
    """Certified sup of ||F|| and per-component maxima by interval B&B (or None and why not),
    over every t >= 0 where the sinusoids of t lift to angles (:func:`lift_blocks`), else over
    the blocks' [0, T]."""
    sampled = (lift.horizon_domain(float(cast(np.ndarray, blocks[0].hi)[0]))
               if blocks and blocks[0].name == "t" else lift.ALL_TIME)
    if not settings.certify:
        return Certified(None, None, "not requested (--no-certify)", sampled)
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


def elementwise_max(arrays: list[np.ndarray | None], *, all_needed: bool) -> np.ndarray | None:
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
        components_est=elementwise_max([m.components_est for m in members], all_needed=False),
        components_bound=elementwise_max([m.components_bound for m in members],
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
