"""Tests of auvsym.verify.interval: sound enclosures per opcode, tightness, branch and bound."""

from __future__ import annotations

from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvsym.errors import ModelError
from auvsym.model import kinematics as kin
from auvsym.verify.branch_and_bound import BBResult, enclose, maximize_norm, norm_upper
from auvsym.verify.interval import IntervalFunction

pytestmark = pytest.mark.unit

_X = ca.SX.sym("x")
_Y = ca.SX.sym("y")

# name -> (expression of x, y; opcode that must appear in its instruction list)
OPS = {
    "add": (_X + _Y, ca.OP_ADD),
    "sub": (_X - _Y, ca.OP_SUB),
    "mul": (_X * _Y, ca.OP_MUL),
    "div": (_X / _Y, ca.OP_DIV),
    "neg": (-_X, ca.OP_NEG),
    "twice": (2 * _X, ca.OP_TWICE),
    "sq": (_X**2, ca.OP_SQ),
    "inv": (1 / _X, ca.OP_INV),
    "sqrt": (ca.sqrt(_X), ca.OP_SQRT),
    "pow": (_X**_Y, ca.OP_POW),
    "constpow_2.5": (_X**2.5, ca.OP_CONSTPOW),
    "constpow_-1.5": (_X**-1.5, ca.OP_CONSTPOW),
    "constpow_1/3": (_X ** (1 / 3), ca.OP_CONSTPOW),
    "exp": (ca.exp(_X), ca.OP_EXP),
    "log": (ca.log(_X), ca.OP_LOG),
    "sin": (ca.sin(_X), ca.OP_SIN),
    "cos": (ca.cos(_X), ca.OP_COS),
    "tan": (ca.tan(_X), ca.OP_TAN),
    "tanh": (ca.tanh(_X), ca.OP_TANH),
    "sinh": (ca.sinh(_X), ca.OP_SINH),
    "cosh": (ca.cosh(_X), ca.OP_COSH),
    "atan": (ca.atan(_X), ca.OP_ATAN),
    "asin": (ca.asin(_X), ca.OP_ASIN),
    "acos": (ca.acos(_X), ca.OP_ACOS),
    "asinh": (ca.asinh(_X), ca.OP_ASINH),
    "acosh": (ca.acosh(_X), ca.OP_ACOSH),
    "atanh": (ca.atanh(_X), ca.OP_ATANH),
    "fabs": (ca.fabs(_X), ca.OP_FABS),
    "sign": (ca.sign(_X), ca.OP_SIGN),
    "floor": (ca.floor(_X), ca.OP_FLOOR),
    "ceil": (ca.ceil(_X), ca.OP_CEIL),
    "fmin": (ca.fmin(_X, _Y), ca.OP_FMIN),
    "fmax": (ca.fmax(_X, _Y), ca.OP_FMAX),
    "lt": (_X < _Y, ca.OP_LT),
    "le": (_X <= _Y, ca.OP_LE),
    "eq": (_X == _Y, ca.OP_EQ),
    "ne": (_X != _Y, ca.OP_NE),
    "not": (ca.logic_not(_X), ca.OP_NOT),
    "and": (ca.logic_and(_X, _Y), ca.OP_AND),
    "or": (ca.logic_or(_X, _Y), ca.OP_OR),
    "if_else_zero": (ca.if_else(_X, _Y, 0), ca.OP_IF_ELSE_ZERO),
    "if_else": (ca.if_else(_X > 0.5, ca.sin(_Y), _Y**2), ca.OP_IF_ELSE_ZERO),
    "copysign": (ca.copysign(_X, _Y), ca.OP_COPYSIGN),
    "hypot": (ca.hypot(_X, _Y), ca.OP_HYPOT),
    "atan2": (ca.atan2(_X, _Y), ca.OP_ATAN2),
    "log1p": (ca.log1p(_X), ca.OP_LOG1P),
    "expm1": (ca.expm1(_X), ca.OP_EXPM1),
    "erf": (ca.erf(_X), ca.OP_ERF),
}
_FUNCS = {
    name: ca.Function(f"op_{k}", [_X, _Y], [e]) for k, (name, (e, _)) in enumerate(OPS.items())
}
_IFUNCS = {name: IntervalFunction(f) for name, f in _FUNCS.items()}

_SPECIAL = [0.0, 1.0, -1.0, 2.0, -3.0, np.pi / 2, -np.pi / 2, np.pi, 3 * np.pi / 2, 2 * np.pi]
_centre = st.one_of(
    st.sampled_from(_SPECIAL),
    st.floats(-3.0, 3.0),
    st.floats(-20.0, 20.0),
    st.floats(-800.0, 800.0),
    st.integers(-4, 4).map(float),
)
_width = st.one_of(
    st.just(0.0),
    st.floats(0.0, 1e-12),
    st.floats(0.0, 1.0),
    st.floats(0.0, 10.0),
    st.floats(0.0, 100.0),
)


@st.composite
def _interval(draw):
    c, w, s = draw(_centre), draw(_width), draw(st.floats(0.0, 1.0))
    lo = c - s * w
    return lo, max(lo + w, lo)


def _points(lo, hi, fractions):
    p = np.array([lo, hi] + [lo + t * (hi - lo) for t in fractions])
    return np.clip(p, lo, hi)


@pytest.mark.parametrize("name", list(OPS))
def test_opcode_present(name):
    f = _FUNCS[name]
    ids = {f.instruction_id(k) for k in range(f.n_instructions())}
    assert OPS[name][1] in ids


@pytest.mark.parametrize("name", list(OPS))
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    bx=_interval(),
    by=_interval(),
    fx=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6),
    fy=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6),
)
def test_enclosure_contains_samples(name, bx, by, fx, fy):
    f, ifun = _FUNCS[name], _IFUNCS[name]
    lo, hi = ifun.evaluate([bx[0], by[0]], [bx[1], by[1]])
    lo, hi = lo[0][0, 0], hi[0][0, 0]
    xs, ys = np.meshgrid(_points(*bx, fx), _points(*by, fy))
    xs, ys = xs.ravel(), ys.ravel()
    vals = np.asarray(f.map(xs.size)(xs[None, :], ys[None, :]), dtype=float).ravel()
    real = ~np.isnan(vals)
    bad = real & ~((lo <= vals) & (vals <= hi))
    assert not np.any(bad), (
        f"{name}: x in {bx}, y in {by}: enclosure [{lo!r}, {hi!r}] misses "
        f"{list(zip(xs[bad], ys[bad], vals[bad], strict=True))[:3]}"
    )


def test_vectorised_matches_single_boxes():
    f = ca.Function("f", [_X, _Y], [ca.vertcat(ca.sin(_X) * _Y, ca.exp(_X - _Y) / (1 + _Y**2))])
    ifun = IntervalFunction(f)
    rng = np.random.default_rng(0)
    xl, yl = rng.uniform(-3, 3, (2, 50))
    xh, yh = xl + rng.uniform(0, 2, 50), yl + rng.uniform(0, 2, 50)
    lo, hi = ifun.evaluate([xl[None, :], yl[None, :]], [xh[None, :], yh[None, :]])
    assert lo[0].shape == (2, 50)
    for k in (0, 17, 49):
        lk, hk = ifun.evaluate([[xl[k]], [yl[k]]], [[xh[k]], [yh[k]]])
        np.testing.assert_array_equal(lk[0][:, 0], lo[0][:, k])
        np.testing.assert_array_equal(hk[0][:, 0], hi[0][:, k])
    # a (n,) input is one box shared by all K
    lo2, _ = ifun.evaluate([xl[None, :], [yl[0]]], [xh[None, :], [yh[0]]])
    np.testing.assert_array_equal(lo2[0][:, 0], lo[0][:, 0])


def test_sparse_input_and_output():
    a = ca.SX.sym("a", ca.Sparsity.diag(3))
    out = ca.SX(ca.Sparsity.lower(2))
    out[0, 0], out[1, 0], out[1, 1] = a[0, 0] * a[1, 1], ca.sin(a[2, 2]), a[1, 1]
    f = ca.Function("f", [a], [out])
    ifun = IntervalFunction(f)
    assert ifun.nnz_in == (3,) and ifun.nnz_out == (3,)
    lo, hi = ifun.evaluate([[1.0, 2.0, 0.0]], [[2.0, 3.0, np.pi]])
    nz = np.asarray(f(ca.DM(ca.Sparsity.diag(3), [1.5, 2.5, 1.0])).nonzeros())
    assert np.all(lo[0][:, 0] <= nz) and np.all(nz <= hi[0][:, 0])
    np.testing.assert_allclose(hi[0][:, 0], [6.0, 1.0, 3.0], rtol=1e-12)


def test_sin_over_zero_pi_is_tight():
    e = enclose(ca.Function("s", [_X], [ca.sin(_X)]), [0.0], [np.pi])
    assert -1e-15 <= e.lo[0][0] <= 0.0
    assert 1.0 == e.hi[0][0]


def test_dependency_problem_and_sq():
    # x*x is simplified to sq(x) by CasADi; x*y on the same box is how interval arithmetic
    # sees x*x, and x*(x+1) - x is x^2 with the dependency left in
    mul = enclose(ca.Function("m", [_X, _Y], [_X * _Y]), [-1.0, -1.0], [2.0, 2.0])
    sq = enclose(ca.Function("q", [_X], [_X**2]), [-1.0], [2.0])
    dep = enclose(ca.Function("d", [_X], [_X * (_X + 1) - _X]), [-1.0], [2.0])
    np.testing.assert_allclose([mul.lo[0][0], mul.hi[0][0]], [-2.0, 4.0], rtol=1e-15)
    np.testing.assert_allclose([sq.lo[0][0], sq.hi[0][0]], [0.0, 4.0], rtol=1e-15, atol=1e-300)
    assert dep.lo[0][0] <= -5.0 and dep.hi[0][0] >= 7.0


def test_division_by_interval_with_zero_is_unbounded():
    e = enclose(_FUNCS["div"], [1.0, -1.0], [2.0, 1.0])
    assert e.lo[0][0] == -np.inf and e.hi[0][0] == np.inf
    e = enclose(_FUNCS["tan"], [1.0, 0.0], [2.0, 0.0])
    assert e.lo[0][0] == -np.inf and e.hi[0][0] == np.inf


def test_outside_domain_is_nan():
    e = enclose(_FUNCS["sqrt"], [-3.0, 0.0], [-1.0, 0.0])
    assert np.isnan(e.lo[0][0]) and np.isnan(e.hi[0][0])
    e = enclose(_FUNCS["sqrt"], [-3.0, 0.0], [4.0, 0.0])
    np.testing.assert_allclose([e.lo[0][0], e.hi[0][0]], [0.0, 2.0], rtol=1e-15)


def test_cross_check_against_mpmath():
    iv = pytest.importorskip("mpmath").iv
    f = ca.Function("c", [_X, _Y], [ca.exp(_X) * ca.cos(_Y) - _X / (2 + _Y)])
    e = enclose(f, [0.1, 0.3], [0.7, 1.9])
    x, y = iv.mpf([0.1, 0.7]), iv.mpf([0.3, 1.9])
    ref = iv.exp(x) * iv.cos(y) - x / (2 + y)
    # mpmath's interval is at least as wide as the true range, hence its midpoint lies inside
    assert e.lo[0][0] <= float(ref.mid) <= e.hi[0][0]
    assert e.lo[0][0] <= float(ref.a) + 1e-12 and e.hi[0][0] >= float(ref.b) - 1e-12


def test_norm_upper():
    assert norm_upper([-3.0, 0.0], [1.0, 4.0]) >= 5.0
    assert norm_upper([-3.0, 0.0], [1.0, 4.0]) <= 5.0 * (1 + 1e-14)
    u = norm_upper(np.array([[-3.0, 0.0], [0.0, 1.0]]), np.array([[1.0, 1.0], [4.0, 1.0]]))
    assert u.shape == (2,) and u[0] >= 5.0 and u[1] >= np.sqrt(2.0)


def test_kinematics_J_frobenius_bound():
    J = kin.J_function()
    lo = np.array([-1.0, -1.0, -1.0, -0.4, -0.6, -2.0])
    hi = np.array([1.0, 1.0, 1.0, 0.3, 0.5, 1.0])
    e = enclose(J, lo, hi)
    bound = norm_upper(e.lo[0], e.hi[0])
    rng = np.random.default_rng(1)
    eta = rng.uniform(lo, hi, (400, 6))
    vals = np.asarray(J.map(400)(eta.T), dtype=float).reshape(6, 400, 6)
    for k in range(400):
        Jk = vals[:, k, :]
        assert np.linalg.norm(Jk, 2) <= bound
    # every nonzero sampled lies in its entry's enclosure
    point = np.asarray(J(eta[0]))
    dense_lo = np.asarray(ca.DM(J.sparsity_out(0), e.lo[0]))
    dense_hi = np.asarray(ca.DM(J.sparsity_out(0), e.hi[0]))
    assert np.all(dense_lo <= point) and np.all(point <= dense_hi)


@pytest.mark.parametrize("amp, omega", [(2.0, 3.0), (1.5, 0.4), (0.7, 1.0)])
def test_maximize_norm_harmonic(amp, omega):
    t = ca.SX.sym("t")
    f = ca.Function(
        "h", [t], [ca.vertcat(amp * ca.sin(omega * t), amp * omega * ca.cos(omega * t))]
    )
    true = amp * max(1.0, omega)
    r = maximize_norm(f, [0.0], [10.0], tol_rel=1e-3)
    assert isinstance(r, BBResult) and r.converged
    assert r.upper >= true >= r.lower * (1 - 1e-15)
    assert r.upper - true <= 1e-3 * r.upper
    assert np.linalg.norm(np.asarray(f(r.argmax), dtype=float)) == pytest.approx(r.lower)
    assert set(r.to_dict()) == {
        "upper",
        "lower",
        "argmax",
        "boxes_evaluated",
        "converged",
        "message",
    }


def test_maximize_norm_2d_known_maximiser_and_split():
    p = ca.SX.sym("p", 2)
    e = ca.SX.sym("e", 3)
    # peak value 3 at p = (0.3, -0.2); e enters linearly and is left whole
    g = 3 * ca.exp(-((p[0] - 0.3) ** 2) - 2 * (p[1] + 0.2) ** 2)
    f = ca.Function("g", [p, e], [ca.vertcat(g, 0.01 * ca.sum1(e))])
    lo, hi = np.array([-1, -1, 0, 0, 0.0]), np.array([1, 1, 0, 0, 0.0])
    r = maximize_norm(f, lo, hi, split=[0, 1], tol_rel=1e-4, max_boxes=50000)
    assert r.converged
    assert r.upper >= 3.0 >= r.lower
    assert r.upper - 3.0 <= 1e-4 * r.upper
    np.testing.assert_allclose(r.argmax[:2], [0.3, -0.2], atol=0.05)
    # with the error box whole, the bound must still cover its worst case
    hi_e = np.array([1, 1, 1, 1, 1.0])
    r2 = maximize_norm(f, lo, hi_e, split=[0, 1], tol_rel=1e-3)
    assert r2.upper >= np.hypot(3.0, 0.03)
    r3 = maximize_norm(f, lo, hi_e, split=[0, 1], fixed={2: 0.0, 3: 0.0, 4: 0.0}, tol_rel=1e-3)
    assert r3.upper >= 3.0 and r3.argmax[2:].tolist() == [0.0, 0.0, 0.0]


def test_maximize_norm_stops_at_max_boxes():
    t = ca.SX.sym("t")
    f = ca.Function("w", [t], [ca.sin(50 * t) * t])
    r = maximize_norm(f, [0.0], [10.0], tol_rel=1e-9, max_boxes=64, batch=16)
    assert not r.converged and "max_boxes" in r.message
    grid = np.linspace(0.0, 10.0, 200001)
    assert r.upper >= np.max(np.abs(grid * np.sin(50 * grid)))
    assert r.upper >= r.lower


def test_unsupported_opcode_raises():
    f = ca.Function("m", [_X, _Y], [ca.fmod(_X, _Y)])
    with pytest.raises(NotImplementedError, match="OP_FMOD"):
        IntervalFunction(f)


def test_mx_is_expanded_and_bad_input_rejected():
    x = ca.MX.sym("x", 2)
    ifun = IntervalFunction(ca.Function("mx", [x], [ca.sin(x[0]) + x[1]]))
    lo, hi = ifun.evaluate([[0.0, 1.0]], [[0.0, 1.0]])
    assert lo[0][0, 0] <= 1.0 <= hi[0][0, 0]
    with pytest.raises(ValueError, match="shape"):
        ifun.evaluate([[0.0, 1.0, 2.0]], [[0.0, 1.0, 2.0]])
    with pytest.raises(ModelError):
        IntervalFunction("not a function")


def test_call_that_cannot_be_walked_raises():
    lut = ca.interpolant("lut", "bspline", [np.linspace(0.0, 1.0, 5)], np.arange(5.0))
    x = ca.MX.sym("x")
    with pytest.raises(ModelError, match="cannot be expanded"):
        IntervalFunction(ca.Function("g", [x], [lut(x) + x]))


@pytest.mark.parametrize(
    "name, x, y, exact",
    [
        ("add", 0.1, 0.2, Fraction(0.1) + Fraction(0.2)),
        ("sub", 0.3, 1e-17, Fraction(0.3) - Fraction(1e-17)),
        ("mul", 0.1, 3.0, Fraction(0.1) * 3),
        ("div", 1.0, 3.0, Fraction(1, 3)),
        ("inv", 3.0, 0.0, Fraction(1, 3)),
        ("sq", 0.1, 0.0, Fraction(0.1) ** 2),
    ],
)
def test_outward_rounding_contains_exact_result(name, x, y, exact):
    e = enclose(_FUNCS[name], [x, y], [x, y])
    lo, hi = e.lo[0][0], e.hi[0][0]
    assert Fraction(lo) < exact < Fraction(hi)


def test_library_functions_contain_exact_values():
    mp = pytest.importorskip("mpmath")
    mp.mp.prec = 200
    for name, fn in [("exp", mp.exp), ("sin", mp.sin), ("log", mp.log), ("atan", mp.atan)]:
        for x in (0.1, 0.7, 1.3, 2.9):
            e = enclose(_FUNCS[name], [x, 0.0], [x, 0.0])
            exact = fn(mp.mpf(x))
            assert mp.mpf(e.lo[0][0]) < exact < mp.mpf(e.hi[0][0]), (name, x)


def test_copysign_with_negative_zero():
    # y = -0.0 lies in [0, 1] and flips the sign
    e = enclose(_FUNCS["copysign"], [1.0, -0.0], [2.0, 1.0])
    value = float(_FUNCS["copysign"](1.5, -0.0))
    assert value == -1.5 and e.lo[0][0] <= value <= e.hi[0][0]


def test_maximize_norm_unbounded_never_converges():
    t = ca.SX.sym("t")
    f = ca.Function("p", [t], [1 / (t - 1 / 3)])
    r = maximize_norm(f, [0.0], [1.0], max_boxes=200, batch=8)
    assert r.upper == np.inf and not r.converged


def test_nan_masking_ops_stay_sound():
    # CasADi: log(-1) = nan, fmax(nan, y) = y, (nan < y) = 0, nan && y = (y != 0)
    cases = [
        (ca.fmax(ca.log(_X), _Y), (-2.0, -1.0)),
        (ca.fmin(ca.sqrt(_X), _Y), (-1.0, 4.0)),
        (ca.if_else(ca.sqrt(_X) < _Y, 5.0, -7.0), (-2.0, -1.0)),
        # floor(sqrt(x)) is [0, 0] where defined, NaN (truthy) where x < 0
        (ca.logic_and(ca.floor(ca.sqrt(_X)), _Y), (-1.0, 0.5)),
        (ca.logic_or(ca.floor(ca.sqrt(_X)), _Y - 3), (-1.0, 0.5)),
        (ca.logic_not(ca.floor(ca.sqrt(_X))), (-1.0, 0.5)),
        (ca.copysign(_Y, ca.log(_X)), (-2.0, -1.0)),
        (ca.copysign(_Y, ca.sqrt(_X) + 1), (-1.0, 4.0)),
        (ca.acos(_X) ** ca.fmin(_Y, 0.0), (1.5, 2.0)),
    ]
    for expr, (x_lo, x_hi) in cases:
        f = ca.Function("nanmask", [_X, _Y], [expr])
        e = enclose(f, [x_lo, -1.5], [x_hi, 2.0])
        xs, ys = np.meshgrid(np.linspace(x_lo, x_hi, 5), np.linspace(-1.5, 2.0, 15))
        v = np.asarray(f.map(xs.size)(xs.ravel()[None, :], ys.ravel()[None, :])).ravel()
        ok = np.isnan(v) | ((e.lo[0][0] <= v) & (v <= e.hi[0][0]))
        assert np.all(ok), (expr, e, v[~ok][:3])
    assert float(ca.Function("n", [_X, _Y], [ca.fmax(ca.log(_X), _Y)])(-1.0, 0.5)) == 0.5


@pytest.mark.parametrize("seed", range(4))
def test_random_expression_trees(seed):
    rng = np.random.default_rng(seed)
    x = ca.SX.sym("x", 3)
    unary = [
        ca.sin,
        ca.cos,
        ca.tan,
        ca.exp,
        ca.log,
        ca.sqrt,
        ca.tanh,
        ca.atan,
        ca.fabs,
        ca.sinh,
        ca.cosh,
        ca.asin,
        ca.acos,
        ca.floor,
        ca.sign,
        ca.log1p,
        ca.expm1,
        ca.erf,
        ca.logic_not,
        lambda a: a**2,
        lambda a: -a,
        lambda a: 1 / a,
        lambda a: a**2.5,
    ]
    binary = [
        lambda a, b: a + b,
        lambda a, b: a - b,
        lambda a, b: a * b,
        lambda a, b: a / b,
        ca.fmin,
        ca.fmax,
        ca.atan2,
        ca.hypot,
        ca.copysign,
        lambda a, b: a**b,
        lambda a, b: ca.if_else(a < b, a, b),
        lambda a, b: ca.if_else(a, b, 0),
        lambda a, b: a == b,
        ca.logic_or,
    ]
    for _ in range(40):
        nodes = [x[0], x[1], x[2], ca.SX(rng.uniform(-2, 2))]
        for _ in range(rng.integers(3, 12)):
            pick = [nodes[rng.integers(len(nodes))] for _ in range(2)]
            if rng.random() < 0.5:
                nodes.append(unary[rng.integers(len(unary))](pick[0]))
            else:
                nodes.append(binary[rng.integers(len(binary))](*pick))
        f = ca.Function("tree", [x], [nodes[-1]])
        K = 40
        c, w = rng.uniform(-3, 3, (3, K)), 10 ** rng.uniform(-6, 0.5, (3, K))
        lo, hi = IntervalFunction(f).evaluate([c - w], [c + w])
        for _ in range(10):
            v = np.asarray(f.map(K)(c + w * rng.uniform(-1, 1, (3, K))), dtype=float).ravel()
            bad = ~np.isnan(v) & ~((lo[0][0] <= v) & (v <= hi[0][0]))
            assert not np.any(bad), (nodes[-1], np.flatnonzero(bad))


# ---------------------------------------------------------------- signed zeros, infinite ends
def test_pow_with_a_base_whose_lower_end_is_zero_may_be_negative_zero():
    """A lower end 0 may be -0.0 (ceil(-0.3), copysign(0, -1), sqrt(-0.0)): C's
    pow(-0.0, negative odd integer) is -inf, which the enclosure must contain."""
    f = ca.Function("p", [_X, _Y], [ca.ceil(_X) ** _Y])
    assert float(f(-0.3, -1.0)) == -np.inf and float(f(-0.3, -0.5)) == np.inf
    lo, hi = IntervalFunction(f).evaluate([[-0.5], [-1.5]], [[1.0], [-0.5]])
    assert lo[0][0, 0] == -np.inf and hi[0][0, 0] == np.inf
    pw = _IFUNCS["pow"]
    for x in (0.0, -0.0):
        for y_lo, y_hi in ((-1.5, -0.5), (-3.5, -2.5), (-1.0, -1.0 + 1e-9), (-5.0, 4.0)):
            for x_hi in (x, 1.0):
                lo, hi = pw.evaluate([[x], [y_lo]], [[x_hi], [y_hi]])
                assert lo[0][0, 0] == -np.inf, (x, x_hi, y_lo, y_hi, lo, hi)
    # no negative odd integer in y: the base -0.0 gives +0.0 or +inf only
    lo, hi = pw.evaluate([[0.0], [-0.9]], [[1.0], [-0.1]])
    assert 0.0 <= lo[0][0, 0] <= 1.0 and hi[0][0, 0] == np.inf


_ENDS = [-np.inf, -1e308, -2.0, -0.0, 0.0, 0.5, 3.0, 1e308, np.inf]
_INTERVALS = [(a, b) for i, a in enumerate(_ENDS) for b in _ENDS[i:]]


def _members(a, b, k):
    """k points of [a, b] (extended reals): the ends, signed zeros, huge and ordinary values."""
    cand = [a, b, -0.0, 0.0, np.nextafter(a, b), np.nextafter(b, a), -1e300, -1.0, 1.0, 1e300]
    with np.errstate(over="ignore", invalid="ignore"):
        cand.append(0.5 * a + 0.5 * b)
    pts = [c for c in cand if a <= c <= b and not np.isnan(c)]
    pts = list(dict.fromkeys(pts))[:k]  # -0.0 == 0.0: one of them (the ends come first)
    if a == 0 and b == 0:
        pts = [a, b, -0.0, 0.0]
    return (pts * k)[:k]


@pytest.mark.parametrize("name", list(OPS))
def test_infinite_ends_give_valid_enclosures(name):
    """Boxes with infinite ends (reachable from finite boxes by overflow): the enclosure is
    never NaN where the function has a value, and contains CasADi's value at every point of
    the box tried (the ends included: a register may hold an overflowed inf)."""
    f, ifun = _FUNCS[name], _IFUNCS[name]
    boxes = [(bx, by) for bx in _INTERVALS for by in _INTERVALS]
    xl, xh = (np.array([[bx[i] for bx, _ in boxes]]) for i in (0, 1))
    yl, yh = (np.array([[by[i] for _, by in boxes]]) for i in (0, 1))
    lo, hi = ifun.evaluate([xl, yl], [xh, yh])
    lo, hi = lo[0][0], hi[0][0]
    k = 6
    px = np.array([_members(*bx, k) for bx, _ in boxes])  # (B, k)
    py = np.array([_members(*by, k) for _, by in boxes])
    X = np.repeat(px, k, axis=1).ravel()
    Y = np.tile(py, (1, k)).ravel()
    with np.errstate(all="ignore"):
        v = np.asarray(f.map(X.size)(X[None, :], Y[None, :]), dtype=float).reshape(len(boxes),
                                                                                   k * k)
    defined = ~np.isnan(v)
    nan_encl = np.isnan(lo) | np.isnan(hi)
    bad_nan = nan_encl & defined.any(axis=1)
    assert not np.any(bad_nan), [(boxes[i], v[i][defined[i]][:3])
                                 for i in np.flatnonzero(bad_nan)[:4]]
    inside = (lo[:, None] <= v) & (v <= hi[:, None])
    bad = defined & ~inside & ~nan_encl[:, None]
    rows = np.flatnonzero(bad.any(axis=1))
    assert rows.size == 0, [(boxes[i], (lo[i], hi[i]),
                             list(zip(X.reshape(len(boxes), -1)[i][bad[i]][:2],
                                      Y.reshape(len(boxes), -1)[i][bad[i]][:2],
                                      v[i][bad[i]][:2], strict=True)))
                            for i in rows[:4]]


def test_doubling_rounds_outward_and_overflow_gives_no_nan():
    """2 x on x = 1e308 is 2e308 > the largest double: the enclosure's lower end must stay
    finite (the largest double), so that 2x - 2y on a finite box is [-inf, inf], not NaN."""
    e = enclose(_FUNCS["twice"], [1e308, 0.0], [1e308, 0.0])
    assert e.lo[0][0] <= np.finfo(float).max and e.hi[0][0] == np.inf
    f = ca.Function("d", [_X, _Y], [2 * _X - 2 * _Y])
    e = enclose(f, [1e308, 1e308], [1.5e308, 1.5e308])
    assert e.lo[0][0] == -np.inf and e.hi[0][0] == np.inf
    r = maximize_norm(f, [1e308, 1e308], [1.5e308, 1.5e308], max_boxes=32, batch=4)
    assert r.upper == np.inf and not r.converged


def test_maximize_norm_splits_huge_boxes_without_overflow():
    f = ca.Function("s", [_X], [ca.sin(_X) * 1e-300 + _X])
    r = maximize_norm(f, [1e308], [1.7e308], max_boxes=64, batch=8)
    assert r.upper >= 1.7e308 and r.lower <= r.upper
    assert 1e308 <= r.argmax[0] <= 1.7e308
