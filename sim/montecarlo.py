"""Monte Carlo: many closed-loop runs on the Dask engine, and the fast single-run kernel they
use.

:class:`Engine`
    The generic batched task map of :mod:`auvsym.sim.engine` (it depends on nothing else in
    auvsym), with auvsym's usage errors.

:class:`Kernel`
    One closed-loop run reduced to what a Monte Carlo verdict needs: success, max ||z(t)||
    (z = [e1; e2; r], r from the problem's proof quantities as ``sim.closed_loop``
    diagnostics take it), the final-window max |e1_i| per axis and the RMS of e1. The run is
    the one simulator's (:class:`auvsym.sim.simulator.Simulator`: CVODES, Adams retried with
    BDF when Adams fails, or the compiled sample step), built once per kernel with a compiled
    statistics function and reused for every run; nothing but two vectors (x(0), p) changes
    between runs.

Workers and compiled code
-------------------------
A ``casadi.external`` Function pickles only the path of its shared library, so compiled
Functions are never shipped to workers. A task carries a :class:`ProblemSource` (the validated
config and its hash) and the kernel settings; each worker process rebuilds the problem from the
config once and loads the compiled libraries through the compile cache
(:mod:`auvsym._casadi.compile_cache`: the generated source is hashed, a matching library is
loaded, a missing one, e.g. on another host, is built there).

The per-process memo: :func:`problem_for` keeps one :class:`~auvsym.problem.Problem` per
config hash and :func:`kernel_for` one :class:`Kernel` per (config hash, settings) in the
worker process's memo (:mod:`auvsym.sim.memo`, the one place of every such cache). They only
cache objects built from their key, never settings toggled at run time; a new config or new
settings make a new entry, and the entries live as long as the worker process.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from auvsym.errors import ConfigError, UsageError
from auvsym.sim import engine as _engine
from auvsym.sim.engine import MapResult, TaskFailure
from auvsym.sim.memo import memoized
from auvsym.sim.simulator import BufferedCall, Simulator, resolve_settings

__all__ = [
    "Engine",
    "MapResult",
    "TaskFailure",
    "ProblemSource",
    "KernelSettings",
    "RunStats",
    "Kernel",
    "problem_for",
    "kernel_for",
    "run_initial_state",
]

class Engine(_engine.Engine):
    """:class:`auvsym.sim.engine.Engine` whose usage errors are auvsym's (exit 2)."""

    usage_error = UsageError


# ---------------------------------------------------------------------- problem source
@dataclass(frozen=True)
class ProblemSource:
    """What a worker needs to rebuild the problem: the validated config and its hash.

    Attributes
    ----------
    config : auvsym.config.Config
        Pickles as data (pydantic). A vehicle given by a file path must exist at that path on
        every host that runs workers (built-in vehicles are part of the package).
    key : str
        SHA-256 of the config (the memo key of :func:`problem_for`).
    """

    config: Any
    key: str

    @classmethod
    def of(cls, config_or_path: Any) -> ProblemSource:
        """From a path, a :class:`~auvsym.config.Config` or a Problem built from its config."""
        from auvsym import config as cfgmod
        from auvsym.config.fingerprint import fingerprint

        if isinstance(config_or_path, ProblemSource):
            return config_or_path
        if isinstance(config_or_path, (str, Path)):
            cfg = cfgmod.load(config_or_path)
        elif isinstance(config_or_path, cfgmod.Config):
            cfg = config_or_path
        elif hasattr(config_or_path, "config") and isinstance(config_or_path.config,
                                                              cfgmod.Config):
            cfg = config_or_path.config
        else:
            raise ConfigError(f"montecarlo: expected a config path, a Config or a Problem; "
                              f"received {type(config_or_path).__name__}")
        blob = json.dumps({"config": fingerprint(cfg)["sha256"], "base": cfg.base_dir})
        return cls(cfg, hashlib.sha256(blob.encode()).hexdigest())


def problem_for(source: ProblemSource) -> Any:
    """The worker process's Problem for ``source``, built on first use (:mod:`.memo`, keyed
    by the config hash)."""
    from auvsym.problem import build_problem

    return memoized("problem", source.key, lambda: build_problem(source.config))


def kernel_for(source: ProblemSource, settings: KernelSettings) -> Kernel:
    """The worker process's :class:`Kernel` for (config, settings), built on first use
    (:mod:`.memo`); its compiled code is loaded from the compile cache by source hash."""
    return memoized("kernel", (source.key, settings),
                    lambda: Kernel(problem_for(source), settings))


# ---------------------------------------------------------------------- kernel
@dataclass(frozen=True)
class KernelSettings:
    """How the kernel runs (hashable: part of the memo key): ``simulation``, the config's
    ``simulation`` section with the run's overrides and its horizon resolved (a
    ``SimulationConfig``, :func:`~auvsym.sim.simulator.resolve_settings`), and what that
    section does not hold: the trajectory ``index``, RK4 ``substeps`` of the sampled plant,
    ``compile``, and ``max_num_steps`` (SUNDIALS steps per output interval): 10000 here
    against simulate's 100000, so a run the integrator cannot finish (a stiff loop under Adams,
    a loop that blows up) fails in about a tenth of the time; the paper's run takes fewer than
    one step per output interval. The section's fields read through (``settings.mode``,
    ``settings.horizon``, ...).
    """

    simulation: Any
    index: int = 0
    substeps: int = 1
    compile: bool = True
    max_num_steps: int = 10000

    def _key(self) -> tuple:
        return (self.simulation.model_dump_json(), self.index, self.substeps, self.compile,
                self.max_num_steps)

    def __hash__(self) -> int:
        return hash(self._key())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, KernelSettings) and self._key() == other._key()

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name == "simulation":
            raise AttributeError(name)
        return getattr(self.simulation, name)

    @classmethod
    def resolve(cls, problem: Any, index: int = 0, **overrides: Any) -> KernelSettings:
        """The config's ``simulation`` section with ``overrides`` (None keeps the config's);
        ``substeps``, ``compile`` and ``max_num_steps`` are the kernel's own."""
        own = {k: overrides.pop(k) for k in ("substeps", "compile", "max_num_steps")
               if overrides.get(k) is not None}
        for k in ("substeps", "compile", "max_num_steps"):
            overrides.pop(k, None)
        return cls(resolve_settings(problem, index, **overrides), index, **own)


@dataclass
class RunStats:
    """What a Monte Carlo verdict needs from one run.

    Attributes
    ----------
    success : bool
        The run reached the horizon with a finite state.
    message : str
        Why not, else "".
    t_end : float
        Last output time reached [s].
    method : str
        The integration method that produced the run.
    max_z : float
        max ||z(t)|| over the output grid, z = [e1; e2; r] (rise_nn; [e1; e2] otherwise).
    final_e1 : list of float
        max |e1_i(t)| over the final window (t >= (1 - final_window) horizon), per axis;
        inf when the run stopped before the horizon.
    final_e1_max : float
        The largest of ``final_e1``.
    rms_e1 : list of float
        RMS of e1_i over the output grid, per axis.
    rms_e1_norm : float
        sqrt(mean ||e1(t)||^2).
    e1_end : list of float
        e1 at the last output.
    seconds : float
        Wall time of the run.
    """

    success: bool
    message: str
    t_end: float
    method: str
    max_z: float
    final_e1: list[float]
    final_e1_max: float
    rms_e1: list[float]
    rms_e1_norm: float
    e1_end: list[float]
    seconds: float

    def converged(self, R_op: float, e1_threshold: float) -> bool:
        """The convergence rule: finished, stayed in the operating region (max ||z|| <= R_op)
        and the final-window max |e1_i| below the threshold."""
        return bool(self.success and self.max_z <= R_op and self.final_e1_max < e1_threshold)

    def to_dict(self) -> dict:
        return asdict(self)


class Kernel:
    """The fast single run of one trajectory of ``problem`` (module docstring).

    Parameters
    ----------
    problem : auvsym.problem.Problem
    settings : KernelSettings

    Notes
    -----
    Build cost (once): the :class:`~auvsym.sim.simulator.Simulator` (compiled ODE or sampled
    segment, integrator objects) and the statistics function from the compile cache. Per run:
    the simulator over the horizon in 10 s segments on the output grid, then one call of the
    statistics function mapped over every output (e1 and ||z|| at each output time).
    """

    def __init__(self, problem: Any, settings: KernelSettings):
        from auvsym._casadi import compile_cache as codegen

        self.problem = problem
        self.settings = s = settings
        self.loop = loop = problem.closed_loop(s.index)
        self.n_x, self.n_p = loop.n_x, loop.n_p
        self.R_op = float(problem.region.R_op)
        self.x_c0 = np.asarray(problem.controller.initial_state(), float).reshape(-1)
        stats_fn = self._stats_function()
        lib = codegen.compile_functions([stats_fn], "auvsym_mc_stats", compile=s.compile)
        self._stats_single = lib["mc_stats"]
        self.simulator = Simulator(problem, s.index, s.simulation, loop=loop,
                                   compile=s.compile, substeps=s.substeps,
                                   max_num_steps=s.max_num_steps)
        self.compiled = lib.compiled and self.simulator.compiled
        self.n_out, self.dt = self.simulator.n_out, self.simulator.dt
        self.t = self.simulator.t_grid
        n = self.n_out + 1
        self._stats = BufferedCall(self._stats_single.map("mc_stats_map", "serial", n, [2], []))

    # -------------------------------------------------------------- build
    def _stats_function(self) -> ca.Function:
        """``mc_stats``: (t, x, p) -> (e1 (6), z_norm): e1, e2 from the controller's law, r
        from the problem's proof quantities (:meth:`RiseAnalysis.signals
        <auvsym.analysis.proof.RiseAnalysis.signals>`, as the diagnostics)."""
        loop, pb = self.loop, self.problem
        t, x, p = loop.symbols()
        eta, nu, x_c, _, p_c = loop.split(x, p)
        jet = loop.jet(t, p)
        _, _, e1, e2 = loop.controller.law()(eta, nu, jet, x_c, p_c)
        an = pb.analysis
        if an is not None:
            r = an.signals(loop, t, x, p, jet=jet, errors=(e1, e2)).r
            z = ca.vertcat(e1, e2, r)
        else:
            z = ca.vertcat(e1, e2)
        return ca.Function("mc_stats", [t, x, p], [e1, ca.norm_2(z)], ["t", "x", "p"],
                           ["e1", "z_norm"])

    # -------------------------------------------------------------- numbers
    def initial_state(self, eta0, nu0) -> np.ndarray:
        """x(0) = [eta(0); nu(0); x_c(0)]."""
        return np.concatenate([np.asarray(eta0, float).reshape(6),
                               np.asarray(nu0, float).reshape(6), self.x_c0])

    def parameters(self, eta0, nu0, gains: dict | None = None) -> np.ndarray:
        """p for the run: trajectory parameters, the gains (``gains`` overrides the
        configured ones) and e2(0) captured from (eta0, nu0)."""
        return np.asarray(self.loop.parameters(eta0, nu0, None, gains), float)

    def run(self, eta0, nu0, gains: dict | None = None) -> RunStats:
        """One run from (eta0, nu0) with ``gains`` (None: the configured ones)."""
        return self.run_state(self.initial_state(eta0, nu0), self.parameters(eta0, nu0, gains))

    def run_state(self, x0: np.ndarray, p: np.ndarray) -> RunStats:
        """One run from the closed-loop state ``x0`` with parameters ``p``."""
        start = time.perf_counter()
        run = self.simulator.run(x0, p)
        method = run.method
        if self.settings.mode != "continuous":
            method = f"sampled {self.settings.rate:g} Hz, rk4 x{self.settings.substeps}"
        return self._reduce(run.x, p, run.success, run.message, method,
                            time.perf_counter() - start)

    def _reduce(self, X, p, ok, msg, method, seconds) -> RunStats:
        s = self.settings
        n = X.shape[0]
        full = X if n == self.n_out + 1 else np.vstack([X, np.repeat(X[-1:], self.n_out + 1 - n,
                                                                     axis=0)])
        out = self._stats(t=self.t, x=full.T, p=p)
        e1 = out["e1"].reshape(self.n_out + 1, 6)[:n]
        zn = out["z_norm"][:n]
        t = self.t[:n]
        if not np.all(np.isfinite(zn)):
            ok = False
            msg = msg or "||z|| became non-finite"
            max_z = math.inf
        else:
            max_z = float(np.max(zn))
        t_end = float(t[-1])
        if ok:  # the final window of the horizon
            fin = np.abs(e1[t >= (1.0 - s.final_window) * t_end]).max(axis=0)
        else:  # no final window: the run stopped before the horizon
            fin = np.full(6, math.inf)
        rms = np.sqrt(np.mean(e1**2, axis=0))
        return RunStats(success=bool(ok), message=msg, t_end=t_end, method=method,
                        max_z=max_z, final_e1=[float(v) for v in fin],
                        final_e1_max=float(np.max(fin)), rms_e1=[float(v) for v in rms],
                        rms_e1_norm=float(np.sqrt(np.mean(np.sum(e1**2, axis=1)))),
                        e1_end=[float(v) for v in e1[-1]], seconds=seconds)


def run_initial_state(ctx: tuple[ProblemSource, KernelSettings], item: tuple) -> dict:
    """Engine task body: item ``(eta0, nu0, gains or None)`` -> ``RunStats.to_dict()`` with
    ``converged`` (the rule of :meth:`RunStats.converged`). ``ctx`` = (source, settings)."""
    source, settings = ctx
    kernel = kernel_for(source, settings)
    eta0, nu0, gains = item
    st = kernel.run(eta0, nu0, gains)
    d = st.to_dict()
    d["converged"] = st.converged(kernel.R_op, settings.e1_threshold)
    return d
