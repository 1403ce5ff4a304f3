"""Soundness of what check-gains calls certified: a "bound" is a promise.

* Over a set of trajectories a bound is the max of the members' bounds, or none (estimate only)
  when one member has none; the estimate is the max of the members' estimates and ``where``
  names the trajectory it was found on. A narrow spike in time that the sampler misses next to
  a calm trajectory must not lose its bound (trajectory sups, gamma_d sups, zeta1..zeta5,
  Jbar, delta).
* (35d): a failure is certain only if it fails already on the estimates.
* Transcendental endpoints: numpy's error against mpmath, far inside the widening assumed by
  ``verify/interval.py``, and the assumption stated in the reports.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from helpers import toy_config

import auvsym
from auvsym.config.schema import rise_section
from auvsym.control import network as nn
from auvsym.model import kinematics as kin
from auvsym.verify import BoundSettings, Figure, check, estimate_bounds
from auvsym.verify import bounds as bd
from auvsym.verify import interval as iv

pytestmark = pytest.mark.integration

T0, WIDTH = 13.37, 0.01  # the spike: a Gaussian bump of width 0.01 s at t = 13.37 s
BUMP = f"exp(-((t-{T0})/{WIDTH})**2)"
# few samples, no compilation: the sampler misses the spike (checked below)
FEW = BoundSettings(samples=20, multistart=2, compile=False, seed=0)


def spike_config(horizon_calm=20.0):
    cfg = toy_config()
    # the spike first: the calm trajectory's larger estimate comes last
    cfg["trajectories"] = [
        {"name": "spike", "eta_d": [f"5*{BUMP}", "0", "0", "0", f"0.5*{BUMP}", "0"],
         "horizon": 20.0},
        {"name": "calm", "eta_d": ["sin(0.8*t)", "0", "0", "0", "0", "0"],
         "horizon": horizon_calm},
    ]
    return cfg


def _true_sups(problem):
    """Lower bounds of the true sups over the set (fine evaluation around the spike): each
    series' largest norm and largest components, over both trajectories."""
    out: dict[str, tuple[float, np.ndarray]] = {}
    for traj in problem.trajectories:
        b = bd.Builder(problem, traj)
        t = np.union1d(np.linspace(0, traj.horizon, 20001),
                       T0 + np.linspace(-8 * WIDTH, 8 * WIDTH, 40001))
        t = t[t <= traj.horizon]
        jet = b.jet
        es = problem.error_system
        fd = es.f_d_function(jet)
        series = {f"eta_d^({k})": jet[:, k] for k in range(5)}
        series |= {"gamma_d": nn.gamma_d(jet), "gamma_d_dot": nn.gamma_d_dot(jet),
                   "gamma_d_ddot": ca.vertcat(0, jet[:, 2], jet[:, 3], jet[:, 4]),
                   # no disturbance: N_d = f_d_dot, N_d_dot = f_d_ddot, whatever the errors
                   "zeta1": fd[1], "zeta3": fd[2]}
        for name, ex in series.items():
            F = ca.Function("F", [b.t, b.p], [ex])
            Y = np.asarray(F.map(t.size)(t[None, :], np.zeros((0, t.size))), dtype=float)
            nrm, comp = float(np.linalg.norm(Y, axis=0).max()), np.abs(Y).max(axis=1)
            prev = out.get(name)
            out[name] = (nrm, comp) if prev is None else (max(prev[0], nrm),
                                                          np.maximum(prev[1], comp))
    return out


@pytest.fixture(scope="module")
def spike():
    problem = auvsym.build_problem(spike_config())
    return problem, estimate_bounds(problem, FEW), _true_sups(problem)


@pytest.mark.slow
def test_the_sampler_misses_the_spike(spike):
    """The scenario of the audit: the estimate over the set comes from the calm trajectory."""
    _, b, true = spike
    f = b.trajectory_sups["eta_d"]["eta_d^(0)"]
    assert f["estimate"] < 2.0 < true["eta_d^(0)"][0] == pytest.approx(math.hypot(5, 0.5)), f
    assert f["where"]["trajectory"] == "calm"


@pytest.mark.slow
def test_trajectory_sups_over_the_set_bound_the_spike(spike):
    _, b, true = spike
    for group in ("eta_d", "gamma_d"):
        for name, f in b.trajectory_sups[group].items():
            assert f["method"] == "bound", (name, f)
            assert f["bound"] >= true[name][0] * (1 - 1e-12), (name, f["bound"], true[name][0])
            assert f["value"] == f["bound"]
            assert f["estimate"] <= f["bound"] * (1 + 1e-12), (name, f)


@pytest.mark.slow
def test_zeta1_zeta3_over_the_set_bound_the_spike(spike):
    _, b, true = spike
    for name in ("zeta1", "zeta3"):
        f = b[name]
        assert f.method == "bound", (name, f)
        assert f.bound >= true[name][0] * (1 - 1e-12), (name, f.bound, true[name][0])
        assert f.estimate <= f.bound
        assert f.components_method == "bound"
        assert np.all(f.components >= true[name][1] * (1 - 1e-12)), (name, f.components)


@pytest.mark.slow
def test_closed_forms_zeta2_zeta4_zeta5_use_sound_sups(spike):
    problem, b, true = spike
    c = problem.controller
    sW, sV = math.sqrt(c.W_B), math.sqrt(c.V_B)
    g0, g1, g2 = (true[k][0] for k in ("gamma_d", "gamma_d_dot", "gamma_d_ddot"))
    d1, d2 = nn.LOGISTIC_D1_MAX, nn.LOGISTIC_D2_MAX
    l1, l2 = float(np.max(np.linalg.eigvalsh(c.Gamma1))), float(np.max(np.linalg.eigvalsh(
        c.Gamma2)))
    at_true = {  # the closed forms (docs/check-gains.md) at the true sups (scalar Gammas)
        "zeta2": d1 * sW * sV * g1,
        "zeta4": d1 * sW * sV * g2 + d2 * sW * c.V_B * g1**2,
        "zeta5": l1 * d1**2 * c.V_B * g1**2 + l2 * d1**2 * c.W_B * g1**2
        + l2 * d2 * d1 * c.W_B * sV * g1**2 * g0,
    }
    for name, lower in at_true.items():
        f = b[name]
        assert f.method == "bound", (name, f)
        assert f.bound >= lower * (1 - 1e-9), (name, f.bound, lower)
        assert f.estimate <= f.bound, (name, f.estimate, f.bound)  # the estimate is attained


@pytest.mark.slow
def test_jbar_and_delta_over_the_set(spike):
    problem, b, _ = spike
    # at the top of the pitch spike with e1 = -0.3 in pitch: theta = 0.8
    traj = problem.trajectories[0]
    eta = np.asarray(traj.jet_function(T0, traj.nominal_vector))[:, 0] + \
        np.array([0, 0, 0, 0, 0.3, 0])
    J = np.asarray(kin.J_function()(eta))
    Ji = np.asarray(kin.J_inv_function()(eta))
    assert b["Jbar"].method == "bound"
    assert b["Jbar"].bound >= max(np.linalg.norm(J, 2), np.linalg.norm(Ji, 2))
    assert b["delta"].bound <= 1 / np.linalg.norm(Ji, 2)
    assert b["Jbar"].estimate <= b["Jbar"].bound


@pytest.mark.slow
def test_a_member_without_a_bound_leaves_the_set_without_one(monkeypatch):
    """Interval arithmetic withheld on one trajectory (the spike, the only one with horizon
    20): no figure over the set may be called certified."""
    real = bd.core.certify

    def withheld(F, blocks, settings, *args, **kwargs):
        if any(bl.name == "t" and bl.box()[1][0] == 20.0 for bl in blocks):
            return bd.Certified(None, None, "withheld by the test")
        return real(F, blocks, settings, *args, **kwargs)

    monkeypatch.setattr(bd.core, "certify", withheld)
    problem = auvsym.build_problem(spike_config(horizon_calm=19.0))
    b = estimate_bounds(problem, FEW)
    for group in ("eta_d", "gamma_d"):
        for name, f in b.trajectory_sups[group].items():
            assert f["method"] == "estimate" and f["bound"] is None, (name, f)
    for name in ("zeta1", "zeta2", "zeta3", "zeta4", "zeta5", "Jbar", "delta"):
        f = b[name]
        assert f.method == "estimate" and f.bound is None, (name, f)
        assert f.components_method != "bound", name


def test_over_set_rule():
    m = [bd.Member("a", 1.0, 3.0, "ia", {"t": 0.0}, np.array([1.0, 0]), np.array([3.0, 1])),
         bd.Member("b", 2.0, 2.5, "ib", {"t": 1.0}, np.array([0.5, 2]), np.array([1.0, 2.5]))]
    f = bd.over_set("x", m)
    assert (f.estimate, f.bound, f.where["trajectory"]) == (2.0, 3.0, "b")
    np.testing.assert_array_equal(f.components, [3.0, 2.5])
    f = bd.over_set("x", [m[0], m[1]._replace(bound=None, components_bound=None)])
    assert f.bound is None and f.method == "estimate" and f.value == 2.0
    np.testing.assert_array_equal(f.components, [1.0, 2.0])
    assert "b" in f.note  # which member lacks a bound


# ---------------------------------------------------------------------- (35d) certainty
@pytest.fixture(scope="module")
def toy_feasible():
    """The toy of tests/test_check_gains.py::test_suggested_gains_hold, with gains for which
    lambda1 > 0 and y(0) fits in the region."""
    amp = 0.1
    cfg = toy_config(amplitude=amp, initial_state={"eta": [0.0] * 6,
                                                   "nu": [amp * 0.8, 0, 0, 0, 0, 0]})
    rise_section(cfg, "network").update(W_B=1e-4, V_B=1e-4, Gamma1=1.0, Gamma2=1.0)
    problem = auvsym.build_problem(cfg)
    b = estimate_bounds(problem, BoundSettings(samples=300, multistart=1, compile=False))
    return problem, b


def _with_figure(b, name, **kw):
    figs = dict(b.figures)
    f = figs[name]
    figs[name] = Figure.combine(name, estimate=kw.get("estimate", f.estimate),
                                bound=kw.get("bound", f.bound), bound_method="test")
    return type(b)(figs, b.curves, b.trajectory_sups, b.assumptions, b.settings)


def _35d(v, cid="35d_V0"):
    return next(c for c in v.conditions if c.id == cid)


# both region tests of (35d): the V(0) test decided on, the paper's set-S test beside it
REGION_TESTS = pytest.mark.parametrize("cid", ["35d_V0", "35d_set_S"])


@REGION_TESTS
def test_35d_lambda1_nonpositive_on_bounds_only_is_not_certain(toy_feasible, cid):
    problem, b = toy_feasible
    alpha = float(problem.gains["alpha"].min())
    # k_s far above what the estimates need (rho^2 / 4 with lambda1 = 1: about 150)
    problem = problem.with_gains(ks=np.full(6, 1e4))
    # zeta5: the bound makes lambda1 <= 0, the estimate leaves lambda1 > 0
    b2 = _with_figure(b, "zeta5", estimate=1e-3, bound=10 * alpha)
    c = _35d(check(problem, b2), cid)
    assert not c.holds and c.rhs == math.inf
    assert not c.certain, c
    # fails already on the estimates (lambda1 <= 0 there too): certain
    b3 = _with_figure(b, "zeta5", estimate=10 * alpha, bound=20 * alpha)
    assert _35d(check(problem, b3), cid).certain


@REGION_TESTS
def test_35d_finite_requirement_from_bounds_is_not_a_certain_failure(toy_feasible, cid):
    problem, b = toy_feasible
    g = problem.gains
    k1, alpha = float(g["k1"].min()), float(g["alpha"].min())
    beta2 = b["zeta5"].value * (1 + 1e-6)
    # a Jbar bound that leaves lambda1 just above 0; the estimate (1) leaves it near 1
    jb = math.sqrt(4 * k1 * (alpha - beta2)) * 0.995
    b2 = _with_figure(b, "Jbar", estimate=1.0, bound=jb)
    need = _35d(check(problem, b2), cid).rhs
    assert math.isfinite(need)
    c = _35d(check(problem.with_gains(ks=np.full(6, 0.99 * need)), b2), cid)
    assert not c.holds and not c.certain, c
    # with both ends at the bound the failure is on the estimates: certain
    b3 = _with_figure(b, "Jbar", estimate=jb, bound=jb)
    c3 = _35d(check(problem.with_gains(ks=np.full(6, 1e-6)), b3), cid)
    assert not c3.holds and c3.certain, c3


# ---------------------------------------------------------------------- library functions
def _signed_log(rng, n, lo_exp, hi_exp):
    return rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(lo_exp, hi_exp, n)


def _pos_log(rng, n, lo_exp, hi_exp):
    return 10.0 ** rng.uniform(lo_exp, hi_exp, n)


def _mix(*parts):
    return np.concatenate(parts)


# name -> (mpmath function, arguments over the range the interval rules use it on)
_REFERENCE = {
    "exp": ("exp", lambda r, n: (_mix(r.uniform(-745, 709, n), _signed_log(r, n, -300, 0)),)),
    "expm1": ("expm1", lambda r, n: (_mix(r.uniform(-40, 709, n), _signed_log(r, n, -300, 0)),)),
    "log": ("log", lambda r, n: (_mix(_pos_log(r, n, -300, 300), 1 + _signed_log(r, n, -15, -1)),)),
    "log1p": ("log1p", lambda r, n: (_mix(_signed_log(r, n, -300, -0.01),
                                          _pos_log(r, n, -2, 300)),)),
    # sin, cos, tan: the rules use numpy below |x| = 1e12 only (beyond: [-1, 1] or a pole)
    "sin": ("sin", lambda r, n: (_mix(_signed_log(r, n, -300, 12), r.uniform(-800, 800, n)),)),
    "cos": ("cos", lambda r, n: (_mix(_signed_log(r, n, -300, 12), r.uniform(-800, 800, n)),)),
    "tan": ("tan", lambda r, n: (_mix(_signed_log(r, n, -300, 12), r.uniform(-800, 800, n)),)),
    "sinh": ("sinh", lambda r, n: (_mix(r.uniform(-710, 710, n), _signed_log(r, n, -300, 0)),)),
    "cosh": ("cosh", lambda r, n: (_mix(r.uniform(-710, 710, n), _signed_log(r, n, -300, 0)),)),
    "tanh": ("tanh", lambda r, n: (_signed_log(r, 2 * n, -300, 1.4),)),
    "atan": ("atan", lambda r, n: (_signed_log(r, 2 * n, -300, 300),)),
    "asin": ("asin", lambda r, n: (_mix(r.uniform(-1, 1, n), 1 - _pos_log(r, n, -16, -1)),)),
    "acos": ("acos", lambda r, n: (_mix(r.uniform(-1, 1, n), 1 - _pos_log(r, n, -16, -1),
                                        -1 + _pos_log(r, n, -16, -1)),)),
    "asinh": ("asinh", lambda r, n: (_signed_log(r, 2 * n, -300, 300),)),
    "acosh": ("acosh", lambda r, n: (1 + _pos_log(r, 2 * n, -15, 300),)),
    "atanh": ("atanh", lambda r, n: (_mix(r.uniform(-1, 1, n), 1 - _pos_log(r, n, -16, -1)),)),
    "erf": ("erf", lambda r, n: (_signed_log(r, 2 * n, -300, 0.8),)),
    "hypot": ("hypot", lambda r, n: (_signed_log(r, 2 * n, -150, 150),
                                     _signed_log(r, 2 * n, -150, 150))),
    "atan2": ("atan2", lambda r, n: (_signed_log(r, 2 * n, -150, 150),
                                     _signed_log(r, 2 * n, -150, 150))),
    # pow on a base >= 0 (and integer exponents, as _int_pow calls it)
    "pow": ("power", lambda r, n: (_mix(_pos_log(r, n, -20, 20), _pos_log(r, n, -3, 3)),
                                   _mix(r.uniform(-12, 12, n), r.integers(-30, 31, n) * 1.0))),
}


def _ulp_error(fn_np, fn_mp, args, mp):
    """max |numpy - exact| / max(eps |exact|, 1e-300) over the arguments (exact by mpmath at
    200 bits): eps |y| >= ulp(y), so this is at least the error in ulp."""
    with np.errstate(all="ignore"):
        y = np.asarray(fn_np(*args), dtype=float)
    worst = 0.0
    for k in range(y.size):
        if not np.isfinite(y[k]) or abs(y[k]) < np.finfo(float).tiny:
            continue  # overflow, underflow: the absolute widening and inf cover those
        exact = fn_mp(*(mp.mpf(float(a[k])) for a in args))
        err = abs(mp.mpf(float(y[k])) - exact)
        scale = max(float(abs(exact)) * np.finfo(float).eps, iv._LIB_ABS)
        worst = max(worst, float(err / scale))
    return worst


def test_numpy_library_functions_far_inside_the_assumed_widening():
    """Every library function the interval rules call (interval.LIBRARY_FUNCTIONS), against
    mpmath on random arguments over the range the rules use it on: the error is far inside
    the assumed 16 ulp, the assumption the reports state."""
    mp = pytest.importorskip("mpmath")
    assert set(_REFERENCE) == set(iv.LIBRARY_FUNCTIONS), "a library function is not measured"
    rng = np.random.default_rng(0)
    assumed = iv._LIB_REL / np.finfo(float).eps
    assert assumed == 16
    measured = {}
    with mp.workprec(200):
        for name, fn in iv.LIBRARY_FUNCTIONS.items():
            mp_name, sample = _REFERENCE[name]
            measured[name] = _ulp_error(fn, getattr(mp, mp_name), sample(rng, 150), mp)
    bad = {k: v for k, v in measured.items() if not v <= assumed / 4}
    assert not bad, f"numpy's error (ulp) not far inside {assumed:g} ulp: {bad}"


@pytest.mark.slow
def test_library_assumption_is_stated_in_every_report(toy_feasible, tmp_path):
    from auvsym.verify import check_gains
    from auvsym.verify import report as rep

    problem, _ = toy_feasible
    res = check_gains(problem, samples=100, multistart=0, suggest=False, compile=False)
    d = res.to_dict()
    needle = "16 ulp"
    assert any(needle in a for a in d["assumptions"]), d["assumptions"]
    assert needle in rep.terminal(d) and needle in rep.markdown(d)
    # estimates only: no interval arithmetic, no such assumption
    res = check_gains(problem, samples=100, multistart=0, suggest=False, compile=False,
                      certify=False)
    assert not any(needle in a for a in res.to_dict()["assumptions"])


def test_lambda1_max_is_the_optimum_of_the_split():
    from auvsym.verify.conditions import best_split, lambda1_max

    rng = np.random.default_rng(3)
    for _ in range(200):
        k1, alpha = 10 ** rng.uniform(-2, 2, 2)
        beta2, jbar = alpha * rng.uniform(0, 1.2), 1 + 10 ** rng.uniform(-3, 1)
        exact = lambda1_max(k1, alpha, beta2, jbar)
        _, numeric = best_split(k1, alpha, beta2, jbar)
        assert exact >= numeric - 1e-12 * max(1.0, abs(numeric))
        assert exact == pytest.approx(numeric, rel=1e-6, abs=1e-9) or exact <= 0
