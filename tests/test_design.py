"""auvsym design and the certified rho on a case with closed forms: a decoupled linear vehicle
(M = 2 I, D = 3 I, tests/data/toy_linear.yaml) holding a constant pose, no disturbance.

There gamma_d_dot = 0, so zeta2 = zeta4 = zeta5 = 0 and the update-law terms of N_tilde vanish;
f_d = 0, so zeta1 = zeta3 = 0; and h(z) = S_dot + e2 is, to first order in z,
A z with (scalar k1, alpha; J = I at zero attitude)

    A = [k1^2 (k1 M - D),  -k1^2 M + k1 D - alpha ((k1 + alpha) M - D) + I,  (k1 + alpha) M - D]

(derivation in docs/theorem-in-practice.md), so rho(s) -> ||A||_2 as s -> 0. The design
search decides (35d) on s_req = sqrt(V(y(0), 0) / lambda_U1), lambda_U1 = min(1, m_low) / 2;
its lower bound is ||e1(0)|| / sqrt(2 lambda_U1) when eta_d_dot(0) = 0 and nu(0) = 0 (k1 = 0
makes e2(0) = 0 and r(0) = 0).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import D_TOY, DATA, EXAMPLES, M_TOY, PAPER_CONFIG

import auvsym
from auvsym.cli.main import main as cli_main
from auvsym.verify.bounds import BoundSettings
from auvsym.verify.conditions import REPORTED_ONLY
from auvsym.verify.registry import estimate_bounds

pytestmark = pytest.mark.e2e

K1, ALPHA = 1.0, 2.0


def hold_config(eta0, R_op=0.3, **over) -> dict:
    cfg = {
        "vehicle": str(DATA / "toy_linear.yaml"),
        "trajectories": [{"name": "hold", "eta_d": ["0"] * 6, "horizon": 10.0}],
        "disturbance": {"model": "none"},
        "controller": {"type": "rise_nn", "settings": {
            "gains": {"k1": K1, "ks": 50.0, "alpha": ALPHA, "beta": 1.0},
            "network": {"hidden": 2, "Gamma1": 1.0, "Gamma2": 1.0, "W_B": 0.01, "V_B": 0.01,
                        "W_hat0": {"kind": "zeros"}, "V_hat0": {"kind": "zeros"}}}},
        "initial_state": {"eta": list(map(float, eta0))},
        "region": {"R_op": R_op, "r_dot_max": 1.0},
        "estimation": {"samples": 2000, "seed": 0, "multistart": 4},
        "simulation": {"horizon": 10.0},
    }
    cfg.update(over)
    return cfg


def write(tmp_path: Path, cfg: dict, name="cfg.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(cfg))
    return p


def closed_form_A(k1=K1, alpha=ALPHA, m=M_TOY, d=D_TOY) -> np.ndarray:
    M, D, identity = m * np.eye(6), d * np.eye(6), np.eye(6)
    return np.hstack([k1**2 * (k1 * M - D),
                      -k1**2 * M + k1 * D - alpha * ((k1 + alpha) * M - D) + identity,
                      (k1 + alpha) * M - D])


@pytest.mark.slow  # fast representative: tests/test_rho.py's closed-form tightness test
def test_rho_bound_and_estimate_approach_the_closed_form_at_small_radii():
    problem = auvsym.build_problem(hold_config([0] * 6, R_op=6e-4))
    b = estimate_bounds(problem, BoundSettings(samples=3000, multistart=4))
    curve = b.curves["rho"]
    a2 = np.linalg.norm(closed_form_A(), 2)
    assert curve.certified and curve.method == "bound"
    # the smallest radius is 1e-4: second-order terms are of relative size ~1e-3 there
    assert a2 * (1 - 1e-3) <= curve.bound[0] <= a2 * 1.02, (curve.bound[0], a2)
    assert 0.97 * a2 <= curve.estimate[0] <= curve.bound[0] * (1 + 1e-12)
    assert np.all(np.diff(curve.bound) >= 0) and np.all(curve.estimate <= curve.bound)


@pytest.mark.slow
def test_rho_bound_lies_above_the_attained_ratio_on_a_moving_trajectory():
    """A trajectory with NN terms (g1 > 0): the bound is at least every ratio we can attain,
    checked on fresh random points of the ball (not the estimator's own samples)."""
    cfg = hold_config([0] * 6, R_op=0.05)
    cfg["trajectories"] = [{"name": "sine", "eta_d": ["0.2*sin(0.5*t)", "0", "0", "0", "0",
                                                      "0.1*sin(0.3*t)"], "horizon": 10.0}]
    problem = auvsym.build_problem(cfg)
    b = estimate_bounds(problem, BoundSettings(samples=2000, multistart=2))
    curve = b.curves["rho"]
    assert curve.certified
    es, c = problem.error_system, problem.controller
    traj = problem.trajectories[0]
    rng = np.random.default_rng(7)
    g = problem.gain_vector
    worst = 0.0
    for _ in range(300):
        t = rng.uniform(0, traj.horizon)
        jet = np.asarray(traj.jet_function(t, traj.nominal_vector))
        z = rng.normal(size=18)
        z *= curve.s[-1] * rng.random() / np.linalg.norm(z)
        W = rng.normal(size=c.W_shape)
        W *= math.sqrt(c.W_B) / np.linalg.norm(W)
        V = rng.normal(size=c.V_shape)
        V *= math.sqrt(c.V_B) / np.linalg.norm(V)
        Nt = np.asarray(es.N_tilde_function(z[:6], z[6:12], z[12:], W, V, jet, g)).ravel()
        worst = max(worst, np.linalg.norm(Nt) / np.linalg.norm(z))
    assert worst <= curve.bound[-1]


def factor_toy() -> float:
    """s_req >= ||e1(0)|| times this: 1 / sqrt(2 lambda_U1), lambda_U1 = min(1, m_low) / 2."""
    return 1.0 / math.sqrt(min(1.0, M_TOY))


def test_design_proves_infeasibility_with_the_closed_form_lower_bound(tmp_path):
    eta0 = [1.2, 1.6, 0, 0, 0, 0]  # ||e1(0)|| = 2; factor = 1 for M = 2 I
    cfg = write(tmp_path, hold_config(eta0))
    out = tmp_path / "d.json"
    code = cli_main(["design", str(cfg), "--write-config", str(tmp_path / "w.yaml"),
                     "--json", str(out), "--quiet"])
    d = json.loads(out.read_text())
    assert code == 1 and d["feasible"] is False and d["exhaustive"] is True
    assert d["blocking"] == "35d_V0"
    assert d["lambda_U1"] == 0.5
    piece = d["searched"]["lower_bound_pieces"][0]
    assert piece["e2_least_norm"] == pytest.approx(0.0, abs=1e-12)
    assert piece["rMr_least"] == pytest.approx(0.0, abs=1e-12)
    assert d["lower_bound"] == pytest.approx(2.0 * factor_toy(), rel=1e-12)
    assert d["limit"] == pytest.approx(math.acos(1e-3), rel=1e-9)  # theta_d = 0
    assert 2.0 * factor_toy() >= d["limit"]
    assert not (tmp_path / "w.yaml").exists()


@pytest.mark.slow
def test_design_finds_a_config_that_check_gains_certifies(tmp_path):
    eta0 = [0.002, 0, 0, 0, 0, 0]
    cfg = write(tmp_path, hold_config(eta0))
    target = tmp_path / "sub" / "certified.yaml"
    out = tmp_path / "d.json"
    code = cli_main(["design", str(cfg), "--write-config", str(target), "--json", str(out),
                     "--quiet", "--k1", "1", "--lambda1-fractions", "0.5"])
    d = json.loads(out.read_text())
    assert code == 0 and d["feasible"] is True, d["message"]
    assert d["check"]["verdict"] == "holds" and d["check"]["certain"] is True
    # the written file, checked again from scratch by the real command
    js = tmp_path / "check.json"
    assert cli_main(["check-gains", str(target), "--json", str(js), "--quiet"]) == 0
    chk = json.loads(js.read_text())
    assert chk["verdict"] == "holds" and chk["certain"] is True
    assert chk["bounds"]["rho"]["method"] == "bound"
    ch = d["chosen"]
    # (35d) as the theorem states it: s_req below the region-of-attraction radius and R_op
    assert ch["s_required"] <= chk["choices"]["region_of_attraction_radius"]
    assert chk["choices"]["s_required"] <= ch["R_op"]
    # the lower bound of any design is below what was found
    assert d["searched"]["s_required_lower_bound"] <= chk["choices"]["s_required"]


def test_design_on_the_paper_config_is_blocked_by_the_initial_velocity_error(tmp_path):
    """The paper starts on the trajectory's position (e1(0) = 0), level, at rest, with
    W_hat(0) = 0 and no disturbance at rest: e2(0) = J(0)^-1 eta_d_dot(0) = eta_d_dot(0) = u
    whatever k1, and r(0) = e2_dot(0) + alpha e2(0) = p + (k1 + alpha) u with p =
    eta_d_ddot(0) - nu_dot(0), M nu_dot(0) = -n(0, eta(0)) (tau(0) = 0). So V(y(0), 0) >=
    ||u||^2 / 2 + min_{c >= 0} (p + c u)^T M (p + c u) / 2, in closed form here (c* = max(0,
    -p^T M u / u^T M u)), and s_req = sqrt(V(y(0), 0) / lambda_U1) is above the pitch limit."""
    cfg = PAPER_CONFIG
    out = tmp_path / "d.json"
    code = cli_main(["design", str(cfg), "--write-config", str(tmp_path / "w.yaml"),
                     "--json", str(out), "--quiet"])
    d = json.loads(out.read_text())
    problem = auvsym.build_problem(cfg)
    ev = np.linalg.eigvalsh(problem.vehicle.M)
    lam_U1 = min(1, ev.min()) / 2
    traj = problem.trajectories[0]
    h = 1e-6
    pos = [np.asarray(traj.jet_function(t, traj.nominal_vector))[:, 0] for t in (h, 2 * h)]
    eta_d_dot0 = (4 * pos[0] - pos[1] - 3 * np.asarray(
        traj.jet_function(0.0, traj.nominal_vector))[:, 0]) / (2 * h)
    eta_d0 = np.asarray(traj.jet_function(0.0, traj.nominal_vector))[:, 0]
    # on the trajectory's position, zero attitude (J(eta(0)) = I), at rest
    assert np.allclose(problem.eta0, eta_d0) and np.allclose(problem.eta0[3:], 0)
    assert np.allclose(problem.nu0, 0) and np.all(problem.W_hat0 == 0)
    # (46): eta_d = [2 sin(t/10), 2 cos(t/10), t/20, 0, 0, -t/10]
    assert eta_d_dot0 == pytest.approx([0.2, 0, 0.05, 0, 0, -0.1], abs=1e-8)
    u = np.array([0.2, 0, 0.05, 0, 0, -0.1])
    eta_d_ddot0 = np.array([0, -0.02, 0, 0, 0, 0])
    M = np.asarray(problem.vehicle.M, float)
    p = eta_d_ddot0 - np.linalg.solve(M, -np.asarray(problem.vehicle.n(np.zeros(6),
                                                                        problem.eta0)).ravel())
    c = max(0.0, -(p @ M @ u) / (u @ M @ u))
    rMr = (p + c * u) @ M @ (p + c * u)
    V_low = u @ u / 2 + rMr / 2
    assert code == 1 and d["exhaustive"] is True and d["blocking"] == "35d_V0"
    assert d["lower_bound"] == pytest.approx(math.sqrt(V_low / lam_U1), rel=1e-6)
    assert d["lower_bound"] > d["limit"]
    # ||e2(0)|| alone no longer blocks it (the paper's set S did, through max(m_high/2, 1))
    assert np.linalg.norm(u) / math.sqrt(2 * lam_U1) < d["limit"]


@pytest.mark.slow
def test_the_shipped_certified_example_holds_with_certainty(tmp_path):
    """examples/linear_hold_certified.yaml is `auvsym design examples/linear_hold.yaml`'s
    answer: check-gains certifies every condition (exit 0, certain), rho included."""
    js = tmp_path / "c.json"
    cfg = EXAMPLES["linear_hold_certified"]
    assert cli_main(["check-gains", str(cfg), "--json", str(js), "--quiet"]) == 0
    d = json.loads(js.read_text())
    assert d["verdict"] == "holds" and d["certain"] is True
    assert all(c["holds"] and c["certain"] for c in d["conditions"]
               if c["id"] not in REPORTED_ONLY)
    assert d["bounds"]["rho"]["method"] == "bound"
    assert d["choices"]["s_required"] < d["choices"]["region_of_attraction_radius"]


@pytest.mark.parametrize("argv, key", [
    (["--lambda1-fractions", "1.5"], "--lambda1-fractions"),
    (["--k1", "0,1"], "--k1"),
    (["--samples", "5"], "--samples"),
])
def test_design_usage_errors_exit_2_naming_the_argument(tmp_path, capsys, argv, key):
    cfg = write(tmp_path, hold_config([0.002, 0, 0, 0, 0, 0]))
    code = cli_main(["design", str(cfg), "--write-config", str(tmp_path / "w.yaml"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and key in err and "Traceback" not in err


def test_the_lower_bound_of_V0_lies_below_V0_at_sampled_gains():
    """The design's lower bound of V(y(0), 0) (||e2(0)|| and r(0)^T M r(0) each at their least
    over the gains) against V(y(0), 0) as check-gains computes it at sampled scalar k1, alpha,
    beta, on the paper's config (r(0) far from 0: the bound rests on it there) and on a
    moving, rotated start of the linear vehicle."""
    from auvsym.verify.conditions import initial_y
    from auvsym.verify.design import s_required_lower_bound

    moving = hold_config([0.02, 0.01, 0, 0.1, -0.05, 0.02])
    moving["initial_state"]["nu"] = [0.05, -0.02, 0.01, 0.01, 0.0, -0.02]
    for cfg in (PAPER_CONFIG, moving):
        problem = auvsym.build_problem(cfg)
        _, rows = s_required_lower_bound(problem)
        row = rows[0]
        M = np.asarray(problem.vehicle.M, float)
        for k1 in (0.0, 0.3, 1.0, 4.0):
            for alpha in (0.05, 1.0, 10.0):
                pb = problem.with_gains(k1=np.full(6, k1), alpha=np.full(6, alpha))
                ie = pb.initial_errors(0)
                assert ie["r"] @ M @ ie["r"] >= row["rMr_least"] * (1 - 1e-9)
                assert np.linalg.norm(ie["e2"]) >= row["e2_least_norm"] * (1 - 1e-9)
                y = initial_y(pb, None, 0.5, alpha, 0)
                assert y["V0"] >= row["V0_lower_bound"] * (1 - 1e-9), (k1, alpha)
