"""Simulate the closed loop once: :func:`simulate` is the one simulator
(:class:`~auvsym.sim.simulator.Simulator`: CVODES or IDAS in continuous mode, the compiled
sample step in sampled mode; its docstring says how) run from the config's initial state, plus
the record of the run (:class:`SimResult`) and its signals (:func:`auvsym.sim.outputs.
time_series`)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from auvsym._casadi import compile_cache as codegen
from auvsym.sim.closed_loop import DiagnosedLoop
from auvsym.sim.outputs import time_series
from auvsym.sim.simulator import (
    IDAS_OPTIONS,
    INTEGRATORS,
    METHODS,
    MODES,
    SEGMENT_SECONDS,
    Simulator,
    resolve_settings,
)

# METHODS, INTEGRATORS, IDAS_OPTIONS and MODES are the simulator's, named here for the callers
# of simulate()
__all__ = ["METHODS", "INTEGRATORS", "IDAS_OPTIONS", "MODES", "IntegratorWarning", "SimResult",
           "simulate", "idas_report"]

class IntegratorWarning(UserWarning):
    """A run that succeeded but spent its time on a method unsuited to it (the statistics)."""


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
    closed_loop : DiagnosedLoop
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
    closed_loop: DiagnosedLoop | None = None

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
        cl = cast(DiagnosedLoop, self.closed_loop)  # simulate() always sets it
        return cl.state_layout.get(self.x, "plant.eta")

    @property
    def nu(self) -> np.ndarray:
        """Body velocity nu on :attr:`t`, shape (N, 6)."""
        cl = cast(DiagnosedLoop, self.closed_loop)  # simulate() always sets it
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
    settings = resolve_settings(problem, index, mode=mode, integrator=integrator,
                                method=method, rtol=rtol, atol=atol, rate=rate,
                                horizon=horizon, output_dt=output_dt)
    cl = DiagnosedLoop(problem, index)
    sim = Simulator(problem, index, settings, loop=cl, compile=compile, substeps=int(substeps),
                    max_num_steps=max_num_steps, segment=segment, idas_options=idas_options)
    run = sim.run(cl.x0, cl.p)
    options: dict
    if settings.mode == "continuous":
        integrator = settings.integrator
        options = {"rtol": float(settings.rtol), "atol": float(settings.atol),
                   "output_dt": sim.dt, "max_num_steps": int(max_num_steps)}
        if integrator == "idas":
            note = idas_report(run.stats, run.integrate_seconds)
            if note:
                warnings.warn(note, IntegratorWarning, stacklevel=2)
    else:
        integrator = "zoh-rk4"
        options = {"rate": float(settings.rate), "output_dt": sim.dt, "substeps": sim.substeps,
                   "samples": int(sim.n_out * sim.per_out)}
    return SimResult(
        t=run.t, x=run.x, success=run.success, message=run.message, mode=settings.mode,
        integrator=integrator, method=run.method, compiled=sim.compiled, horizon=sim.horizon,
        options=options, stats=run.stats, build_seconds=sim.build_seconds + run.build_seconds,
        integrate_seconds=run.integrate_seconds, t_fail=run.t_fail,
        library=_lib_dict(sim.lib), closed_loop=cl)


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
