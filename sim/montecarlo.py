"""Monte Carlo engine: many closed-loop runs on Dask, and the fast single-run kernel they use.

Two parts:

:class:`Engine`
    Maps a picklable function over a list of task items on a Dask scheduler, *batched* into
    tasks of many items each (scheduling overhead per item stays small), with results in item
    order, automatic retries of a failed task (``distributed``'s ``retries=``) and every task
    that still fails reported with its error text (:class:`TaskFailure`; never silently
    dropped). ``scheduler=None`` starts a :class:`distributed.LocalCluster` of single-threaded
    worker processes, one per core; ``"synchronous"`` runs the same batches in this process
    (tests, debugging); ``"tcp://host:port"`` connects to a running scheduler.

:class:`Kernel`
    One closed-loop run reduced to what a Monte Carlo verdict needs: success, max ||z(t)||
    (z = [e1; e2; r], r along the continuous law as ``sim.closed_loop`` diagnostics compute
    it), the final-window max |e1_i| per axis and the RMS of e1. Continuous mode integrates the
    compiled ODE with CVODES (Adams, retried with BDF when Adams fails, as
    :func:`auvsym.sim.integrate.simulate` does); sampled mode runs the compiled sample step
    folded over an output interval. The integrator object, the compiled ODE and a compiled
    statistics function are built once per kernel and reused for every run; nothing but two
    vectors (x(0), p) changes between runs.

Workers and compiled code
-------------------------
A ``casadi.external`` Function pickles only the path of its shared library, so compiled
Functions are never shipped to workers. A task carries a :class:`ProblemSource` (the validated
config and its hash) and the kernel settings; each worker process rebuilds the problem from the
config once and loads the compiled libraries through the compile cache
(:mod:`auvsym._casadi.compile_cache`: the generated source is hashed, a matching library is
loaded, a missing one, e.g. on another host, is built there).

The per-process memo: :func:`problem_for` keeps one :class:`~auvsym.problem.Problem` per
config hash and :func:`kernel_for` one :class:`Kernel` per (config hash, settings) in
module-level dictionaries of the worker process (``_PROBLEMS``, ``_KERNELS``). They only cache
objects built from their key, never settings toggled at run time; a new config or new settings
make a new entry, and the entries live as long as the worker process.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from auvsym.errors import ConfigError, UsageError
from auvsym.sim.integrate import BufferedCall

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

#: CVODES methods (as :data:`auvsym.sim.integrate.METHODS`).
_METHODS = {
    "adams": {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
    "bdf": {"linear_multistep_method": "bdf", "nonlinear_solver_iteration": "newton"},
}
#: Simulated seconds per integrator call.
SEGMENT_SECONDS = 10.0


# ---------------------------------------------------------------------- engine
@dataclass(frozen=True)
class TaskFailure:
    """A task that failed for good (after its retries).

    Attributes
    ----------
    task : int
        Index of the task (batch) in submission order.
    items : list of int
        Indices of the items it held (their results are None).
    error : str
        ``ExceptionType: message`` of the last attempt.
    traceback : str
        The traceback text of the last attempt (may be empty for a lost worker).
    """

    task: int
    items: list[int]
    error: str
    traceback: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class MapResult:
    """The outcome of :meth:`Engine.map`.

    Attributes
    ----------
    results : list
        One entry per item, in item order; None for an item of a failed task.
    failures : list of TaskFailure
    tasks : int
        Number of tasks the items were batched into.
    seconds : float
        Wall time of the map.
    """

    results: list
    failures: list[TaskFailure] = field(default_factory=list)
    tasks: int = 0
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failures


def _run_batch(fn: Callable[[Any], Any], items: Sequence[Any]) -> list:
    """A task: ``fn`` over one batch of items. Module level, so it pickles by reference."""
    return [fn(item) for item in items]


def _error_text(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class Engine:
    """A Dask scheduler to map batched tasks on; use as a context manager.

    Parameters
    ----------
    scheduler : str or None
        None: a :class:`distributed.LocalCluster` with ``workers`` single-threaded worker
        processes (default ``os.cpu_count()``); ``"synchronous"``: no cluster, every batch runs
        in this process through the same code path; ``"tcp://host:port"`` (or any address
        :class:`distributed.Client` accepts): a running scheduler.
    workers : int, optional
        Worker processes of the local cluster (ignored otherwise).
    quiet : bool
        No progress bar (tqdm on stderr, one tick per finished task).
    retries : int
        Automatic retries of a failed task before it is reported.

    Examples
    --------
    >>> with Engine("synchronous", quiet=True) as eng:
    ...     eng.map(abs, [-1, 2, -3]).results
    [1, 2, 3]
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None, *,
                 quiet: bool = False, retries: int = 1) -> None:
        if scheduler is not None and not isinstance(scheduler, str):
            raise UsageError(f"--scheduler: expected an address or `synchronous`; received "
                             f"{scheduler!r}")
        if workers is not None and workers < 1:
            raise UsageError(f"workers: expected a positive number; received {workers}")
        self.scheduler = scheduler
        self.quiet = quiet
        self.retries = int(retries)
        self._workers = workers
        self._cluster: Any = None
        self._client: Any = None
        self._stack = contextlib.ExitStack()

    # -------------------------------------------------------------- lifecycle
    @property
    def synchronous(self) -> bool:
        return self.scheduler == "synchronous"

    @property
    def n_workers(self) -> int:
        """Worker processes (threads of the remote workers, 1 in synchronous mode)."""
        if self.synchronous or self._client is None:
            return 1
        info = self._client.scheduler_info()
        return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))

    def describe(self) -> str:
        """The scheduler in words, for outputs (``roa.json`` ``scheduler``)."""
        if self.synchronous:
            return "synchronous"
        if self.scheduler is None:
            return f"LocalCluster ({self.n_workers} single-threaded worker processes)"
        return f"{self.scheduler} ({self.n_workers} worker threads)"

    def __enter__(self) -> Engine:
        if self.synchronous:
            return self
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - dask[distributed] is a dependency
            raise UsageError(f"--scheduler: dask.distributed is not installed ({exc}); use "
                             f"`--scheduler synchronous`") from None
        try:
            if self.scheduler is None:
                n = self._workers or os.cpu_count() or 1
                self._cluster = self._stack.enter_context(LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=logging.ERROR))
                self._client = self._stack.enter_context(Client(self._cluster))
            else:
                self._client = self._stack.enter_context(
                    Client(self.scheduler, timeout="10s"))
        except (OSError, TimeoutError, ValueError) as exc:
            self._stack.close()
            where = "a local cluster" if self.scheduler is None else f"`{self.scheduler}`"
            raise UsageError(f"--scheduler: cannot connect to {where}: {_error_text(exc)}; "
                             f"expected `synchronous` or a running scheduler's address "
                             f"(tcp://host:port)") from None
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._stack.close()
        self._client = self._cluster = None

    def on_every_worker(self, fn: Callable[..., Any], *args: Any) -> list:
        """``fn(*args)`` once in every worker process (synchronous: once here), outside the
        task queue; e.g. to build each worker's kernel before a timed map. Returns the
        results (one per worker)."""
        if self.synchronous or self._client is None:
            return [fn(*args)]
        return list(self._client.run(fn, *args).values())

    # -------------------------------------------------------------- map
    def batch_size(self, n_items: int, batch: int | None = None) -> int:
        """Items per task: ``batch``, else about four tasks per worker, at most 200 items."""
        if batch is not None:
            return max(1, int(batch))
        return max(1, min(200, math.ceil(n_items / (4 * self.n_workers))))

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], *, batch: int | None = None,
            label: str = "auvsym") -> MapResult:
        """``fn(item)`` for every item, batched into tasks; results in item order.

        Parameters
        ----------
        fn : callable
            Picklable (a module-level function or a :func:`functools.partial` of one); it runs
            on the workers.
        items : sequence
            Picklable task items.
        batch : int, optional
            Items per task (default :meth:`batch_size`).
        label : str
            Prefix of the task keys and the progress bar's description.

        Returns
        -------
        MapResult
            A task that raised is retried ``retries`` times; if it still fails its items are
            None and it is listed in ``failures`` with the error text.
        """
        start = time.perf_counter()
        items = list(items)
        size = self.batch_size(len(items), batch)
        chunks = [list(range(i, min(i + size, len(items)))) for i in range(0, len(items), size)]
        results: list = [None] * len(items)
        failures: list[TaskFailure] = []
        if not chunks:
            return MapResult(results, failures, 0, 0.0)
        with self._progress(len(chunks), label) as bar:
            if self.synchronous or self._client is None:
                for ti, idx in enumerate(chunks):
                    out, fail = self._attempt(fn, [items[i] for i in idx], ti, idx)
                    self._store(results, ti, idx, out, fail, failures)
                    bar.update(1)
            else:
                self._distributed(fn, items, chunks, label, results, failures, bar)
        failures.sort(key=lambda f: f.task)
        return MapResult(results, failures, len(chunks), time.perf_counter() - start)

    def _attempt(self, fn, batch_items, ti, idx):
        """Synchronous: run one batch with up to ``retries`` retries."""
        last: BaseException | None = None
        tb = ""
        for _ in range(self.retries + 1):
            try:
                return _run_batch(fn, batch_items), None
            except Exception as exc:  # noqa: BLE001 -- a task's error is data, reported below
                last, tb = exc, traceback.format_exc()
        assert last is not None
        return None, TaskFailure(ti, list(idx), _error_text(last), tb)

    @staticmethod
    def _store(results, ti, idx, out, fail, failures) -> None:
        if fail is not None:
            failures.append(fail)
            return
        if out is None or len(out) != len(idx):
            failures.append(TaskFailure(ti, list(idx), f"the task returned "
                                        f"{'no' if out is None else len(out)} results for "
                                        f"{len(idx)} items"))
            return
        for i, r in zip(idx, out, strict=True):
            results[i] = r

    def _distributed(self, fn, items, chunks, label, results, failures, bar) -> None:
        from distributed import as_completed

        client = self._client
        token = uuid.uuid4().hex[:8]
        futures = []
        where: dict[str, tuple[int, list[int]]] = {}
        for ti, idx in enumerate(chunks):
            fut = client.submit(_run_batch, fn, [items[i] for i in idx], pure=False,
                                retries=self.retries, key=f"{label}-{token}-{ti}")
            futures.append(fut)
            where[fut.key] = (ti, idx)
        for fut in as_completed(futures):
            ti, idx = where[fut.key]
            if fut.status == "finished":
                self._store(results, ti, idx, fut.result(), None, failures)
            else:
                try:
                    exc = fut.exception()
                    tb_obj = fut.traceback()
                    tb = "".join(traceback.format_tb(tb_obj)) if tb_obj is not None else ""
                    text = _error_text(exc) if exc is not None else f"task {fut.status}"
                except Exception as err:  # noqa: BLE001 -- e.g. a lost worker's CancelledError
                    text, tb = _error_text(err), ""
                failures.append(TaskFailure(ti, list(idx), text, tb))
            bar.update(1)
            fut.release()

    @contextlib.contextmanager
    def _progress(self, total: int, label: str) -> Iterator[Any]:
        if self.quiet:
            yield _NoBar()
            return
        from tqdm import tqdm

        with tqdm(total=total, desc=label, unit="task", file=sys.stderr, leave=False,
                  dynamic_ncols=True) as bar:
            yield bar


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass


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


_PROBLEMS: dict[str, Any] = {}
_KERNELS: dict[tuple, Kernel] = {}


def problem_for(source: ProblemSource) -> Any:
    """The worker process's Problem for ``source``, built on first use (the memo
    ``_PROBLEMS``, keyed by the config hash)."""
    from auvsym.problem import build_problem

    pb = _PROBLEMS.get(source.key)
    if pb is None:
        pb = _PROBLEMS[source.key] = build_problem(source.config)
    return pb


def kernel_for(source: ProblemSource, settings: KernelSettings) -> Kernel:
    """The worker process's :class:`Kernel` for (config, settings), built on first use (the
    memo ``_KERNELS``); its compiled code is loaded from the compile cache by source hash."""
    key = (source.key, settings)
    k = _KERNELS.get(key)
    if k is None:
        k = _KERNELS[key] = Kernel(problem_for(source), settings)
    return k


# ---------------------------------------------------------------------- kernel
@dataclass(frozen=True)
class KernelSettings:
    """How the kernel integrates (hashable: part of the memo key).

    ``mode`` continuous (CVODES on the compiled ODE) or sampled (the compiled sample step);
    ``method`` adams / bdf / None (adams, retried with bdf on failure); the rest as
    :func:`auvsym.sim.integrate.simulate`, except ``max_num_steps`` (SUNDIALS steps per
    output interval): 10000 here against simulate's 100000, so a run the integrator cannot
    finish (a stiff loop under Adams, a loop that blows up) fails in about a tenth of the time;
    the paper's run takes fewer than one step per output interval. ``final_window`` and
    ``e1_threshold`` define the convergence statistic.
    """

    index: int = 0
    mode: str = "continuous"
    method: str | None = None
    rtol: float = 1e-6
    atol: float = 1e-8
    horizon: float = 100.0
    output_dt: float = 0.05
    rate: float = 1000.0
    substeps: int = 1
    compile: bool = True
    max_num_steps: int = 10000
    final_window: float = 0.1
    e1_threshold: float = 1e-3

    @classmethod
    def resolve(cls, problem: Any, index: int = 0, **overrides: Any) -> KernelSettings:
        """The config's ``simulation`` section with ``overrides`` (None keeps the config's)."""
        sc = problem.simulation
        if not 0 <= index < len(problem.trajectories):
            raise ConfigError(f"--trajectory: index {index} out of range; the config has "
                              f"{len(problem.trajectories)} trajectories")
        traj = problem.trajectories[index]
        base = cls(index=index, mode=sc.mode, method=sc.method, rtol=sc.rtol, atol=sc.atol,
                   horizon=float(sc.horizon if sc.horizon is not None else traj.horizon),
                   output_dt=sc.output_dt, rate=sc.rate, final_window=sc.final_window,
                   e1_threshold=sc.e1_threshold)
        out = replace(base, **{k: v for k, v in overrides.items() if v is not None})
        for name in ("horizon", "output_dt", "rtol", "atol", "rate"):
            val = float(getattr(out, name))
            if not (val > 0 and math.isfinite(val)):
                raise ConfigError(f"simulation.{name}: must be positive and finite; "
                                  f"received {val}")
        if out.mode not in ("continuous", "sampled"):
            raise ConfigError(f"simulation.mode: expected continuous or sampled; received "
                              f"`{out.mode}`")
        if out.method not in (None, *_METHODS):
            raise ConfigError(f"simulation.method: expected adams or bdf; received "
                              f"`{out.method}`")
        return out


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
    Build cost (once): the compiled ODE (or sampled segment) and the statistics function from
    the compile cache, and the integrator object. Per run: the integrator over the horizon in
    10 s segments on the output grid, then one call of the statistics function mapped over
    every output (e1 and ||z|| at each output time).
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
        self.compiled = lib.compiled
        self._stats_single = lib["mc_stats"]
        self._integrators: dict[str, BufferedCall] = {}
        if s.mode == "continuous":
            self.n_out = max(1, int(round(s.horizon / s.output_dt)))
            self.dt = s.horizon / self.n_out
            self.k_seg = max(1, min(self.n_out, int(round(SEGMENT_SECONDS / self.dt))))
            f = loop.ode
            self._ode_lib = codegen.compile_functions([f, f.forward(1)], "auvsym_cl_ode",
                                                      compile=s.compile, load_names=["cl_ode"],
                                                      hot=True)
            self.compiled = self.compiled and self._ode_lib.compiled
            self._integrator(s.method or "adams")
            self.t = self.dt * np.arange(self.n_out + 1)
        else:
            n_samples = max(1, int(round(s.horizon * s.rate)))
            self.per_out = max(1, int(round(s.output_dt * s.rate)))
            self.n_out = math.ceil(n_samples / self.per_out)
            self.dt = self.per_out / s.rate
            self.k_seg = max(1, min(self.n_out, int(round(SEGMENT_SECONDS / self.dt))))
            step = loop.sample_step(s.rate, s.substeps)
            seg = step.fold(self.per_out).mapaccum("cl_seg", self.k_seg)
            seg = ca.Function("cl_seg", seg.mx_in(), seg.call(seg.mx_in()), ["xk"], ["xk_out"])
            slib = codegen.compile_functions([seg], "auvsym_cl_sampled", compile=s.compile,
                                             hot=True)
            self.compiled = self.compiled and slib.compiled
            self._seg = BufferedCall(slib["cl_seg"])
            self.t = self.dt * np.arange(self.n_out + 1)
        n = self.n_out + 1
        self._stats = BufferedCall(self._stats_single.map("mc_stats_map", "serial", n, [2], []))

    # -------------------------------------------------------------- build
    def _stats_function(self) -> ca.Function:
        """``mc_stats``: (t, x, p) -> (e1 (6), z_norm): e1, e2 from the controller's law,
        r = nu_d_dot - nu_dot + alpha e2 along the continuous loop (as the diagnostics)."""
        loop, pb = self.loop, self.problem
        t, x, p = loop.symbols()
        eta, nu, x_c, _, p_c = loop.split(x, p)
        jet = loop.jet(t, p)
        _, _, e1, e2 = loop.controller.law()(eta, nu, jet, x_c, p_c)
        if pb.is_rise_nn:
            x_dot = loop.ode(t, x, p)
            nu_dot = loop.state_layout.get(x_dot, "plant.nu")
            gains, _ = loop.controller.split_parameters(p_c)
            nu_d_dot = pb.error_system.nu_d_function(e1, e2, jet, gains.p)[1]
            r = nu_d_dot - nu_dot + gains.alpha * e2
            z = ca.vertcat(e1, e2, r)
        else:
            z = ca.vertcat(e1, e2)
        return ca.Function("mc_stats", [t, x, p], [e1, ca.norm_2(z)], ["t", "x", "p"],
                           ["e1", "z_norm"])

    def _integrator(self, method: str) -> BufferedCall:
        got = self._integrators.get(method)
        if got is not None:
            return got
        s = self.settings
        T, X, P, T0 = ca.MX.sym("t"), ca.MX.sym("x", self.n_x), ca.MX.sym("p", self.n_p), \
            ca.MX.sym("t0")
        dae = {"t": T, "x": X, "p": ca.vertcat(P, T0),
               "ode": self._ode_lib["cl_ode"](T + T0, X, P)}
        opts: dict[str, Any] = dict(_METHODS[method])
        opts.update({"reltol": s.rtol, "abstol": s.atol, "max_num_steps": int(s.max_num_steps)})
        grid = self.dt * np.arange(1, self.k_seg + 1)
        F = ca.integrator(f"mc_{method}", "cvodes", dae, 0.0, grid, opts)
        got = self._integrators[method] = BufferedCall(F)
        return got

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
        s = self.settings
        if s.mode == "continuous":
            method = s.method or "adams"
            X, ok, msg = self._continuous(x0, p, method)
            if not ok and s.method is None:
                X2, ok2, msg2 = self._continuous(x0, p, "bdf")
                if ok2 or X2.shape[0] > X.shape[0]:
                    X, ok, msg, method = X2, ok2, msg2, "bdf (after adams failed)"
                else:
                    msg = f"{msg}; retried with BDF: {msg2}"
        else:
            X, ok, msg = self._sampled(x0, p)
            method = f"sampled {s.rate:g} Hz, rk4 x{s.substeps}"
        return self._reduce(X, p, ok, msg, method, time.perf_counter() - start)

    def _continuous(self, x0, p, method) -> tuple[np.ndarray, bool, str]:
        call = self._integrator(method)
        X = np.empty((self.n_out + 1, self.n_x))
        X[0] = x0
        done = 0
        while done < self.n_out:
            try:
                res = call(x0=X[done], p=np.r_[p, done * self.dt])
            except RuntimeError as exc:
                tcur = float(call.stats().get("tcur", 0.0) or 0.0)
                return X[: done + 1], False, (f"CVODES ({method}) failed at t = "
                                              f"{done * self.dt + tcur:.6g} s: "
                                              f"{_sundials(exc)}")
            take = min(self.k_seg, self.n_out - done)
            block = res["xf"].reshape(self.k_seg, self.n_x)[:take]
            bad = self._first_bad(block)
            if bad is not None:
                X[done + 1 : done + 1 + bad] = block[:bad]
                return X[: done + 1 + bad], False, self._bad_message(done + bad + 1, block, bad)
            X[done + 1 : done + 1 + take] = block
            done += take
        return X, True, ""

    def _sampled(self, x0, p) -> tuple[np.ndarray, bool, str]:
        X = np.empty((self.n_out + 1, self.n_x))
        X[0] = x0
        xk = np.r_[x0, 0.0, p]
        n_row = self.n_x + 1 + self.n_p
        done = 0
        while done < self.n_out:
            out = self._seg(xk=xk)["xk_out"].reshape(self.k_seg, n_row)
            take = min(self.k_seg, self.n_out - done)
            block = out[:take, : self.n_x]
            bad = self._first_bad(block)
            if bad is not None:
                X[done + 1 : done + 1 + bad] = block[:bad]
                return X[: done + 1 + bad], False, self._bad_message(done + bad + 1, block, bad)
            X[done + 1 : done + 1 + take] = block
            done += take
            xk = out[self.k_seg - 1].copy()
        return X, True, ""

    @staticmethod
    def _first_bad(block: np.ndarray) -> int | None:
        finite = np.all(np.isfinite(block), axis=1)
        if finite.all():
            return None
        return int(np.argmax(~finite))

    def _bad_message(self, k: int, block, bad) -> str:
        return f"the state became non-finite at t = {k * self.dt:.6g} s"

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


def _sundials(exc: Exception) -> str:
    import re

    text = str(exc)
    m = re.search(r"(CVode|IDA\w*|CVODES|IDAS)\w* returned \"?(\w+)\"?", text)
    if m:
        return f"SUNDIALS returned {m.group(2)}"
    return (text.strip().splitlines() or [""])[-1].rsplit(": ", 1)[-1].rstrip(".")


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
