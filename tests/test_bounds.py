"""Bounds of Theorem 2 against closed forms (1-DOF toy) and soundness properties.

The toy: M = m I, n = d nu (linear damping), x_d = A sin(w t), every other component 0, no
disturbance. Then J = I along eta_d, nu* = eta_d_dot, f_d = m x_d'' + d x_d' in the x row, and
    zeta1 = sup |f_d'| = A w^2 sqrt(m^2 w^2 + d^2),
    zeta3 = sup |f_d''| = A w^3 sqrt(m^2 w^2 + d^2)
exactly (N_d = f_d_dot with no disturbance does not depend on the errors).
"""

import math

import numpy as np
import pytest
from helpers import A_TOY, D_TOY, M_TOY, PAPER_CONFIG, W_TOY, toy_config

import auvsym
from auvsym.verify import BoundSettings, estimate_bounds

pytestmark = pytest.mark.integration


def exact_toy():
    s = math.sqrt(M_TOY**2 * W_TOY**2 + D_TOY**2)
    return A_TOY * W_TOY**2 * s, A_TOY * W_TOY**3 * s


@pytest.fixture(scope="module")
def toy_bounds():
    problem = auvsym.build_problem(toy_config())
    return problem, estimate_bounds(problem, BoundSettings(samples=2000, multistart=4))


def test_toy_zeta1_zeta3_estimates_converge_and_bounds_lie_above(toy_bounds):
    _, b = toy_bounds
    z1, z3 = exact_toy()
    for name, exact in (("zeta1", z1), ("zeta3", z3)):
        f = b[name]
        assert f.estimate <= exact * (1 + 1e-9), (name, f.estimate, exact)
        assert f.estimate == pytest.approx(exact, rel=1e-6), (name, f.estimate, exact)
        assert f.bound is not None and f.method == "bound"
        assert f.bound >= exact, (name, f.bound, exact)
        assert f.bound <= exact * 1.05, (name, f.bound, exact)


def test_estimates_never_exceed_certified_bounds(toy_bounds):
    _, b = toy_bounds
    for name, f in b.figures.items():
        if f.bound is not None and f.estimate is not None and name != "delta":
            assert f.estimate <= f.bound * (1 + 1e-9), (name, f.estimate, f.bound)
    for group in ("eta_d", "gamma_d"):
        for name, f in b.trajectory_sups[group].items():
            if f["bound"] is not None:
                assert f["estimate"] <= f["bound"] * (1 + 1e-9), (name, f)


def test_toy_closed_forms_for_the_network_figures(toy_bounds):
    problem, b = toy_bounds
    c = problem.controller
    g1 = b.trajectory_sups["gamma_d"]["gamma_d_dot"]["value"]
    assert b["zeta2"].bound == pytest.approx(0.25 * math.sqrt(c.W_B * c.V_B) * g1, rel=1e-12)
    # sup ||gamma_d_dot|| for the sine: sqrt(x_d'^2 + x_d''^2 + x_d'''^2) max at t = 0 or pi/2w
    a, w = A_TOY, W_TOY
    exact_g1 = a * max(math.hypot(w, w**3), w**2)
    assert b.trajectory_sups["gamma_d"]["gamma_d_dot"]["estimate"] == pytest.approx(exact_g1,
                                                                                  rel=1e-6)
    assert g1 >= exact_g1


def test_jbar_at_least_one_and_bounded(toy_bounds):
    _, b = toy_bounds
    assert b["Jbar"].estimate >= 1.0 - 1e-12
    assert b["Jbar"].bound >= b["Jbar"].estimate


def test_f_d_dot_vanishes_along_the_paper_helix():
    """On the helix the desired body velocity is constant, so f_d is constant: N_d = tau_d_dot.

    With the disturbance off, the tool must find sup ||N_d|| = 0 at e = 0 (only f_d_dot)."""
    problem = auvsym.build_problem(PAPER_CONFIG)
    es = problem.error_system
    traj = problem.trajectories[0]
    ts = np.linspace(0, 100, 101)
    jets = traj.evaluate(ts)
    fdd = np.array([np.asarray(es.f_d_function(j)[1]).ravel() for j in jets])
    assert np.abs(fdd).max() < 1e-10


def test_35c_fails_for_the_paper_gains_without_estimates(toy_bounds):
    from auvsym.verify import check

    problem = auvsym.build_problem(PAPER_CONFIG)
    _, b = toy_bounds
    # any bounds: (35c) needs alpha_min > Jbar^2/(4 k_B) >= 1/(4 min k1) = 0.5 > 0.1
    v = check(problem, b)
    c = next(c for c in v.conditions if c.id == "35c")
    assert not c.holds and c.certain
    assert c.lhs == pytest.approx(0.1) and c.rhs > 0.5


def test_region_of_attraction_grows_with_ks():
    from auvsym.verify import check

    problem = auvsym.build_problem(toy_config(gains={"k1": 2.0, "ks": 50.0, "alpha": 3.0,
                                                     "beta": 2.0}))
    b = estimate_bounds(problem, BoundSettings(samples=500, multistart=1, certify=False))
    radii = []
    for ks in (1.0, 10.0, 100.0, 1000.0):
        p2 = problem.with_gains(ks=np.full(6, ks))
        radii.append(check(p2, b).choices["region_of_attraction_radius"])
    assert all(b2 >= b1 for b1, b2 in zip(radii, radii[1:], strict=False))
    assert radii[-1] > radii[0]
