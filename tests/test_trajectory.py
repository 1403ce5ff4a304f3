"""Tests of desired trajectories: exact derivatives, the CasADi jet, families and boundedness."""

import functools

import casadi as ca
import numpy as np
import pytest
import sympy

from auvsym.errors import ConfigError
from auvsym.model.trajectory import JET_ORDER, Trajectory, TrajectorySet, paper_helix

pytestmark = pytest.mark.unit


def helix_closed_form(t):
    """Jet of (46) by hand, shape (len(t), 6, 5)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros((t.size, 6, JET_ORDER + 1))
    for k in range(JET_ORDER + 1):
        scale = 2.0 * 0.1**k
        out[:, 0, k] = scale * np.sin(t / 10 + k * np.pi / 2)
        out[:, 1, k] = scale * np.cos(t / 10 + k * np.pi / 2)
    out[:, 2, 0], out[:, 2, 1] = t / 20, 1 / 20
    out[:, 5, 0], out[:, 5, 1] = -t / 10, -1 / 10
    return out


def test_helix_symbolic_derivatives_match_closed_forms():
    helix = paper_helix()
    t = helix.t_symbol
    assert len(helix.derivatives_sym) == JET_ORDER + 1
    for k, derivative in enumerate(helix.derivatives_sym):
        assert derivative.shape == (6, 1)
        expected = [
            2 * sympy.Rational(1, 10) ** k * sympy.sin(t / 10 + k * sympy.pi / 2),
            2 * sympy.Rational(1, 10) ** k * sympy.cos(t / 10 + k * sympy.pi / 2),
            [t / 20, sympy.Rational(1, 20), 0, 0, 0][k],
            0,
            0,
            [-t / 10, -sympy.Rational(1, 10), 0, 0, 0][k],
        ]
        for i in range(6):
            assert sympy.simplify(derivative[i] - expected[i]) == 0, (k, i)


def test_helix_jet_matches_closed_forms_numerically():
    helix = paper_helix()
    times = np.linspace(0.0, helix.horizon, 257)
    jet = helix.evaluate(times)
    assert jet.shape == (257, 6, 5)
    np.testing.assert_allclose(jet, helix_closed_form(times), rtol=0, atol=1e-14)


FAMILY = [
    "R*sin(omega*t)*exp(-t/50)",
    "R*cos(omega*t) + t^2/100",
    "sqrt(1 + t^2)/3",
    "0.1*sin(2*t)*cos(omega*t)",
    "tan(t/50)/5",
    "-omega*t + abs(R)*sin(t)^3",
]


@functools.cache
def family():
    return Trajectory(
        "family",
        FAMILY,
        {"R": (1.0, 3.0), "omega": (0.1, 0.5)},
        horizon=20.0,
        where="trajectories[1]",
    )


@pytest.mark.parametrize("seed", range(6))
def test_jet_columns_are_derivatives_of_the_column_before(seed):
    traj = family()
    t0 = np.random.default_rng(seed).uniform(0.5, 19.5)
    p = [2.3, 0.37]
    h = 1e-5
    jet = np.asarray(traj.jet_function(t0, p))
    plus = np.asarray(traj.jet_function(t0 + h, p))
    minus = np.asarray(traj.jet_function(t0 - h, p))
    for k in range(1, JET_ORDER + 1):
        difference = (plus[:, k - 1] - minus[:, k - 1]) / (2 * h)
        scale = 1.0 + np.abs(jet[:, k - 1 : k + 1]).max()
        np.testing.assert_allclose(jet[:, k], difference, rtol=0, atol=1e-7 * scale)


def test_jet_matches_sympy_substitution():
    traj = family()
    t0, p = 3.7, [1.4, 0.2]
    jet = np.asarray(traj.jet_function(t0, p))
    values = {traj.t_symbol: sympy.Rational("3.7")}
    exact = (sympy.Rational("1.4"), sympy.Rational("0.2"))
    values.update(dict(zip(traj.parameter_symbols, exact, strict=True)))
    for k in range(JET_ORDER + 1):
        reference = np.array(
            [float(e.subs(values).evalf(30)) for e in traj.derivatives_sym[k]], dtype=float
        )
        np.testing.assert_allclose(jet[:, k], reference, rtol=1e-13, atol=1e-15)


def test_evaluate_matches_per_sample_calls():
    traj = family()
    rng = np.random.default_rng(7)
    times = rng.uniform(0.0, 20.0, 40)
    params = np.column_stack([rng.uniform(1, 3, 40), rng.uniform(0.1, 0.5, 40)])
    mapped = traj.evaluate(times, params)
    pairs = zip(times, params, strict=True)
    single = np.stack([np.asarray(traj.jet_function(t, p)) for t, p in pairs])
    np.testing.assert_array_equal(mapped, single)
    nominal = traj.evaluate(times)
    single = np.stack([np.asarray(traj.jet_function(t, traj.nominal_vector)) for t in times])
    np.testing.assert_array_equal(nominal, single)


def test_evaluate_shapes_and_errors():
    traj = family()
    assert traj.evaluate([]).shape == (0, 6, 5)
    assert traj.evaluate(1.0).shape == (1, 6, 5)
    with pytest.raises(ValueError, match="expected"):
        traj.evaluate([1.0, 2.0], [1.0, 2.0, 3.0])


def test_jet_expr_is_symbolic_in_t_and_p():
    traj = family()
    t, p = ca.SX.sym("t"), ca.SX.sym("p", 2)
    jet = traj.jet_expr(t, p)
    assert isinstance(jet, ca.SX) and jet.shape == (6, 5)
    assert ca.depends_on(jet, t) and ca.depends_on(jet, p)
    with pytest.raises(ValueError, match="expected 2"):
        traj.jet_expr(t, ca.SX.sym("p", 3))
    mx = paper_helix().jet_expr(ca.MX.sym("t"), ca.MX.sym("p", 0))
    assert isinstance(mx, ca.MX) and mx.shape == (6, 5)


def test_jet_function_is_built_once_and_named():
    helix = paper_helix()
    assert helix.jet_function is helix.jet_function
    assert helix.jet_function.name() == "eta_d_jet"
    assert helix.jet_function.size_in(1) == (0, 1)
    assert helix.jet_function.size_out(0) == (6, 5)


def test_parameter_box_and_nominal():
    traj = family()
    assert traj.parameter_names == ("R", "omega")
    np.testing.assert_array_equal(traj.box, [[1.0, 3.0], [0.1, 0.5]])
    np.testing.assert_allclose(traj.nominal_vector, [2.0, 0.3])
    fixed = Trajectory(
        "circle",
        ["R*sin(omega*t)", "R*cos(omega*t)", "0", "0", "0", "0"],
        {"R": (2.0, 2.0), "omega": (0.1, 0.4)},
        nominal={"omega": 0.25},
        horizon=10.0,
    )
    np.testing.assert_allclose(fixed.nominal_vector, [2.0, 0.25])
    jet = fixed.evaluate([1.5])[0]
    assert jet[0, 0] == pytest.approx(2.0 * np.sin(0.375), rel=1e-15)
    assert jet[1, 2] == pytest.approx(-2.0 * 0.25**2 * np.cos(0.375), rel=1e-15)
    jet = fixed.evaluate([1.5], [2.0, 0.1])[0]
    assert jet[0, 1] == pytest.approx(2.0 * 0.1 * np.cos(0.15), rel=1e-15)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"parameters": {"R": (3.0, 1.0)}}, "trajectory.parameters.R: expected finite lo <= hi"),
        ({"parameters": {"R": (1.0,)}}, "trajectory.parameters.R: expected a box"),
        ({"parameters": {"t": (1.0, 2.0)}}, "`t` is reserved"),
        ({"parameters": {"sin": (1.0, 2.0)}}, "`sin` is reserved"),
        ({"parameters": {"for": (1.0, 2.0)}}, "`for` is not a valid parameter name"),
        ({"parameters": {"R": (1.0, 2.0)}, "nominal": {"R": 5.0}}, "nominal.R: expected a value"),
        ({"parameters": {"R": (1.0, 2.0)}, "nominal": {"Q": 1.0}}, "unknown parameter `Q`"),
        ({"horizon": -1.0}, "trajectory.horizon: expected a finite positive"),
        ({"horizon": float("inf")}, "trajectory.horizon"),
        ({"eta_d": ["t"] * 5}, "trajectory.eta_d: expected a list of 6"),
        ({"eta_d": "t"}, "trajectory.eta_d: expected a list of 6"),
        ({"name": ""}, "trajectory.name"),
    ],
)
def test_invalid_trajectories_are_refused(kwargs, fragment):
    args = {"name": "x", "eta_d": ["R*t"] + ["0"] * 5, "parameters": {"R": (1.0, 2.0)}}
    args["horizon"] = 10.0
    args.update(kwargs)
    with pytest.raises(ConfigError) as info:
        Trajectory(**args)
    assert fragment in str(info.value)


def test_expression_errors_name_the_field():
    with pytest.raises(ConfigError) as info:
        Trajectory(
            "bad",
            ["0", "0", "0", "0", "0", "R*sin(omega*tt)"],
            {"R": (1.0, 2.0), "omega": (0.1, 0.2)},
            horizon=1.0,
            where="trajectories[3]",
        )
    message = str(info.value)
    assert message.startswith("trajectories[3].eta_d[5]: unknown name `tt`")
    assert "t, R, omega" in message


def test_symbols_are_unique_per_instance():
    a, b = paper_helix(), paper_helix()
    assert a.t_symbol != b.t_symbol
    assert not (a.derivatives_sym[0].free_symbols & b.derivatives_sym[0].free_symbols)


def test_helix_growing_components():
    # z = t/20 and psi = -t/10 grow; their derivatives are constants; x, y are sin/cos of t.
    assert paper_helix().growing_components() == [(2, 0), (5, 0)]


@pytest.mark.parametrize(
    "text, certified",
    [
        ("sin(t)^2 + cos(3*t)*sin(t)", True),
        ("R*sin(omega*t)", True),
        ("exp(sin(t)) + abs(cos(t))", True),
        ("sin(t^2)", True),  # bounded; its derivatives 2t cos(t^2) are not (next test)
        ("t", False),
        ("t/(1 + t)", False),  # bounded, but not certified: division by a t-dependent term
        ("1/(2 + sin(t))", False),  # bounded, not certified (conservative)
        ("exp(-t)", False),
        ("tan(t)", False),
        ("sqrt(2 + sin(t))", False),
    ],
)
def test_growth_rule(text, certified):
    traj = Trajectory("g", [text, "0", "0", "0", "0", "0"], {"R": (1, 2), "omega": (1, 2)},
                      horizon=1.0)
    growing = traj.growing_components()
    assert ((0, 0) not in growing) is certified
    assert all(i == 0 for i, _ in growing)


def test_sin_t_squared_derivatives_grow():
    growing = Trajectory("g", ["sin(t^2)"] + ["0"] * 5, horizon=1.0).growing_components()
    assert growing == [(0, 1), (0, 2), (0, 3), (0, 4)]


def test_smooth_flag():
    assert paper_helix().smooth
    assert not Trajectory("k", ["abs(t - 1)"] + ["0"] * 5, horizon=2.0).smooth


def test_trajectory_set():
    helix = paper_helix()
    other = Trajectory("hover", ["0"] * 6, horizon=250.0)
    trajectories = TrajectorySet([helix, other])
    assert len(trajectories) == 2
    assert list(trajectories) == [helix, other]
    assert trajectories.names == ["helix", "hover"]
    assert trajectories.max_horizon == 250.0
    assert trajectories["hover"] is other and trajectories[0] is helix
    with pytest.raises(KeyError):
        trajectories["nope"]
    with pytest.raises(ConfigError, match="distinct names"):
        TrajectorySet([helix, paper_helix()])
    with pytest.raises(ConfigError, match="at least one"):
        TrajectorySet([])
    with pytest.raises(ConfigError, match=r"trajectories\[1\]: expected a Trajectory"):
        TrajectorySet([helix, "helix"])


def test_describe_mentions_growth():
    text = paper_helix().describe()
    assert "helix" in text and "z^(0)" in text and "psi^(0)" in text


def test_numbers_in_eta_d_are_constants():
    """YAML `0` or `1.5` where an expression goes: the constant, exactly."""
    traj = Trajectory("const", ["t/20", 0, 1.5, "0", -0.25, 2], horizon=10.0)
    assert traj.eta_d_text == ("t/20", "0", "1.5", "0", "-0.25", "2")
    jet = traj.evaluate(np.array([0.0, 3.0]))
    np.testing.assert_allclose(jet[:, 1:, 0], [[0, 1.5, 0, -0.25, 2]] * 2)
    np.testing.assert_allclose(jet[:, 1:, 1:], 0)
    with pytest.raises(ConfigError, match=r"eta_d\[4\]: expected an expression or a finite"):
        Trajectory("bad", ["t", 0, 0, 0, float("nan"), 0], horizon=1.0)
