"""Ball Taylor models: enclosures of an SX function on a ball of its z-input, as an affine
part plus a quadratic remainder (used by :mod:`.rho` for sup ||h(z)|| / ||z||).

For a Function ``F(x)`` whose input holds a block z in R^n (the ball ||z|| <= s) and other
entries w in a box (time, parameters), every node v of the graph is represented, for every
z in the ball and every w in the box, by

    v(z, w) = c(w) + a(z, w)^T z + q(z, w),   c(w) = v(0, w) in [c],  a(z, w) in [a],
    |q(z, w)| <= Q ||z||^2,

with [c] an interval, [a] an interval vector, Q >= 0 a float; plus a range enclosure of v
over the ball and the box (the Taylor model's own range, intersected with the plain interval
enclosure). c is the node's exact value at z = 0: each rule below keeps that, so for an
output with v(0, w) = 0 for every w, v(z, w) = a(z, w)^T z + q(z, w) and the interval [c]
(which then only contains 0, widened by rounding) never enters a bound of v / ||z||.

Rules (||a|| is the 2-norm of the vector of magnitudes max(|a_lo|, |a_hi|), and
|a^T z| <= ||a|| ||z||; every float bound is rounded outward):

- inputs: z_i -> c = 0, a = e_i, Q = 0; the entries of w and constants are plain intervals
  (a = 0, Q = 0, stored without a; every operation on plain intervals alone is
  :mod:`.interval`'s rule);
- add, sub, neg, twice: componentwise, the Q add (scale by 2);
- mul: x y = cx cy + (cx ay + cy ax)^T z + R, with |R| <= [||ax|| ||ay|| + s (||ax|| Qy +
  Qx ||ay||) + |cx| Qy + |cy| Qx + s^2 Qx Qy] ||z||^2 (expand (cx + ax^T z + qx)(cy +
  ay^T z + qy); |ax^T z + qx| <= (||ax|| + Qx s) ||z||);
- smooth unary f (sin, cos, tan, exp, log, sqrt, inv, sq): with X a range of x over the
  ball, Taylor's theorem with the Lagrange remainder at xi between c and x (both in X):
  f(x) = f(c) + f'(c) d + f''(xi) d^2 / 2, d = a^T z + q, so a' = f'([c]) a and Q' =
  |f'([c])| Q + sup|f''(X)| (||a|| + Q s)^2 / 2; refused (the column flagged) where X leaves
  the domain of f or f'' (0 for inv, x <= 0 for sqrt and log, a pole of tan);
- div: x * inv(y);
- fabs: |x| - |c| = sigma (x - c) with sigma in [-1, 1] (the reverse triangle inequality),
  sigma = 1 (-1) where X >= 0 (<= 0): a' = sigma a (a' in [-|a|, |a|] when sigma is not
  fixed), Q' = Q;
- sign and the other piecewise-constant operations (comparisons, floor, ...): a plain
  constant where their interval value over the ball is one point, else refused;
- any other operation on a node that depends on z: refused.

sign(u) with 0 in the range of u is not O(||z||) close to sign(u(0)). In the h of
:mod:`.rho` it only occurs as the derivative of |u| (AD of |nu| nu: sign(nu) nu_dot nu), in
products that also hold u itself: :func:`rewrite_sign_products` rewrites sign(u) * w * u into
w * |u| (the same real function: sign(u) u = |u| for every real u) before evaluation.

A refused column is flagged in ``ok``: the caller falls back to other bounds there.
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca
import numpy as np

from auvsym.verify import interval as iv

__all__ = ["rewrite_sign_products", "BallTaylor", "TaylorEnclosure", "ratio_bounds",
           "SecondOrderTaylor", "SecondOrderEnclosure", "second_order_ratio_bounds"]

# the interval primitives (verify/interval.py), by short names
iv_BINARY = iv.BINARY_RULES
iv_FLAG1 = iv.FLAG_UNARY
iv_FLAG2 = iv.FLAG_BINARY
iv_POST = iv.POST_RULES
iv_UNARY = iv.UNARY_RULES
iv_abs = iv.interval_abs
iv_add = iv.interval_add
iv_as_sx_function = iv.as_sx_function
iv_dn = iv.round_down
iv_excl0 = iv.excludes_zero
iv_inv = iv.interval_inv
iv_mul = iv.interval_mul
iv_sin_cos = iv.interval_sin_cos
iv_sq = iv.interval_sq
iv_sqrt = iv.interval_sqrt
iv_tan = iv.interval_tan
iv_twice = iv.interval_twice
iv_up = iv.round_up

_INF = np.inf
#: Relative slack for a float expression of nonnegative terms (sums, products, one sqrt) of
#: at most a few dozen operations, each with a relative error of at most eps / 2.
_REL = 1e-12
_ABS = 1e-300


def _grow(x):
    """A float expression of nonnegative terms, rounded up (see :data:`_REL`)."""
    return np.asarray(x) * (1.0 + _REL) + _ABS


def _signed_sum(xa, ya, x, y, sign):
    """The interval coefficient of x + sign y from x's ``xa`` and y's ``ya`` (lo, hi), where a
    plain interval (:class:`_P`, no z-dependence) contributes nothing: exact copies then,
    outward-rounded sums otherwise."""
    if isinstance(y, _P):
        return xa
    if isinstance(x, _P):
        return ya if sign > 0 else (-ya[1], -ya[0])
    return iv_add(*xa, *ya, sign)


def _mag(lo, hi):
    return np.maximum(np.abs(lo), np.abs(hi))


def _norm_mag(alo, ahi):
    """Upper bound of ||a||_2 over the interval vector (axis 0), scaled against underflow."""
    m = _mag(alo, ahi)
    top = np.max(m, axis=0)
    safe = np.where(top > 0, top, 1.0)
    return np.where(top > 0, _grow(top * np.sqrt(np.sum((m / safe) ** 2, axis=0))), 0.0)


# ---------------------------------------------------------------- the sign rewrite
def _root(reg, w, negs):
    """(base, polarity) of a register's value: NEG nodes peeled (x = polarity * base)."""
    return negs.get(reg, (w[reg], 1.0))


#: Depth to which two SX nodes are compared structurally (the same expression built twice is
#: the same real function) when a product is matched with the argument of a sign.
_EQUAL_DEPTH = 4


def rewrite_sign_products(F: ca.Function) -> ca.Function:
    """F with every product sign(u) * w1 * ... * wk * u (a chain of multiplications, in any
    order, through negations and doublings, that holds sign(u) and u itself, also as -u)
    rebuilt as
    +-w1 * ... * wk * |u|. The same real function everywhere (sign(u) u = |u|, sign(-u) =
    -sign(u)); the other nodes are rebuilt unchanged (CasADi may fold trivial operations)."""
    F = iv_as_sx_function(F)
    ins = [ca.SX.sym(f"x{i}", F.sparsity_in(i)) for i in range(F.n_in())]
    outs: list[dict[int, ca.SX]] = [{} for _ in range(F.n_out())]
    w: dict[int, ca.SX] = {}
    negs: dict[int, tuple[ca.SX, float]] = {}
    # a register holding sign(u) * rest: (u, polarity, rest)
    rec: dict[int, tuple[ca.SX, float, ca.SX]] = {}
    for k in range(F.n_instructions()):
        op = F.instruction_id(k)
        i_ = list(F.instruction_input(k))
        o_ = list(F.instruction_output(k))
        if op == ca.OP_OUTPUT:
            outs[o_[0]][o_[1]] = w[i_[0]]
            continue
        o = o_[0]
        new_neg = new_rec = None
        if op == ca.OP_INPUT:
            val = ins[i_[0]].nz[i_[1]]
        elif op == ca.OP_CONST:
            val = ca.SX(float(F.instruction_constant(k)))
        elif op == ca.OP_ASSIGN:
            val = w[i_[0]]
            new_neg, new_rec = negs.get(i_[0]), rec.get(i_[0])
        elif op == ca.OP_MUL:
            a, b = i_[0], i_[1]
            val = None
            for x, y in ((a, b), (b, a)):
                if x in rec and y not in rec:
                    u, pol, rest = rec[x]
                    base, py = _root(y, w, negs)
                    if ca.is_equal(base, u, _EQUAL_DEPTH):
                        val = (pol * py) * (rest * ca.fabs(u))
                    else:
                        new_rec = (u, pol, rest * w[y])
                    break
            if val is None:
                val = w[a] * w[b]
        elif op in (ca.OP_NEG, ca.OP_SIGN, ca.OP_TWICE):
            a = i_[0]
            val = ca.SX.unary(op, w[a])
            base, pol = _root(a, w, negs)
            if op == ca.OP_TWICE:
                if a in rec:
                    u, p, rest = rec[a]
                    new_rec = (u, p, 2.0 * rest)
            elif op == ca.OP_NEG:
                new_neg = (base, -pol)
                if a in rec:
                    u, p, rest = rec[a]
                    new_rec = (u, -p, rest)
            else:
                new_rec = (base, pol, ca.SX(1.0))
        else:
            n_args = 2 if _is_binary(op) else 1
            args = [w[j] for j in i_[:n_args]]
            val = (ca.SX.binary(op, args[0], args[1]) if n_args == 2
                   else ca.SX.unary(op, args[0]))
        assert val is not None  # every branch above sets it
        w[o] = val
        negs.pop(o, None)
        rec.pop(o, None)
        if new_neg is not None:
            negs[o] = new_neg
        if new_rec is not None:
            rec[o] = new_rec
    out_sx = []
    for j in range(F.n_out()):
        sp = F.sparsity_out(j)
        vals = [outs[j].get(i, ca.SX(0.0)) for i in range(sp.nnz())]
        out_sx.append(ca.SX(sp, ca.vertcat(*vals)) if vals else ca.SX(sp))
    return ca.Function(F.name() + "_signs", ins, out_sx)


_BINARY_OPS = frozenset(iv_BINARY) | {ca.OP_CONSTPOW, ca.OP_POW}


def _is_binary(op) -> bool:
    return op in _BINARY_OPS


# ---------------------------------------------------------------- the model
class _P(NamedTuple):
    """A plain interval (independent of z on the ball), with a refusal flag."""

    lo: np.ndarray
    hi: np.ndarray
    bad: np.ndarray


class _T(NamedTuple):
    """A Taylor model: [c], [a] (n, K), Q, a range over the ball, a refusal flag."""

    clo: np.ndarray
    chi: np.ndarray
    alo: np.ndarray
    ahi: np.ndarray
    Q: np.ndarray
    rlo: np.ndarray
    rhi: np.ndarray
    bad: np.ndarray


class TaylorEnclosure(NamedTuple):
    """Per output row i and column k: h_i(0, w) in [c_lo, c_hi], h_i(z, w) - h_i(0, w) =
    a^T z + q with a in [a_lo, a_hi] (m, n, K), |q| <= Q ||z||^2 (m, K); ``ok`` (K,) False
    where the model was refused."""

    c_lo: np.ndarray
    c_hi: np.ndarray
    a_lo: np.ndarray
    a_hi: np.ndarray
    Q: np.ndarray
    ok: np.ndarray


_PIECEWISE_CONSTANT = frozenset(
    getattr(ca, f"OP_{n}") for n in ("SIGN", "FLOOR", "CEIL", "LT", "LE", "EQ", "NE", "NOT",
                                     "AND", "OR"))


def _taylor_range(clo, chi, nrm, Q, s, rlo, rhi):
    """X: the model's range over the ball (c +- (||a|| s + Q s^2)) intersected with the
    interval range."""
    r = _grow(nrm * s + Q * s * s)
    lo, hi = iv_dn(clo - r), iv_up(chi + r)
    return np.maximum(lo, rlo), np.minimum(hi, rhi)


def _inv_mag(lo, hi):
    """sup |1 / x| over [lo, hi] (inf where it holds 0)."""
    il, ih = iv_inv(lo, hi)
    return _mag(il, ih)


def _smooth(op, clo, chi, Xlo, Xhi):
    """(f'([c]) as an interval, sup |f''(X)|, where X is in the domain) of a smooth unary
    op, or None when op has no rule here."""
    with np.errstate(all="ignore"):
        if op == ca.OP_SIN:
            fp = iv_sin_cos(np.cos, 0.0, clo, chi)
            return fp, _mag(*iv_sin_cos(np.sin, 0.5 * np.pi, Xlo, Xhi)), np.isfinite(Xlo)
        if op == ca.OP_COS:
            sl, sh = iv_sin_cos(np.sin, 0.5 * np.pi, clo, chi)
            return (-sh, -sl), _mag(*iv_sin_cos(np.cos, 0.0, Xlo, Xhi)), np.isfinite(Xlo)
        if op == ca.OP_EXP:
            ex = iv_UNARY[ca.OP_EXP]
            return ex(clo, chi), ex(Xlo, Xhi)[1], np.isfinite(Xhi)
        if op == ca.OP_SQ:
            return iv_twice(clo, chi), np.full_like(clo, 2.0), np.isfinite(Xlo)
        if op == ca.OP_INV:
            il, ih = iv_inv(clo, chi)
            sl, sh = iv_sq(il, ih)
            m = _inv_mag(Xlo, Xhi)
            return (-sh, -sl), _grow(2.0 * m * m * m), iv_excl0(Xlo, Xhi)
        if op == ca.OP_SQRT:
            ok = Xlo > 0
            rl, rh = iv_sqrt(np.maximum(clo, 0.0), chi)
            il, ih = iv_inv(rl, rh)
            m = _inv_mag(*iv_sqrt(np.where(ok, Xlo, 1.0), np.where(ok, Xlo, 1.0)))
            return (iv_dn(0.5 * il), iv_up(0.5 * ih)), _grow(0.25 * m * m * m), ok
        if op == ca.OP_LOG:
            ok = Xlo > 0
            m = _inv_mag(np.where(ok, Xlo, 1.0), np.where(ok, Xhi, 1.0))
            return iv_inv(clo, chi), _grow(m * m), ok
        if op == ca.OP_TAN:
            tl, th = iv_tan(clo, chi)
            sl, sh = iv_sq(tl, th)
            fp = (iv_dn(1.0 + sl), iv_up(1.0 + sh))
            m = _mag(*iv_tan(Xlo, Xhi))
            return fp, _grow(2.0 * m * (1.0 + m * m)), np.isfinite(m)
    return None


class BallTaylor:
    """Ball Taylor model of a Function of one dense input vector x, whose entries ``z``
    (a slice) are the ball's coordinates; see the module docstring. Sign products are
    rewritten first (:func:`rewrite_sign_products`)."""

    #: the node type of a model that depends on z (a plain interval is :class:`_P`)
    _NODE: type = _T

    def __init__(self, F: ca.Function, z: slice):
        F = rewrite_sign_products(iv_as_sx_function(F))
        if F.n_in() != 1 or F.n_out() != 1:
            raise ValueError("taylor: expected a Function of one input and one output")
        self.function = F
        self.n_x = F.nnz_in(0)
        self.z = range(*z.indices(self.n_x))
        self.n_z = len(self.z)
        self.m = F.nnz_out(0)
        prog = []
        for k in range(F.n_instructions()):
            op = F.instruction_id(k)
            prog.append((op, list(F.instruction_input(k)), list(F.instruction_output(k)),
                         float(F.instruction_constant(k)) if op == ca.OP_CONST else 0.0))
        self._prog = prog

    # -- operations
    def _plain_unary(self, op, x: _P) -> _P:
        lo, hi = iv_UNARY[op](x.lo, x.hi)
        post = iv_POST.get(op, iv_FLAG1)
        lo, hi, f = post(lo, hi, x.lo, x.hi, x.bad)
        return _P(lo, hi, f | x.bad)

    def _plain_binary(self, op, x: _P, y: _P) -> _P:
        lo, hi = iv_BINARY[op](x.lo, x.hi, y.lo, y.hi)
        post = iv_POST.get(op, iv_FLAG2)
        lo, hi, f = post(lo, hi, x.lo, x.hi, x.bad, y.lo, y.hi, y.bad)
        return _P(lo, hi, f | x.bad | y.bad)

    def _lift(self, x: _P) -> _T:
        K = x.lo.shape[0]
        zero = np.zeros((self.n_z, K))
        return _T(x.lo, x.hi, zero, zero, np.zeros(K), x.lo, x.hi, x.bad)

    def _refused(self, K) -> _P:
        return _P(np.full(K, -_INF), np.full(K, _INF), np.ones(K, bool))

    def _sum_parts(self, x, y, sign):
        """x + sign y of two models (at least one not plain): both lifted to this class's node
        type, the constant, linear and range parts of the sum."""
        xt = x if isinstance(x, self._NODE) else self._lift(x)
        yt = y if isinstance(y, self._NODE) else self._lift(y)
        c = iv_add(xt.clo, xt.chi, yt.clo, yt.chi, sign)
        a = _signed_sum((xt.alo, xt.ahi), (yt.alo, yt.ahi), x, y, sign)
        r = iv_add(xt.rlo, xt.rhi, yt.rlo, yt.rhi, sign)
        return xt, yt, c, a, r

    def _add(self, x, y, sign, s):
        if isinstance(x, _P) and isinstance(y, _P):
            return self._plain_binary(ca.OP_ADD if sign > 0 else ca.OP_SUB, x, y)
        xt, yt, c, a, r = self._sum_parts(x, y, sign)
        return _T(*c, *a, _grow(xt.Q + yt.Q), *r, xt.bad | yt.bad)

    def _mul(self, x, y, s):
        if isinstance(x, _P) and isinstance(y, _P):
            return self._plain_binary(ca.OP_MUL, x, y)
        if isinstance(x, _P):
            x, y = y, x
        if isinstance(y, _P):  # x a model, y plain
            c = iv_mul(x.clo, x.chi, y.lo, y.hi)
            a = iv_mul(x.alo, x.ahi, y.lo[None], y.hi[None])
            r = iv_mul(x.rlo, x.rhi, y.lo, y.hi)
            return _T(*c, *a, _grow(x.Q * _mag(y.lo, y.hi)), *r, x.bad | y.bad)
        c = iv_mul(x.clo, x.chi, y.clo, y.chi)
        a = iv_add(*iv_mul(x.alo, x.ahi, y.clo[None], y.chi[None]),
                    *iv_mul(y.alo, y.ahi, x.clo[None], x.chi[None]))
        nx, ny = _norm_mag(x.alo, x.ahi), _norm_mag(y.alo, y.ahi)
        cx, cy = _mag(x.clo, x.chi), _mag(y.clo, y.chi)
        Q = _grow(nx * ny + s * (nx * y.Q + x.Q * ny) + cx * y.Q + cy * x.Q
                  + s * s * x.Q * y.Q)
        r = iv_mul(x.rlo, x.rhi, y.rlo, y.rhi)
        return _T(*c, *a, Q, *r, x.bad | y.bad)

    def _unary(self, op, x, s):
        if isinstance(x, _P):
            return self._plain_unary(op, x)
        if op == ca.OP_NEG:
            return _T(-x.chi, -x.clo, -x.ahi, -x.alo, x.Q, -x.rhi, -x.rlo, x.bad)
        if op == ca.OP_TWICE:
            return _T(*iv_twice(x.clo, x.chi), *iv_twice(x.alo, x.ahi), _grow(2.0 * x.Q),
                      *iv_twice(x.rlo, x.rhi), x.bad)
        nrm = _norm_mag(x.alo, x.ahi)
        Xlo, Xhi = _taylor_range(x.clo, x.chi, nrm, x.Q, s, x.rlo, x.rhi)
        # c(w) = x(0, w) lies in X too (0 is in the ball)
        clo, chi = np.maximum(x.clo, Xlo), np.minimum(x.chi, Xhi)
        if op == ca.OP_FABS:
            pos, neg = Xlo >= 0, Xhi <= 0
            m = _mag(x.alo, x.ahi)
            alo = np.where(pos, x.alo, np.where(neg, -x.ahi, -m))
            ahi = np.where(pos, x.ahi, np.where(neg, -x.alo, m))
            return _T(*iv_abs(clo, chi), alo, ahi, x.Q, *iv_abs(Xlo, Xhi), x.bad)
        if op in _PIECEWISE_CONSTANT:
            lo, hi = iv_UNARY[op](Xlo, Xhi)
            return _P(lo, hi, x.bad | (lo != hi) | ~np.isfinite(lo))
        sm = _smooth(op, clo, chi, Xlo, Xhi)
        if sm is None:
            return self._refused(x.Q.shape[0])
        (fl, fh), M2, dom = sm
        a = iv_mul(x.alo, x.ahi, fl[None], fh[None])
        t = nrm + x.Q * s
        Q = _grow(_mag(fl, fh) * x.Q + 0.5 * M2 * t * t)
        c = iv_UNARY[op](clo, chi)
        r = iv_UNARY[op](Xlo, Xhi)
        bad = x.bad | ~dom | ~np.isfinite(Q) | ~np.isfinite(c[0]) | ~np.isfinite(c[1])
        return _T(*c, *a, Q, *r, bad)

    def _binary(self, op, x, y, s):
        if op == ca.OP_ADD:
            return self._add(x, y, 1.0, s)
        if op == ca.OP_SUB:
            return self._add(x, y, -1.0, s)
        if op == ca.OP_MUL:
            return self._mul(x, y, s)
        if isinstance(x, _P) and isinstance(y, _P):
            return self._plain_binary(op, x, y)
        if op == ca.OP_DIV:
            return self._mul(x, self._unary(ca.OP_INV, y, s), s)
        if op in _PIECEWISE_CONSTANT:
            xr = x if isinstance(x, _P) else _P(*_taylor_range(
                x.clo, x.chi, _norm_mag(x.alo, x.ahi), x.Q, s, x.rlo, x.rhi), x.bad)
            yr = y if isinstance(y, _P) else _P(*_taylor_range(
                y.clo, y.chi, _norm_mag(y.alo, y.ahi), y.Q, s, y.rlo, y.rhi), y.bad)
            p = self._plain_binary(op, xr, yr)
            return _P(p.lo, p.hi, p.bad | (p.lo != p.hi) | ~np.isfinite(p.lo))
        return self._refused(s.shape[0])

    def _input_z(self, i, s):
        K = s.shape[0]
        a = np.zeros((self.n_z, K))
        a[i] = 1.0
        zero = np.zeros(K)
        return _T(zero, zero, a, a, zero, -s, s, np.zeros(K, bool))

    def evaluate(self, lo, hi, s) -> TaylorEnclosure:
        """The model on K columns: ``lo``, ``hi`` (n_x, K) the box of x (its z entries are
        ignored: z ranges over the ball of radius ``s[k]``, (K,))."""
        out, K = self._run(lo, hi, s)
        n = self.n_z
        f, ok = _gather(out, K, {"clo": (), "chi": (), "alo": (n,), "ahi": (n,), "Q": ()})
        return TaylorEnclosure(f["clo"], f["chi"], f["alo"], f["ahi"], f["Q"], ok)

    def _run(self, lo, hi, s):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        s = np.asarray(s, float)
        K = s.shape[0]
        zset = {j: i for i, j in enumerate(self.z)}
        work: dict[int, _P | _T] = {}
        out: list[_P | _T | None] = [None] * self.m
        with np.errstate(all="ignore"):
            for op, i_, o_, const in self._prog:
                if op == ca.OP_OUTPUT:
                    out[o_[1]] = work[i_[0]]
                    continue
                if op == ca.OP_INPUT:
                    j = i_[1]
                    if j in zset:
                        v = self._input_z(zset[j], s)
                    else:
                        v = _P(lo[j].copy(), hi[j].copy(), np.zeros(K, bool))
                elif op == ca.OP_CONST:
                    v = _P(np.full(K, const), np.full(K, const),
                           np.full(K, not np.isfinite(const)))
                elif op == ca.OP_ASSIGN:
                    v = work[i_[0]]
                elif op in iv_UNARY and not _is_binary(op):
                    v = self._unary(op, work[i_[0]], s)
                elif op in iv_BINARY:
                    v = self._binary(op, work[i_[0]], work[i_[1]], s)
                else:
                    v = self._refused(K)
                work[o_[0]] = v
        return out, K


def _gather(out, K: int, shapes: dict[str, tuple]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The output rows' models stacked field by field, each (m, *shape, K): a row that is a
    plain interval gives its c (``clo``, ``chi``) and zeros elsewhere, a row never computed
    zeros. Also the columns where no row was refused and every field but c is finite."""
    m = len(out)
    f = {k: np.zeros((m, *shape, K)) for k, shape in shapes.items()}
    ok = np.ones(K, bool)
    for i, v in enumerate(out):
        if v is None:
            continue
        if isinstance(v, _P):
            f["clo"][i], f["chi"][i] = v.lo, v.hi
        else:
            for k in shapes:
                f[k][i] = getattr(v, k)
        ok &= ~v.bad
    for k, a in f.items():
        if k not in ("clo", "chi"):
            ok &= np.all(np.isfinite(a), axis=tuple(range(a.ndim - 1)))
    return f, ok


def ratio_bounds(enc: TaylorEnclosure, s, matrix_norm) -> np.ndarray:
    """Per column, an upper bound of sup ||h(z)|| / ||z|| over 0 < ||z|| <= s[k], for an h
    with h(0, w) = 0 for every w: then h(z, w) = A(z, w) z + q(z, w) with A in the interval
    matrix [a] and |q_i| <= Q_i ||z||^2, so ||h|| / ||z|| <= ||A||_2 + ||z|| ||Q||_2 <=
    sup ||[a]||_2 + s ||Q||_2 (``matrix_norm`` bounds the first, on (K, m, n) stacks). inf
    where the model was refused or its [c] misses 0 (h(0) = 0 not confirmed)."""
    s = np.asarray(s, float)
    zero_in = np.all((enc.c_lo <= 0) & (enc.c_hi >= 0), axis=0)
    ok = enc.ok & zero_in
    alo = np.where(ok[None, None], enc.a_lo, 0.0).transpose(2, 0, 1)
    ahi = np.where(ok[None, None], enc.a_hi, 0.0).transpose(2, 0, 1)
    an = np.asarray(matrix_norm(alo, ahi), float)
    qn = _grow(np.sqrt(np.sum(np.where(ok[None], enc.Q, 0.0) ** 2, axis=0)))
    b = an + _grow(s * qn)
    return np.where(ok, _grow(b), _INF)


# ---------------------------------------------------------------- second order
class _S(NamedTuple):
    """A second-order model: [c], [a] (n, K), [B] (n, n, K), R, a range, a refusal flag."""

    clo: np.ndarray
    chi: np.ndarray
    alo: np.ndarray
    ahi: np.ndarray
    Blo: np.ndarray
    Bhi: np.ndarray
    R: np.ndarray
    rlo: np.ndarray
    rhi: np.ndarray
    bad: np.ndarray


class SecondOrderEnclosure(NamedTuple):
    """Per output row i and column k: h_i(z, w) - h_i(0, w) = a^T z + z^T B z + r with a in
    [a_lo, a_hi] (m, n, K), B in [B_lo, B_hi] (m, n, n, K), |r| <= R ||z||^3 (m, K);
    h_i(0, w) in [c_lo, c_hi]; ``ok`` (K,) False where the model was refused."""

    c_lo: np.ndarray
    c_hi: np.ndarray
    a_lo: np.ndarray
    a_hi: np.ndarray
    B_lo: np.ndarray
    B_hi: np.ndarray
    R: np.ndarray
    ok: np.ndarray


def _frob_mag(Blo, Bhi):
    """Upper bound of sup |z^T B z| / ||z||^2 over the interval matrix (axes 0, 1): with S the
    symmetrised magnitudes (|B| + |B|^T) / 2 (|z^T B z| <= |z|^T S |z|), the smaller of its
    Frobenius norm and sqrt(||S||_1 ||S||_inf) = its largest row sum (both bound ||S||_2),
    scaled against underflow."""
    m = _mag(Blo, Bhi)
    m = 0.5 * (m + m.transpose(1, 0, *range(2, m.ndim)))
    top = np.max(m, axis=(0, 1))
    safe = np.where(top > 0, top, 1.0)
    u = m / safe
    fro = np.sqrt(np.sum(u * u, axis=(0, 1)))
    row = np.max(np.sum(u, axis=1), axis=0)
    return np.where(top > 0, _grow(top * np.minimum(fro, row)), 0.0)


def _smooth2(op, clo, chi, Xlo, Xhi):
    """(f'([c]), f''([c]) as intervals, sup |f'''(X)|, where X is in the domain) of a smooth
    unary op, or None when op has no rule here."""
    sin = lambda lo, hi: iv_sin_cos(np.sin, 0.5 * np.pi, lo, hi)  # noqa: E731
    cos = lambda lo, hi: iv_sin_cos(np.cos, 0.0, lo, hi)  # noqa: E731
    neg = lambda p: (-p[1], -p[0])  # noqa: E731
    with np.errstate(all="ignore"):
        fin = np.isfinite(Xlo) & np.isfinite(Xhi)
        if op == ca.OP_SIN:
            return cos(clo, chi), neg(sin(clo, chi)), _mag(*cos(Xlo, Xhi)), fin
        if op == ca.OP_COS:
            return neg(sin(clo, chi)), neg(cos(clo, chi)), _mag(*sin(Xlo, Xhi)), fin
        if op == ca.OP_EXP:
            ex = iv_UNARY[ca.OP_EXP](clo, chi)
            return ex, ex, iv_UNARY[ca.OP_EXP](Xlo, Xhi)[1], fin
        if op == ca.OP_SQ:
            two = np.full_like(clo, 2.0)
            return iv_twice(clo, chi), (two, two), np.zeros_like(clo), fin
        if op == ca.OP_INV:
            il, ih = iv_inv(clo, chi)
            sl, sh = iv_sq(il, ih)
            cl, ch = iv_mul(sl, sh, il, ih)
            m = _inv_mag(Xlo, Xhi)
            return (-sh, -sl), iv_twice(cl, ch), _grow(6.0 * m ** 4), iv_excl0(Xlo, Xhi)
        if op == ca.OP_SQRT:
            ok = Xlo > 0
            rl, rh = iv_sqrt(np.maximum(clo, 0.0), chi)
            il, ih = iv_inv(rl, rh)  # c^(-1/2)
            cl, ch = iv_mul(*iv_sq(il, ih), il, ih)  # c^(-3/2)
            m = _inv_mag(*iv_sqrt(np.where(ok, Xlo, 1.0), np.where(ok, Xlo, 1.0)))
            return ((iv_dn(0.5 * il), iv_up(0.5 * ih)), (iv_dn(-0.25 * ch), iv_up(-0.25 * cl)),
                    _grow(0.375 * m ** 5), ok)
        if op == ca.OP_LOG:
            ok = Xlo > 0
            il, ih = iv_inv(clo, chi)
            sl, sh = iv_sq(il, ih)
            m = _inv_mag(np.where(ok, Xlo, 1.0), np.where(ok, Xhi, 1.0))
            return (il, ih), (-sh, -sl), _grow(2.0 * m ** 3), ok
        if op == ca.OP_TAN:
            tl, th = iv_tan(clo, chi)
            sl, sh = iv_sq(tl, th)
            p1 = (iv_dn(1.0 + sl), iv_up(1.0 + sh))
            p2 = iv_twice(*iv_mul(tl, th, *p1))
            m = _mag(*iv_tan(Xlo, Xhi))
            return p1, p2, _grow(2.0 * (1.0 + m * m) * (1.0 + 3.0 * m * m)), np.isfinite(m)
    return None


class SecondOrderTaylor(BallTaylor):
    """Second-order ball Taylor model: every node as c + a^T z + z^T B z + r, |r| <= R ||z||^3
    (B an interval matrix, z-dependent members allowed: B(z, w) in [B]), with E2 = ||B|| + R s
    bounding (v - c - a^T z) / ||z||^2 and D1 = ||a|| + E2 s bounding (v - c) / ||z||
    (||B|| the Frobenius norm of its magnitudes). Rules:

    - mul: x y = cx cy + (cx ay + cy ax)^T z + z^T (cx By + cy Bx + ax ay^T) z + r, |r| <=
      [|cx| Ry + |cy| Rx + ||ax|| E2y + E2x ||ay|| + s E2x E2y] ||z||^3;
    - smooth unary f, d = v - c: f(c) + f'(c) d + f''(c) d^2 / 2 + f'''(xi) d^3 / 6, d^2 =
      (a^T z)^2 + e (2 a^T z + e) with |e| <= E2 ||z||^2: a' = f'([c]) a, B' = f'([c]) B +
      f''([c]) a a^T / 2, R' = |f'([c])| R + |f''([c])| (2 ||a|| E2 + s E2^2) / 2 + sup
      |f'''(X)| D1^3 / 6;
    - fabs: |x| = |c| + sigma d, sigma in [-1, 1] (+-1 where X is one-sided): a' = sigma a,
      B' = sigma B, R' = R;
    - the rest as in :class:`BallTaylor`."""

    _NODE = _S

    def _lift(self, x: _P) -> _S:  # type: ignore[override]  # the second-order node type
        K = x.lo.shape[0]
        n = self.n_z
        za, zB = np.zeros((n, K)), np.zeros((n, n, K))
        return _S(x.lo, x.hi, za, za, zB, zB, np.zeros(K), x.lo, x.hi, x.bad)

    def _input_z(self, i, s):
        K = s.shape[0]
        n = self.n_z
        a = np.zeros((n, K))
        a[i] = 1.0
        zero = np.zeros(K)
        zB = np.zeros((n, n, K))
        return _S(zero, zero, a, a, zB, zB, zero, -s, s, np.zeros(K, bool))

    @staticmethod
    def _e2(x: _S, s):
        return _grow(_frob_mag(x.Blo, x.Bhi) + x.R * s)

    def _range(self, x: _S, s):
        nrm = _norm_mag(x.alo, x.ahi)
        e2 = self._e2(x, s)
        d1 = _grow(nrm + e2 * s)
        r = _grow(d1 * s)
        lo, hi = iv_dn(x.clo - r), iv_up(x.chi + r)
        return np.maximum(lo, x.rlo), np.minimum(hi, x.rhi), nrm, e2, d1

    def _add(self, x, y, sign, s):
        if isinstance(x, _P) and isinstance(y, _P):
            return self._plain_binary(ca.OP_ADD if sign > 0 else ca.OP_SUB, x, y)
        xt, yt, c, a, r = self._sum_parts(x, y, sign)
        B = _signed_sum((xt.Blo, xt.Bhi), (yt.Blo, yt.Bhi), x, y, sign)
        return _S(*c, *a, *B, _grow(xt.R + yt.R), *r, xt.bad | yt.bad)

    def _mul(self, x, y, s):
        if isinstance(x, _P) and isinstance(y, _P):
            return self._plain_binary(ca.OP_MUL, x, y)
        if isinstance(x, _P):
            x, y = y, x
        if isinstance(y, _P):
            c = iv_mul(x.clo, x.chi, y.lo, y.hi)
            a = iv_mul(x.alo, x.ahi, y.lo[None], y.hi[None])
            B = iv_mul(x.Blo, x.Bhi, y.lo[None, None], y.hi[None, None])
            r = iv_mul(x.rlo, x.rhi, y.lo, y.hi)
            return _S(*c, *a, *B, _grow(x.R * _mag(y.lo, y.hi)), *r, x.bad | y.bad)
        c = iv_mul(x.clo, x.chi, y.clo, y.chi)
        a = iv_add(*iv_mul(x.alo, x.ahi, y.clo[None], y.chi[None]),
                    *iv_mul(y.alo, y.ahi, x.clo[None], x.chi[None]))
        B = iv_add(*iv_mul(x.Blo, x.Bhi, y.clo[None, None], y.chi[None, None]),
                    *iv_mul(y.Blo, y.Bhi, x.clo[None, None], x.chi[None, None]))
        B = iv_add(*B, *iv_mul(x.alo[:, None], x.ahi[:, None], y.alo[None], y.ahi[None]))
        nx, ny = _norm_mag(x.alo, x.ahi), _norm_mag(y.alo, y.ahi)
        ex, ey = self._e2(x, s), self._e2(y, s)
        cx, cy = _mag(x.clo, x.chi), _mag(y.clo, y.chi)
        R = _grow(cx * y.R + cy * x.R + nx * ey + ex * ny + s * ex * ey)
        r = iv_mul(x.rlo, x.rhi, y.rlo, y.rhi)
        return _S(*c, *a, *B, R, *r, x.bad | y.bad)

    def _unary(self, op, x, s):
        if isinstance(x, _P):
            return self._plain_unary(op, x)
        if op == ca.OP_NEG:
            return _S(-x.chi, -x.clo, -x.ahi, -x.alo, -x.Bhi, -x.Blo, x.R, -x.rhi, -x.rlo,
                      x.bad)
        if op == ca.OP_TWICE:
            return _S(*iv_twice(x.clo, x.chi), *iv_twice(x.alo, x.ahi),
                      *iv_twice(x.Blo, x.Bhi), _grow(2.0 * x.R), *iv_twice(x.rlo, x.rhi),
                      x.bad)
        Xlo, Xhi, nrm, e2, d1 = self._range(x, s)
        clo, chi = np.maximum(x.clo, Xlo), np.minimum(x.chi, Xhi)
        if op == ca.OP_FABS:
            pos, neg = Xlo >= 0, Xhi <= 0

            def sigma(lo, hi):
                m = _mag(lo, hi)
                return (np.where(pos, lo, np.where(neg, -hi, -m)),
                        np.where(pos, hi, np.where(neg, -lo, m)))

            return _S(*iv_abs(clo, chi), *sigma(x.alo, x.ahi), *sigma(x.Blo, x.Bhi), x.R,
                      *iv_abs(Xlo, Xhi), x.bad)
        if op in _PIECEWISE_CONSTANT:
            lo, hi = iv_UNARY[op](Xlo, Xhi)
            return _P(lo, hi, x.bad | (lo != hi) | ~np.isfinite(lo))
        sm = _smooth2(op, clo, chi, Xlo, Xhi)
        if sm is None:
            return self._refused(s.shape[0])
        (f1l, f1h), (f2l, f2h), M3, dom = sm
        a = iv_mul(x.alo, x.ahi, f1l[None], f1h[None])
        B = iv_mul(x.Blo, x.Bhi, f1l[None, None], f1h[None, None])
        hl, hh = 0.5 * f2l, 0.5 * f2h  # exact (no underflow at these magnitudes: rounded out)
        hl, hh = iv_dn(hl), iv_up(hh)
        aa = iv_mul(x.alo[:, None], x.ahi[:, None], x.alo[None], x.ahi[None])
        B = iv_add(*B, *iv_mul(*aa, hl[None, None], hh[None, None]))
        R = _grow(_mag(f1l, f1h) * x.R + 0.5 * _mag(f2l, f2h) * (2.0 * nrm * e2 + s * e2 * e2)
                  + M3 * d1 * d1 * d1 / 6.0)
        c = iv_UNARY[op](clo, chi)
        r = iv_UNARY[op](Xlo, Xhi)
        bad = x.bad | ~dom | ~np.isfinite(R) | ~np.isfinite(c[0]) | ~np.isfinite(c[1])
        return _S(*c, *a, *B, R, *r, bad)

    def _binary(self, op, x, y, s):
        if op in (ca.OP_ADD, ca.OP_SUB, ca.OP_MUL) or (isinstance(x, _P) and isinstance(y, _P)):
            return super()._binary(op, x, y, s)
        if op == ca.OP_DIV:
            return self._mul(x, self._unary(ca.OP_INV, y, s), s)
        if op in _PIECEWISE_CONSTANT:
            xr = x if isinstance(x, _P) else _P(*self._range(x, s)[:2], x.bad)
            yr = y if isinstance(y, _P) else _P(*self._range(y, s)[:2], y.bad)
            p = self._plain_binary(op, xr, yr)
            return _P(p.lo, p.hi, p.bad | (p.lo != p.hi) | ~np.isfinite(p.lo))
        return self._refused(s.shape[0])

    def evaluate(self, lo, hi, s) -> SecondOrderEnclosure:  # type: ignore[override]
        out, K = self._run(lo, hi, s)
        n = self.n_z
        f, ok = _gather(out, K, {"clo": (), "chi": (), "alo": (n,), "ahi": (n,),
                                 "Blo": (n, n), "Bhi": (n, n), "R": ()})
        return SecondOrderEnclosure(f["clo"], f["chi"], f["alo"], f["ahi"], f["Blo"], f["Bhi"],
                                    f["R"], ok)


def second_order_ratio_bounds(enc: SecondOrderEnclosure, s, matrix_norm) -> np.ndarray:
    """Per column, an upper bound of sup ||h(z)|| / ||z|| over 0 < ||z|| <= s[k], for an h
    with h(0, w) = 0 for every w: h = A z + (z^T B_i z)_i + r, so ||h|| / ||z|| <= ||[A]||_2
    + s N_B + s^2 ||R||_2 with N_B bounding sup ||(z^T B_i z)_i|| over unit z: the smaller of
    sqrt(sum_i ||[B_i]||_2^2) and ||[M]||_2 for the m x n^2 matrix M of rows vec(B_i)
    ((z^T B_i z)_i = M (z (x) z), ||z (x) z|| = ||z||^2). inf where the model was refused or
    [c] misses 0."""
    s = np.asarray(s, float)
    zero_in = np.all((enc.c_lo <= 0) & (enc.c_hi >= 0), axis=0)
    ok = enc.ok & zero_in
    m, n, K = enc.a_lo.shape
    alo = np.where(ok[None, None], enc.a_lo, 0.0).transpose(2, 0, 1)
    ahi = np.where(ok[None, None], enc.a_hi, 0.0).transpose(2, 0, 1)
    an = np.asarray(matrix_norm(alo, ahi), float)
    Blo = np.where(ok, enc.B_lo, 0.0)
    Bhi = np.where(ok, enc.B_hi, 0.0)
    rows = np.asarray(matrix_norm(Blo.transpose(3, 0, 1, 2), Bhi.transpose(3, 0, 1, 2)), float)
    per_row = _grow(np.sqrt(np.sum(rows ** 2, axis=1)))
    Mlo = Blo.reshape(m, n * n, K).transpose(2, 0, 1)
    Mhi = Bhi.reshape(m, n * n, K).transpose(2, 0, 1)
    nb = np.minimum(per_row, np.asarray(matrix_norm(Mlo, Mhi), float))
    rn = _grow(np.sqrt(np.sum(np.where(ok[None], enc.R, 0.0) ** 2, axis=0)))
    first = _grow(an + _grow(s * nb))
    # jointly: for ||z|| = rho <= s, z = rho v, h / rho = A v + rho M w (w = v (x) v, ||v|| =
    # ||w|| = 1) = [A / al, al rho M] [al v; w / al], so ||A v + rho M w|| <= ||[A / al,
    # al s M]||_2 sqrt(al^2 + al^-2) for every al > 0 (||[A, rho M]|| grows with rho)
    base = np.sqrt(np.maximum(an, 1e-300) / np.maximum(s * nb, 1e-300))
    for f in (0.5, 0.8, 1.0, 1.25, 2.0):
        al = base * f
        Jlo = np.concatenate([alo / al[:, None, None], (al * s)[:, None, None] * Mlo], axis=2)
        Jhi = np.concatenate([ahi / al[:, None, None], (al * s)[:, None, None] * Mhi], axis=2)
        # the scalings of the ends are single roundings: widen by 2 eps relative
        Jlo, Jhi = Jlo - np.abs(Jlo) * 4e-16, Jhi + np.abs(Jhi) * 4e-16
        joint = _grow(np.asarray(matrix_norm(Jlo, Jhi), float)
                      * np.sqrt(al * al + 1.0 / (al * al)))
        first = np.where(np.isfinite(joint), np.minimum(first, joint), first)
    b = _grow(first + _grow(s * s * rn))
    return np.where(ok, b, _INF)
