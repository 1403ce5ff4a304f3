"""Tests of the whitelisted expression parser and the SymPy -> CasADi lowering."""

import math
import pathlib
import re

import casadi as ca
import numpy as np
import pytest
import sympy
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import auvsym.model.expressions as expressions
from auvsym.errors import ConfigError
from auvsym.model.expressions import parse_expression, to_casadi

pytestmark = pytest.mark.unit

T = sympy.Symbol("t", real=True)
R = sympy.Symbol("R", real=True)
OMEGA = sympy.Symbol("omega", real=True)
NAMES = {"t": T, "R": R, "omega": OMEGA}
WHERE = "trajectory.eta_d[5]"


def parse(text, **kwargs):
    return parse_expression(text, NAMES, WHERE, **kwargs)


def numeric(expr, **values):
    """Value of a SymPy expression through CasADi (a second implementation of the tree)."""
    symbols = {"t": ca.SX.sym("t"), "R": ca.SX.sym("R"), "omega": ca.SX.sym("omega")}
    lowered = to_casadi(expr, {NAMES[k]: v for k, v in symbols.items()})
    f = ca.Function("f", list(symbols.values()), [lowered])
    args = [values.get(k, 0.0) for k in symbols]
    return float(np.asarray(f(*args)).item())


@pytest.mark.parametrize(
    "text, expected",
    [
        ("2*sin(t/10)", 2 * sympy.sin(T / 10)),
        ("t^2", T**2),
        ("t**2", T**2),
        ("-t^2", -(T**2)),
        ("2*t^2*3", 6 * T**2),
        ("2^3^2", sympy.Integer(512)),
        ("2^-1", sympy.Rational(1, 2)),
        ("0.1*t", T / 10),
        ("1.5e-3", sympy.Rational(3, 2000)),
        ("1E2", sympy.Integer(100)),
        ("  +t", T),
        ("R*cos(omega*t)", R * sympy.cos(OMEGA * T)),
        ("abs(t) + sqrt(t) + exp(t) + tan(t)", sympy.Abs(T) + sympy.sqrt(T) + sympy.exp(T)
         + sympy.tan(T)),
        ("pi/2", sympy.pi / 2),
        ("(t + 1)*(t - 1)", (T + 1) * (T - 1)),
    ],
)
def test_grammar_builds_the_expected_tree(text, expected):
    assert sympy.simplify(parse(text) - expected) == 0


def test_decimal_literals_are_exact_rationals():
    expr = parse("0.1")
    assert expr == sympy.Rational(1, 10)
    assert isinstance(expr, sympy.Rational)


@pytest.mark.parametrize(
    "text, token",
    [
        ("__import__('os')", "__import__"),
        ("t.real", "t.real"),
        ("lambda: 1", "lambda: 1"),
        ("[t for t in x]", "[t for t in x]"),
        ("x[0]", "x[0]"),
        ("'a'", "'a'"),
        ("sin(t, 2)", "sin(t, 2)"),
        ("sin(x=t)", "x="),
        ("t < 1", "t < 1"),
        ("t if t else 1", "t if t else 1"),
        ("t and 1", "t and 1"),
        ("t % 2", "%"),
        ("t // 2", "//"),
        ("~t", "~"),
        ("(t, 1)", "(t, 1)"),
        ("True", "True"),
        ("1j", "1j"),
        ("foo(t)", "foo"),
        ("sin", "sin"),
        ("sin(*t)", "sin(*t)"),
        ("f'{t}'", "f'{t}'"),
        ("(t).real^2", "(t).real"),
    ],
)
def test_refused_constructs_name_field_and_token(text, token):
    with pytest.raises(ConfigError) as info:
        parse(text)
    message = str(info.value)
    assert message.startswith(WHERE + ":")
    assert f"`{token}`" in message
    assert "expected" in message


def test_unknown_name_lists_the_valid_names():
    with pytest.raises(ConfigError) as info:
        parse("2*tt")
    message = str(info.value)
    assert message.startswith("trajectory.eta_d[5]: unknown name `tt`")
    for valid in ("t", "R", "omega", "pi"):
        assert valid in message
    assert "did you mean `t`" in message


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("", "empty"),
        ("   ", "empty"),
        ("2*(t", "syntax error at column 3"),
        ("t^^2", "syntax error"),
        ("t +* 1", "syntax error"),
        ("t" + " + t" * 500, "at most 2000"),
        ("1/0", "division by zero"),
        ("0^-1", "negative power"),
        ("sqrt(-1)", "complex"),
        ("9^9^9", "too large"),
        ("1e999", "double range"),
        ("-" * 1500 + "t", "nested"),
    ],
)
def test_refused_text(text, fragment):
    with pytest.raises(ConfigError) as info:
        parse(text)
    assert str(info.value).startswith(WHERE + ":")
    assert fragment in str(info.value)


def test_non_string_is_refused():
    with pytest.raises(ConfigError, match="expected an expression string"):
        parse(3.0)


def test_extra_functions_are_called_with_the_argument():
    seen = []

    def channel(argument):
        seen.append(argument)
        return sympy.sin(3 * argument)

    expr = parse("2*n1(t/2)", functions={"n1": channel})
    assert seen == [T / 2]
    assert expr == 2 * sympy.sin(sympy.Rational(3, 2) * T)
    with pytest.raises(ConfigError, match="unknown function `n2`"):
        parse("n2(t)", functions={"n1": channel})
    with pytest.raises(ConfigError, match="`n1` is a function"):
        parse("n1 + t", functions={"n1": channel})


def test_declared_name_shadows_pi():
    p = sympy.Symbol("pi_param", real=True)
    assert parse_expression("pi", {"pi": p}, WHERE) == p


def test_to_casadi_matches_sympy_through_order_four():
    expr = parse("abs(t - 1)^2.5 + sqrt(t)^3 + tan(t)*exp(t) + t^-3 + t^(-1/2) + pi + 2^t")
    for k in range(5):
        derivative = sympy.diff(expr, T, k)
        reference = float(derivative.subs(T, sympy.Rational(7, 10)).evalf(30))
        assert numeric(derivative, t=0.7) == pytest.approx(reference, rel=1e-12)


@pytest.mark.parametrize(
    "exponent",
    [sympy.Integer(k) for k in range(-3, 5)]
    + [sympy.Rational(k, 2) for k in (-5, -3, -1, 1, 3, 5)]
    + [sympy.Rational(3, 10), sympy.Rational(-7, 3)],
)
def test_to_casadi_powers(exponent):
    assert numeric(T**exponent, t=1.7) == pytest.approx(1.7 ** float(exponent), rel=1e-14)
    assert numeric(R**exponent * 0 + T**exponent, t=0.4) == pytest.approx(
        0.4 ** float(exponent), rel=1e-14
    )


def test_to_casadi_matrix_and_undefined_functions():
    n = sympy.Function("n1")
    expr = sympy.Matrix([[n(2 * T) * T, sympy.diff(n(2 * T) * T, T, 2)], [sympy.diff(n(T), T), 1]])
    t = ca.SX.sym("t")

    def lower(argument, order):
        return [ca.sin, ca.cos, lambda a: -ca.sin(a)][order](argument)

    out = to_casadi(expr, {T: t}, {"n1": lower})
    assert out.shape == (2, 2)
    f = ca.Function("f", [t], [out])
    value = np.asarray(f(0.3))
    # d2/dt2 [t sin(2t)] = 4 cos(2t) - 4 t sin(2t)
    assert value[0, 1] == pytest.approx(4 * math.cos(0.6) - 4 * 0.3 * math.sin(0.6), rel=1e-14)
    assert value[1, 0] == pytest.approx(math.cos(0.3), rel=1e-14)
    assert value[0, 0] == pytest.approx(0.3 * math.sin(0.6), rel=1e-14)


def test_to_casadi_refuses_unknown_nodes_and_symbols():
    t = ca.SX.sym("t")
    with pytest.raises(TypeError, match="asin"):
        to_casadi(sympy.asin(T), {T: t})
    with pytest.raises(ConfigError, match="`R`"):
        to_casadi(R * T, {T: t})
    with pytest.raises(ConfigError, match="n9"):
        to_casadi(sympy.Function("n9")(T), {T: t})


def test_to_casadi_memoises_shared_subtrees():
    # 40 levels of f -> sin(f) + cos(f): a tree of 2^40 paths, a DAG of 121 nodes
    expr = T
    for _ in range(40):
        expr = sympy.sin(expr) + sympy.cos(expr)
    t = ca.SX.sym("t")
    out = to_casadi(expr, {T: t})
    assert ca.Function("f", [t], [out]).n_instructions() < 1000


@pytest.mark.parametrize("module", ["expressions", "trajectory", "disturbance"])
def test_no_forbidden_calls(module):
    path = pathlib.Path(expressions.__file__).with_name(f"{module}.py")
    text = path.read_text()
    pattern = r"\b(sympify|lambdify|parse_expr|eval|exec)\b\s*\("
    assert re.search(pattern, text) is None, re.search(pattern, text)
    assert re.search(r"\b(sympify|lambdify|parse_expr)\b", text) is None


# ---------------------------------------------------------------------------------------------
# Property: random trees of the grammar, rendered to text, parsed, lowered and evaluated agree
# with a direct evaluation of the same tree.
# ---------------------------------------------------------------------------------------------

_FUNCS = {
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "exp": math.exp,
    "sqrt": math.sqrt,
    "abs": abs,
}

numbers = st.one_of(
    st.integers(0, 20).map(lambda n: ("num", str(n), float(n))),
    st.decimals(min_value=0, max_value=50, places=3, allow_nan=False, allow_infinity=False).map(
        lambda d: ("num", str(d), float(d))
    ),
    st.tuples(st.integers(1, 9), st.integers(-3, 3)).map(
        lambda m: ("num", f"{m[0]}.5e{m[1]}", float(f"{m[0]}.5e{m[1]}"))
    ),
)
variables = st.sampled_from([("var", "t"), ("var", "t"), ("var", "R"), ("var", "omega")])
leaves = st.one_of(variables, variables, numbers)


def _extend(children):
    return st.one_of(
        st.tuples(st.sampled_from(["+", "-", "*", "/"]), children, children).map(
            lambda x: ("bin", *x)
        ),
        st.tuples(st.just("^"), children, st.integers(-3, 4)).map(
            lambda x: ("pow", x[1], x[2])
        ),
        st.tuples(st.just("**"), children, st.sampled_from([0.5, 1.5, 2.0])).map(
            lambda x: ("powf", x[1], x[2])
        ),
        children.map(lambda c: ("neg", c)),
        st.tuples(st.sampled_from(sorted(_FUNCS)), children).map(lambda x: ("call", *x)),
    )


trees = st.recursive(leaves, _extend, max_leaves=12)


def render(tree) -> str:
    kind = tree[0]
    if kind == "num":
        return tree[1]
    if kind == "var":
        return tree[1]
    if kind == "bin":
        return f"({render(tree[2])} {tree[1]} {render(tree[3])})"
    if kind == "pow":
        return f"({render(tree[1])})^({tree[2]})"
    if kind == "powf":
        return f"({render(tree[1])})**{tree[2]}"
    if kind == "neg":
        return f"-({render(tree[1])})"
    return f"{tree[1]}({render(tree[2])})"


class _Invalid(Exception):
    pass


def direct(tree, env, seen):
    """Evaluate the tree with Python floats; raise _Invalid off the real domain."""
    kind = tree[0]
    try:
        if kind == "num":
            value = tree[2]
        elif kind == "var":
            value = env[tree[1]]
        elif kind == "bin":
            a, b = direct(tree[2], env, seen), direct(tree[3], env, seen)
            value = {"+": a + b, "-": a - b, "*": a * b}.get(tree[1])
            if tree[1] == "/":
                if abs(b) < 1e-3:
                    raise _Invalid
                value = a / b
        elif kind == "pow":
            a = direct(tree[1], env, seen)
            if tree[2] < 0 and abs(a) < 1e-3:
                raise _Invalid
            value = a ** tree[2]
        elif kind == "powf":
            a = direct(tree[1], env, seen)
            if a < 1e-3:
                raise _Invalid
            value = a ** tree[2]
        elif kind == "neg":
            value = -direct(tree[1], env, seen)
        else:
            a = direct(tree[2], env, seen)
            if tree[1] == "sqrt" and a < 1e-3:
                raise _Invalid
            if tree[1] == "tan" and abs(math.cos(a)) < 1e-3:
                raise _Invalid
            value = _FUNCS[tree[1]](a)
    except (OverflowError, ValueError, ZeroDivisionError):
        raise _Invalid from None
    if isinstance(value, complex) or not math.isfinite(value) or abs(value) > 1e8:
        raise _Invalid
    seen.append(abs(value))
    return value


@settings(max_examples=300, deadline=None)
@given(tree=trees, t=st.floats(0, 10), r=st.floats(-3, 3), omega=st.floats(0.1, 2))
def test_random_trees_parse_and_evaluate_like_the_tree(tree, t, r, omega):
    env = {"t": t, "R": r, "omega": omega}
    seen = []
    try:
        expected = direct(tree, env, seen)
    except _Invalid:
        assume(False)
    text = render(tree)
    assume(len(text) <= expressions.MAX_LENGTH)
    try:
        expr = parse(text)
    except ConfigError as exc:  # only refusals of exact singular constants are acceptable
        assert any(w in str(exc) for w in ("division by zero", "negative power", "complex"))
        assume(False)
    value = numeric(expr, t=t, R=r, omega=omega)
    scale = 1.0 + max(seen)
    assert abs(value - expected) <= 1e-9 * scale, (text, value, expected)


@pytest.mark.parametrize("value,text", [(0, "0"), (-3, "-3"), (1.5, "1.5"), (0.1, "0.1"),
                                        (1e-05, "1e-05"), (2.0, "2.0")])
def test_numbers_among_six_expressions_are_their_constants(value, text):
    texts = expressions.six_expressions(["t", value, "0", "0", "0", "0"], "traj.eta_d",
                                        "x y z phi theta psi".split())
    assert texts[1] == text
    t = sympy.Symbol("t", real=True)
    assert parse_expression(texts[1], {"t": t}, "traj.eta_d[1]") == sympy.Rational(text)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_numbers_among_six_expressions_are_refused(value):
    with pytest.raises(ConfigError, match=r"traj\.eta_d\[2\]: expected an expression or a "
                                          r"finite number"):
        expressions.six_expressions(["t", "0", value, "0", "0", "0"], "traj.eta_d",
                                    "x y z phi theta psi".split())


def test_a_bool_among_six_expressions_is_not_a_number():
    texts = expressions.six_expressions(["t", True, "0", "0", "0", "0"], "traj.eta_d",
                                        "x y z phi theta psi".split())
    with pytest.raises(ConfigError, match="expected an expression string"):
        parse_expression(texts[1], {}, "traj.eta_d[1]")
