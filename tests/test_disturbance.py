"""Tests of the disturbance model: noise channels, tau_d and its total time derivatives."""

import math

import casadi as ca
import numpy as np
import pytest

from auvsym.errors import ConfigError
from auvsym.model.disturbance import (
    NOISE_KINDS,
    Disturbance,
    SampleAndHold,
    SmoothNoise,
    make_noise,
)

pytestmark = pytest.mark.unit


def nu_path(t):
    """A smooth body-velocity path nu(t) and its first two derivatives, each shape (6,)."""
    w = np.array([1.0, 2.0, 3.0, 0.5, 1.5, 0.7])
    a = np.array([0.8, -0.5, 0.3, 0.2, -0.4, 0.6])
    c = np.array([0.1, 0.2, 0.5, 0.0, 0.1, -0.2])
    return c + a * np.sin(w * t), a * w * np.cos(w * t), -a * w**2 * np.sin(w * t)


def noise_through_casadi(dist, times, order):
    """n^(order)(t) recovered from the paper disturbance's third row (w = 5: 0.2 w n = n)."""
    nu = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    zero = np.zeros(6)
    funcs = [dist.tau_d_function, dist.tau_d_dot_function, dist.tau_d_ddot_function]
    args = [(nu,), (nu, zero), (nu, zero, zero)][order]
    mapped = funcs[order].map(len(times))
    out = mapped(times.reshape(1, -1), *[np.tile(a.reshape(-1, 1), (1, len(times))) for a in args])
    return np.asarray(out)[2]


@pytest.mark.parametrize(
    "options", [{}, {"seed": 5}, {"bandwidth": 0.5, "components": 3, "seed": 2}]
)
def test_smooth_noise_bounds_hold_and_are_approached(options):
    channel = SmoothNoise(**options)
    assert np.all(channel.amplitudes >= 0)
    assert channel.amplitudes.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.all((channel.frequencies > 0) & (channel.frequencies <= channel.bandwidth))
    bounds = channel.bounds
    assert sorted(bounds) == [0, 1, 2, 3]
    assert bounds[0] == pytest.approx(1.0, abs=1e-15)
    step = 0.1 / channel.bandwidth
    times = np.arange(0.0, 4000.0, step)
    for k in range(4):
        sampled = np.abs(channel.evaluate(times, k)).max()
        assert sampled <= bounds[k] * (1 + 1e-12), (k, sampled, bounds[k])
        assert bounds[k] <= channel.bandwidth**k * (1 + 1e-12)
    assert np.abs(channel.evaluate(times)).max() > 0.5


def test_smooth_noise_symbolic_derivatives_match_closed_form():
    dist = Disturbance.paper(seed=3)
    channel = dist.noise["n"]
    times = np.linspace(0.0, 50.0, 401)
    for k in range(3):
        np.testing.assert_allclose(
            noise_through_casadi(dist, times, k), channel.evaluate(times, k), rtol=0, atol=1e-13
        )


def test_smooth_noise_is_reproducible_by_seed():
    a, b, c = SmoothNoise(seed=4), SmoothNoise(seed=4), SmoothNoise(seed=5)
    times = np.linspace(0, 10, 50)
    np.testing.assert_array_equal(a.evaluate(times), b.evaluate(times))
    assert not np.allclose(a.evaluate(times), c.evaluate(times))


def test_sample_and_hold_is_piecewise_constant_and_reproducible():
    channel = SampleAndHold(hold_period=0.05, horizon=10.0, seed=11)
    assert channel.values.size == math.ceil(10.0 / 0.05) + 1
    assert np.all(np.abs(channel.values) <= 1.0)
    assert channel.values.std() > 0.3
    h = channel.hold_period
    index = np.arange(channel.values.size - 1)
    for fraction in (0.1, 0.5, 0.9):
        np.testing.assert_array_equal(channel.evaluate((index + fraction) * h), channel.values[:-1])
    np.testing.assert_array_equal(
        SampleAndHold(hold_period=0.05, horizon=10.0, seed=11).values, channel.values
    )
    assert not np.array_equal(SampleAndHold(hold_period=0.05, horizon=10.0, seed=12).values[:5],
                              channel.values[:5])
    assert channel.evaluate(-1.0) == channel.values[0]
    assert channel.evaluate(1e6) == channel.values[-1]
    assert not channel.smooth
    assert channel.bounds[0] == 1.0 and all(math.isinf(channel.bounds[k]) for k in (1, 2, 3))


def test_sample_and_hold_in_casadi_returns_table_entries_exactly():
    dist = Disturbance.paper("sample_and_hold", seed=2, hold_period=0.01, horizon=20.0)
    channel = dist.noise["n"]
    rng = np.random.default_rng(0)
    times = np.concatenate([rng.uniform(-1.0, 25.0, 3000), np.arange(channel.values.size) * 0.01])
    np.testing.assert_array_equal(noise_through_casadi(dist, times, 0), channel.evaluate(times))
    np.testing.assert_array_equal(noise_through_casadi(dist, times[:50], 1), 0.0)
    assert not dist.assumption2_holds
    assert dist.depends_on_nu


def _paper_like():
    return Disturbance(
        ["u*v*sin(t) + w^2*n1(2*t)", "exp(-p^2)*n1(t)", "0.5*q*r*cos(t/3)", "n2(t)", "sin(r)", "0"],
        {"n1": SmoothNoise(seed=1), "n2": SmoothNoise(bandwidth=1.0, components=4, seed=9)},
    )


@pytest.mark.parametrize("make", [Disturbance.paper, _paper_like], ids=["paper", "mixed"])
@pytest.mark.parametrize("t0", [0.3, 4.1, 17.9])
def test_total_derivatives_match_finite_differences_along_a_path(make, t0):
    dist = make()
    h = 1e-5

    def tau(t):
        return np.asarray(dist.tau_d_function(t, nu_path(t)[0])).ravel()

    def tau_dot(t):
        nu, nu_dot, _ = nu_path(t)
        return np.asarray(dist.tau_d_dot_function(t, nu, nu_dot)).ravel()

    nu, nu_dot, nu_ddot = nu_path(t0)
    dot = tau_dot(t0)
    ddot = np.asarray(dist.tau_d_ddot_function(t0, nu, nu_dot, nu_ddot)).ravel()
    np.testing.assert_allclose(dot, (tau(t0 + h) - tau(t0 - h)) / (2 * h), rtol=0, atol=1e-8)
    np.testing.assert_allclose(
        ddot, (tau_dot(t0 + h) - tau_dot(t0 - h)) / (2 * h), rtol=0, atol=1e-8
    )
    assert np.abs(dot).max() > 1e-3


def test_sample_and_hold_derivative_inside_a_hold_interval():
    dist = Disturbance.paper("sample_and_hold", seed=1, hold_period=0.1, horizon=10.0)
    t0, h = 3.05, 1e-5  # the middle of a hold interval: the noise is constant around t0
    nu, nu_dot, _ = nu_path(t0)
    dot = np.asarray(dist.tau_d_dot_function(t0, nu, nu_dot)).ravel()
    plus = np.asarray(dist.tau_d_function(t0 + h, nu_path(t0 + h)[0])).ravel()
    minus = np.asarray(dist.tau_d_function(t0 - h, nu_path(t0 - h)[0])).ravel()
    np.testing.assert_allclose(dot, (plus - minus) / (2 * h), rtol=0, atol=1e-8)


def test_expression_builders_accept_symbols():
    dist = Disturbance.paper()
    t, nu, nu_dot, nu_ddot = (ca.SX.sym("t"), ca.SX.sym("nu", 6), ca.SX.sym("a", 6),
                              ca.SX.sym("b", 6))
    assert dist.tau_d_expr(t, nu).shape == (6, 1)
    assert dist.tau_d_dot_expr(t, nu, nu_dot).shape == (6, 1)
    ddot = dist.tau_d_ddot_expr(t, nu, nu_dot, nu_ddot)
    assert ddot.shape == (6, 1) and ca.depends_on(ddot, nu_ddot)
    mx = Disturbance.paper("sample_and_hold").tau_d_expr(ca.MX.sym("t"), ca.MX.sym("nu", 6))
    assert isinstance(mx, ca.MX) and mx.shape == (6, 1)
    with pytest.raises(ValueError, match="6-vector"):
        dist.tau_d_expr(t, ca.SX.sym("nu", 5))


def test_paper_disturbance_values():
    dist = Disturbance.paper()
    nu = np.array([0.7, -0.4, 0.9, 0.1, 0.2, 0.3])
    t0 = 2.5
    value = np.asarray(dist.tau_d_function(t0, nu)).ravel()
    n = dist.noise["n"].evaluate(t0)
    expected = [0.7 * math.sin(1.25), 0.5 * -0.4 * math.sin(0.625), 0.2 * 0.9 * n, 0, 0, 0]
    np.testing.assert_allclose(value, expected, rtol=1e-14, atol=1e-15)
    assert dist.depends_on_nu and dist.assumption2_holds
    assert dist.used_noise == ("n",)


def test_flags():
    assert not Disturbance.none().depends_on_nu
    assert Disturbance.none().assumption2_holds
    assert np.all(np.asarray(Disturbance.none().tau_d_function(1.0, np.ones(6))) == 0)
    assert not Disturbance(["sin(t)"] + ["0"] * 5).depends_on_nu
    assert not Disturbance(["abs(u)"] + ["0"] * 5).assumption2_holds
    unused = Disturbance(["sin(t)"] + ["0"] * 5, {"n": SampleAndHold()})
    assert unused.assumption2_holds and unused.used_noise == ()


def test_describe():
    assert "Assumption 2: fails" in Disturbance.paper("sample_and_hold").describe()
    text = Disturbance.paper().describe()
    assert "u*sin(t/2)" in text and "smooth band-limited" in text and "depends on nu: yes" in text


def test_registry_and_errors():
    assert set(NOISE_KINDS) == {"smooth", "sample_and_hold"}
    assert isinstance(make_noise("smooth", seed=3), SmoothNoise)
    with pytest.raises(ConfigError, match="unknown noise kind `white`; expected one of smooth, "
                       "sample_and_hold"):
        make_noise("white")
    with pytest.raises(ConfigError, match="unknown option `hold_period`.*bandwidth"):
        Disturbance.paper("smooth", hold_period=0.1)
    with pytest.raises(ConfigError, match="noise.bandwidth"):
        SmoothNoise(bandwidth=-1.0)
    with pytest.raises(ConfigError, match="noise.components"):
        SmoothNoise(components=0)
    with pytest.raises(ConfigError, match="noise.hold_period"):
        SampleAndHold(hold_period=0.0)
    with pytest.raises(ConfigError, match=r"disturbance.tau_d: expected a list of 6"):
        Disturbance(["0"] * 5)
    with pytest.raises(ConfigError, match=r"`u` cannot name a noise channel"):
        Disturbance(["0"] * 6, {"u": SmoothNoise()})
    with pytest.raises(ConfigError, match=r"disturbance.noise.n: expected a noise channel"):
        Disturbance(["0"] * 6, {"n": 3})
    with pytest.raises(ConfigError) as info:
        Disturbance(["0", "0", "0.2*w*m(t)", "0", "0", "0"], {"n": SmoothNoise()})
    assert str(info.value).startswith("disturbance.tau_d[2]: unknown function `m`")
    assert "n" in str(info.value).split("expected one of")[1]
    with pytest.raises(ConfigError, match=r"disturbance.tau_d\[0\]: unknown name `x`"):
        Disturbance(["x"] + ["0"] * 5)


def test_symbols_are_unique_per_instance():
    a, b = Disturbance.paper(), Disturbance.paper()
    assert not (a.tau_d_sym.free_symbols & b.tau_d_sym.free_symbols)


@pytest.mark.parametrize("make", [Disturbance.paper, _paper_like], ids=["paper", "mixed"])
def test_ad_derivatives_equal_the_sympy_derivatives(make):
    """The AD derivatives the error system uses against SymPy's exact total derivatives,
    lowered to CasADi (an independent computation of the same quantity)."""
    dist = make()
    t, nu, a, b = ca.SX.sym("t"), ca.SX.sym("nu", 6), ca.SX.sym("a", 6), ca.SX.sym("b", 6)
    sym1 = ca.Function("s1", [t, nu, a], [dist._lower(dist.tau_d_dot_sym, (t, nu, a))])
    sym2 = ca.Function("s2", [t, nu, a, b],
                       [dist._lower(dist.tau_d_ddot_sym, (t, nu, a, b))])
    for t0 in (0.3, 4.1, 17.9):
        x, xd, xdd = nu_path(t0)
        np.testing.assert_allclose(np.asarray(dist.tau_d_dot_function(t0, x, xd)),
                                   np.asarray(sym1(t0, x, xd)), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(np.asarray(dist.tau_d_ddot_function(t0, x, xd, xdd)),
                                   np.asarray(sym2(t0, x, xd, xdd)), rtol=1e-12, atol=1e-13)
