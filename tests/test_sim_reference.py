"""The CasADi closed loop against the independent numpy + solve_ivp one (disturbance off)."""

import copy

import numpy as np
import pytest
import yaml
from helpers import PAPER_CONFIG

import auvsym
from auvsym.sim import simulate
from auvsym.sim.reference_numpy import NumpyClosedLoop, solve_reference

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def problem_no_disturbance():
    data = yaml.safe_load(PAPER_CONFIG.read_text())
    data = copy.deepcopy(data)
    data["disturbance"] = {"model": "none"}
    return auvsym.build_problem(data)


def test_rhs_agrees_pointwise(problem_no_disturbance):
    """Same x_dot at random states: every formula was rewritten, so this is a real check."""
    pb = problem_no_disturbance
    ref = NumpyClosedLoop(pb)
    f = pb.closed_loop_function(0)
    p = pb.parameter_vector(0)
    rng = np.random.default_rng(3)
    for t in (0.0, 3.3, 41.0):
        x = ref.x0 + np.r_[0.1 * rng.standard_normal(12), rng.standard_normal(137)]
        a = ref.rhs(t, x)
        b = np.asarray(f(t, x, p)[0]).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())


@pytest.mark.slow
def test_short_run_agrees_with_solve_ivp(problem_no_disturbance):
    pb = problem_no_disturbance
    cas = simulate(pb, horizon=2.0, rtol=1e-10, atol=1e-12, compile=False)
    t, X, _, sol = solve_reference(pb, 2.0, rtol=1e-10, atol=1e-12)
    assert sol.status == 0 and cas.success
    np.testing.assert_allclose(t, cas.t, atol=1e-12)
    diff = np.abs(X[:, :12] - cas.x[:, :12]).max()
    assert diff < 1e-7, f"plant states differ by {diff:.3g}"
    scale = np.abs(cas.x).max()
    assert np.abs(X - cas.x).max() < 1e-6 * scale
