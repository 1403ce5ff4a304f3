"""The registry of bounds: every figure of Theorem 2 is one registered :class:`BoundSpec`.

A spec says what it bounds and over which domain, how it is estimated and certified (the
callables of :mod:`.bounds`), how the report labels it and how a simulation checks it
(:class:`Validation`, carried into the check-gains JSON as data, so that ``auvsym.sim`` needs no
list of its own). Figures computed together share a :class:`Stage`: its ``shared`` callable runs
once, then each of its specs' estimator and certifier. A :class:`Registry` holds the stages in
run order and the specs in report order; :func:`estimate_bounds`, the reports, the progress
display and the validation table all iterate it, so a new bound is one ``with_spec`` call::

    reg = DEFAULT_REGISTRY.with_spec(BoundSpec("zeta6", "sup ||X||", "t in [0, T]",
                                               certifier=my_certifier, estimator=my_estimator,
                                               validation=Validation("X", "sup_norm",
                                                                     "sup ||X|| <= zeta6")))
    check_gains(problem, registry=reg)

Protocols (``ctx`` is a :class:`~auvsym.verify.bounds.BoundContext`; ``shared`` the result of
the spec's stage's ``shared`` callable, None without one):

* ``Stage.shared(ctx) -> object``;
* ``BoundSpec.estimator(ctx, shared) -> estimate`` (any object; None when there is no separate
  estimate, e.g. exact figures or figures the stage's shared computation estimates);
* ``BoundSpec.certifier(ctx, shared, estimate) -> Figure`` (``kind="figure"``) or ``Curve``
  (``kind="curve"``): the certified bound or closed form, combined with the estimate;
* ``Stage.report(ctx, shared, results) -> dict``: JSON-ready entries for ``bounds.trajectory``;
* ``BoundSpec.depends_on_gains(problem) -> bool``: estimated again at the suggested gains.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import Any, Protocol, cast

from auvsym.verify import bounds as bd
from auvsym.verify import rho as rh
from auvsym.verify.bounds import BoundContext, BoundSettings
from auvsym.verify.figures import Bounds, Curve, Figure
from auvsym.verify.sampling import Evaluator

__all__ = ["Validation", "BoundSpec", "Stage", "Registry", "Progress", "DEFAULT_REGISTRY",
           "STATISTICS", "estimate_bounds", "ProgressEvents"]

#: The statistics a :class:`Validation` may name (computed by ``auvsym.sim.validate`` on the
#: simulated signals; ``params`` as listed).
STATISTICS = {
    "sup_norm": "max over the run of ||signal(t)||, against the figure's value",
    "sup_norm_minus": "max over the run of ||signal(t)|| - F ||other(t)||, against the figure's "
                      "value; params: figure (the key of F), signal (other)",
    "sup_ratio_to_curve": "max over the run of ||signal(t)|| / (curve(a(t)) a(t)), against 1; "
                          "params: argument (the simulated norm a)",
}


def never(problem: Any) -> bool:
    """The default of :attr:`BoundSpec.depends_on_gains`: the figure is gain independent."""
    return False


@dataclass(frozen=True)
class Validation:
    """How a simulation checks a figure: the simulated ``signal`` (a key of
    ``auvsym.sim.outputs.time_series``), the ``statistic`` of it (a key of
    :data:`STATISTICS`) and the row ``label`` of the theorem table."""

    signal: str
    statistic: str
    label: str
    params: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if self.statistic not in STATISTICS:
            raise ValueError(f"validation: unknown statistic {self.statistic!r}; known: "
                             f"{', '.join(STATISTICS)}")

    def to_dict(self) -> dict:
        return {"signal": self.signal, "statistic": self.statistic, "label": self.label,
                "params": dict(self.params)}


@dataclass(frozen=True)
class BoundSpec:
    """One bounded quantity of Theorem 2 (see the module docstring for the callables).

    ``key`` names it everywhere (``zeta1``; the JSON key); ``bounds`` and ``domain`` say what
    it bounds and over what (text); ``label`` is its name in the report (default the key);
    ``stage`` the name of the :class:`Stage` it shares (None: a stage of its own, named by the
    key); ``kind`` ``"figure"`` (a number) or ``"curve"`` (a function of a radius).
    """

    key: str
    bounds: str
    domain: str
    certifier: Callable[[BoundContext, Any, Any], Figure | Curve]
    estimator: Callable[[BoundContext, Any], Any] | None = None
    label: str = ""
    validation: Validation | None = None
    stage: str | None = None
    depends_on_gains: Callable[[Any], bool] = never
    kind: str = "figure"

    def __post_init__(self) -> None:
        if self.kind not in ("figure", "curve"):
            raise ValueError(f"bound spec `{self.key}`: kind must be figure or curve; "
                             f"received {self.kind!r}")

    @property
    def report_label(self) -> str:
        return self.label or self.key

    @property
    def stage_name(self) -> str:
        return self.stage or self.key


@dataclass(frozen=True)
class Stage:
    """A unit of computation (and a step of the progress display): ``shared`` runs once for
    the specs that name the stage; ``report`` adds entries to ``bounds.trajectory``."""

    name: str
    shared: Callable[[BoundContext], Any] | None = None
    report: Callable[[BoundContext, Any, dict], dict] | None = None


@dataclass(frozen=True)
class Registry:
    """Stages in run order, specs in report order. Immutable: ``with_spec`` and
    ``with_stage`` return extended copies (a spec without a registered stage gets one of its
    own, run last)."""

    stages: tuple[Stage, ...] = ()
    specs: tuple[BoundSpec, ...] = ()

    def __post_init__(self) -> None:
        keys = [s.key for s in self.specs]
        dup = {k for k in keys if keys.count(k) > 1}
        if dup:
            raise ValueError(f"registry: duplicate bound keys {sorted(dup)}")
        names = [s.name for s in self.stages]
        if len(set(names)) != len(names):
            raise ValueError(f"registry: duplicate stage names in {names}")
        stages = list(self.stages)
        for spec in self.specs:
            if spec.stage_name not in names:
                if spec.stage is not None:
                    raise ValueError(f"bound spec `{spec.key}`: no stage {spec.stage!r} in the "
                                     f"registry (stages: {', '.join(names)})")
                stages.append(Stage(spec.key))
                names.append(spec.key)
        object.__setattr__(self, "stages", tuple(stages))

    # ------------------------------------------------------------------ building
    def with_spec(self, spec: BoundSpec, *, before: str | None = None) -> Registry:
        """A copy with ``spec`` added to the report order, before the spec ``before`` (else
        last)."""
        return replace(self, specs=_insert(self.specs, spec, before, [s.key for s in self.specs]))

    def with_stage(self, stage: Stage, *, before: str | None = None) -> Registry:
        """A copy with ``stage`` added to the run order, before the stage ``before`` (else
        last)."""
        return replace(self, stages=_insert(self.stages, stage, before,
                                            [s.name for s in self.stages]))

    # ------------------------------------------------------------------ reading
    def __iter__(self) -> Iterator[BoundSpec]:
        return iter(self.specs)

    def __len__(self) -> int:
        return len(self.specs)

    def __contains__(self, key: object) -> bool:
        return any(s.key == key for s in self.specs)

    def __getitem__(self, key: str) -> BoundSpec:
        for s in self.specs:
            if s.key == key:
                return s
        raise KeyError(key)

    def keys(self) -> tuple[str, ...]:
        return tuple(s.key for s in self.specs)

    def figures(self) -> tuple[BoundSpec, ...]:
        """The specs of numbers (the report's figure table), in report order."""
        return tuple(s for s in self.specs if s.kind == "figure")

    def curves(self) -> tuple[BoundSpec, ...]:
        """The specs of functions of a radius (rho), in report order."""
        return tuple(s for s in self.specs if s.kind == "curve")

    def specs_of(self, stage: str) -> tuple[BoundSpec, ...]:
        return tuple(s for s in self.specs if s.stage_name == stage)

    def plan(self, problem: Any = None, *, reuse: bool = False) -> tuple[Stage, ...]:
        """The stages to run, in order: all of them, or with ``reuse`` (figures known at
        other gains) only those with a spec that depends on the gains for ``problem``."""
        if not reuse:
            return self.stages
        return tuple(st for st in self.stages
                     if any(s.depends_on_gains(problem) for s in self.specs_of(st.name)))


def _insert(items: tuple, item, before: str | None, names: list[str]) -> tuple:
    if before is None:
        return (*items, item)
    if before not in names:
        raise KeyError(f"registry: no {before!r} to insert before (have {', '.join(names)})")
    i = names.index(before)
    return (*items[:i], item, *items[i:])


class ProgressEvents(Protocol):
    """What receives a check's stage events (:class:`Progress` and the CLI's bar alike)."""

    def plan(self, stages: Sequence[str]) -> None: ...

    def begin(self, stage: str) -> None: ...

    def end(self, stage: str) -> None: ...


class Progress:
    """Stage events of a check: ``plan`` (every stage label, once, before the first),
    ``begin`` and ``end`` of each stage. This base class ignores them."""

    def plan(self, stages: Sequence[str]) -> None:
        """Called once with the labels of every stage the check will run."""

    def begin(self, stage: str) -> None:
        """A stage starts."""

    def end(self, stage: str) -> None:
        """A stage is done."""


@dataclass(frozen=True)
class Labelled(Progress):
    """Forwards to ``inner`` with ``suffix`` appended to every label."""

    inner: ProgressEvents
    suffix: str = ""

    def plan(self, stages: Sequence[str]) -> None:
        self.inner.plan([s + self.suffix for s in stages])

    def begin(self, stage: str) -> None:
        self.inner.begin(stage + self.suffix)

    def end(self, stage: str) -> None:
        self.inner.end(stage + self.suffix)


# ---------------------------------------------------------------------- the default registry
#: Time: every t >= 0 where the sinusoids of t lift to angles, else [0, T] (each figure's
#: ``t_domain`` says which).
_T = "t >= 0 (or [0, T], see t_domain)"
_TPZ = f"{_T} and the trajectory parameters (every trajectory); ||z|| <= R_op"
_TPW = (f"{_T} and the trajectory parameters (every trajectory); ||W_hat||_F^2 <= W_B, "
        "||V_hat||_F^2 <= V_B")


def _n_d(key: str, order: int, salt: int, what: str, domain: str) -> BoundSpec:
    """zeta1 (order 0) or zeta3 (order 1): sup ||N_d^(order)||, checked against the run."""
    signal = "N_d" if order == 0 else "N_d_dot"
    return BoundSpec(key, what, domain,
                     estimator=partial(bd.estimate_n_d, name=key, order=order, salt=salt),
                     certifier=partial(bd.certify_n_d, name=key, order=order),
                     validation=Validation(signal, "sup_norm", f"sup ||{signal}|| <= {key}"),
                     stage="zeta1, zeta3", depends_on_gains=bd.through_disturbance)


def _n_b(key: str, salt: int, what: str, domain: str,
         validation: Validation | None = None) -> BoundSpec:
    """zeta2, zeta4, zeta5: sampled estimates beside the closed forms of their stage."""
    return BoundSpec(key, what, domain, estimator=partial(bd.estimate_n_b, name=key, salt=salt),
                     certifier=partial(bd.certify_n_b, name=key), validation=validation,
                     stage="zeta2, zeta4, zeta5")


DEFAULT_REGISTRY = Registry(
    stages=(
        Stage("m_low, m_high", shared=bd.mass_eigenvalues),
        Stage(bd.TRAJECTORY_STAGE, shared=bd.trajectory_sups, report=bd.report_trajectory_sups),
        Stage(bd.JACOBIAN_STAGE, shared=bd.jacobian_sups, report=bd.report_pitch),
        Stage("zeta1, zeta3"),
        Stage("zeta2, zeta4, zeta5", shared=bd.n_b_closed_forms, report=bd.report_closed_forms),
        Stage("rho", report=rh.report_rho),
    ),
    specs=(
        _n_d("zeta1", 0, 21, "sup ||N_d|| (f_d_dot + tau_d_dot)", _TPZ),
        _n_b("zeta2", 31, "sup ||N_B||", _TPW,
             Validation("N_B", "sup_norm", "sup ||N_B|| <= zeta2")),
        _n_d("zeta3", 1, 23, "sup ||N_d_dot|| (f_d_ddot + tau_d_ddot)",
             f"{_TPZ}; r_dot the closed-loop value at the state (weights in their balls)"),
        _n_b("zeta4", 33, "sup ||N_B_dot|| at e2 = 0", _TPW,
             Validation("N_B_dot", "sup_norm_minus", "||N_B_dot|| - zeta5 ||e2|| <= zeta4",
                        (("figure", "zeta5"), ("signal", "e2")))),
        _n_b("zeta5", 35, "sup ||N_B_dot(e2) - N_B_dot(0)|| / ||e2||", f"{_TPW}; ||e2|| <= 1"),
        BoundSpec("Jbar", "sup max(||J||_2, ||J^-1||_2)",
                  f"{_T} and the trajectory parameters; ||e1|| <= R_op",
                  certifier=bd.jbar, stage=bd.JACOBIAN_STAGE),
        BoundSpec("delta", "inf sigma_min(J) (a certified lower bound)",
                  f"{_T} and the trajectory parameters; ||e1|| <= R_op",
                  certifier=bd.delta, stage=bd.JACOBIAN_STAGE),
        BoundSpec("m_low", "lambda_min(M)", "constant", certifier=bd.m_low,
                  stage="m_low, m_high"),
        BoundSpec("m_high", "lambda_max(M)", "constant", certifier=bd.m_high,
                  stage="m_low, m_high"),
        BoundSpec("rho", "sup ||N_tilde|| / ||z|| over ||z|| <= s, nondecreasing in s",
                  "s on a grid in (0, R_op]; t, the trajectory parameters; ||z|| <= s; the "
                  "weight balls",
                  estimator=rh.estimate_rho, certifier=rh.rho_curve,
                  validation=Validation("N_tilde", "sup_ratio_to_curve",
                                        "||N_tilde|| / (rho(||z||) ||z||) <= 1",
                                        (("argument", "z_norm"),)),
                  stage="rho", depends_on_gains=rh.through_s_dot, kind="curve"),
    ),
)


# ---------------------------------------------------------------------- running it
def estimate_bounds(problem: Any, settings: BoundSettings | None = None, gains: dict | None = None,
                    reuse: Bounds | None = None, *, registry: Registry | None = None,
                    evaluator: Evaluator | None = None,
                    progress: ProgressEvents | None = None) -> Bounds:
    """Every figure of ``registry`` (default :data:`DEFAULT_REGISTRY`: docs/formulation.md
    section 6) for ``problem`` and ``gains`` (default the problem's).

    ``reuse``: bounds computed for the same problem with other gains; only the stages with a
    gain-dependent spec (rho; zeta1 and zeta3 when tau_d depends on nu) run again, the other
    figures are taken from it. ``evaluator``: how to evaluate sampled functions, with its
    caches (default: a new one following ``settings.compile``). ``progress``: stage events.
    """
    registry = DEFAULT_REGISTRY if registry is None else registry
    settings = BoundSettings() if settings is None else settings
    gains = problem.gains if gains is None else gains
    evaluator = Evaluator(settings.compile) if evaluator is None else evaluator
    progress = Progress() if progress is None else progress
    t0 = time.perf_counter()
    ctx = BoundContext(problem, gains, settings, evaluator)
    results: dict[str, Figure | Curve] = {}
    reported: dict = {}
    if reuse is not None:
        results.update(reuse.figures)
        results.update(reuse.curves)
        reported.update(reuse.trajectory_sups)
    for stage in registry.plan(problem, reuse=reuse is not None):
        progress.begin(stage.name)
        shared = stage.shared(ctx) if stage.shared is not None else None
        ctx.shared[stage.name] = shared
        out: dict[str, Figure | Curve] = {}
        for spec in registry.specs_of(stage.name):
            est = spec.estimator(ctx, shared) if spec.estimator is not None else None
            out[spec.key] = _checked(spec, spec.certifier(ctx, shared, est))
        results.update(out)
        if stage.report is not None:
            reported.update(stage.report(ctx, shared, out))
        progress.end(stage.name)
    done = [s for s in registry if s.key in results]
    return Bounds(
        figures={s.key: cast(Figure, results[s.key]) for s in done if s.kind == "figure"},
        curves={s.key: cast(Curve, results[s.key]) for s in done if s.kind == "curve"},
        trajectory_sups=reported,
        assumptions=list(reuse.assumptions) if reuse is not None
        else bd.assumptions(problem, ctx.shared, settings),
        settings=settings.to_dict(), seconds=time.perf_counter() - t0,
        validation={s.key: s.validation.to_dict() if s.validation else None for s in done})


def _checked(spec: BoundSpec, result: Any) -> Figure | Curve:
    kind = Figure if spec.kind == "figure" else Curve
    if not isinstance(result, kind):
        raise TypeError(f"bound spec `{spec.key}`: the certifier returned "
                        f"{type(result).__name__}, not a {kind.__name__}")
    return result
