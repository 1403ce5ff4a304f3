"""Estimates of the weight-ball sups zeta2, zeta4, zeta5 (docs/check-gains.md): the largest
values found over t, the trajectory parameters and the balls ||W_hat||_F^2 <= W_B,
||V_hat||_F^2 <= V_B (and ||e2|| <= 1 for zeta5). Attained values: lower bounds of the sups.

Random samples of the balls almost never come near these sups: the maximisers are rank one
and aligned with the trajectory. With ``x = V_hat^T gamma_d`` and ``W1`` the rows of W_hat
below the bias row (the bias row never enters N_B)::

    N_B              = -W1^T (s'(x) * V_hat^T gamma_d_dot)
    N_B_dot (e2 = 0) = -W1^T (s''(x) * (V_hat^T gamma_d_dot)^2 + s'(x) * V_hat^T gamma_d_ddot)

so for one neuron j, ``V_hat = R_V a e_j^T`` and ``W1 = R_W e_j d^T`` (R the ball radii, a, d
unit vectors) reach ``R_W |s'(x) R_V a.gamma_d_dot|`` and ``R_W |s''(x) (R_V a.gamma_d_dot)^2
+ s'(x) R_V a.gamma_d_ddot|`` with ``x = R_V a.gamma_d``. Because R_V ||gamma_d|| is large, a
must be nearly orthogonal to gamma_d (x of order 1, where s' and s'' are not small: s' is
largest at x = 0, |s''| at x = +-ln(2 + sqrt 3)) and otherwise along gamma_d_dot and
gamma_d_ddot. The candidates are therefore::

    a = c e_gamma + sqrt(1 - c^2) (cos psi e_1 + sin psi e_2),   c = x / (R_V ||gamma_d||)

with (e_gamma, e_1, e_2) the Gram-Schmidt basis of (gamma_d, gamma_d_dot, gamma_d_ddot), over a
grid of t (and trajectory parameters), x and psi (and, with an anisotropic Gamma1, the neuron
with the largest gain). For zeta5 the three e2 terms of N_B_dot (the W_hat update, s'' times
the V_hat update along gamma_d, the V_hat update along gamma_d_dot) are all along d when
e2 = d, so the same family with e2 = d serves. The best distinct grid points are refined on
three finer grids, maximised over the family's coordinates by Nelder-Mead, then by local
ascent over the full (t, p, W_hat, V_hat[, e2]) (:func:`~auvsym.verify.sampling.local_max`;
on the paper's example the rank-one points are local maxima there, and the ascent gains
little). The generic sampled estimate (:func:`~auvsym.verify.sampling.estimate_sup`) runs too;
the larger of the two is returned.

Where the closed forms stay above the estimates, it is the closed forms: zeta5's dominant term
multiplies sup ||gamma_d_dot||^2 sup ||gamma_d|| by max s' max |s''|, while the rank-one value
carries |gamma_d_dot . Gamma2 gamma_d| at one time and max s'|s''| (0.0179 at |x| = 0.962,
against 1/4 * 1/(6 sqrt 3) = 0.0241); on examples/fischer2011.yaml that is about 31 %.

The structured candidates lie strictly inside the weight balls (radii times
``1 - 1e-9``): on the sphere the projection of the update laws switches on, and N_B_dot(e2) is
discontinuous there. Every value returned is the CasADi function evaluated again at the
returned point, and the point is checked to lie in the balls.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, cast

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from auvsym.control import network as nn
from auvsym.verify.sampling import (
    Block,
    Domain,
    SupEstimate,
    estimate_figure,
    estimate_window,
    local_max,
    local_problem,
    split_point,
)

__all__ = ["estimate", "weight_blocks", "nn_function", "structured_estimate",
           "ZETA_NAMES", "INSIDE", "X_S2_EXTREME"]

#: The figures this module estimates.
ZETA_NAMES = ("zeta2", "zeta4", "zeta5")
#: Radius factor of the structured candidates: strictly inside the balls (projection inactive).
INSIDE = 1.0 - 1e-9
#: Where |s''| of the logistic is largest: x = +-ln(2 + sqrt 3).
X_S2_EXTREME = math.log(2.0 + math.sqrt(3.0))

# the coarse grid: x = V_hat^T gamma_d of the active neuron, the angle psi in span(e_1, e_2)
_X_GRID = np.unique(np.concatenate([np.linspace(-3.0, 3.0, 25),
                                    [0.0, X_S2_EXTREME, -X_S2_EXTREME]]))
_N_PSI = 12
_N_T = 121
_N_P = 5          # parameter points per time (centre, corners, random) when there are any
_REFINE_KEEP = 4  # distinct coarse points refined
_REFINE_STEPS = 3  # +- steps of each refinement grid (7 points per coordinate)
_POLISH = 2       # refined points polished by local ascent
_BATCH = 8192
_BATCH_COLUMNS = 65536  # candidates built at once


def weight_blocks(problem):
    """The weight balls as sampling blocks (radii sqrt(W_B), sqrt(V_B))."""
    c = problem.controller
    return [Block.ball("W_hat", c.n_W, math.sqrt(c.W_B)), Block.ball("V_hat", c.n_V,
                                                                      math.sqrt(c.V_B))]


def nn_function(problem, b, name: str) -> tuple[ca.Function, list[Block]]:
    """The function whose sup over its domain is ``name`` and the domain's blocks.

    Inputs (t, p, W_hat, V_hat) and, for zeta5, e2 (the unit ball ``e2_unit``); W_hat and
    V_hat are column-major vecs of (N2 + 1, 6) and (19, N2). zeta2: N_B; zeta4: N_B_dot at
    e2 = 0; zeta5: N_B_dot(e2) - N_B_dot(0). ``b`` is the trajectory's function builder
    (``bounds.Builder``).
    """
    if name not in ZETA_NAMES:
        raise ValueError(f"weight sups: unknown figure {name!r}; known: {', '.join(ZETA_NAMES)}")
    c = problem.controller
    es = problem.error_system
    W = ca.SX.sym("W", c.n_W)
    V = ca.SX.sym("V", c.n_V)
    Wm, Vm = ca.reshape(W, *c.W_shape), ca.reshape(V, *c.V_shape)
    blocks = [*b.time_blocks(), *weight_blocks(problem)]
    if name == "zeta2":
        F = b.fn(name, [W, V], es.N_B_function(Wm, Vm, b.jet, ca.DM.zeros(6))[0])
    elif name == "zeta4":
        F = b.fn(name, [W, V], es.N_B_function(Wm, Vm, b.jet, ca.DM.zeros(6))[1])
    else:
        u = ca.SX.sym("u", 6)
        expr = es.N_B_function(Wm, Vm, b.jet, u)[1] - \
            es.N_B_function(Wm, Vm, b.jet, ca.DM.zeros(6))[1]
        F = b.fn(name, [W, V, u], expr)
        blocks.append(Block.ball("e2_unit", 6, 1.0))
    return F, blocks


def estimate(ctx, b, name: str, salt: int) -> SupEstimate:
    """One trajectory's estimate of ``name`` (zeta2, zeta4 or zeta5): the larger of the
    generic sampled estimate and the structured one (:func:`structured_estimate`).

    ``b`` is the trajectory's function builder (``bounds.Builder``). The value is ||F|| at
    ``where`` (evaluated again there), a point of the balls; ``components`` are the largest
    |F_i| found, including the point rotated so that F lies along each axis (N_B and N_B_dot
    are equivariant under W_hat -> W_hat H, e2 -> H e2 for orthogonal H: F -> H F).
    """
    t0 = time.perf_counter()
    F, blocks = nn_function(ctx.problem, b, name)
    # the closed forms bound these figures through sup ||gamma_d^(k)|| (zeta5 also through
    # sup ||gamma_d||): where those hold for every t >= 0, sample time past the horizon too
    jet = b.jet
    parts = [nn.gamma_d_dot(jet), nn.gamma_d_ddot(jet)]
    if name == "zeta5":
        parts.append(nn.gamma_d(jet))
    blocks = estimate_window(b.fn("gammas", [], ca.vertcat(*parts)), blocks)
    sampled = estimate_figure(ctx, F, blocks, salt)
    chunk = min(_BATCH, max(int(ctx.settings.samples), 1))
    polish = _POLISH if ctx.settings.multistart > 0 else 0
    structured = structured_estimate(ctx.problem, b.traj, F, blocks, name,
                                     evaluator=ctx.evaluator, chunk=chunk, polish=polish,
                                     seed=ctx.settings.seed + salt)
    # each point made feasible to the last bit and evaluated again; the larger value wins
    fs, fz = _feasible_point(F, blocks, sampled.where), _feasible_point(F, blocks,
                                                                       structured.where)
    found = {"sampled": fs[1], "structured": fz[1]}
    (pt, value), how = (fz, "structured") if fz[1] > fs[1] else (fs, "sampled")
    comp = np.maximum(np.maximum(sampled.components, structured.components),
                      _rotated_components(ctx.problem, F, blocks, pt))
    where = {bl.name: np.asarray(x, float).tolist() for bl, x in zip(blocks, pt, strict=True)}
    return SupEstimate(value=value, components=comp, where=where,
                       n_samples=sampled.n_samples + structured.n_samples,
                       seconds=time.perf_counter() - t0,
                       local_runs=sampled.local_runs + structured.local_runs,
                       extra={"found_by": how, "values": found})


# ---------------------------------------------------------------------- structured candidates
@dataclass(frozen=True)
class _Cands:
    """Rank-one candidates: time, parameters (n_p, n), x, psi, neuron (n,); ``k`` (n,), when
    given, labels the distinct (t, p) (equal labels, equal (t, p)), which saves finding them."""

    t: np.ndarray
    p: np.ndarray
    x: np.ndarray
    psi: np.ndarray
    j: np.ndarray
    k: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t.size)

    def take(self, idx) -> _Cands:
        return _Cands(self.t[idx], self.p[:, idx], self.x[idx], self.psi[idx], self.j[idx],
                      None if self.k is None else self.k[idx])


def _jets(traj, t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The jet (6, 5, n) at the columns (t, p), one mapped call on CasADi's virtual machine
    (a few hundred points: not worth compiling)."""
    n = t.size
    f = traj.jet_function if n == 1 else traj.jet_function.map(n)
    out = np.asarray(f(t.reshape(1, n), p))
    return out.reshape(6, n, 5).transpose(0, 2, 1)


def _gammas(jet: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """gamma_d, gamma_d_dot, gamma_d_ddot (19, n) from jets (6, 5, n)."""
    n = jet.shape[2]
    one, zero = np.ones((1, n)), np.zeros((1, n))
    g0 = np.vstack([one, jet[:, 0], jet[:, 1], jet[:, 2]])
    g1 = np.vstack([zero, jet[:, 1], jet[:, 2], jet[:, 3]])
    g2 = np.vstack([zero, jet[:, 2], jet[:, 3], jet[:, 4]])
    return g0, g1, g2


def _orthonormal(vs: list[np.ndarray]) -> list[np.ndarray]:
    """Gram-Schmidt per column of the (19, n) arrays ``vs``; where a vector lies (numerically)
    in the span of the previous ones, a coordinate vector completes the basis instead."""
    basis: list[np.ndarray] = []
    for v in vs:
        u = v.copy()
        for q in basis:
            u -= np.sum(u * q, axis=0) * q
        nrm = np.linalg.norm(u, axis=0)
        bad = nrm <= 1e-9 * np.maximum(np.linalg.norm(v, axis=0), 1e-300)
        for k in range(u.shape[0]):
            if not np.any(bad):
                break
            e = np.zeros_like(u[:, bad])
            e[k] = 1.0
            for q in basis:
                e -= np.sum(e * q[:, bad], axis=0) * q[:, bad]
            ne = np.linalg.norm(e, axis=0)
            ok = ne > 0.5
            idx = np.flatnonzero(bad)[ok]
            u[:, idx] = e[:, ok]
            nrm[idx] = ne[ok]
            bad[idx] = False
        basis.append(u / nrm)
    return basis


def _columns(problem, traj, cands: _Cands, zeta5: bool) -> list[np.ndarray]:
    """The function's inputs at the candidates, in block order: t, p, W_hat, V_hat[, e2]."""
    c = problem.controller
    n = len(cands)
    n_in = c.V_shape[0]
    rv = math.sqrt(c.V_B) * INSIDE
    rw = math.sqrt(c.W_B) * INSIDE
    # the trajectory's part once per distinct (t, p), then spread over the candidates
    if cands.k is None:
        tp, inv = np.unique(np.vstack([cands.t, cands.p]), axis=1, return_inverse=True)
    else:
        _, first, inv = np.unique(cands.k, return_index=True, return_inverse=True)
        tp = np.vstack([cands.t[first], cands.p[:, first]])
    inv = inv.ravel()
    g0, g1, g2 = _gammas(_jets(traj, tp[0], tp[1:]))
    eg, e1, e2 = (q[:, inv] for q in _orthonormal([g0, g1, g2]))
    cg = np.clip(cands.x / (rv * np.linalg.norm(g0, axis=0)[inv]), -1.0, 1.0)
    a = cg * eg + np.sqrt(1.0 - cg**2) * (np.cos(cands.psi) * e1 + np.sin(cands.psi) * e2)
    cols = np.arange(n)
    V = np.zeros((c.n_V, n))
    for i in range(n_in):  # V_hat[:, j] = rv a (column-major vec: row i of column j at i + 19 j)
        V[i + n_in * cands.j, cols] = rv * a[i]
    W = np.zeros((c.n_W, n))
    W[cands.j + 1, cols] = rw  # W_hat[j + 1, 0]: neuron j (below the bias row) to output 0
    out = [cands.t.reshape(1, n), cands.p, W, V]
    if zeta5:
        d = np.zeros((6, n))
        d[0] = 1.0
        out.append(d)
    return out


def _values(problem, traj, evaluator, F, cands: _Cands, zeta5: bool, chunk: int
            ) -> np.ndarray:
    """||F|| at the candidates (non-finite values count as -inf), built and evaluated in
    batches of :data:`_BATCH_COLUMNS` (the columns of W_hat and V_hat are large)."""
    out = np.empty(len(cands))
    for s in range(0, len(cands), _BATCH_COLUMNS):
        part = cands.take(np.arange(s, min(s + _BATCH_COLUMNS, len(cands))))
        Y = evaluator.evaluate(F, _columns(problem, traj, part, zeta5), chunk)
        with np.errstate(invalid="ignore", over="ignore"):
            v = np.sqrt(np.sum(Y**2, axis=0))
        out[s : s + len(part)] = np.where(np.isfinite(v), v, -np.inf)
    return out


def _neurons(problem) -> np.ndarray:
    """The neurons tried: the first, and the one with the largest W_hat adaptation gain (the
    W_hat update term of zeta5 carries Gamma1[j + 1, j + 1]); all are alike when Gamma1 is
    isotropic."""
    g = np.diag(problem.controller.Gamma1)[1:]
    return np.unique([0, int(np.argmax(g))])


def _coarse(problem, traj, rng: np.random.Generator, T: float
            ) -> tuple[_Cands, tuple[float, float, float]]:
    """The coarse grid over (t in [0, T], p) x x x psi x neuron, and its steps in t, x and
    psi."""
    ts = np.linspace(0.0, T, _N_T)
    n_p = traj.n_parameters
    tp_t, tp_p = ts, np.zeros((n_p, ts.size))
    if n_p:  # every time with: the box centre, its corners (up to 4), uniform random points
        lo, hi = traj.box[:, 0], traj.box[:, 1]
        ps = [0.5 * (lo + hi)]
        if 2**n_p <= _N_P - 1:
            ps += [np.where(np.array([(m >> i) & 1 for i in range(n_p)], bool), hi, lo)
                   for m in range(2**n_p)]
        ps += [lo + (hi - lo) * rng.random(n_p) for _ in range(_N_P - len(ps))]
        tp_t = np.repeat(ts, len(ps))
        tp_p = np.tile(np.stack(ps, axis=1), (1, ts.size))
    psis = np.linspace(0.0, 2 * np.pi, _N_PSI, endpoint=False)
    js = _neurons(problem)
    # |x| <= R_V ||gamma_d||: with small weight balls the fixed grid would collapse onto its
    # ends, so it is cut there and completed by a grid relative to that largest |x|
    g0 = _gammas(_jets(traj, tp_t, tp_p))[0]
    x_max = math.sqrt(problem.controller.V_B) * float(np.max(np.linalg.norm(g0, axis=0)))
    rel = x_max * np.linspace(-1.0, 1.0, 9)
    xs = np.unique(np.concatenate([_X_GRID[np.abs(_X_GRID) <= x_max],
                                   rel[np.abs(rel) < np.max(_X_GRID)]]))
    # index grid: (tp, x, psi, j)
    I, X, P, J = np.meshgrid(np.arange(tp_t.size), xs, psis, js, indexing="ij")
    I, X, P, J = (a.ravel() for a in (I, X, P, J))
    cands = _Cands(tp_t[I], tp_p[:, I], X, P, J.astype(int), I)
    dx = float(np.max(np.diff(xs))) if xs.size > 1 else x_max
    return cands, (T / (_N_T - 1), dx, 2 * np.pi / _N_PSI)


def _distinct(cands: _Cands, vals: np.ndarray, k: int, dt: float) -> list[int]:
    """Up to ``k`` of the best candidates, pairwise apart (in t by more than 3 dt, or in the
    sign of x, or in the parameters)."""
    chosen: list[int] = []
    for i in np.argsort(vals)[::-1]:
        if not np.isfinite(vals[i]) or vals[i] <= 0:
            break
        if all(abs(cands.t[i] - cands.t[m]) > 3 * dt or
               np.sign(cands.x[i]) != np.sign(cands.x[m]) or
               not np.allclose(cands.p[:, i], cands.p[:, m]) for m in chosen):
            chosen.append(int(i))
        if len(chosen) == k:
            break
    return chosen


def _refine(centre: _Cands, T: float, dt: float, dx: float, dpsi: float) -> _Cands:
    """A (2 s + 1)^3 grid around one candidate over (t, x, psi), t clipped to [0, T]."""
    s = np.arange(-_REFINE_STEPS, _REFINE_STEPS + 1) / _REFINE_STEPS
    ts = np.clip(centre.t[0] + dt * s, 0.0, T)
    kk, xx, pp = np.meshgrid(np.arange(ts.size), centre.x[0] + dx * s,
                             centre.psi[0] + dpsi * s, indexing="ij")
    n = kk.size
    return _Cands(ts[kk.ravel()], np.repeat(centre.p[:, :1], n, axis=1), xx.ravel(),
                  pp.ravel(), np.full(n, int(centre.j[0])), kk.ravel())


def structured_estimate(problem, traj, F: ca.Function, blocks: list[Block], name: str, *,
                        evaluator, chunk: int = _BATCH, polish: int = _POLISH,
                        seed: int = 0, maxiter: int = 60) -> SupEstimate:
    """The rank-one construction (module docstring) on a grid, refined, then polished.

    Parameters
    ----------
    problem, traj
        The problem and the trajectory (``F`` is built on it, see :func:`nn_function`).
    F, blocks
        The function of (t, p, W_hat, V_hat[, e2]) and its domain.
    name : str
        zeta2, zeta4 or zeta5 (zeta5 sets e2 = d, the output direction of W_hat).
    evaluator : Evaluator
        The run's evaluator (compiled mapped calls and objectives, cached).
    chunk : int
        Mapped-call size (pass the generic sampling's, so that its compiled map is reused).
    polish : int
        Refined points polished, by Nelder-Mead on the family and local ascent over the full
        domain (0: none).
    seed : int
        Seed of the random trajectory parameters of the coarse grid.
    maxiter : int
        Iteration scale of the local ascent (:func:`~auvsym.verify.sampling.local_max`).

    Returns
    -------
    SupEstimate
        The largest ||F|| found and where (a point strictly inside the weight balls).
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    zeta5 = name == "zeta5"
    # the sampled time window: the blocks' (a figure for every t >= 0 samples past the horizon)
    T = float(cast(np.ndarray, blocks[0].hi)[0]) if blocks[0].name == "t" else traj.horizon
    cands, (dt, dx, dpsi) = _coarse(problem, traj, rng, T)
    vals = _values(problem, traj, evaluator, F, cands, zeta5, chunk)
    n_eval = len(cands)
    keep = _distinct(cands, vals, _REFINE_KEEP, dt)
    centres = [cands.take([i]) for i in keep]
    cvals = [float(vals[i]) for i in keep]
    h = 1.0
    for _ in range(3):  # three refinements, each grid a third as wide, all centres at once
        grids = [_refine(c, T, dt * h, dx * h, dpsi * h) for c in centres]
        if not grids:
            break
        allg = _Cands(np.concatenate([g.t for g in grids]),
                      np.concatenate([g.p for g in grids], axis=1),
                      np.concatenate([g.x for g in grids]),
                      np.concatenate([g.psi for g in grids]),
                      np.concatenate([g.j for g in grids]),
                      np.concatenate([cast(np.ndarray, g.k) + q * (2 * _REFINE_STEPS + 1)
                                      for q, g in enumerate(grids)]))
        rv = _values(problem, traj, evaluator, F, allg, zeta5, chunk)
        n_eval += len(allg)
        m = len(grids[0])
        for q in range(len(centres)):
            k = int(np.argmax(rv[q * m : (q + 1) * m]))
            if rv[q * m + k] > cvals[q]:
                centres[q], cvals[q] = grids[q].take([k]), float(rv[q * m + k])
        h /= 3.0
    best = sorted(zip(cvals, centres, strict=True), key=lambda vc: -vc[0])
    if not best:  # F vanishes on the grid (e.g. a constant trajectory)
        best = [(float(max(vals[0], 0.0)), cands.take([0]))]
    runs = 0
    for k in range(min(polish, len(best))):  # on the rank-one family first: few coordinates
        v, c, n = _polish_family(problem, traj, T, F, best[k][1], zeta5,
                                 (dt / 27, dx / 27, dpsi / 27))
        n_eval += n
        runs += 1
        if v > best[k][0]:
            best[k] = (v, c)
    points = [[col[:, 0] for col in _columns(problem, traj, c, zeta5)] for _, c in best]
    values = [v for v, _ in best]
    if polish > 0:
        inner = _inner_domain(blocks)
        objf = local_problem(F, inner, evaluator=evaluator)
        for k in range(min(polish, len(points))):
            try:
                x = local_max(objf, inner, points[k], maxiter)
            except (ValueError, RuntimeError):
                continue
            runs += 1
            pt = split_point(x, inner)
            y = np.asarray(F(*pt), float).ravel()
            if np.all(np.isfinite(y)) and float(np.linalg.norm(y)) > values[k]:
                points[k], values[k] = pt, float(np.linalg.norm(y))
    k = int(np.argmax(values))
    y = np.asarray(F(*points[k]), float).ravel()
    where = {b.name: np.asarray(x, float).tolist() for b, x in zip(blocks, points[k],
                                                                  strict=True)}
    return SupEstimate(value=float(np.linalg.norm(y)), components=np.abs(y), where=where,
                       n_samples=n_eval, seconds=time.perf_counter() - t0, local_runs=runs,
                       extra={"method": "rank-one grid, refined, polished by local ascent"})


def _polish_family(problem, traj, T: float, F: ca.Function, cand: _Cands, zeta5: bool,
                   steps: tuple[float, float, float], maxfev: int = 300
                   ) -> tuple[float, _Cands, int]:
    """Nelder-Mead over the rank-one family's coordinates (t, x, psi and the trajectory
    parameters) from ``cand``, t and p clipped to their box: the refined grids stop a few
    1e-7 short of the family's maximum. Returns the value, the candidate, the evaluations."""
    n_p = traj.n_parameters
    lo = np.concatenate([[0.0], traj.box[:, 0] if n_p else []])
    hi = np.concatenate([[T], traj.box[:, 1] if n_p else []])
    j = int(cand.j[0])

    def make(z: np.ndarray) -> _Cands:
        tp = np.clip(np.concatenate([z[:1], z[3:]]), lo, hi)
        return _Cands(tp[:1], tp[1:].reshape(n_p, 1), z[1:2], z[2:3], np.array([j]))

    c = problem.controller
    rv, rw = math.sqrt(c.V_B) * INSIDE, math.sqrt(c.W_B) * INSIDE
    W = np.zeros(c.n_W)
    W[j + 1] = rw
    V = np.zeros(c.V_shape)
    extra = [np.eye(6)[0]] if zeta5 else []
    memo: dict[tuple, tuple[np.ndarray, ...]] = {}

    def neg(z: np.ndarray) -> float:
        # the point of _columns for one candidate, without its vectorised bookkeeping
        tp = np.clip(np.concatenate([z[:1], z[3:]]), lo, hi)
        key = tuple(tp)
        if key not in memo:
            jet = np.asarray(traj.jet_function(tp[0], tp[1:]))[:, :, None]
            g0, g1, g2 = _gammas(jet)
            memo[key] = (*(q[:, 0] for q in _orthonormal([g0, g1, g2])),
                         np.array([np.linalg.norm(g0)]))
        eg, e1, e2, n0 = memo[key]
        cg = min(max(z[1] / (rv * n0[0]), -1.0), 1.0)
        V[:, :] = 0.0
        V[:, j] = rv * (cg * eg + math.sqrt(1.0 - cg**2) * (math.cos(z[2]) * e1 +
                                                           math.sin(z[2]) * e2))
        v = float(np.linalg.norm(np.asarray(F(tp[:1], tp[1:], W, V.ravel(order="F"),
                                              *extra), float)))
        return -v if math.isfinite(v) else math.inf

    z0 = np.concatenate([cand.t, cand.x, cand.psi, cand.p[:, 0]])
    width = np.concatenate([steps, 0.01 * (hi[1:] - lo[1:])])
    simplex = np.vstack([z0, z0 + np.diag(np.where(width > 0, width, 1e-3))])
    f0 = neg(z0)
    res = minimize(neg, z0, method="Nelder-Mead",
                   options={"initial_simplex": simplex, "maxfev": maxfev, "xatol": 1e-12,
                            "fatol": 1e-13 * max(abs(f0), 1e-300)})
    if res.fun < f0:
        return -float(res.fun), make(res.x), int(res.nfev) + 1
    return -f0, cand, int(res.nfev) + 1


def _inner_domain(blocks: list[Block]) -> Domain:
    """The domain with the weight balls shrunk by :data:`INSIDE` (the projection of the
    update laws switches on at their spheres: keep the ascent where N_B_dot is smooth)."""
    return Domain(tuple(replace(b, radius=cast(float, b.radius) * INSIDE)
                        if b.kind == "ball" and b.name in ("W_hat", "V_hat") else b
                        for b in blocks))


# ---------------------------------------------------------------------- the returned point
def _inside(x: np.ndarray, radius: float) -> np.ndarray:
    """``x`` scaled (by factors 1 - 1e-12) until both ways of computing its squared norm are
    at most radius^2: a point of the ball to the last bit, not to rounding."""
    x = np.asarray(x, float).copy()
    r2 = radius**2
    for _ in range(100):
        if float(x @ x) <= r2 and float(np.linalg.norm(x)) ** 2 <= r2:
            return x
        x *= (radius / max(float(np.linalg.norm(x)), 1e-300)) * (1.0 - 1e-12)
    raise ValueError("weight sups: could not place a point inside its ball")


def _feasible_point(F: ca.Function, blocks: list[Block], where: dict[str, Any]
                    ) -> tuple[list[np.ndarray], float]:
    """The point ``where`` (block names to values) made feasible (intervals clipped, balls
    entered: see :func:`_inside`) and ||F|| evaluated there."""
    pt = []
    for b in blocks:
        x = np.atleast_1d(np.asarray(where[b.name], float)).ravel()
        if b.kind == "interval":
            lo, hi = b.box()
            x = np.clip(x, lo, hi)
        elif b.kind == "ball":
            x = _inside(x, cast(float, b.radius))
        pt.append(x)
    y = np.asarray(F(*pt), float).ravel()
    value = float(np.linalg.norm(y))
    if not math.isfinite(value):
        raise ValueError("weight sups: the function is not finite at the estimate's point")
    return pt, value


def _rotated_components(problem, F: ca.Function, blocks: list[Block],
                        pt: list[np.ndarray]) -> np.ndarray:
    """|F_i| at the point rotated so that F lies along axis i, for each i: W_hat -> W_hat H,
    e2 -> H e2 with H the Householder reflection of F / ||F|| onto e_i (norms unchanged, so
    the rotated point is feasible too). Evaluated, not assumed."""
    y = np.asarray(F(*pt), float).ravel()
    comp = np.abs(y)
    nrm = float(np.linalg.norm(y))
    if not nrm > 0:
        return comp
    names = [b.name for b in blocks]
    iw = names.index("W_hat")
    ie = names.index("e2_unit") if "e2_unit" in names else None
    shape = problem.controller.W_shape
    Wm = pt[iw].reshape(shape, order="F")
    for i in range(y.size):
        u = y / nrm
        u[i] -= 1.0
        un = float(u @ u)
        H = np.eye(y.size) if un < 1e-30 else np.eye(y.size) - 2.0 * np.outer(u, u) / un
        q = list(pt)
        q[iw] = _inside((Wm @ H).ravel(order="F"), cast(float, blocks[iw].radius))
        if ie is not None:
            q[ie] = _inside(H @ pt[ie], cast(float, blocks[ie].radius))
        yi = np.asarray(F(*q), float).ravel()
        if np.all(np.isfinite(yi)):
            comp[i] = max(comp[i], abs(yi[i]))
    return comp
