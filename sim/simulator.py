"""The one simulator of the closed loop: built once per (problem, trajectory, settings), run from
any initial state and parameter vector.

Continuous mode runs the exact law with sgn on SUNDIALS through ``casadi.integrator`` with the
integrator's own output grid. The right-hand side (or residual) and its forward derivative are
compiled C from :mod:`auvsym._casadi.compile_cache` (CasADi builds the Jacobian a Newton
iteration needs from the forward derivative), wrapped in an MX DAE whose time is shifted by a
parameter, so one integrator object serves every segment of the horizon. The horizon runs in
segments (default 10 s): a failure keeps every finished segment, returned as partial results
with ``success = False``.

Methods (:data:`METHODS`): for CVODES ``adams`` (Adams-Moulton with functional iteration, no
Jacobian, the default: this loop is not stiff and the sign term makes BDF's step sizes collapse)
or ``bdf`` (BDF with a dense Newton solve, about 50-100x dearer here); without an explicit
method a failed Adams run is repeated with BDF (kept when it gets further). IDAS is always BDF +
Newton.

Sampled mode builds one compiled function that runs a whole segment: ``cl_step`` (controller
sample + RK4 plant under zero-order hold) folded over the samples of one output interval and
accumulated over the output intervals of a segment (``fold`` + ``mapaccum``); Python calls it
once per segment.

:func:`auvsym.sim.integrate.simulate` is this simulator plus the run's record and signals; the
Monte Carlo kernel (:class:`auvsym.sim.montecarlo.Kernel`) is this simulator plus a reduction of
each run to its statistics.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from auvsym._casadi import compile_cache as codegen
from auvsym.errors import ConfigError

__all__ = ["METHODS", "INTEGRATORS", "IDAS_OPTIONS", "MODES", "SEGMENT_SECONDS", "Run",
           "Simulator", "BufferedCall", "sundials_detail", "resolve_settings"]

#: CVODES linear multistep methods by name -> casadi options.
METHODS = {
    "adams": {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
    "bdf": {"linear_multistep_method": "bdf", "nonlinear_solver_iteration": "newton"},
}
#: SUNDIALS integrators of the continuous mode.
INTEGRATORS = ("cvodes", "idas")
#: IDAS options. ``calc_ic``: IDAS corrects z(0) (guess 0) to a consistent initial value.
#: ``suppress_algebraic``: the algebraic z = nu_dot is left out of the local error test (the
#: usual choice for an index-1 DAE): z is a function of the state, kinked wherever the sign
#: term of (20) switches, and judging it made IDAS reject 77 % of its steps (paper's 100 s,
#: rtol 1e-6: 11,155 steps, 8,620 error-test failures, 17,954 Jacobian setups, 51 s); without
#: it, 3,314 steps, 704 failures, 1,820 setups, 5.9 s (same load; benchmarks/idas.py). The
#: differential variables are still controlled to rtol, atol.
IDAS_OPTIONS = {"calc_ic": True, "suppress_algebraic": True}
#: Simulation modes.
MODES = ("continuous", "sampled")
#: Simulated seconds per integrator call (segment), the unit of partial results.
SEGMENT_SECONDS = 10.0


class BufferedCall:
    """Call a casadi Function on preallocated numpy arrays (``Function.buffer``).

    Converting a (149, 200) DM result to numpy costs about 1 ms, as much as integrating the
    segment; the buffer interface writes straight into numpy memory instead.
    """

    def __init__(self, F: ca.Function):
        self._buf, self._trigger = F.buffer()
        self.ins = {n: np.zeros(F.sparsity_in(i).nnz()) for i, n in enumerate(F.name_in())}
        self.outs = {n: np.zeros(F.sparsity_out(i).nnz()) for i, n in enumerate(F.name_out())}
        # ignores: CasADi's stub gives the C++ signature (i, buffer, size) but the binding takes
        # the size from the memoryview; numpy types its buffer protocol for Python >= 3.12 only
        for i, n in enumerate(F.name_in()):
            self._buf.set_arg(i, memoryview(self.ins[n]))  # type: ignore[call-arg,arg-type]
        for i, n in enumerate(F.name_out()):
            self._buf.set_res(i, memoryview(self.outs[n]))  # type: ignore[call-arg,arg-type]

    def stats(self) -> dict:
        """The Function's statistics of the last call made through this buffer."""
        return self._buf.stats()

    def __call__(self, **args) -> dict:
        for name, value in args.items():
            self.ins[name][:] = np.ravel(value, order="F")  # CasADi is column-major
        self._trigger()
        return self.outs


def sundials_detail(exc: Exception) -> str:
    """The SUNDIALS flag of a casadi integrator error, without casadi's source paths."""
    text = str(exc)
    m = re.search(r"(CVode|IDA\w*|CVODES|IDAS)\w* returned \"?(\w+)\"?", text)
    if m:
        return f"SUNDIALS returned {m.group(2)}"
    return (text.strip().splitlines() or [""])[-1].rsplit(": ", 1)[-1].rstrip(".")


def _failure_message(t_fail: float, x_last: np.ndarray, detail: str, what: str) -> str:
    if what.startswith("the sampled"):
        hint = "a higher controller rate (--rate), --mode continuous, or smaller gains"
    else:
        hint = ("looser tolerances (--rtol 1e-6 --atol 1e-8), --integrator cvodes with "
                "--method adams or bdf, --mode sampled, or smaller gains")
    return (f"{what} failed at t = {t_fail:.6g} s (||x|| = {np.linalg.norm(x_last):.6g} at the "
            f"last output): {detail}. Try: {hint}")


def _stat_sum(acc: dict, stats: dict) -> None:
    for key in ("nsteps", "nfevals", "netfails", "nniters", "nncfails", "nlinsetups",
                "n_call_jacF", "n_call_daeF"):
        if key in stats:
            acc[key] = acc.get(key, 0) + int(stats[key])


def resolve_settings(problem, index: int = 0, **overrides: Any):
    """The config's ``simulation`` section (a ``SimulationConfig``) with ``overrides`` (None
    keeps the config's) and the horizon resolved (default: trajectory ``index``'s), every
    number checked: ConfigError naming the key otherwise."""
    if not 0 <= index < len(problem.trajectories):
        raise ConfigError(f"--trajectory: index {index} out of range; the config has "
                          f"{len(problem.trajectories)} trajectories")
    sc = problem.simulation
    upd = {k: v for k, v in overrides.items() if v is not None}
    if upd.get("horizon", sc.horizon) is None:
        upd["horizon"] = float(problem.trajectories[index].horizon)
    out = sc.model_copy(update=upd)
    for name in ("horizon", "output_dt", "rtol", "atol", "rate"):
        val = float(getattr(out, name))
        if not (val > 0 and math.isfinite(val)):
            raise ConfigError(f"simulation.{name}: must be positive and finite; received {val}")
    if out.mode not in MODES:
        raise ConfigError(f"simulation.mode: expected continuous or sampled; received "
                          f"`{out.mode}`")
    if out.integrator not in INTEGRATORS:
        raise ConfigError(f"simulation.integrator: unknown integrator `{out.integrator}`; "
                          f"expected {', '.join(INTEGRATORS)}")
    if out.method not in (None, *METHODS):
        raise ConfigError(f"simulation.method: expected adams or bdf; received `{out.method}`")
    if out.integrator == "idas" and out.method not in (None, "bdf"):
        raise ConfigError(f"simulate: idas only has method `bdf`; received `{out.method}`")
    return out


@dataclass
class Run:
    """One run of a :class:`Simulator`: the output times reached, the states on them, whether
    it finished, why not, the method that produced it, and the integrator's statistics."""

    t: np.ndarray
    x: np.ndarray
    success: bool
    message: str
    method: str
    t_fail: float | None = None
    stats: dict = field(default_factory=dict)
    build_seconds: float = 0.0
    integrate_seconds: float = 0.0


class Simulator:
    """The closed loop of trajectory ``index`` of ``problem`` under ``settings``, built once.

    Parameters
    ----------
    problem : auvsym.problem.Problem
    index : int
    settings : SimulationConfig
        The run's settings (:func:`resolve_settings`: the config's section with overrides);
        ``horizon`` must be set.
    loop : auvsym.closed_loop.ClosedLoop, optional
        The loop to integrate (default ``problem.closed_loop(index)``).
    compile : bool
        False: CasADi's virtual machine.
    substeps : int
        Sampled mode: RK4 steps of the plant per sample.
    max_num_steps : int
        SUNDIALS steps allowed per output interval.
    segment : float
        Seconds of simulated time per integrator call.
    idas_options : dict, optional
        IDAS only: casadi options over :data:`IDAS_OPTIONS`.

    Attributes
    ----------
    n_out, dt : output intervals and their length [s]; ``t_grid`` = dt * (0..n_out)
    compiled : bool
    library : the compile-cache entry of the loop's code
    build_seconds : float
    """

    def __init__(self, problem, index: int, settings, *, loop=None, compile: bool = True,
                 substeps: int = 1, max_num_steps: int = 100000,
                 segment: float = SEGMENT_SECONDS, idas_options: dict | None = None):
        t_build = time.perf_counter()
        self.loop = loop if loop is not None else problem.closed_loop(index)
        self.settings = s = settings
        if s.horizon is None:
            raise ValueError("Simulator: settings.horizon must be resolved (resolve_settings)")
        if s.mode == "sampled" and substeps < 1:
            raise ConfigError(f"simulate: `substeps` must be >= 1; received {substeps}")
        self.mode, self.integrator = s.mode, s.integrator
        self.horizon = float(s.horizon)
        self.compile, self.substeps = compile, int(substeps)
        self.max_num_steps = int(max_num_steps)
        self.idas_options = idas_options
        self.n_x, self.n_p = self.loop.n_x, self.loop.n_p
        self._calls: dict[str, BufferedCall] = {}
        if s.mode == "continuous":
            self.n_out = max(1, int(round(self.horizon / s.output_dt)))
            self.dt = self.horizon / self.n_out
            self.k_seg = max(1, min(self.n_out, int(round(segment / self.dt))))
            if s.integrator == "cvodes":
                f = self.loop.ode
                self.lib = codegen.compile_functions([f, f.forward(1)], "auvsym_cl_ode",
                                                     compile=compile, load_names=["cl_ode"],
                                                     hot=True)
            else:
                f = self.loop.dae
                self.lib = codegen.compile_functions([f, f.forward(1)], "auvsym_cl_dae",
                                                     compile=compile, load_names=["cl_dae"],
                                                     hot=True)
            self.default_method = s.method or ("adams" if s.integrator == "cvodes" else "bdf")
            self._integrator(self.default_method)
        else:
            rate = float(s.rate)
            n_samples = max(1, int(round(self.horizon * rate)))
            self.per_out = max(1, int(round(s.output_dt * rate)))
            self.n_out = math.ceil(n_samples / self.per_out)
            self.dt = self.per_out / rate
            self.k_seg = max(1, min(self.n_out, int(round(segment / self.dt))))
            step = self.loop.sample_step(rate, self.substeps)
            seg = step.fold(self.per_out).mapaccum("cl_seg", self.k_seg)
            seg = ca.Function("cl_seg", seg.mx_in(), seg.call(seg.mx_in()), ["xk"], ["xk_out"])
            self.lib = codegen.compile_functions([seg], "auvsym_cl_sampled", compile=compile,
                                                 hot=True)
            self._seg = BufferedCall(self.lib["cl_seg"])
            self.default_method = f"euler controller, rk4 x{self.substeps} plant"
        self.compiled = self.lib.compiled
        self.t_grid = self.dt * np.arange(self.n_out + 1)
        self.build_seconds = time.perf_counter() - t_build

    # ------------------------------------------------------------------ build
    def _integrator(self, method: str) -> BufferedCall:
        got = self._calls.get(method)
        if got is not None:
            return got
        s = self.settings
        T, X, P, T0 = ca.MX.sym("t"), ca.MX.sym("x", self.n_x), ca.MX.sym("p", self.n_p), \
            ca.MX.sym("t0")
        if self.integrator == "cvodes":
            dae = {"t": T, "x": X, "p": ca.vertcat(P, T0),
                   "ode": self.lib["cl_ode"](T + T0, X, P)}
            opts: dict[str, Any] = dict(METHODS[method])
        else:
            Z = ca.MX.sym("z", 6)
            ode, alg = self.lib["cl_dae"](T + T0, X, Z, P)
            dae = {"t": T, "x": X, "z": Z, "p": ca.vertcat(P, T0), "ode": ode, "alg": alg}
            opts = {**IDAS_OPTIONS, **(self.idas_options or {})}
        opts.update({"reltol": float(s.rtol), "abstol": float(s.atol),
                     "max_num_steps": self.max_num_steps})
        grid = self.dt * np.arange(1, self.k_seg + 1)
        F = ca.integrator("closed_loop", self.integrator, dae, 0.0, grid, opts)
        got = self._calls[method] = BufferedCall(F)
        return got

    # ------------------------------------------------------------------ runs
    def run(self, x0, p) -> Run:
        """One run from the closed-loop state ``x0`` with the parameter vector ``p``."""
        x0 = np.asarray(x0, float).reshape(self.n_x)
        p = np.asarray(p, float).reshape(self.n_p)
        if self.mode == "sampled":
            return self._sampled(x0, p)
        res = self._continuous(x0, p, self.default_method)
        if not res.success and self.settings.method is None and self.integrator == "cvodes":
            # Adams with functional iteration fails on stiff loops: BDF + Newton is the remedy
            alt = self._continuous(x0, p, "bdf")
            if alt.success or alt.t[-1] > res.t[-1]:
                alt.method = "bdf (after adams failed)"
                alt.build_seconds += res.build_seconds
                alt.integrate_seconds += res.integrate_seconds
                return alt
            res.message = f"{res.message}; retried with BDF: {alt.message}"
            res.integrate_seconds += alt.integrate_seconds
            res.build_seconds += alt.build_seconds
        return res

    def _continuous(self, x0, p, method: str) -> Run:
        t_build = time.perf_counter()
        call = self._integrator(method)
        build = time.perf_counter() - t_build
        n_out, dt, k_seg, n_x = self.n_out, self.dt, self.k_seg, self.n_x
        idas = self.integrator == "idas"
        what = self.integrator.upper()
        T = np.empty(n_out + 1)
        X = np.empty((n_out + 1, n_x))
        T[0], X[0] = 0.0, x0
        stats: dict = {}
        success, message, t_fail = True, "", None
        z_guess = np.zeros(6)
        done = 0
        start = time.perf_counter()
        while done < n_out:
            t0 = done * dt
            args = {"x0": X[done], "p": np.r_[p, t0]}
            if idas:
                args["z0"] = z_guess
            try:
                res = call(**args)
            except RuntimeError as exc:
                st = call.stats()
                _stat_sum(stats, st)
                tcur = st.get("tcur", np.nan)
                t_fail = t0 + float(tcur) if np.isfinite(tcur) else t0
                success = False
                message = _failure_message(t_fail, X[done], sundials_detail(exc), what)
                break
            _stat_sum(stats, call.stats())
            take = min(k_seg, n_out - done)
            block = res["xf"].reshape(k_seg, n_x)[:take]
            finite = np.all(np.isfinite(block), axis=1)
            if not finite.all():
                bad = int(np.argmax(~finite))
                t_fail = t0 + (bad + 1) * dt
                success = False
                message = _failure_message(t_fail, X[done] if bad == 0 else block[bad - 1],
                                           "the state became non-finite", what)
                take = bad
            T[done + 1 : done + 1 + take] = t0 + dt * np.arange(1, take + 1)
            X[done + 1 : done + 1 + take] = block[:take]
            done += take
            if not success:
                break
            if idas:
                z_guess = res["zf"].reshape(k_seg, 6)[take - 1].copy()
        return Run(T[: done + 1], X[: done + 1], success, message, method, t_fail, stats,
                   build, time.perf_counter() - start)

    def _sampled(self, x0, p) -> Run:
        rate = float(self.settings.rate)
        n_out, k_seg, n_x = self.n_out, self.k_seg, self.n_x
        xk = np.r_[x0, 0.0, p]
        n_row = n_x + 1 + self.n_p
        T = np.empty(n_out + 1)
        X = np.empty((n_out + 1, n_x))
        T[0], X[0] = 0.0, x0
        success, message, t_fail = True, "", None
        done = 0
        start = time.perf_counter()
        while done < n_out:
            out = self._seg(xk=xk)["xk_out"].reshape(k_seg, n_row)
            take = min(k_seg, n_out - done)
            block = out[:take, : n_x + 1]
            finite = np.all(np.isfinite(block), axis=1)
            if not finite.all():
                bad = int(np.argmax(~finite))
                t_fail = (done + bad + 1) * self.dt
                success = False
                message = _failure_message(t_fail, X[done] if bad == 0 else block[bad - 1, :-1],
                                           "the state became non-finite",
                                           "the sampled-data loop")
                take = bad
            T[done + 1 : done + 1 + take] = block[:take, -1] / rate
            X[done + 1 : done + 1 + take] = block[:take, :-1]
            done += take
            if not success:
                break
            xk = out[k_seg - 1].copy()
        return Run(T[: done + 1], X[: done + 1], success, message, self.default_method, t_fail,
                   {"samples": int(done * self.per_out)}, 0.0, time.perf_counter() - start)
