"""Actuator feasibility in check-gains (verify/actuation.py): the attainable wrench set of the
thrust box, the feedforward the trajectory set needs, and whether it is attainable."""

import itertools
import json

import numpy as np
import pytest
import yaml
from helpers import EXAMPLES, PAPER_CONFIG
from scipy.optimize import lsq_linear

import auvsym
from auvsym.config.schema import rise_section
from auvsym.model.actuation import allocation_matrix_of, thrusters_of
from auvsym.model.vehicles import load_vehicle
from auvsym.verify import check_gains
from auvsym.verify import report as rep
from auvsym.verify.actuation import (
    NO_THRUSTERS,
    WRENCH_AXES,
    actuator_feasibility,
    attainable_range,
    utilisation,
)

pytestmark = pytest.mark.integration

SAMPLES = 400


def _config(eta_d=("0.5*sin(w*t)", "0", "0", "0", "0", "0"), w=(0.05, 0.1), disturbance=None,
            horizon=60.0):
    d = yaml.safe_load((PAPER_CONFIG).read_text())
    d["vehicle"] = "bluerov2_heavy"
    d["trajectories"] = [{"name": "surge", "eta_d": list(eta_d), "horizon": horizon,
                          "parameters": {"w": list(w)}}]
    d["disturbance"] = disturbance or {"model": "none"}
    d["controller"]["settings"]["gains"] = {"k1": 2, "ks": 300, "alpha": 2, "beta": 2}
    rise_section(d, "network").update(Gamma1=10, Gamma2=1, W_B=1e4, V_B=1e3)
    d["initial_state"] = {"eta": [0, 0, 0, 0, 0, 0], "nu": [0, 0, 0, 0, 0, 0]}
    return d


def _feasibility(d, **kw):
    return actuator_feasibility(auvsym.build_problem(d), samples=SAMPLES, **kw)


# ------------------------------------------------------------------ the attainable set
def test_per_axis_range_is_the_hull_of_the_thrust_box_vertices():
    T = thrusters_of(load_vehicle("bluerov2_heavy"))
    B = T.allocation_matrix
    assert B.shape == (6, 8)
    V = np.array(list(itertools.product(*zip(T.u_min, T.u_max, strict=True)))).T  # (8, 256)
    W = B @ V
    lo, hi = attainable_range(B, T.u_min, T.u_max)
    np.testing.assert_allclose(lo, W.min(axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(hi, W.max(axis=1), rtol=0, atol=1e-12)
    # the figures of docs/vehicles/bluerov2_heavy.md
    np.testing.assert_allclose(hi[[0, 1, 2, 5]], [129.68, 129.68, 160.8, 34.63], atol=0.01)
    assert lo[2] == pytest.approx(-206.0)
    # asymmetric random limits and a random B: still the vertex hull
    rng = np.random.default_rng(3)
    B2 = rng.normal(size=(6, 8))
    a = -rng.uniform(1, 50, 8)
    b = rng.uniform(1, 50, 8)
    W2 = B2 @ np.array(list(itertools.product(*zip(a, b, strict=True)))).T
    lo2, hi2 = attainable_range(B2, a, b)
    np.testing.assert_allclose(lo2, W2.min(axis=1), atol=1e-9)
    np.testing.assert_allclose(hi2, W2.max(axis=1), atol=1e-9)


def test_utilisation_uses_the_limit_on_the_side_used():
    u = np.array([51.5, -40.2, 0.0, 10.3, -20.1])
    r = utilisation(u, np.full(5, -40.2), np.full(5, 51.5))
    np.testing.assert_allclose(r, [1, 1, 0, 0.2, 0.5])


# ------------------------------------------------------------------ the verdicts
def test_slow_trajectory_is_feasible_and_the_needed_sup_is_right():
    f = _feasibility(_config())
    assert f.has_thrusters and f.verdict == "feasible" and f.feasible
    assert f.attainable_as_vectors and f.worst_residual == 0.0
    assert 0 < f.max_utilisation < 0.05
    assert np.all(f.margin > 0) and np.all(f.margin_ratio > 0.9)
    # independent: X = M11 x_ddot + (d_l + d_q |u|) u on a fine grid (no disturbance, J = I)
    t = np.linspace(0, 60, 20001)[:, None]
    w = np.linspace(0.05, 0.1, 51)[None, :]
    u, a = 0.5 * w * np.cos(w * t), -0.5 * w**2 * np.sin(w * t)
    X = 19.86 * a + 13.7 * u + 141.0 * u * np.abs(u)
    assert f.needed_max[0] == pytest.approx(X.max(), rel=1e-4)
    assert f.needed_min[0] == pytest.approx(X.min(), rel=1e-4)
    assert f.needed_sup[2] == pytest.approx(132.57 - 131.588, rel=1e-3)  # W - B, upwards
    assert f.needed_min[2] < 0
    assert f.margin[0] == pytest.approx(min(129.6834 - X.max(), X.min() + 129.6834), abs=1e-2)


def test_sped_up_trajectory_is_infeasible_in_surge():
    f = _feasibility(_config(w=(0.05, 4.0)))
    assert f.verdict == "infeasible" and not f.attainable_as_vectors
    assert f.where["axis"] == "X" and f.where["reason"] == "per-axis range"
    assert f.where["p"][0] == pytest.approx(4.0, abs=1e-6)  # the fastest in the box
    assert f.margin[0] < 0 and np.all(f.margin[1:] > 0)
    assert f.needed_sup[0] > 500  # 141 (0.5 * 4)^2 alone is 564 N
    assert "X" in f.message and "`surge`" in f.message and f.worst_residual > 0


def test_big_constant_yaw_disturbance_is_infeasible_in_yaw():
    d = _config(disturbance={"model": "expression", "tau_d": [0, 0, 0, 0, 0, 50]})
    f = _feasibility(d)
    assert f.verdict == "infeasible" and f.where["axis"] == "N"
    assert f.needed_sup[5] == pytest.approx(50.0)
    assert f.margin[5] == pytest.approx(34.6255 - 50.0, abs=1e-3)
    assert np.all(np.delete(f.margin, 5) > 0)


def test_every_axis_in_range_yet_not_attainable_as_a_vector():
    """120 N surge and 30 N m yaw are each within range but share the horizontal thrusters."""
    d = _config(eta_d=["0"] * 6, disturbance={"model": "expression",
                                               "tau_d": [120, 0, 0, 0, 0, 30]})
    f = _feasibility(d)
    assert np.all(f.margin > 0)
    assert f.verdict == "infeasible" and not f.attainable_as_vectors
    assert f.where["reason"] == "as a vector"
    # independent: bounded least squares (BVLS) leaves the same residual
    T = thrusters_of(load_vehicle("bluerov2_heavy"))
    tau = np.array(f.where["tau_needed"])
    ls = lsq_linear(T.allocation_matrix, tau, bounds=(T.u_min, T.u_max), method="bvls")
    assert np.linalg.norm(ls.fun) > 1.0
    assert f.worst_residual == pytest.approx(np.linalg.norm(ls.fun), rel=1e-4)


def test_paper_config_has_no_thrusters(paper_config_dict):
    problem = auvsym.build_problem(paper_config_dict)
    assert allocation_matrix_of(problem.vehicle) is None
    d = actuator_feasibility(problem).to_dict()
    assert d["has_thrusters"] is False and d["attainable"] is None
    assert d["message"] == NO_THRUSTERS
    json.dumps(d, allow_nan=False)
    text = rep.terminal({"actuation": d, **_minimal_report()})
    assert NO_THRUSTERS in text


# ------------------------------------------------------------------ in check-gains
@pytest.mark.slow
def test_check_gains_reports_actuation_beside_the_conditions():
    problem = auvsym.build_problem(_config())
    res = check_gains(problem, samples=200, multistart=1, certify=False, suggest=False,
                      compile=False)
    d = res.to_dict()
    a = d["actuation"]
    for key in ("has_thrusters", "attainable", "needed_sup", "needed_method", "margin",
                "margin_ratio", "attainable_as_vectors", "worst_residual", "max_utilisation",
                "where", "note"):
        assert key in a
    assert a["has_thrusters"] and a["attainable_as_vectors"] and a["verdict"] == "feasible"
    assert len(a["attainable"]["min"]) == len(a["needed_sup"]) == len(a["margin"]) == 6
    assert a["needed_method"].startswith("estimate (sampled")
    assert "necessary condition" in a["note"]
    assert all(c["id"] != "actuation" for c in d["conditions"])
    json.dumps(d, allow_nan=False, default=rep._default)
    text = rep.terminal(d, res.registry)
    assert "Actuator feasibility" in text and "actuation: feasible" in text
    assert all(ax in text for ax in WRENCH_AXES)
    md = rep.markdown(d, res.registry)
    assert "## Actuator feasibility" in md and "**feasible:" in md
    # a result without the section (an older JSON) still renders
    d.pop("actuation")
    assert "Actuator feasibility" not in rep.terminal(d, res.registry)


def _minimal_report() -> dict:
    return {"config": "x.yaml", "verdict": "fails", "certain": True, "decided_on": "euclidean",
            "bounds": {"trajectory": {"eta_d": {}, "gamma_d": {}, "growing": {}}},
            "conditions": [], "per_axis": [],
            "choices": {k: 0.0 for k in ("k_B", "beta2", "lambda1",
                                         "region_of_attraction_radius", "s_required")},
            "y0": {"z0_norm": 0, "P0": 0, "Q0_bound": 0, "y0_norm": 0},
            "suggested": {"margin": 1.05, "alpha": 1, "beta": 1, "ks": 1, "alpha_infimum": 1},
            "assumptions": [], "notes": []}


def test_unsolved_wrenches_leave_the_answer_undetermined():
    """Wrenches that fail the minimum-norm screen but are not handed to the QP may be
    unattainable: the verdict is `undetermined`, never `feasible` (found by a review: it said
    feasible); solving them all gives a definite answer."""
    import copy

    import yaml

    import auvsym
    from auvsym.verify.actuation import actuator_feasibility

    d = yaml.safe_load((EXAMPLES["bluerov2_heavy"]).read_text())
    e = copy.deepcopy(d)
    k = 2.9  # the survey 2.9 times faster: some wrenches beyond the minimum-norm allocation
    e["trajectories"][0]["eta_d"][0:2] = [f"1.5*sin({k}*t/6)", f"1.5*(1 - cos({k}*t/6))"]
    pb = auvsym.build_problem(e)
    few = actuator_feasibility(pb, samples=400, qp_samples=0).to_dict()
    assert few["counts"]["unchecked"] > 0
    assert few["verdict"] == "undetermined" and few["attainable_as_vectors"] is False
    every = actuator_feasibility(pb, samples=400, qp_samples=1000).to_dict()
    assert every["counts"]["unchecked"] == 0 and every["verdict"] in ("feasible", "infeasible")
