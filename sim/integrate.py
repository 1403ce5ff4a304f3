"""Integrate the closed loop: continuous (CVODES or IDAS) and sampled-data modes.

Continuous mode runs the exact law with sgn on SUNDIALS through ``casadi.integrator`` with the
integrator's own output grid. The right-hand side (or residual) and its forward derivative are
compiled C from :mod:`auvsym._casadi.compile_cache` (CasADi builds the Jacobian a Newton
iteration needs from the forward derivative), wrapped in an MX DAE whose time is shifted by a
parameter, so one integrator object serves every segment of the horizon. The horizon runs in
segments (default 10 s): a failure keeps every finished segment, which :func:`simulate` returns as
partial results with ``success = False``.

Methods (:data:`METHODS`): for CVODES ``adams`` (Adams-Moulton with functional iteration, no
Jacobian, the default: this loop is not stiff and the sign term makes BDF's step sizes collapse)
or ``bdf`` (BDF with a dense Newton solve, about 50-100x dearer here); without an explicit
method a failed Adams run is repeated with BDF. IDAS is always BDF + Newton.

Sampled mode builds one compiled function that runs a whole segment: ``cl_step`` (controller
sample + RK4 plant under zero-order hold) folded over the samples of one output interval and
accumulated over the output intervals of a segment (``fold`` + ``mapaccum``); Python calls it
once per segment.
"""

from __future__ import annotations

import math
import re
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, cast

import casadi as ca
import numpy as np

from auvsym._casadi import compile_cache as codegen
from auvsym.errors import ConfigError
from auvsym.sim.closed_loop import ClosedLoop
from auvsym.sim.outputs import time_series

__all__ = ["METHODS", "INTEGRATORS", "IDAS_OPTIONS", "MODES", "IntegratorWarning", "SimResult",
           "simulate", "idas_report"]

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


class IntegratorWarning(UserWarning):
    """A run that succeeded but spent its time on a method unsuited to it (the statistics)."""

#: Output intervals per integrator call (segment), the unit of partial results.
SEGMENT_SECONDS = 10.0


@dataclass
class SimResult:
    """One closed-loop run.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Output times [s] (t[0] = 0). On failure, the times reached before it.
    x : ndarray, shape (N, n_x)
        Closed-loop state on ``t``: eta, nu, vec W_hat, vec V_hat, v.
    success : bool
    message : str
        "" on success; on failure where it failed, the state norm and what to try.
    mode, integrator, method : str
    compiled : bool
        Whether compiled C ran (False: CasADi virtual machine).
    horizon : float
        Requested horizon [s].
    options : dict
        rtol, atol, rate, output_dt, substeps.
    stats : dict
        Integrator statistics summed over segments (steps, RHS evaluations, ...).
    build_seconds, integrate_seconds : float
        Wall time to build (generate, compile or load, create integrators) and to integrate.
    t_fail : float or None
        Time the integrator reached when it failed.
    library : dict or None
        The cache entry used (path, key, rebuilt, seconds).
    closed_loop : ClosedLoop
    """

    t: np.ndarray
    x: np.ndarray
    success: bool
    message: str
    mode: str
    integrator: str
    method: str
    compiled: bool
    horizon: float
    options: dict
    stats: dict = field(default_factory=dict)
    build_seconds: float = 0.0
    integrate_seconds: float = 0.0
    t_fail: float | None = None
    library: dict | None = None
    closed_loop: ClosedLoop | None = None

    # ------------------------------------------------------------------ signals
    def series(self) -> dict[str, np.ndarray]:
        """Every output signal on :attr:`t` (:func:`auvsym.sim.outputs.time_series`), cached."""
        cached = self.__dict__.get("_series")
        if cached is None:
            cached = self.__dict__["_series"] = time_series(self)
        return cached

    @property
    def eta(self) -> np.ndarray:
        """Pose eta on :attr:`t`, shape (N, 6)."""
        cl = cast(ClosedLoop, self.closed_loop)  # simulate() always sets it
        return cl.state_layout.get(self.x, "plant.eta")

    @property
    def nu(self) -> np.ndarray:
        """Body velocity nu on :attr:`t`, shape (N, 6)."""
        cl = cast(ClosedLoop, self.closed_loop)  # simulate() always sets it
        return cl.state_layout.get(self.x, "plant.nu")

    @property
    def tau(self) -> np.ndarray:
        """Control tau on :attr:`t`, shape (N, 6)."""
        return self.series()["tau"]

    @property
    def e1(self) -> np.ndarray:
        """Tracking error e1 = eta_d - eta on :attr:`t`, shape (N, 6)."""
        return self.series()["e1"]

    @property
    def e2(self) -> np.ndarray:
        """Velocity error e2 on :attr:`t`, shape (N, 6)."""
        return self.series()["e2"]

    def to_dict(self) -> dict:
        """JSON-ready run description (no time series)."""
        return {
            "success": self.success, "message": self.message, "mode": self.mode,
            "integrator": self.integrator, "method": self.method, "compiled": self.compiled,
            "horizon_s": self.horizon, "t_end_s": float(self.t[-1]) if self.t.size else 0.0,
            "n_outputs": int(self.t.size), "options": self.options, "stats": self.stats,
            "wall_time_s": {"build": self.build_seconds, "integrate": self.integrate_seconds},
            "t_fail_s": self.t_fail, "library": self.library,
        }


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


def _pick(value, default):
    return default if value is None else value


def _stat_sum(acc: dict, stats: dict) -> None:
    for key in ("nsteps", "nfevals", "netfails", "nniters", "nncfails", "nlinsetups",
                "n_call_jacF", "n_call_daeF"):
        if key in stats:
            acc[key] = acc.get(key, 0) + int(stats[key])


def _failure_message(t_fail: float, x_last: np.ndarray, detail: str, what: str) -> str:
    if what.startswith("the sampled"):
        hint = "a higher controller rate (--rate), --mode continuous, or smaller gains"
    else:
        hint = ("looser tolerances (--rtol 1e-6 --atol 1e-8), --integrator cvodes with "
                "--method adams or bdf, --mode sampled, or smaller gains")
    return (f"{what} failed at t = {t_fail:.6g} s (||x|| = {np.linalg.norm(x_last):.6g} at the "
            f"last output): {detail}. Try: {hint}")


def _sundials_detail(exc: Exception) -> str:
    """The SUNDIALS flag of a casadi integrator error, without casadi's source paths."""
    text = str(exc)
    m = re.search(r"(CVode|IDA\w*|CVODES|IDAS)\w* returned \"?(\w+)\"?", text)
    if m:
        return f"SUNDIALS returned {m.group(2)}"
    return text.strip().splitlines()[-1].rsplit(": ", 1)[-1].rstrip(".")


def simulate(problem, index: int = 0, *, mode: str | None = None,
             integrator: str | None = None, method: str | None = None,
             rtol: float | None = None, atol: float | None = None, rate: float | None = None,
             horizon: float | None = None, output_dt: float | None = None,
             compile: bool = True, substeps: int = 1, max_num_steps: int = 100000,
             segment: float = SEGMENT_SECONDS, idas_options: dict | None = None) -> SimResult:
    """Simulate trajectory ``index`` of ``problem`` (docs/formulation.md section 8 for the paper's
    case).

    Parameters
    ----------
    problem : auvsym.problem.Problem
    index : int, optional
        Trajectory index.
    mode : {"continuous", "sampled"}, optional
    integrator : {"cvodes", "idas"}, optional
        Continuous mode only.
    method : {"adams", "bdf"}, optional
        CVODES method. Default: ``adams``, and if that fails, a second run with ``bdf``
        (whose result is kept when it gets further; ``SimResult.method`` says so).
    rtol, atol : float, optional
        Integrator tolerances (continuous mode).
    rate : float, optional
        Controller rate [Hz] (sampled mode).
    horizon, output_dt : float, optional
        [s]; defaults from ``problem.simulation`` (horizon: the trajectory's).
    compile : bool, optional
        False: run CasADi's virtual machine.
    substeps : int, optional
        Sampled mode: RK4 steps of the plant per sample, default 1.
    max_num_steps : int, optional
        SUNDIALS steps allowed per output interval.
    segment : float, optional
        Seconds of simulated time per integrator call.
    idas_options : dict, optional
        IDAS only: casadi options over :data:`IDAS_OPTIONS` (e.g. ``{"suppress_algebraic":
        False}`` to put z back into the error test, as before issue 13).

    Returns
    -------
    SimResult
        ``success`` is False when the integrator failed or the state became non-finite; ``t``,
        ``x`` then hold what was reached.
    """
    sc = problem.simulation
    mode = _pick(mode, sc.mode)
    integrator = _pick(integrator, sc.integrator)
    if mode not in MODES:
        raise ConfigError(f"simulate: unknown mode `{mode}`; expected {', '.join(MODES)}")
    if integrator not in INTEGRATORS:
        raise ConfigError(f"simulate: unknown integrator `{integrator}`; expected "
                          f"{', '.join(INTEGRATORS)}")
    method = _pick(method, sc.method)
    auto = method is None and integrator == "cvodes"
    method = _pick(method, "adams" if integrator == "cvodes" else "bdf")
    if integrator == "cvodes" and method not in METHODS:
        raise ConfigError(f"simulate: unknown method `{method}`; expected {', '.join(METHODS)}")
    if integrator == "idas" and method != "bdf":
        raise ConfigError(f"simulate: idas only has method `bdf`; received `{method}`")
    traj = problem.trajectories[index]
    horizon = float(_pick(horizon, sc.horizon if sc.horizon is not None else traj.horizon))
    output_dt = float(_pick(output_dt, sc.output_dt))
    rtol = float(_pick(rtol, sc.rtol))
    atol = float(_pick(atol, sc.atol))
    rate = float(_pick(rate, sc.rate))
    for name, val in (("horizon", horizon), ("output_dt", output_dt), ("rtol", rtol),
                      ("atol", atol), ("rate", rate)):
        if not (val > 0 and math.isfinite(val)):
            raise ConfigError(f"simulation.{name}: must be positive and finite; received {val}")
    cl = ClosedLoop(problem, index)
    if mode == "continuous":
        res = _continuous(cl, integrator, method, rtol, atol, horizon, output_dt, compile,
                          max_num_steps, segment, idas_options)
        if auto and not res.success:
            # Adams with functional iteration fails on stiff loops: BDF + Newton is the remedy
            alt = _continuous(cl, integrator, "bdf", rtol, atol, horizon, output_dt, compile,
                              max_num_steps, segment)
            if alt.success or alt.t[-1] > res.t[-1]:
                alt.method = "bdf (after adams failed)"
                alt.build_seconds += res.build_seconds
                alt.integrate_seconds += res.integrate_seconds
                return alt
        return res
    return _sampled(cl, rate, horizon, output_dt, compile, int(substeps), segment)


# ---------------------------------------------------------------------- continuous
def _continuous(cl: ClosedLoop, integrator, method, rtol, atol, horizon, output_dt, compile,
                max_num_steps, segment, idas_options=None) -> SimResult:
    t_build = time.perf_counter()
    n_out = max(1, int(round(horizon / output_dt)))
    dt = horizon / n_out
    k_seg = max(1, min(n_out, int(round(segment / dt))))
    T = ca.MX.sym("t")
    X = ca.MX.sym("x", cl.n_x)
    P = ca.MX.sym("p", cl.n_p)
    T0 = ca.MX.sym("t0")
    if integrator == "cvodes":
        f = cl.ode
        lib = codegen.compile_functions([f, f.forward(1)], "auvsym_cl_ode", compile=compile,
                                        load_names=["cl_ode"], hot=True)
        dae = {"t": T, "x": X, "p": ca.vertcat(P, T0), "ode": lib["cl_ode"](T + T0, X, P)}
        opts: dict[str, Any] = dict(METHODS[method])
    else:
        f = cl.dae
        lib = codegen.compile_functions([f, f.forward(1)], "auvsym_cl_dae", compile=compile,
                                        load_names=["cl_dae"], hot=True)
        Z = ca.MX.sym("z", 6)
        ode, alg = lib["cl_dae"](T + T0, X, Z, P)
        dae = {"t": T, "x": X, "z": Z, "p": ca.vertcat(P, T0), "ode": ode, "alg": alg}
        opts = {**IDAS_OPTIONS, **(idas_options or {})}
    opts.update({"reltol": rtol, "abstol": atol, "max_num_steps": int(max_num_steps)})
    grid = dt * np.arange(1, k_seg + 1)
    F = ca.integrator("closed_loop", integrator, dae, 0.0, grid, opts)
    call = BufferedCall(F)
    build_seconds = time.perf_counter() - t_build

    ts = [0.0]
    xs = [cl.x0.copy()]
    stats: dict = {}
    success, message, t_fail = True, "", None
    z_guess = np.zeros(6)
    start = time.perf_counter()
    done = 0
    while done < n_out:
        t0 = done * dt
        args = {"x0": xs[-1], "p": np.r_[cl.p, t0]}
        if integrator == "idas":
            args["z0"] = z_guess
        try:
            res = call(**args)
        except RuntimeError as exc:
            st = call.stats()
            _stat_sum(stats, st)
            t_fail = t0 + float(st.get("tcur", 0.0)) if np.isfinite(st.get("tcur", np.nan)) \
                else t0
            detail = _sundials_detail(exc)
            success = False
            message = _failure_message(t_fail, xs[-1], detail, integrator.upper())
            break
        _stat_sum(stats, call.stats())
        Xs = res["xf"].reshape(k_seg, cl.n_x).copy()
        take = min(k_seg, n_out - done)
        if not np.all(np.isfinite(Xs[:take])):
            bad = int(np.argmax(~np.all(np.isfinite(Xs[:take]), axis=1)))
            Xs, take = Xs[:bad], bad
            t_fail = t0 + (bad + 1) * dt
            success = False
            message = _failure_message(t_fail, xs[-1] if bad == 0 else Xs[-1],
                                       "the state became non-finite", integrator.upper())
        ts.extend(t0 + dt * np.arange(1, take + 1))
        xs.extend(Xs[:take])
        done += take
        if not success:
            break
        if integrator == "idas":
            z_guess = res["zf"].reshape(k_seg, 6)[take - 1].copy()
    integrate_seconds = time.perf_counter() - start
    if integrator == "idas":
        note = idas_report(stats, integrate_seconds)
        if note:
            warnings.warn(note, IntegratorWarning, stacklevel=3)
    return SimResult(
        t=np.asarray(ts), x=np.asarray(xs), success=success, message=message,
        mode="continuous", integrator=integrator, method=method, compiled=lib.compiled,
        horizon=horizon, options={"rtol": rtol, "atol": atol, "output_dt": dt,
                                  "max_num_steps": int(max_num_steps)},
        stats=stats, build_seconds=build_seconds, integrate_seconds=integrate_seconds,
        t_fail=t_fail, library=_lib_dict(lib), closed_loop=cl)


def idas_report(stats: dict, seconds: float) -> str:
    """One line on an IDAS run that spent much of its effort on rejected steps or Jacobians
    (error-test failures above 10 % of the steps, or Jacobian setups above 25 %), else "".

    IDAS is BDF + Newton only: every setup is a dense Jacobian of the whole loop (from the
    forward derivative) and its LU factorisation, where CVODES Adams needs none; the sign term
    of (20) forces step-size cuts. The run stays the M-never-inverted cross-check of CVODES."""
    steps = int(stats.get("nsteps", 0))
    fails = int(stats.get("netfails", 0))
    setups = int(stats.get("nlinsetups", 0))
    if steps <= 0 or (fails <= 0.1 * steps and setups <= 0.25 * steps):
        return ""
    return (f"IDAS took {steps} steps with {fails} error-test failures and {setups} Jacobian "
            f"setups ({seconds:.2f} s): BDF + Newton on this loop is a cross-check, not a fast "
            f"path; --integrator cvodes (Adams, no Jacobian) integrates the same loop much "
            f"faster")


def _lib_dict(lib: codegen.CompiledFunctions) -> dict:
    d = {"compiled": lib.compiled, "message": lib.message, "seconds": lib.seconds}
    if lib.library is not None:
        d.update({"path": str(lib.library.path), "key": lib.library.key,
                  "rebuilt": lib.library.rebuilt, "compile_seconds": lib.library.seconds})
    return d


# ---------------------------------------------------------------------- sampled
def _sampled(cl: ClosedLoop, rate, horizon, output_dt, compile, substeps, segment) -> SimResult:
    if substeps < 1:
        raise ConfigError(f"simulate: `substeps` must be >= 1; received {substeps}")
    t_build = time.perf_counter()
    n_samples = max(1, int(round(horizon * rate)))
    per_out = max(1, int(round(output_dt * rate)))
    n_out = math.ceil(n_samples / per_out)
    dt_out = per_out / rate
    k_seg = max(1, min(n_out, int(round(segment / dt_out))))
    step = cl.sample_step(rate, substeps)
    chunk = step.fold(per_out)
    seg = chunk.mapaccum("cl_seg", k_seg)
    seg = ca.Function("cl_seg", seg.mx_in(), seg.call(seg.mx_in()), ["xk"], ["xk_out"])
    lib = codegen.compile_functions([seg], "auvsym_cl_sampled", compile=compile, hot=True)
    call = BufferedCall(lib["cl_seg"])
    build_seconds = time.perf_counter() - t_build

    xk = np.r_[cl.x0, 0.0, cl.p]
    n_row = cl.n_x + 1 + cl.n_p
    ts = [0.0]
    xs = [cl.x0.copy()]
    success, message, t_fail = True, "", None
    done = 0
    start = time.perf_counter()
    while done < n_out:
        out = call(xk=xk)["xk_out"].reshape(k_seg, n_row)[:, : cl.n_x + 1].copy()
        take = min(k_seg, n_out - done)
        block = out[:take]
        finite = np.all(np.isfinite(block), axis=1)
        if not finite.all():
            bad = int(np.argmax(~finite))
            block, take = block[:bad], bad
            t_fail = (done + bad + 1) * dt_out
            success = False
            message = _failure_message(t_fail, xs[-1] if bad == 0 else block[-1, :-1],
                                       "the state became non-finite", "the sampled-data loop")
        ts.extend(block[:, -1] / rate)
        xs.extend(block[:, :-1])
        done += take
        if not success:
            break
        xk = np.r_[out[k_seg - 1], cl.p]
    integrate_seconds = time.perf_counter() - start
    return SimResult(
        t=np.asarray(ts), x=np.asarray(xs), success=success, message=message, mode="sampled",
        integrator="zoh-rk4", method=f"euler controller, rk4 x{substeps} plant",
        compiled=lib.compiled, horizon=horizon,
        options={"rate": rate, "output_dt": dt_out, "substeps": substeps,
                 "samples": int(n_out * per_out)},
        stats={"samples": int(done * per_out)}, build_seconds=build_seconds,
        integrate_seconds=integrate_seconds, t_fail=t_fail, library=_lib_dict(lib),
        closed_loop=cl)
