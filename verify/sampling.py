"""Estimates of sups by sampling and local maximisation (lower bounds of the true sup).

A sup is taken of ``||F(x)||`` over a product of simple sets (:class:`Block`): intervals (time,
trajectory parameters), Euclidean balls (the error vector z, the NN weights) and fixed values
(gains). :func:`estimate_sup` samples the product with one mapped CasADi Function call per chunk
(no Python loop over samples), then maximises locally from the best samples (multi-start SLSQP
with CasADi gradients). The value found is attained, hence a *lower* bound of the sup; it is
reported with method ``estimate`` and where it was found. How functions are evaluated
(compiled C or CasADi's virtual machine) and the caches of what was compiled belong to an
:class:`Evaluator`, one per run: this module keeps no state of its own.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from auvsym.verify import lift

__all__ = ["Block", "Domain", "SupEstimate", "Evaluator", "estimate_sup", "sample_domain",
           "estimate_window", "estimate_figure", "ESTIMATE_WINDOW_MAX",
           "local_max", "local_problem", "evaluate_samples", "split_point"]


@dataclass(frozen=True)
class Block:
    """One factor of the domain of a sup.

    kind ``interval``: ``lo <= x <= hi`` elementwise; ``ball``: ``||x||_2 <= radius``;
    ``fixed``: ``x = value``. ``size`` is the length of the (column) vector.
    """

    name: str
    size: int
    kind: str
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    radius: float | None = None
    value: np.ndarray | None = None

    @classmethod
    def interval(cls, name, lo, hi):
        lo = np.atleast_1d(np.asarray(lo, float))
        hi = np.atleast_1d(np.asarray(hi, float))
        return cls(name, lo.size, "interval", lo=lo, hi=hi)

    @classmethod
    def ball(cls, name, size, radius):
        return cls(name, int(size), "ball", radius=float(radius))

    @classmethod
    def fixed(cls, name, value):
        v = np.atleast_1d(np.asarray(value, float)).ravel(order="F")
        return cls(name, v.size, "fixed", value=v)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """An enclosing box (a ball becomes [-R, R]^n)."""
        if self.kind == "interval":
            return cast(np.ndarray, self.lo), cast(np.ndarray, self.hi)
        if self.kind == "ball":
            radius = cast(float, self.radius)
            return np.full(self.size, -radius), np.full(self.size, radius)
        value = cast(np.ndarray, self.value)
        return value, value


@dataclass(frozen=True)
class Domain:
    """A product of blocks, in the input order of the function whose sup is taken."""

    blocks: tuple[Block, ...]

    @property
    def free(self) -> list[Block]:
        return [b for b in self.blocks if b.kind != "fixed"]

    def names(self) -> list[str]:
        return [b.name for b in self.blocks]


@dataclass
class SupEstimate:
    """Largest ``||F||`` found (a lower bound of the sup) and where."""

    value: float
    components: np.ndarray  # (m,) largest |F_i| found per component
    where: dict
    n_samples: int
    seconds: float
    local_runs: int = 0
    extra: dict = field(default_factory=dict)


def _sample_block(b: Block, n: int, rng: np.random.Generator) -> np.ndarray:
    if b.kind == "fixed":
        return np.repeat(cast(np.ndarray, b.value)[:, None], n, axis=1)
    if b.kind == "interval":
        lo, hi = b.box()
        u = rng.random((b.size, n))
        return lo[:, None] + (hi - lo)[:, None] * u
    d = rng.normal(size=(b.size, n))
    d /= np.maximum(np.linalg.norm(d, axis=0), 1e-300)
    # half on the sphere (where sups of growing functions sit), half uniform in the ball
    rad = np.where(np.arange(n) % 2 == 0, 1.0, rng.random(n) ** (1.0 / b.size))
    return d * (cast(float, b.radius) * rad)


def sample_domain(domain: Domain, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Samples of every block, each an array (size, n)."""
    return [_sample_block(b, n, rng) for b in domain.blocks]


class _Buffered:
    """A mapped Function called on preallocated numpy memory (``Function.buffer``): converting
    large DM results to numpy costs far more than evaluating small functions."""

    def __init__(self, fm: ca.Function):
        self.buf, self.trigger = fm.buffer()
        self.ins = [np.zeros(fm.nnz_in(i)) for i in range(fm.n_in())]
        self.outs = [np.zeros(fm.nnz_out(i)) for i in range(fm.n_out())]
        # ignores: CasADi's stub gives the C++ signature (i, buffer, size) but the binding takes
        # the size from the memoryview; numpy types its buffer protocol for Python >= 3.12 only
        for i, a in enumerate(self.ins):
            if a.size:
                self.buf.set_arg(i, memoryview(a))  # type: ignore[call-arg,arg-type]
        for i, a in enumerate(self.outs):
            self.buf.set_res(i, memoryview(a))  # type: ignore[call-arg,arg-type]

    def __call__(self, parts: list[np.ndarray]) -> np.ndarray:
        for a, part in zip(self.ins, parts, strict=True):
            if a.size:
                a[:] = part.ravel(order="F")  # casadi stores column-major
        self.trigger()
        return self.outs[0]


def chunk_for(n: int, chunk: int = 8192) -> int:
    """The map size that evaluates ``n`` samples: ``chunk``, or below one chunk the smallest
    power of two >= n (at least 1024), padded. Few compiled sizes then serve every call,
    instead of one library per sample count; padding to the full chunk measured slower (the
    extra evaluations cost more than the saved compiles)."""
    if n >= chunk:
        return chunk
    return max(1024, 1 << (n - 1).bit_length()) if n > 1024 else min(1024, chunk)


class Evaluator:
    """Evaluation of sampled functions for one run, with that run's caches.

    ``compile``: evaluate ``F.map(chunk)`` and the local objectives as compiled C (through
    :mod:`auvsym._casadi.compile_cache`: generate -> build -> load, cached on disk by source
    hash), else on CasADi's virtual machine. The mapped Functions (with their buffers) and the
    compiled objectives are cached in this object, keyed by the serialized Function, so one
    evaluator serves a whole check and two evaluators never share anything.
    """

    def __init__(self, compile: bool = True) -> None:
        self.compile = bool(compile)
        self._mapped: dict[tuple[str, int], tuple[ca.Function, _Buffered]] = {}
        self._objectives: dict[str, ca.Function] = {}

    def _build(self, f: ca.Function) -> ca.Function:
        if not self.compile:
            return f
        from auvsym._casadi.compile_cache import compile_functions

        return compile_functions([f], f"verify_{f.name()}").functions[f.name()]

    def mapped(self, F: ca.Function, chunk: int) -> tuple[ca.Function, _Buffered]:
        """``F.map(chunk)`` (compiled when enabled) and its buffered caller."""
        key = (F.serialize(), chunk)
        hit = self._mapped.get(key)
        if hit is None:
            fm = self._build(F.map(chunk))
            hit = self._mapped[key] = (fm, _Buffered(fm))
        return hit

    def prepare(self, maps: Sequence[tuple[ca.Function, int]],
                objectives: Sequence[ca.Function] = ()) -> None:
        """Compile the maps ``(F, map size)`` (sizes from :func:`chunk_for`) and the local
        objectives that later calls will ask for, in one
        :func:`~auvsym._casadi.compile_cache.compile_many` (the compilers run side by side);
        a no-op without compilation or with fewer than two libraries to build."""
        if not self.compile:
            return
        from auvsym._casadi.compile_cache import compile_many

        todo_maps = [(F, c) for F, c in maps if (F.serialize(), c) not in self._mapped]
        todo_objs = [f for f in objectives if f.serialize() not in self._objectives]
        if len(todo_maps) + len(todo_objs) < 2:
            return  # nothing to run side by side: the lazy path compiles it
        fms = [F.map(c) for F, c in todo_maps]
        jobs = [([fm], f"verify_{fm.name()}") for fm in fms] + \
            [([f], f"verify_{f.name()}") for f in todo_objs]
        libs = compile_many(jobs)
        for (F, c), fm, lib in zip(todo_maps, fms, libs[: len(fms)], strict=True):
            fn = lib.functions[fm.name()]
            self._mapped[(F.serialize(), c)] = (fn, _Buffered(fn))
        for f, lib in zip(todo_objs, libs[len(fms):], strict=True):
            self._objectives[f.serialize()] = lib.functions[f.name()]

    def evaluate(self, F: ca.Function, cols: list[np.ndarray], chunk: int = 8192) -> np.ndarray:
        """F at every sample (one mapped call per chunk): array (m, n)."""
        n = cols[0].shape[1]
        chunk = chunk_for(n, chunk)
        _, call = self.mapped(F, chunk)
        m = F.nnz_out(0)
        out = np.empty((m, n))
        for s in range(0, n, chunk):
            part = [c[:, s : s + chunk] for c in cols]
            k = part[0].shape[1]
            if k < chunk:  # pad the last chunk so that one compiled size serves every call
                part = [np.concatenate([p, np.repeat(p[:, -1:], chunk - k, axis=1)], axis=1)
                        for p in part]
            out[:, s : s + k] = call(part).reshape((m, chunk), order="F")[:, :k]
        return out

    def objective(self, f: ca.Function) -> ca.Function:
        """``f`` compiled when enabled (cached), else ``f`` itself."""
        if not self.compile:
            return f
        key = f.serialize()
        hit = self._objectives.get(key)
        if hit is None:
            hit = self._objectives[key] = self._build(f)
        return hit


def _local_problem(F: ca.Function, domain: Domain, weights: np.ndarray | None):
    """obj(theta, fixed) = -sum w_i F_i^2 and its gradient over the free blocks ``theta``, as
    one Function. The fixed blocks' values are the second input, not constants folded into the
    graph, so one compiled objective serves every value of them (e.g. every set of gains)."""
    syms: list[Any] = []
    fixed: list[Any] = []
    args: list[Any] = []
    for b in domain.blocks:
        s = ca.SX.sym(b.name, b.size)
        args.append(s)
        (fixed if b.kind == "fixed" else syms).append(s)
    theta = ca.vertcat(*syms)
    fix = ca.vertcat(*fixed) if fixed else ca.SX(0, 1)
    y = F(*args)
    w = ca.DM.ones(y.shape[0]) if weights is None else ca.DM(weights)
    obj = -ca.sum1(w * y**2)
    return ca.Function("obj", [theta, fix], [obj, ca.gradient(obj, theta)])


def local_objective(F: ca.Function, domain: Domain,
                    weights: np.ndarray | None = None) -> ca.Function:
    """The Function :func:`local_problem` compiles for (F, domain, weights): what
    :meth:`Evaluator.prepare` takes to build it ahead of time."""
    return _local_problem(F, domain, weights)


def _fixed_values(domain: Domain) -> np.ndarray:
    vals = [np.asarray(b.value, float).ravel() for b in domain.blocks if b.kind == "fixed"]
    return np.concatenate(vals) if vals else np.zeros(0)


def split_point(theta: np.ndarray, domain: Domain) -> list[np.ndarray]:
    out, k = [], 0
    for b in domain.blocks:
        if b.kind == "fixed":
            out.append(cast(np.ndarray, b.value))
        else:
            out.append(theta[k : k + b.size])
            k += b.size
    return out


def _maximise_locally(objf, domain: Domain, start: list[np.ndarray], maxiter: int):
    free = domain.free
    x0 = np.concatenate([s for s, b in zip(start, domain.blocks, strict=True)
                         if b.kind != "fixed"])
    bounds, cons, k = [], [], 0
    for b in free:
        if b.kind == "interval":
            bounds += list(zip(*b.box(), strict=True))
        else:
            radius = cast(float, b.radius)
            bounds += [(-radius, radius)] * b.size
            sl = slice(k, k + b.size)
            r2 = radius**2
            cons.append({"type": "ineq",
                         "fun": lambda x, sl=sl, r2=r2: (r2 - x[sl] @ x[sl]) / max(r2, 1e-300),
                         "jac": lambda x, sl=sl, r2=r2:
                         _ball_jac(x, sl, x.size) / max(r2, 1e-300)})
        k += b.size

    def fun(x):
        return objf(x)

    res = minimize(fun, x0, jac=True, method="SLSQP", bounds=bounds, constraints=cons,
                   options={"maxiter": maxiter, "ftol": 1e-12})
    x = np.clip(res.x, [b[0] for b in bounds], [b[1] for b in bounds])
    # pull back into the balls exactly (SLSQP may end a hair outside)
    k = 0
    for b in free:
        if b.kind == "ball":
            radius = cast(float, b.radius)
            nrm = np.linalg.norm(x[k : k + b.size])
            if nrm > radius:
                x[k : k + b.size] *= radius / nrm
        k += b.size
    return x


def _project(x, domain: Domain):
    k = 0
    x = x.copy()
    for b in domain.free:
        sl = slice(k, k + b.size)
        if b.kind == "interval":
            x[sl] = np.clip(x[sl], *b.box())
        else:
            radius = cast(float, b.radius)
            nrm = np.linalg.norm(x[sl])
            if nrm > radius:
                x[sl] *= radius / nrm
        k += b.size
    return x


def _extent(b: Block) -> float:
    """A free block's scale for the first step: the radius of a ball, the widest side of a box."""
    if b.kind == "ball":
        return cast(float, b.radius)
    lo, hi = b.box()
    return float(np.max(hi - lo, initial=0))


def _ascend(objf, domain: Domain, start: list[np.ndarray], maxiter: int):
    """Projected gradient ascent with an adaptive step (for high-dimensional domains, where
    SLSQP's dense quadratic subproblems cost more than they gain)."""
    x = np.concatenate([s for s, b in zip(start, domain.blocks, strict=True)
                        if b.kind != "fixed"])
    o, g = objf(x)
    f, g = -o, -g
    scale = max(max(_extent(b) for b in domain.free), 1e-12)
    step = 0.05 * scale / max(cast(float, np.linalg.norm(g)), 1e-300)
    for _ in range(4 * maxiter):
        xn = _project(x + step * g, domain)
        on, gn = objf(xn)
        fn = -on
        if np.isfinite(fn) and fn > f:
            rel = (fn - f) / max(abs(fn), 1e-300)
            x, f, g = xn, fn, -gn
            step *= 1.5
            if rel < 1e-13:
                break
        else:
            step *= 0.3
            if step * np.linalg.norm(g) < 1e-14 * scale:
                break
    return x


def local_max(objf, domain: Domain, start: list[np.ndarray], maxiter: int = 60,
              n_free: int | None = None) -> np.ndarray:
    """Local maximisation from ``start``: projected gradient ascent, polished by SLSQP when
    the domain has few free dimensions (SLSQP's dense subproblems are costly beyond that)."""
    n_free = sum(b.size for b in domain.free) if n_free is None else n_free
    x = _ascend(objf, domain, start, maxiter)
    if n_free <= 4:
        x = _maximise_locally(objf, domain, split_point(x, domain), maxiter)
    return x


def local_problem(F: ca.Function, domain: Domain, weights: np.ndarray | None = None,
                  evaluator: Evaluator | None = None) -> Callable[[np.ndarray],
                                                                 tuple[float, np.ndarray]]:
    """The objective -sum w_i F_i^2 and its gradient over the free blocks (see local_max),
    compiled like the sampled evaluations when ``evaluator`` compiles (default: a fresh
    compiling :class:`Evaluator`); a callable ``x -> (objective, gradient)`` on numpy arrays."""
    evaluator = Evaluator() if evaluator is None else evaluator
    b = _Buffered(evaluator.objective(_local_problem(F, domain, weights)))
    if b.ins[1].size:
        b.ins[1][:] = _fixed_values(domain)

    def objf(x):
        b.ins[0][:] = x
        b.trigger()
        return float(b.outs[0][0]), b.outs[1].copy()

    return objf


def evaluate_samples(F: ca.Function, cols: list[np.ndarray], chunk: int = 8192,
                     evaluator: Evaluator | None = None) -> np.ndarray:
    """F at every sample (one mapped call per chunk): array (m, n). ``evaluator``: see
    :class:`Evaluator` (default: a fresh compiling one)."""
    return (Evaluator() if evaluator is None else evaluator).evaluate(F, cols, chunk)


def _ball_jac(x, sl, n):
    g = np.zeros(n)
    g[sl] = -2 * x[sl]
    return g


def estimate_sup(F: ca.Function, domain: Domain, *, samples: int, seed: int = 0,
                 multistart: int = 4, chunk: int = 8192, maxiter: int = 60,
                 weights: np.ndarray | None = None,
                 evaluator: Evaluator | None = None) -> SupEstimate:
    """Largest ``||F(x)||_2`` over the domain found by sampling + multi-start local search.

    Parameters
    ----------
    F : casadi.Function
        Inputs in the order of ``domain.blocks`` (each a column vector of the block's size),
        one vector output (m, 1).
    samples : int
        Random samples (the first block kinds: see :func:`sample_domain`).
    multistart : int
        Local maximisations started from the best samples.
    evaluator : Evaluator, optional
        How (compiled or not) and with which caches to evaluate (default: a fresh compiling
        one).

    Returns
    -------
    SupEstimate
        ``value`` is attained at ``where``: a lower bound of the true sup.
    """
    t0 = time.perf_counter()
    evaluator = Evaluator() if evaluator is None else evaluator
    local = multistart > 0 and bool(domain.free)
    # the map and the local objective compile side by side
    evaluator.prepare([(F, chunk_for(samples, chunk))],
                      [_local_problem(F, domain, weights)] if local else [])
    rng = np.random.default_rng(seed)
    cols = sample_domain(domain, samples, rng)
    Y = evaluator.evaluate(F, cols, chunk)
    with np.errstate(invalid="ignore"):
        nrm = np.sqrt(np.sum(Y**2, axis=0))
    nrm = np.where(np.isfinite(nrm), nrm, -np.inf)
    comp = np.nanmax(np.where(np.isfinite(Y), np.abs(Y), 0.0), axis=1)
    order = np.argsort(nrm)[::-1]
    best_i = int(order[0])
    best_val = float(nrm[best_i])
    best_x = [c[:, best_i] for c in cols]
    runs = 0
    if local:
        objf = local_problem(F, domain, weights, evaluator)
        n_free = sum(b.size for b in domain.free)
        for i in order[:multistart]:
            start = [c[:, int(i)] for c in cols]
            try:
                x = local_max(objf, domain, start, maxiter, n_free)
            except (ValueError, RuntimeError):
                continue
            runs += 1
            pt = split_point(x, domain)
            y = np.asarray(F(*pt)).ravel()
            if not np.all(np.isfinite(y)):
                continue
            comp = np.maximum(comp, np.abs(y))
            v = float(np.linalg.norm(y))
            if v > best_val:
                best_val, best_x = v, pt
    where = {b.name: np.asarray(x, float).tolist() for b, x in zip(domain.blocks, best_x,
                                                                      strict=True)
             if b.kind != "fixed"}
    return SupEstimate(value=best_val, components=comp, where=where, n_samples=samples,
                       seconds=time.perf_counter() - t0, local_runs=runs)


# ---------------------------------------------------------------------- figures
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


def estimate_figure(ctx, F, blocks, salt, **kw) -> SupEstimate:
    """:func:`estimate_sup` of F over ``blocks`` (time widened by :func:`estimate_window`)
    with the sample count, multistart, seed (plus ``salt``) and evaluator of ``ctx`` (a
    :class:`~auvsym.verify.bounds.BoundContext`)."""
    st = ctx.settings
    kw.setdefault("multistart", st.multistart)
    return estimate_sup(F, Domain(tuple(estimate_window(F, blocks))), samples=st.samples,
                        seed=st.seed + salt, evaluator=ctx.evaluator, **kw)
