"""auvsym.sim: the closed loop on CVODES / IDAS / sampled data, convergence and agreement."""


import numpy as np
import pytest
from helpers import PAPER_CONFIG

import auvsym
from auvsym.errors import ConfigError
from auvsym.sim import DiagnosedLoop, simulate
from auvsym.sim.reference_numpy import NumpyClosedLoop
from auvsym.sim.validate import E1_THRESHOLD, FINAL_WINDOW

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module", autouse=True)
def _cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("AUVSYM_CACHE", str(tmp_path_factory.getbasetemp() / "auvsym-cache"))
        yield


@pytest.fixture(scope="module")
def problem():
    return auvsym.build_problem(PAPER_CONFIG)


def _e1(problem, res):
    jet = problem.trajectories[0].evaluate(res.t)
    return jet[:, :, 0] - res.x[:, :6]


def test_closed_loop_forms_agree_at_a_point(problem):
    """The ODE equals the independent numpy closed loop (sim/reference_numpy.py, every formula
    rewritten, the paper's disturbance included); the IDAS residual vanishes at z = nu_dot of
    that numpy ODE and its differential part is the same right-hand side."""
    cl = DiagnosedLoop(problem)
    assert cl.n_x == 149
    ref = NumpyClosedLoop(problem)
    rng = np.random.default_rng(1)
    x = cl.x0 + 0.01 * rng.standard_normal(cl.n_x)
    want = ref.rhs(0.7, x)
    ode = np.asarray(cl.ode(0.7, x, cl.p)).ravel()
    np.testing.assert_allclose(ode, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    dae_ode, alg = cl.dae(0.7, x, want[6:12], cl.p)
    np.testing.assert_allclose(np.asarray(alg).ravel(), 0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(dae_ode).ravel(), want, rtol=1e-9,
                               atol=1e-9 * np.abs(want).max())
    # a wrong nu_dot leaves a residual: the algebraic part does check z
    _, alg_off = cl.dae(0.7, x, want[6:12] + 1e-3, cl.p)
    assert np.abs(np.asarray(alg_off)).max() > 1e-6


@pytest.mark.needs_cc
def test_continuous_converges_under_tolerance_refinement(problem):
    ref = simulate(problem, horizon=5.0, rtol=1e-11, atol=1e-13)
    assert ref.success and ref.compiled
    errs = {}
    for rtol in (1e-4, 1e-6, 1e-9):
        res = simulate(problem, horizon=5.0, rtol=rtol, atol=rtol * 1e-2)
        errs[rtol] = float(np.abs(res.x[:, :12] - ref.x[:, :12]).max())
        assert errs[rtol] <= 1e3 * rtol, f"rtol {rtol:g}: plant error {errs[rtol]:.3g}"
    assert errs[1e-9] < errs[1e-4] / 100, errs


@pytest.mark.needs_cc
def test_compiled_and_vm_give_the_same_run(problem):
    a = simulate(problem, horizon=3.0)
    b = simulate(problem, horizon=3.0, compile=False)
    assert a.compiled and not b.compiled
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-9)


@pytest.mark.needs_cc
def test_cvodes_and_idas_agree(problem):
    a = simulate(problem, horizon=2.0, rtol=1e-8, atol=1e-10)
    b = simulate(problem, horizon=2.0, integrator="idas", rtol=1e-8, atol=1e-10)
    assert a.success and b.success and b.integrator == "idas"
    diff = np.abs(a.x[:, :12] - b.x[:, :12]).max()
    assert diff < 1e-6, f"CVODES vs IDAS plant states differ by {diff:.3g}"
    bdf = simulate(problem, horizon=2.0, method="bdf", rtol=1e-8, atol=1e-10)
    assert np.abs(bdf.x[:, :12] - a.x[:, :12]).max() < 1e-6


@pytest.mark.slow
def test_sampled_approaches_continuous(problem):
    cont = simulate(problem, horizon=2.0, rtol=1e-10, atol=1e-12, compile=False)
    errs = []
    for rate in (100.0, 400.0, 1600.0):
        s = simulate(problem, horizon=2.0, mode="sampled", rate=rate, compile=False)
        assert s.success and s.t.shape == cont.t.shape
        np.testing.assert_allclose(s.t, cont.t, atol=1e-12)
        errs.append(float(np.abs(s.x[:, :12] - cont.x[:, :12]).max()))
    # explicit Euler in the controller: first order in the sample period (4x rate -> ~4x)
    assert errs[1] < errs[0] / 2.5 and errs[2] < errs[1] / 2.5, errs
    assert errs[2] < 1e-3, errs


@pytest.mark.needs_cc
def test_sampled_compiled_matches_vm(problem):
    a = simulate(problem, horizon=1.0, mode="sampled", rate=500.0)
    b = simulate(problem, horizon=1.0, mode="sampled", rate=500.0, compile=False)
    assert a.compiled and not b.compiled
    np.testing.assert_allclose(a.x, b.x, rtol=1e-10, atol=1e-10)


@pytest.mark.slow
@pytest.mark.needs_cc
def test_paper_gains_drive_e1_to_zero(problem):
    """With the paper's gains the 100 s run settles: final-window max |e1_i| <= threshold."""
    res = simulate(problem)
    assert res.success and res.t[-1] == pytest.approx(100.0)
    e1 = _e1(problem, res)
    final = np.abs(e1[res.t >= (1 - FINAL_WINDOW) * 100.0]).max()
    transient = np.abs(e1).max()
    assert final <= E1_THRESHOLD, f"final-window max |e1| = {final:.3g}"
    assert transient > 50 * E1_THRESHOLD, "the run should start with a visible transient"


def test_impossible_tolerance_is_reported_not_raised(problem):
    res = simulate(problem, horizon=1.0, rtol=1e-30, atol=1e-30, compile=False)
    assert not res.success
    assert "t = 0" in res.message and "Try" in res.message
    assert res.t.shape == (1,) and res.x.shape == (1, 149)


def test_bad_options_are_config_errors(problem):
    with pytest.raises(ConfigError, match="mode"):
        simulate(problem, mode="hybrid")
    with pytest.raises(ConfigError, match="integrator"):
        simulate(problem, integrator="rk4")
    with pytest.raises(ConfigError, match="rtol"):
        simulate(problem, rtol=-1.0)
    with pytest.raises(ConfigError, match="idas"):
        simulate(problem, integrator="idas", method="adams")


def test_idas_report_names_the_wasted_effort():
    from auvsym.sim.integrate import idas_report

    line = idas_report({"nsteps": 3228, "netfails": 723, "nlinsetups": 1753}, 8.3)
    assert "3228 steps" in line and "723 error-test failures" in line
    assert "1753 Jacobian setups" in line and "cvodes" in line
    assert idas_report({"nsteps": 100, "netfails": 10, "nlinsetups": 25}, 0.1) == ""
    assert idas_report({"nsteps": 100, "netfails": 11, "nlinsetups": 0}, 0.1) != ""
    assert idas_report({"nsteps": 100, "netfails": 0, "nlinsetups": 26}, 0.1) != ""
    assert idas_report({}, 0.0) == ""


@pytest.mark.needs_cc
def test_idas_runs_warn_exactly_when_the_statistics_say_so(problem):
    import warnings

    from auvsym.sim.integrate import IDAS_OPTIONS, IntegratorWarning, idas_report

    assert IDAS_OPTIONS["suppress_algebraic"] and IDAS_OPTIONS["calc_ic"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = simulate(problem, horizon=5.0, integrator="idas")
    ours = [w for w in caught if issubclass(w.category, IntegratorWarning)]
    want = idas_report(res.stats, res.integrate_seconds)
    assert res.success and res.stats["nsteps"] > 0
    assert len(ours) == (1 if want else 0)
    if ours:
        assert f"{res.stats['nsteps']} steps" in str(ours[0].message)


def test_shared_sinusoids_rewrite_keeps_the_values(problem):
    """The sampled step's sinusoids of t, rebuilt over one sin / cos per frequency, against the
    same graph without the rewrite (the independent evaluation) at random points."""
    import casadi as ca

    from auvsym.closed_loop import _shared_sinusoids

    cl = DiagnosedLoop(problem, 0)
    t, x, p = cl.symbols()
    eta, nu, x_c, _, p_c = cl.split(x, p)
    tau, x_c_next, _, _ = problem.controller.step(1e-3)(eta, nu, cl.jet(t, p), x_c, p_c)
    plant = problem.plant.rk4_step(t, cl.state_layout.get(x, "plant"), tau, 1e-3)
    raw = ca.Function("raw", [x, t, p], [ca.vertcat(plant, x_c_next), tau])
    new = _shared_sinusoids(raw, 1)

    def count(f, op):
        return sum(f.instruction_id(k) == op for k in range(f.n_instructions()))

    assert count(new, ca.OP_TAN) == 0 < count(raw, ca.OP_TAN)
    assert count(new, ca.OP_SIN) < count(raw, ca.OP_SIN) - 15
    rng = np.random.default_rng(5)
    for tt in (0.0, 0.37, 12.5, 99.999):
        xx = cl.x0 + rng.normal(0, 0.05, cl.n_x)
        for a, b in zip(new(xx, tt, cl.p), raw(xx, tt, cl.p), strict=True):
            a, b = np.asarray(a), np.asarray(b)
            assert np.abs(a - b).max() <= 1e-14 * np.abs(b).max()
    # sin(w t + o) with several offsets of one frequency, and cos, against numpy
    s = ca.SX.sym("s")
    y = ca.SX.sym("y")
    g = ca.Function("g", [y, s], [ca.vertcat(ca.sin(3 * (s + 0.25) + 1), ca.cos(3 * s - 2) * y,
                                             ca.sin(3 * s), ca.tan(y), ca.sin(s * y))])
    h = _shared_sinusoids(g, 1)
    assert count(h, ca.OP_SIN) + count(h, ca.OP_COS) == 5  # sin, cos of 3 s + 1.75; of y; sin(s y)
    for sv in (0.0, 1.7, 40.0):
        want = [np.sin(3 * (sv + 0.25) + 1), np.cos(3 * sv - 2) * 0.3, np.sin(3 * sv),
                np.tan(0.3), np.sin(sv * 0.3)]
        np.testing.assert_allclose(np.asarray(h(0.3, sv)).ravel(), want, rtol=1e-13, atol=1e-14)
