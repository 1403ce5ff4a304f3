"""Test vectors of the export: a closed-loop run of the Python controller recorded sample by
sample (:func:`record_vectors`; in float mode the double controller replayed on
float32-rounded inputs) and the little-endian file ``main.c`` replays (:class:`TestVectors`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from auvsym.errors import CodegenError, ConfigError
from auvsym.export.kernels import step_functions
from auvsym.export.plan import (
    INPUT,
    NEXT_STATE,
    OUTPUT,
    VECTORS,
    CSignature,
    ExportPlan,
    allocation_outputs,
    plan,
    vectors_layout,
)
from auvsym.layout import PLANT_STATE, Layout

if TYPE_CHECKING:
    from auvsym.problem import Problem

__all__ = ["TestVectors", "record_vectors", "record"]

_MAGIC = b"AUVSYMV1"
_FORMAT_VERSION = 1.0


# ----------------------------------------------------------------------------- test vectors
@dataclass
class TestVectors:
    """A recorded closed-loop run and the Python controller's outputs on it.

    Attributes
    ----------
    dt : float
        Sample period (s).
    records : ndarray, shape (N, layout.size)
        Per sample, the fields of :attr:`layout`: measured eta, nu, the desired jet columns,
        then the reference tau, e1, e2 of the step at that sample (and u, scale of its thrust
        allocation for a vehicle with thrusters).
    e2_0 : ndarray
        The captured parameters (:attr:`CSignature.captured`: e2(0)) from the first sample.
    x_c0 : ndarray, shape (n_state,)
        Controller state before the first step.
    checkpoints : ndarray, shape (N // every, n_state)
        Controller state after samples every-1, 2 every-1, ...
    every : int
    layout : Layout
        One record (:func:`vectors_layout`; :data:`VECTORS` without thrust allocation).
    """

    __test__ = False  # not a pytest class

    dt: float
    records: np.ndarray
    e2_0: np.ndarray
    x_c0: np.ndarray
    checkpoints: np.ndarray
    every: int
    layout: Layout = VECTORS

    @property
    def output(self) -> Layout:
        """The reference outputs of a record (the C output struct)."""
        if self.layout is VECTORS:
            return OUTPUT
        return Layout("c.output", [(f.short_name, f.shape, f.description) for f in self.layout
                                   if f.name.startswith("output.")])

    @property
    def n_samples(self) -> int:
        return int(self.records.shape[0])

    def field(self, name: str) -> np.ndarray:
        """One (N, size) column block of :attr:`records` by its :attr:`layout` field name."""
        return self.layout.get(self.records, name)

    def scales(self) -> np.ndarray:
        """max over samples of ||y||_inf for each output field, and of ||x_c||_inf."""
        s = [float(np.max(np.abs(self.field(f.name)))) for f in self.output]
        s.append(float(np.max(np.abs(self.checkpoints)) if self.checkpoints.size else 1.0))
        return np.array(s)

    def write(self, path: str | Path) -> int:
        """Write the little-endian binary file ``main.c`` reads; returns its size in bytes."""
        n_state = self.x_c0.size
        head = np.array([_FORMAT_VERSION, self.n_samples, INPUT.size, self.output.size, n_state,
                         self.every, self.dt, len(self.checkpoints)], dtype="<f8")
        with open(path, "wb") as fh:
            fh.write(_MAGIC)
            head.tofile(fh)
            self.scales().astype("<f8").tofile(fh)
            self.e2_0.astype("<f8").tofile(fh)
            self.x_c0.astype("<f8").tofile(fh)
            for c in range(self.n_samples // self.every):
                lo = c * self.every
                self.records[lo : lo + self.every].astype("<f8").tofile(fh)
                self.checkpoints[c].astype("<f8").tofile(fh)
            rest = self.records[(self.n_samples // self.every) * self.every :]
            rest.astype("<f8").tofile(fh)
        return Path(path).stat().st_size


def _chunked_accum(one: ca.Function, x0, mapped, fixed, chunk: int, every: int):
    """Run ``one(x, mapped[:, k], fixed) -> (x_next, out_k)`` over the columns of ``mapped``.

    Returns (out (N, n_out), states after samples every-1, 2 every-1, ... (K, n_x), x_final).
    """
    n = mapped.shape[1]
    outs, states = [], []
    cache_ = {}
    x = np.asarray(x0, float)
    for k in range(0, n, chunk):
        m = min(chunk, n - k)
        if m not in cache_:
            cache_[m] = one.mapaccum(m)
        X, R = cache_[m](x, mapped[:, k : k + m], fixed)
        X, R = np.asarray(X), np.asarray(R)
        outs.append(R.T)
        for j in range(m):
            if (k + j + 1) % every == 0:
                states.append(X[:, j].copy())
        x = X[:, -1]
    return np.vstack(outs), states, x


def _record_function(loop, dt: float, layout: Layout = VECTORS,
                     problem: Problem | None = None) -> ca.Function:
    """``(x, t, p) -> (x_next, record)``: one sample of the closed loop and its ``layout``
    record (measurement and jet columns at the sample, the step's outputs, and, when the
    layout has them, u and scale of :func:`allocation_outputs` of the step's tau)."""
    t, x, p = loop.symbols()
    fn = loop.sample_function(dt)
    sample = dict(zip(fn.name_out(), fn(x, t, p), strict=True))
    if layout is not VECTORS and problem is not None:
        sample.update(allocation_outputs(problem, sample["tau"]))
    jet = loop.jet(t, p)
    values = {f.name: loop.state_layout.get(x, f"plant.{f.name}") for f in PLANT_STATE}
    values.update((f.name, jet[:, k])
                  for k, f in enumerate(f for f in INPUT if f.name not in PLANT_STATE))
    values.update((f.short_name, sample[f.short_name]) for f in layout
                  if f.name.startswith("output."))
    rec = ca.vertcat(*(values[f.short_name] for f in layout))
    return ca.Function("sample", [x, t, p], [sample["x_next"], rec])


def record_vectors(problem: Problem, rate: float, horizon: float, index: int = 0,
                   real: str = "double", every: int | None = None,
                   chunk: int = 2000, allocation: bool = True) -> TestVectors:
    """:func:`record` of the plan of ``problem`` at ``rate`` in ``real``."""
    return record(plan(problem, real=real, rate=rate, allocation=allocation,
                       error=CodegenError), horizon, index, every, chunk)


def record(p: ExportPlan, horizon: float, index: int = 0, every: int | None = None,
           chunk: int = 2000) -> TestVectors:
    """Run the sampled-data loop in Python and record the controller's inputs and outputs.

    One sample is :meth:`ClosedLoop.sample_function` of ``problem.closed_loop(index)`` at
    ``dt = 1/rate`` (the controller's step, the Python reference in double, then one RK4 step
    of the plant with tau held); the run is a ``mapaccum`` of it, evaluated in chunks, from
    the loop's initial state and parameters.

    With ``real="float"`` the recorded inputs, the gains and the initial weights are rounded to
    float32 (the values a float controller receives) and the reference outputs are those of the
    double Python controller replayed on exactly these values, so the comparison measures the
    float arithmetic and not the quantisation of the inputs.

    For a vehicle with thrusters (and ``allocation``) each record also holds u and scale of
    the reference tau (:func:`allocation_outputs`: ``problem.plant.thrust(tau)``).
    """
    problem, sig, rate, real = p.problem, p.signature, p.rate, p.real
    layout = p.record
    dt = p.dt
    n = int(round(horizon * rate))
    if n < 1:
        raise ConfigError(f"codegen: `vectors horizon` {horizon} s gives no sample at {rate} Hz")
    every = every or max(1, min(n, int(round(rate))))
    loop = problem.closed_loop(index)
    x0 = problem.initial_state(index)
    p_num = problem.parameter_vector(index)
    records, states, _ = _chunked_accum(_record_function(loop, dt, layout, problem), x0,
                                        (np.arange(n) * dt).reshape(1, n), p_num, chunk, every)
    sl, pl = loop.state_layout, loop.param_layout
    x_c0 = sl.get(x0, "controller").copy()
    checkpoints = np.array([sl.get(s, "controller") for s in states]).reshape(-1, sig.state.size)
    p_c = pl.get(p_num, "controller")
    captured = np.concatenate([sig.params.get(p_c, f.name) for f in sig.captured])
    if real == "float":
        step, init = step_functions(p)
        gains = np.concatenate([sig.params.get(p_c, f.name) for f in sig.gains])
        records, captured, x_c0, checkpoints = _float_reference(sig, step, init, records, x_c0,
                                                                gains, chunk, every)
    if not np.all(np.isfinite(records)):
        raise CodegenError("codegen: the recorded closed-loop run became non-finite")
    return TestVectors(dt=dt, records=records, e2_0=captured, x_c0=x_c0,
                       checkpoints=checkpoints.reshape(-1, sig.state.size), every=every,
                       layout=layout)


def _f32(x) -> np.ndarray:
    return np.asarray(x, float).astype(np.float32).astype(float)


def _float_reference(sig: CSignature, step: ca.Function, init: ca.Function, records, x_c0,
                     gains, chunk: int, every: int):
    """Reference outputs of the double controller on float32-rounded inputs (see above)."""
    inputs = _f32(vectors_layout(sig.output).get(records, "input"))
    gains = _f32(gains)
    x_c0 = _f32(x_c0)
    first = {f.name: INPUT.get(inputs[0], f.name) for f in INPUT}
    first.update((f.name, sig.gains.get(gains, f.name)) for f in sig.gains)
    captured = np.concatenate([np.asarray(v).ravel()
                               for v in init.call({n: first[n] for n in init.name_in()}).values()])
    xc = ca.SX.sym("xc", x_c0.size)
    u = INPUT.symbol("u")
    cp = sig.c_params
    par = cp.symbol("par")
    args = {f.name: INPUT.get(u, f.name) for f in INPUT}
    args.update((f.name, cp.get(par, f.name)) for f in cp)
    args["x_c"] = xc
    res = step.call({n: args[n] for n in step.name_in()})
    one = ca.Function("replay", [xc, u, par],
                      [res[NEXT_STATE], ca.vertcat(*(res[f.name] for f in sig.output))])
    outs, states, _ = _chunked_accum(one, x_c0, inputs.T.copy(),
                                     np.concatenate([captured, gains]), chunk, every)
    return (np.hstack([inputs, outs]), captured, x_c0,
            np.array(states).reshape(-1, x_c0.size))
