"""Certified enclosures of CasADi SX functions by interval arithmetic.

CasADi has no interval arithmetic, so :class:`IntervalFunction` walks the SX instruction list of
a ``casadi.Function`` once into a compact program and evaluates it on K boxes at once with numpy.
:func:`auvsym.verify.branch_and_bound.maximize_norm` uses it for certified upper bounds of
:math:`\\sup_{x \\in B} \\|f(x)\\|_2` (docs/formulation.md section 6, the "bound" figures).

Soundness conventions
---------------------
* An interval is a pair ``(lo, hi)`` of float arrays; every enclosure contains the exact
  real-valued range of the operation over the argument intervals.
* Outward rounding: for IEEE correctly rounded operations (``+ - * /``, ``sqrt``) the computed
  ``lo`` is moved one ulp down and ``hi`` one ulp up with ``np.nextafter``. For library functions
  (``exp``, ``sin``, ``pow``, ...), whose results are not correctly rounded, the endpoints are
  widened by ``16 ulp`` relative plus ``1e-300`` absolute, then one more ``nextafter``; this
  assumes numpy's routines are accurate to 16 ulp (glibc and numpy's SIMD routines document at
  most 4). It is an assumption, not a proof: every report that uses interval arithmetic states
  it (:data:`LIBRARY_ASSUMPTION`), and ``tests/test_soundness.py`` measures every function of
  :data:`LIBRARY_FUNCTIONS` against mpmath on random arguments. Correctly rounded endpoints
  (mpmath, python-flint) would cost a Python call per endpoint, far too slow for the vectorised
  branch and bound. Known ranges (``sin`` in [-1, 1], ``exp >= 0``, ...) are clipped after
  widening. Doubling is exact except where it overflows; there it rounds outward too.
* Infinite ends: an interval may have infinite ends (an overflow, a pole); every rule returns
  a valid, possibly unbounded, enclosure for them, never NaN where the operation has a value
  (``inf - inf`` gives an unbounded end, ``[-inf, inf] / [inf, inf]`` is ``[-inf, inf]``).
* Signed zeros: a lower end 0 may stand for ``-0.0`` (``ceil(-0.3)``, ``copysign``,
  ``sqrt(-0.0)``): ``pow`` accounts for C's ``pow(-0.0, negative odd integer) = -inf``.
* Domains: where an argument interval lies partly outside the real domain of ``sqrt``, ``log``,
  ``asin``, ... it is clipped to the domain, so the enclosure covers the points where the
  function is real-valued; an interval entirely outside gives ``[nan, nan]`` (no real value).
  Either way the result is flagged "may be NaN", and the ops through which CasADi turns NaN
  back into numbers (fmin, fmax, comparisons, logic, if_else_zero, copysign, pow) widen their
  result accordingly, so enclosures stay sound for CasADi's own evaluation of such graphs.
* Division by (or a negative power of) an interval containing 0, including at an endpoint,
  gives ``[-inf, inf]``; endpoint products use the convention ``0 * inf = 0``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy import special as _special

from auvsym.errors import ModelError

__all__ = ["IntervalFunction", "LIBRARY_FUNCTIONS", "LIBRARY_ASSUMPTION", "round_down", "round_up",
           "interval_add", "interval_mul", "interval_inv", "interval_twice", "interval_abs",
           "interval_sq", "interval_sqrt", "interval_tan", "interval_sin_cos", "excludes_zero",
           "as_sx_function", "UNARY_RULES", "BINARY_RULES", "POST_RULES", "FLAG_UNARY",
           "FLAG_BINARY"]

_INF = np.inf
#: The relative widening of library-function endpoints: 16 ulp (see the module docstring).
_LIB_REL = 16.0 * np.finfo(float).eps
_LIB_ABS = 1e-300
_PI = np.pi
_TWO_PI = 2.0 * np.pi
_OPNAMES = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}

#: Every library (not correctly rounded) function the interval rules call, by name; their
#: endpoints are widened by 16 ulp (``_lib_dn`` / ``_lib_up``). The assumption that they are
#: accurate to 16 ulp is stated in every check-gains report that uses interval arithmetic, and
#: ``tests/test_soundness.py`` measures each of them against mpmath.
LIBRARY_FUNCTIONS = {
    "exp": np.exp, "expm1": np.expm1, "log": np.log, "log1p": np.log1p,
    "sin": np.sin, "cos": np.cos, "tan": np.tan,
    "sinh": np.sinh, "cosh": np.cosh, "tanh": np.tanh,
    "atan": np.arctan, "asin": np.arcsin, "acos": np.arccos,
    "asinh": np.arcsinh, "acosh": np.arccosh, "atanh": np.arctanh,
    "erf": _special.erf, "hypot": np.hypot, "atan2": np.arctan2, "pow": np.power,
}
_L = LIBRARY_FUNCTIONS

#: The assumption the library endpoints rest on, as the reports state it.
LIBRARY_ASSUMPTION = (
    "interval arithmetic: the endpoints of exp, log, sin, cos, tan, pow and the other "
    "transcendental functions are numpy's / scipy's values (not correctly rounded) widened by "
    "16 ulp; this assumes those libraries are accurate to 16 ulp (they document at most 4; "
    "tests/test_soundness.py measures them against mpmath)")


# ---------------------------------------------------------------- rounding helpers
def _dn(x):
    return np.nextafter(x, -_INF)


def _up(x):
    return np.nextafter(x, _INF)


def _lib_widen(x, direction):
    """Move a library-function result by 16 ulp relative + 1e-300 absolute, then 1 ulp more."""
    y = np.where(np.isinf(x), x, x + direction * (np.abs(x) * _LIB_REL + _LIB_ABS))
    return np.nextafter(y, direction * _INF)


def _lib_dn(x):
    return _lib_widen(x, -1.0)


def _lib_up(x):
    return _lib_widen(x, 1.0)


def _excl0(lo, hi):
    """True where the interval does not contain 0."""
    return (lo > 0) | (hi < 0)


def _hull4(c, lo_fn=np.minimum, hi_fn=np.maximum):
    """Hull of four corner values."""
    return lo_fn(lo_fn(c[0], c[1]), lo_fn(c[2], c[3])), hi_fn(hi_fn(c[0], c[1]), hi_fn(c[2], c[3]))


def _is0(lo, hi):
    return (lo == 0) & (hi == 0)


def _bool(true, false):
    """Boolean interval: [1,1] where certainly true, [0,0] where certainly false, else [0,1]."""
    return np.where(true, 1.0, 0.0), np.where(false, 0.0, 1.0)


def _hits(lo, hi, phase, period):
    """Whether [lo, hi] may contain a point phase + k * period (conservative: may say True)."""
    na = (lo - phase) / period
    nb = (hi - phase) / period
    slack = 1e-12 * (1.0 + np.maximum(np.abs(na), np.abs(nb)))
    return np.floor(nb + slack) >= np.ceil(na - slack)


# ---------------------------------------------------------------- arithmetic
# Op rules run inside `np.errstate(all="ignore")` (set by `evaluate`): inf and NaN are intended.
def _opposite_infinities(a, b):
    return np.isinf(a) & np.isinf(b) & (a != b)


def _add(al, ah, bl, bh, sign=1.0):
    """a + b, or a - b with sign = -1 (then b's bounds swap). Where opposite infinities meet
    (inf - inf is NaN) the end is unbounded: -inf below, inf above."""
    if sign < 0:
        bl, bh = -bh, -bl
    lo = np.where(_opposite_infinities(al, bl), -_INF, _dn(al + bl))
    hi = np.where(_opposite_infinities(ah, bh), _INF, _up(ah + bh))
    return lo, hi


def _mul(al, ah, bl, bh):
    p = [np.where((x == 0) | (y == 0), 0.0, x * y) for x in (al, ah) for y in (bl, bh)]
    lo, hi = _hull4(p)
    return _dn(lo), _up(hi)


def _div(al, ah, bl, bh):
    q = [x / y for x in (al, ah) for y in (bl, bh)]
    # inf/inf corners are NaN: the other corners bound that limit, so they are skipped (fmin);
    # where every corner is inf/inf ([-inf, inf] / [inf, inf]) nothing bounds it
    lo, hi = _hull4(q, np.fmin, np.fmax)
    given = ~(np.isnan(al) | np.isnan(ah) | np.isnan(bl) | np.isnan(bh))
    pole = ~_excl0(bl, bh) | (given & (np.isnan(lo) | np.isnan(hi)))
    return np.where(pole, -_INF, _dn(lo)), np.where(pole, _INF, _up(hi))


def _inv(al, ah):
    lo, hi = _dn(1.0 / ah), _up(1.0 / al)
    pole = ~_excl0(al, ah)
    return np.where(pole, -_INF, lo), np.where(pole, _INF, hi)


def _twice(al, ah):
    """2 a: exact, except where it overflows; there the end is rounded outward (2 x > the
    largest double is enclosed from below by the largest double, not by inf)."""
    lo, hi = 2.0 * al, 2.0 * ah
    lo = np.where((lo == _INF) & np.isfinite(al), _dn(lo), lo)
    hi = np.where((hi == -_INF) & np.isfinite(ah), _up(hi), hi)
    return lo, hi


def _abs(al, ah):
    m = np.maximum(np.abs(al), np.abs(ah))
    return np.where(_excl0(al, ah), np.minimum(np.abs(al), np.abs(ah)), 0.0), m


def _sq(al, ah):
    lo, hi = _abs(al, ah)
    return np.maximum(_dn(lo * lo), 0.0), _up(hi * hi)


def _sqrt(al, ah):
    lo, hi = _dn(np.sqrt(np.maximum(al, 0.0))), _up(np.sqrt(ah))
    return np.where(ah < 0, np.nan, np.maximum(lo, 0.0)), hi


def _monotone(fn, al, ah, dom=(-_INF, _INF), rng=(-_INF, _INF), increasing=True):
    """Enclosure of a monotone library function, argument clipped to its domain ``dom``."""
    out = (ah < dom[0]) | (al > dom[1])
    xl, xh = np.clip(al, *dom), np.clip(ah, *dom)
    if not increasing:
        xl, xh = xh, xl
    lo = np.clip(_lib_dn(fn(xl)), *rng)
    hi = np.clip(_lib_up(fn(xh)), *rng)
    return np.where(out, np.nan, lo), np.where(out, np.nan, hi)


def _unary_monotone(fn, **kw):
    return lambda al, ah: _monotone(fn, al, ah, **kw)


def _cosh(al, ah):
    lo, hi = _abs(al, ah)
    return _monotone(_L["cosh"], lo, hi, rng=(1.0, _INF))


def _sin_cos(fn, peak, al, ah):
    """Range of sin / cos: endpoints, plus +-1 where a maximum (peak) or minimum is inside."""
    ya, yb = fn(al), fn(ah)
    lo, hi = _lib_dn(np.minimum(ya, yb)), _lib_up(np.maximum(ya, yb))
    full = ~(ah - al < _TWO_PI) | (np.maximum(np.abs(al), np.abs(ah)) > 1e12)
    lo = np.where(full | _hits(al, ah, peak + _PI, _TWO_PI), -1.0, np.maximum(lo, -1.0))
    hi = np.where(full | _hits(al, ah, peak, _TWO_PI), 1.0, np.minimum(hi, 1.0))
    return lo, hi


def _tan(al, ah):
    lo, hi = _lib_dn(_L["tan"](al)), _lib_up(_L["tan"](ah))
    pole = ~(ah - al < _PI) | _hits(al, ah, 0.5 * _PI, _PI) | (np.abs(al) > 1e12)
    return np.where(pole, -_INF, lo), np.where(pole, _INF, hi)


def _eq(al, ah, bl, bh, negate=False):
    """a == b (or a != b): certain only for equal points or disjoint intervals."""
    same, apart = (al == ah) & (bl == bh) & (al == bl), (ah < bl) | (bh < al)
    return _bool(apart, same) if negate else _bool(same, apart)


def _if_else_zero(cl, ch, xl, xh):
    """c ? x : 0 -- x where c excludes 0, 0 where c == 0, else hull(x, 0)."""
    t, z = _excl0(cl, ch), _is0(cl, ch)
    # fmin/fmax: an x that is NaN everywhere still leaves the value 0
    lo = np.where(t, xl, np.where(z, 0.0, np.fmin(xl, 0.0)))
    hi = np.where(t, xh, np.where(z, 0.0, np.fmax(xh, 0.0)))
    return lo, hi


def _copysign(xl, xh, yl, yh):
    ml, mh = _abs(xl, xh)
    # y == 0 may be -0.0, so only a strictly signed y fixes the sign
    lo = np.where(yl > 0, ml, -mh)
    hi = np.where(yh < 0, -ml, mh)
    return lo, hi


def _hypot(xl, xh, yl, yh):
    axl, axh = _abs(xl, xh)
    ayl, ayh = _abs(yl, yh)
    return np.maximum(_lib_dn(_L["hypot"](axl, ayl)), 0.0), _lib_up(_L["hypot"](axh, ayh))


def _atan2(yl, yh, xl, xh):
    """atan2(y, x): corners, or [-pi, pi] where the box meets the cut x <= 0, y = 0."""
    lo, hi = _hull4([_L["atan2"](y, x) for y in (yl, yh) for x in (xl, xh)])
    cut = (xl <= 0) & (yl <= 0) & (yh >= 0)
    pi_up = _up(_PI)
    lo = np.where(cut, -pi_up, np.maximum(_lib_dn(lo), -pi_up))
    return lo, np.where(cut, pi_up, np.minimum(_lib_up(hi), pi_up))


def _int_pow(xl, xh, n):
    """x**n for integer n (per box), n may differ between boxes."""
    even = np.mod(n, 2) == 0
    an = np.abs(n)
    al, ah = _abs(xl, xh)
    # odd: x**n = sign(x) |x|**n is increasing; even: even function of |x|
    ol, oh = np.sign(xl) * _L["pow"](np.abs(xl), an), np.sign(xh) * _L["pow"](np.abs(xh), an)
    el, eh = _L["pow"](al, an), _L["pow"](ah, an)
    lo, hi = np.where(even, el, ol), np.where(even, eh, oh)
    lo, hi = _lib_dn(lo), _lib_up(hi)
    lo = np.where(even, np.maximum(lo, 0.0), lo)
    neg = n < 0
    if np.any(neg):
        il, ih = _inv(lo, hi)
        lo, hi = np.where(neg, il, lo), np.where(neg, ih, hi)
        lo = np.where(neg & even, np.maximum(lo, 0.0), lo)
    return np.where(n == 0, 1.0, lo), np.where(n == 0, 1.0, hi)


def _has_odd_integer(a, b):
    """Whether [a, b] holds an odd integer 2 m + 1 (False where a > b)."""
    return (a <= b) & (np.floor((b - 1.0) / 2.0) >= np.ceil((a - 1.0) / 2.0))


def _pow(xl, xh, yl, yh):
    """pow(x, y): integer rule for a point integer exponent, else x clipped to x >= 0."""
    point_int = (yl == yh) & (np.floor(yl) == yl) & np.isfinite(yl)
    n = np.where(point_int, yl, 0.0)
    il, ih = _int_pow(xl, xh, n)
    # x >= 0: x**y is monotone in x and in y separately, so its extremes are at corners
    bl, bh = np.maximum(xl, 0.0), np.maximum(xh, 0.0)
    gl, gh = _hull4([_L["pow"](x, y) for x in (bl, bh) for y in (yl, yh)])
    gl, gh = np.maximum(_lib_dn(gl), 0.0), _lib_up(gh)
    # C's pow(-inf, y) is 0 or +inf for non-integer y (the base is an overflow or a pole)
    minf = xl == -_INF
    gl, gh = np.where(minf, np.fmin(gl, 0.0), gl), np.where(minf, _INF, gh)
    # a lower end 0 may be -0.0 (from ceil, copysign, sqrt(-0.0), ...), and C's pow(-0.0, y)
    # is -inf for a negative odd integer y
    gl = np.where((xl == 0) & _has_odd_integer(yl, np.minimum(yh, -1.0)), -_INF, gl)
    # a negative base is real only at integer y: a y-interval holding an integer -> unbounded
    int_in = (np.floor(yh) >= np.ceil(yl)) & (xl < 0)
    gl = np.where(int_in, -_INF, np.where((xh < 0) & ~minf, np.nan, gl))
    gh = np.where(int_in, _INF, np.where((xh < 0) & ~minf, np.nan, gh))
    return np.where(point_int, il, gl), np.where(point_int, ih, gh)


_UNARY = {
    ca.OP_NEG: lambda al, ah: (-ah, -al),
    ca.OP_TWICE: _twice,
    ca.OP_SQ: _sq,
    ca.OP_INV: _inv,
    ca.OP_SQRT: _sqrt,
    ca.OP_FABS: _abs,
    ca.OP_SIGN: lambda al, ah: (np.sign(al), np.sign(ah)),
    ca.OP_FLOOR: lambda al, ah: (np.floor(al), np.floor(ah)),
    ca.OP_CEIL: lambda al, ah: (np.ceil(al), np.ceil(ah)),
    ca.OP_NOT: lambda al, ah: _bool(_is0(al, ah), _excl0(al, ah)),
    ca.OP_SIN: lambda al, ah: _sin_cos(_L["sin"], 0.5 * _PI, al, ah),
    ca.OP_COS: lambda al, ah: _sin_cos(_L["cos"], 0.0, al, ah),
    ca.OP_TAN: _tan,
    ca.OP_COSH: _cosh,
    ca.OP_EXP: _unary_monotone(_L["exp"], rng=(0.0, _INF)),
    ca.OP_EXPM1: _unary_monotone(_L["expm1"], rng=(-1.0, _INF)),
    ca.OP_LOG: _unary_monotone(_L["log"], dom=(0.0, _INF)),
    ca.OP_LOG1P: _unary_monotone(_L["log1p"], dom=(-1.0, _INF)),
    ca.OP_TANH: _unary_monotone(_L["tanh"], rng=(-1.0, 1.0)),
    ca.OP_SINH: _unary_monotone(_L["sinh"]),
    ca.OP_ATAN: _unary_monotone(_L["atan"], rng=(-_up(_PI / 2), _up(_PI / 2))),
    ca.OP_ASIN: _unary_monotone(_L["asin"], dom=(-1.0, 1.0), rng=(-_up(_PI / 2), _up(_PI / 2))),
    ca.OP_ACOS: _unary_monotone(_L["acos"], dom=(-1.0, 1.0), rng=(0.0, _up(_PI)), increasing=False),
    ca.OP_ASINH: _unary_monotone(_L["asinh"]),
    ca.OP_ACOSH: _unary_monotone(_L["acosh"], dom=(1.0, _INF), rng=(0.0, _INF)),
    ca.OP_ATANH: _unary_monotone(_L["atanh"], dom=(-1.0, 1.0)),
    ca.OP_ERF: _unary_monotone(_L["erf"], rng=(-1.0, 1.0)),
}
_BINARY = {
    ca.OP_ADD: _add,
    ca.OP_SUB: lambda al, ah, bl, bh: _add(al, ah, bl, bh, -1.0),
    ca.OP_MUL: _mul,
    ca.OP_DIV: _div,
    ca.OP_POW: _pow,
    ca.OP_CONSTPOW: _pow,
    ca.OP_FMIN: lambda al, ah, bl, bh: (np.minimum(al, bl), np.minimum(ah, bh)),
    ca.OP_FMAX: lambda al, ah, bl, bh: (np.maximum(al, bl), np.maximum(ah, bh)),
    ca.OP_LT: lambda al, ah, bl, bh: _bool(ah < bl, al >= bh),
    ca.OP_LE: lambda al, ah, bl, bh: _bool(ah <= bl, al > bh),
    ca.OP_EQ: _eq,
    ca.OP_NE: lambda al, ah, bl, bh: _eq(al, ah, bl, bh, True),
    ca.OP_AND: lambda al, ah, bl, bh: _bool(
        _excl0(al, ah) & _excl0(bl, bh), _is0(al, ah) | _is0(bl, bh)
    ),
    ca.OP_OR: lambda al, ah, bl, bh: _bool(
        _excl0(al, ah) | _excl0(bl, bh), _is0(al, ah) & _is0(bl, bh)
    ),
    ca.OP_IF_ELSE_ZERO: _if_else_zero,
    ca.OP_COPYSIGN: _copysign,
    ca.OP_HYPOT: _hypot,
    ca.OP_ATAN2: _atan2,
}


# ---------------------------------------------------------------- NaN possibility
# CasADi evaluates an undefined value as NaN, and fmin/fmax, comparisons, logic, if_else_zero,
# copysign and pow(., 0) / pow(1, .) turn NaN into numbers. Each register therefore carries a
# flag "may be NaN somewhere in the box" (set by a domain violation, 0/0, or an unbounded
# argument, where inf - inf and the like arise), and those ops widen their result by what a NaN
# argument can produce.
def _unbounded(lo, hi):
    return ~np.isfinite(lo - hi)


def _has(lo, hi, v):
    return (lo <= v) & (v <= hi)


def _flag1(dom=None):
    def post(lo, hi, al, ah, fa):
        f = fa | _unbounded(al, ah)
        return lo, hi, (f | dom(al, ah)) if dom else f

    return post


def _flag2(dom=None):
    def post(lo, hi, al, ah, fa, bl, bh, fb):
        f = fa | fb | _unbounded(al, ah) | _unbounded(bl, bh)
        return lo, hi, (f | dom(al, ah, bl, bh)) if dom else f

    return post


def _pow_dom(xl, xh, yl, yh):
    return (xl < 0) & ~((yl == yh) & (np.floor(yl) == yl))


def _post_pow(lo, hi, al, ah, fa, bl, bh, fb):
    lo, hi, f = _flag2(_pow_dom)(lo, hi, al, ah, fa, bl, bh, fb)
    one = (fa & _has(bl, bh, 0.0)) | (fb & _has(al, ah, 1.0))
    return np.where(one, np.fmin(lo, 1.0), lo), np.where(one, np.fmax(hi, 1.0), hi), f


def _post_fminmax(lo, hi, al, ah, fa, bl, bh, fb):
    # fmin(nan, b) = b: a possibly-NaN argument adds the other one to the hull
    lo = np.where(fa, np.fmin(lo, bl), lo)
    hi = np.where(fa, np.fmax(hi, bh), hi)
    lo = np.where(fb, np.fmin(lo, al), lo)
    hi = np.where(fb, np.fmax(hi, ah), hi)
    return lo, hi, fa & fb


def _post_bool(value):
    """Comparisons and logic: a NaN argument may give ``value`` (0 for <, <=, ==; 1 for !=)."""

    def post(lo, hi, al, ah, fa, bl, bh, fb):
        f = fa | fb
        lo, hi = np.where(f, np.fmin(lo, value), lo), np.where(f, np.fmax(hi, value), hi)
        return lo, hi, np.zeros_like(f)

    return post


def _post_logic(lo, hi, al, ah, fa, bl, bh, fb):
    f = fa | fb
    return np.where(f, 0.0, lo), np.where(f, 1.0, hi), np.zeros_like(f)


def _post_not(lo, hi, al, ah, fa):
    return np.where(fa, 0.0, lo), hi, np.zeros_like(fa)


def _post_if_else_zero(lo, hi, cl, ch, fc, xl, xh, fx):
    # a NaN condition counts as true
    return np.where(fc, np.fmin(lo, xl), lo), np.where(fc, np.fmax(hi, xh), hi), fx


def _post_copysign(lo, hi, xl, xh, fx, yl, yh, fy):
    m = _abs(xl, xh)[1]
    return np.where(fy, np.fmin(lo, -m), lo), np.where(fy, np.fmax(hi, m), hi), fx


_DOMAIN = {
    ca.OP_SQRT: lambda al, ah: al < 0,
    ca.OP_LOG: lambda al, ah: al < 0,
    ca.OP_LOG1P: lambda al, ah: al < -1,
    ca.OP_ASIN: lambda al, ah: (al < -1) | (ah > 1),
    ca.OP_ACOS: lambda al, ah: (al < -1) | (ah > 1),
    ca.OP_ATANH: lambda al, ah: (al < -1) | (ah > 1),
    ca.OP_ACOSH: lambda al, ah: al < 1,
}
_POST = {
    ca.OP_DIV: _flag2(lambda al, ah, bl, bh: _has(al, ah, 0.0) & _has(bl, bh, 0.0)),
    ca.OP_POW: _post_pow,
    ca.OP_CONSTPOW: _post_pow,
    ca.OP_FMIN: _post_fminmax,
    ca.OP_FMAX: _post_fminmax,
    ca.OP_LT: _post_bool(0.0),
    ca.OP_LE: _post_bool(0.0),
    ca.OP_EQ: _post_bool(0.0),
    ca.OP_NE: _post_bool(1.0),
    ca.OP_AND: _post_logic,
    ca.OP_OR: _post_logic,
    ca.OP_NOT: _post_not,
    ca.OP_IF_ELSE_ZERO: _post_if_else_zero,
    ca.OP_COPYSIGN: _post_copysign,
    **{op: _flag1(dom) for op, dom in _DOMAIN.items()},
}
_FLAG1, _FLAG2 = _flag1(), _flag2()
_K_INPUT, _K_CONST, _K_OUTPUT, _K_ASSIGN, _K_UNARY, _K_BINARY = range(6)


# ---------------------------------------------------------------- the program
def _as_sx_function(f) -> ca.Function:
    if not isinstance(f, ca.Function):
        raise ModelError(f"interval: expected a casadi.Function; received {type(f).__name__}")
    if not f.is_a("SXFunction"):
        try:
            f = f.expand()
        except RuntimeError as exc:
            raise ModelError(
                f"interval: `{f.name()}` cannot be expanded to SX (it calls functions that "
                f"cannot be walked): {exc}"
            ) from exc
    if not f.is_a("SXFunction"):
        raise ModelError(f"interval: `{f.name()}` did not expand to an SXFunction")
    return f


class IntervalFunction:
    """Interval evaluation of a ``casadi.Function`` on K boxes at once.

    Parameters
    ----------
    f : casadi.Function
        SX function (an MX function is expanded with ``f.expand()``). Inputs and outputs may be
        sparse; boxes and enclosures are given on their nonzeros, in CasADi's nonzero order.

    Raises
    ------
    ModelError
        If ``f`` cannot be turned into an SX function or still calls other functions
        (interpolants, Callbacks, external code) after ``expand()``.
    NotImplementedError
        If the instruction list contains an opcode without an interval rule.

    Notes
    -----
    The instruction list is walked once, here; :meth:`evaluate` then runs a loop of numpy
    operations on arrays of shape (K,), one per instruction.
    """

    def __init__(self, f):
        f = _as_sx_function(f)
        self.function = f
        self.n_in = f.n_in()
        self.n_out = f.n_out()
        self.nnz_in = tuple(f.nnz_in(i) for i in range(self.n_in))
        self.nnz_out = tuple(f.nnz_out(i) for i in range(self.n_out))
        prog, n_work = [], 1
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            ins, outs = list(f.instruction_input(k)), list(f.instruction_output(k))
            if op == ca.OP_INPUT:
                prog.append((_K_INPUT, None, outs[0], ins[0], ins[1]))
            elif op == ca.OP_OUTPUT:
                prog.append((_K_OUTPUT, None, ins[0], outs[0], outs[1]))
            elif op == ca.OP_CONST:
                prog.append((_K_CONST, None, outs[0], float(f.instruction_constant(k)), 0))
            elif op == ca.OP_ASSIGN:
                prog.append((_K_ASSIGN, None, outs[0], ins[0], 0))
            elif op in _UNARY:
                post = _POST.get(op, _FLAG1)
                prog.append((_K_UNARY, (_UNARY[op], post), outs[0], ins[0], 0))
            elif op in _BINARY:
                post = _POST.get(op, _FLAG2)
                prog.append((_K_BINARY, (_BINARY[op], post), outs[0], ins[0], ins[1]))
            elif op == ca.OP_CALL:
                raise ModelError(
                    f"interval: `{f.name()}` instruction {k} calls another function (e.g. an "
                    f"interpolant, a Callback or external code) that cannot be expanded into SX "
                    f"instructions; interval evaluation needs a plain SX expression graph"
                )
            else:
                name = _OPNAMES.get(op, "unknown")
                raise NotImplementedError(
                    f"interval: `{f.name()}` instruction {k} uses opcode {op} ({name}), which "
                    f"has no interval rule"
                )
            work = ins if op == ca.OP_OUTPUT else outs[:1] if op == ca.OP_INPUT else ins + outs
            n_work = max([n_work, *(w + 1 for w in work)])
        self._prog = prog
        self._n_work = n_work
        self.n_instructions = len(prog)

    def _split(self, lo_list, hi_list):
        if len(lo_list) != self.n_in or len(hi_list) != self.n_in:
            raise ValueError(
                f"interval: expected {self.n_in} input boxes; received {len(lo_list)} lower "
                f"and {len(hi_list)} upper bounds"
            )
        arrs = [np.asarray(a, dtype=float) for a in (*lo_list, *hi_list)]
        arrs = [a.reshape(-1, 1) if a.ndim < 2 else a for a in arrs]
        K = max([1, *(a.shape[1] for a in arrs if a.ndim == 2)])
        for j, a in enumerate(arrs):
            n = self.nnz_in[j % self.n_in]
            if a.ndim != 2 or a.shape[0] != n or a.shape[1] not in (1, K):
                raise ValueError(
                    f"interval: input {j % self.n_in} must have shape ({n}, {K}), ({n}, 1) or "
                    f"({n},); received {a.shape}"
                )
        los, his = arrs[: self.n_in], arrs[self.n_in :]
        with np.errstate(invalid="ignore"):
            if any(np.any(lo > hi) for lo, hi in zip(los, his, strict=True)):
                raise ValueError("interval: an input box has a lower bound above its upper")
        return los, his, K

    def evaluate(self, lo_list, hi_list, *, nan_flags: bool = False):
        """Enclose every output nonzero over K boxes.

        Parameters
        ----------
        lo_list, hi_list : sequence of array_like, one per input
            Input ``i`` as an array of shape (nnz_in[i], K), or (nnz_in[i],) / (nnz_in[i], 1)
            for one box shared by all K.
        nan_flags : bool
            Also return where an output may be NaN (undefined) at some point of the box.

        Returns
        -------
        lo_out, hi_out : list of ndarray, shape (nnz_out[j], K)
            Sound enclosure of output ``j`` on each box, over the points where it is defined
            (``nan`` where it is defined nowhere in the box).
        maybe_nan : list of ndarray of bool, shape (nnz_out[j], K)
            Only with ``nan_flags=True``.
        """
        los, his, K = self._split(lo_list, hi_list)
        wl, wh = np.zeros((self._n_work, K)), np.zeros((self._n_work, K))
        wf = np.zeros((self._n_work, K), dtype=bool)
        out_l = [np.zeros((n, K)) for n in self.nnz_out]
        out_h = [np.zeros((n, K)) for n in self.nnz_out]
        out_f = [np.zeros((n, K), dtype=bool) for n in self.nnz_out]
        with np.errstate(all="ignore"):
            for kind, fn, o, a, b in self._prog:
                if kind == _K_BINARY:
                    al, ah, bl, bh = wl[a], wh[a], wl[b], wh[b]
                    lo, hi = fn[0](al, ah, bl, bh)
                    wl[o], wh[o], wf[o] = fn[1](lo, hi, al, ah, wf[a], bl, bh, wf[b])
                elif kind == _K_UNARY:
                    al, ah = wl[a], wh[a]
                    lo, hi = fn[0](al, ah)
                    wl[o], wh[o], wf[o] = fn[1](lo, hi, al, ah, wf[a])
                elif kind == _K_INPUT:
                    wl[o], wh[o], wf[o] = los[a][b], his[a][b], False
                elif kind == _K_CONST:
                    wl[o], wh[o], wf[o] = a, a, not np.isfinite(a)
                elif kind == _K_ASSIGN:
                    wl[o], wh[o], wf[o] = wl[a], wh[a], wf[a]
                else:
                    out_l[a][b], out_h[a][b], out_f[a][b] = wl[o], wh[o], wf[o]
        return (out_l, out_h, out_f) if nan_flags else (out_l, out_h)


# ------------------------------------------------------ the primitives, for other enclosures
# The outward-rounded interval primitives and rule tables that the package's other enclosures
# build on (verify/taylor.py: ball Taylor models; verify/branch_and_bound.py), published here so
# that every enclosure shares one implementation of the rounding.
round_down, round_up = _dn, _up
interval_add, interval_mul, interval_inv, interval_twice = _add, _mul, _inv, _twice
interval_abs, interval_sq, interval_sqrt, interval_tan = _abs, _sq, _sqrt, _tan
interval_sin_cos, excludes_zero, as_sx_function = _sin_cos, _excl0, _as_sx_function
UNARY_RULES, BINARY_RULES, POST_RULES = _UNARY, _BINARY, _POST
FLAG_UNARY, FLAG_BINARY = _FLAG1, _FLAG2
