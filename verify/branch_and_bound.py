"""Branch and bound on interval enclosures: certified sups of ``||f(x)||_2`` over boxes.

:func:`maximize_norm` bisects a box along the dimensions it may split, encloses every child in
one vectorised :class:`~auvsym.verify.interval.IntervalFunction` evaluation and evaluates the
midpoints for a lower bound; :func:`enclose` is the one-shot range of each output. Together with
:mod:`.interval` this is what makes auvsym's ``bound`` figures certified (docs/formulation.md
section 6).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from auvsym.errors import ModelError
from auvsym.verify.interval import IntervalFunction, round_up

__all__ = ["BBResult", "Enclosure", "enclose", "maximize_norm", "norm_upper"]

_INF = np.inf


# ---------------------------------------------------------------- norms and results
def norm_upper(lo, hi):
    """Upper bound of :math:`\\|v\\|_2` for every vector v in the box [lo, hi].

    Parameters
    ----------
    lo, hi : array_like, shape (m,) or (m, K)

    Returns
    -------
    float or ndarray, shape (K,)
        :math:`\\sqrt{\\sum_i \\max(lo_i^2, hi_i^2)}` rounded up (``nan`` if any bound is).
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    m = max(lo.shape[0] if lo.ndim else 1, 1)
    with np.errstate(over="ignore", invalid="ignore"):
        s = np.sum(round_up(np.maximum(lo * lo, hi * hi)), axis=0)
        # a sum of m nonnegative terms has relative rounding error below m * eps
        s = round_up(s * (1.0 + 2.0 * m * np.finfo(float).eps))
        r = round_up(np.sqrt(s))
    return float(r) if np.ndim(r) == 0 else r


@dataclass(frozen=True)
class Enclosure:
    """Range of each output nonzero of a function over one box.

    Attributes
    ----------
    lo, hi : tuple of ndarray, shape (nnz_out[j],) each
        Sound lower and upper bounds of output ``j``.
    """

    lo: tuple
    hi: tuple

    def to_dict(self) -> dict:
        return {"lo": [a.tolist() for a in self.lo], "hi": [a.tolist() for a in self.hi]}


@dataclass(frozen=True)
class BBResult:
    """Result of :func:`maximize_norm`.

    Attributes
    ----------
    upper : float
        Certified upper bound of :math:`\\sup_{x \\in B} \\|f(x)\\|_2`.
    lower : float
        :math:`\\|f(x^*)\\|_2` at ``argmax`` (plain float evaluation): a lower bound of the sup.
    argmax : ndarray, shape (n,)
        The point x* (concatenated input nonzeros).
    boxes_evaluated : int
        Number of boxes enclosed by interval evaluation.
    converged : bool
        Whether ``upper - lower <= tol_rel * upper`` was reached (never with ``upper = inf``).
    message : str
    """

    upper: float
    lower: float
    argmax: np.ndarray = field(repr=False)
    boxes_evaluated: int
    converged: bool
    message: str

    def to_dict(self) -> dict:
        return {**asdict(self), "argmax": np.asarray(self.argmax).tolist()}


def _box(ifun: IntervalFunction, box_lo, box_hi):
    n = sum(ifun.nnz_in)
    lo = np.asarray(box_lo, dtype=float).reshape(-1)
    hi = np.asarray(box_hi, dtype=float).reshape(-1)
    if lo.shape != (n,) or hi.shape != (n,):
        raise ValueError(
            f"interval: `box_lo` and `box_hi` must have shape ({n},) (concatenated input "
            f"nonzeros); received {lo.shape} and {hi.shape}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
        raise ValueError("interval: the box must be finite with `box_lo` <= `box_hi`")
    return lo, hi


def _midpoint(lo, hi):
    """A point of [lo, hi] near its middle, without overflow (0.5 lo + 0.5 hi, not
    0.5 (lo + hi), which is inf for lo = 1e308, hi = 1.7e308), clipped into the box."""
    return np.clip(0.5 * lo + 0.5 * hi, lo, hi)


def _per_input(ifun: IntervalFunction, x):
    """Split a (n, K) array of concatenated inputs into one (nnz_in[i], K) block per input."""
    return np.split(x, np.cumsum(ifun.nnz_in)[:-1], axis=0)


def enclose(f, box_lo, box_hi) -> Enclosure:
    """One-shot enclosure of every output nonzero of ``f`` over a box, without splitting.

    Parameters
    ----------
    f : casadi.Function or IntervalFunction
    box_lo, box_hi : array_like, shape (n,)
        The box on the concatenated input nonzeros, n = sum of ``f.nnz_in(i)``.

    Returns
    -------
    Enclosure
    """
    ifun = f if isinstance(f, IntervalFunction) else IntervalFunction(f)
    lo, hi = _box(ifun, box_lo, box_hi)
    ol, oh = ifun.evaluate(_per_input(ifun, lo[:, None]), _per_input(ifun, hi[:, None]))
    return Enclosure(tuple(a[:, 0] for a in ol), tuple(a[:, 0] for a in oh))


# ---------------------------------------------------------------- branch and bound
def _point_function(f: ca.Function) -> ca.Function:
    """The same function on one dense vector of concatenated input nonzeros -> output nonzeros."""
    syms = [ca.SX.sym(f"x{i}", f.nnz_in(i)) for i in range(f.n_in())]
    args = [ca.SX(f.sparsity_in(i), syms[i]) for i in range(f.n_in())]
    outs = f.call(args)
    # SXElem nonzeros: vertcat takes them, its stub overloads do not list them
    nz: list[Any] = [e for o in outs for e in ca.SX(o).nonzeros()]
    return ca.Function("point", [ca.vertcat(*syms)], [ca.vertcat(*nz) if nz else ca.SX(0, 1)])


def maximize_norm(
    f,
    box_lo,
    box_hi,
    *,
    split: Sequence[int] | None = None,
    fixed: Mapping[int, float] | None = None,
    tol_rel: float = 1e-3,
    max_boxes: int = 20000,
    batch: int = 256,
) -> BBResult:
    """Certified bracket of :math:`\\sup_{x \\in B} \\|f(x)\\|_2` by branch and bound.

    The norm is over all output nonzeros of ``f``, concatenated. Each round takes the ``batch``
    boxes with the largest upper bounds, bisects each along its widest dimension among ``split``,
    encloses all children in one vectorised evaluation (upper bounds by :func:`norm_upper`) and
    evaluates ``f`` at their midpoints (``f.map(K)``) for the lower bound. Children whose upper
    bound does not exceed the lower bound are dropped (their bounds still count in ``upper``).

    Parameters
    ----------
    f : casadi.Function
    box_lo, box_hi : array_like, shape (n,)
        The box B on the concatenated input nonzeros, n = sum of ``f.nnz_in(i)``.
    split : sequence of int, optional
        Indices (into the n entries) that may be bisected; the others stay whole. Default: all.
    fixed : mapping int -> float, optional
        Entries pinned to a value (the box is the point there); never split.
    tol_rel : float
        Stop when ``upper - lower <= tol_rel * upper``.
    max_boxes : int
        Stop once this many boxes have been enclosed.
    batch : int
        Boxes bisected per round (2 * batch children per vectorised evaluation).

    Returns
    -------
    BBResult
        ``upper`` is a sound upper bound of the sup over all of B (over the points where ``f``
        is defined; the message says when it may be NaN somewhere); ``lower`` is attained at
        ``argmax``.

    Raises
    ------
    ModelError
        If the enclosure is undefined (``nan``) on a box, i.e. ``f`` is undefined on all of it.
    """
    ifun = f if isinstance(f, IntervalFunction) else IntervalFunction(f)
    f = ifun.function
    lo, hi = _box(ifun, box_lo, box_hi)
    n = lo.size
    for i, v in (fixed or {}).items():
        lo[i] = hi[i] = float(v)
    can = np.zeros(n, dtype=bool)
    can[np.arange(n) if split is None else np.asarray(split, dtype=int)] = True
    for i in fixed or {}:
        can[i] = False
    point = _point_function(f)
    maps: dict[int, ca.Function] = {}

    maybe_nan = [False]

    def upper_of(bl, bh):
        ol, oh, of = ifun.evaluate(_per_input(ifun, bl.T), _per_input(ifun, bh.T), nan_flags=True)
        maybe_nan[0] = maybe_nan[0] or any(np.any(a) for a in of)
        u = np.atleast_1d(norm_upper(np.concatenate(ol, axis=0), np.concatenate(oh, axis=0)))
        if np.any(np.isnan(u)):
            raise ModelError(
                f"interval: `{f.name()}` is undefined (nan enclosure) on a box of "
                f"maximize_norm; restrict the box to the function's domain"
            )
        return u

    def values_at(x):
        k = x.shape[0]
        if k not in maps:
            maps[k] = point.map(k)
        y = np.asarray(maps[k](x.T), dtype=float).reshape(-1, k)
        with np.errstate(invalid="ignore", over="ignore"):
            v = np.sqrt(np.sum(y * y, axis=0))
            # the squares overflow for huge finite values: the norm itself may not
            big = np.isinf(v) & np.all(np.isfinite(y), axis=0)
            if np.any(big):
                v[big] = np.hypot.reduce(y[:, big], axis=0)
        return np.where(np.isnan(v), -_INF, v)

    def note():
        return "; f may be NaN (undefined) in parts of the box" if maybe_nan[0] else ""

    L, H = lo[None, :], hi[None, :]
    U = upper_of(L, H)
    mid0 = _midpoint(lo, hi)
    lower, argmax = float(values_at(mid0[None, :])[0]), mid0
    evaluated, dropped_upper = 1, -_INF
    while True:
        upper = float(max(np.max(U) if U.size else -_INF, dropped_upper))
        if np.isfinite(upper) and upper - lower <= tol_rel * upper:
            return BBResult(upper, lower, argmax, evaluated, True, "converged" + note())
        take = min(batch, U.size, (max_boxes - evaluated) // 2)
        if not np.any(can):
            message = "nothing to split (the box is a point in every split dimension)"
            break
        if take < 1:
            message = f"max_boxes={max_boxes} reached"
            break
        sel = np.argpartition(-U, take - 1)[:take] if take < U.size else np.arange(U.size)
        width = np.where(can, H[sel] - L[sel], -1.0)
        dim = np.argmax(width, axis=1)
        ok = width[np.arange(take), dim] > 0
        if not np.any(ok):
            message = "no splittable width left in the worst boxes"
            break
        sel, dim = sel[ok], dim[ok]
        bl, bh = L[sel], H[sel]
        rows = np.arange(sel.size)
        m = _midpoint(bl[rows, dim], bh[rows, dim])
        left_h, right_l = bh.copy(), bl.copy()
        left_h[rows, dim] = m
        right_l[rows, dim] = m
        cl, ch = np.vstack([bl, right_l]), np.vstack([left_h, bh])
        cu = upper_of(cl, ch)
        evaluated += cl.shape[0]
        mids = _midpoint(cl, ch)
        vals = values_at(mids)
        j = int(np.argmax(vals))
        if vals[j] > lower:
            lower, argmax = float(vals[j]), mids[j]
        keep = np.ones(U.size, dtype=bool)
        keep[sel] = False
        L, H, U = L[keep], H[keep], U[keep]
        alive = cu > lower
        if np.any(~alive):
            dropped_upper = max(dropped_upper, float(np.max(cu[~alive])))
        L, H = np.vstack([L, cl[alive]]), np.vstack([H, ch[alive]])
        U = np.concatenate([U, cu[alive]])
    return BBResult(upper, lower, argmax, evaluated, False, message + note())
