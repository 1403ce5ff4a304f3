"""The controller seam: registry, the PD controller (one module, one entry) through config and
through the API, simulated on the paper's scenario; the RISE + NN law through the protocol."""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np
import pytest
import yaml
from helpers import PAPER_CONFIG

import auvsym
from auvsym.control import controller_names
from auvsym.control.pd import PD
from auvsym.errors import ConfigError
from auvsym.model import kinematics as kin
from auvsym.sim import simulate

pytestmark = pytest.mark.e2e

KP = [2000, 2000, 2000, 4000, 4000, 4000]
KD = [4000] * 6


@pytest.fixture
def paper(paper_config_dict):
    return paper_config_dict


def _with_controller(paper, controller):
    d = copy.deepcopy(paper)
    d["controller"] = controller
    return d


def test_registry_names_and_unknown_type(paper):
    assert {"rise_nn", "pd"} <= set(controller_names())
    with pytest.raises(ConfigError, match=r"controller.type: unknown controller `pid2`; "
                                          r"expected one of .*pd.*rise_nn"):
        auvsym.build_problem(_with_controller(paper, {"type": "pid2"}))
    with pytest.raises(ConfigError, match=r"controller.settings: unknown key `kq`"):
        auvsym.build_problem(_with_controller(paper, {"type": "pd",
                                                      "settings": {"kp": 1, "kd": 1, "kq": 1}}))


def test_pd_law_against_numpy():
    pd = PD(KP, KD)
    law = pd.law()
    rng = np.random.default_rng(4)
    for _ in range(5):
        eta = rng.normal(size=6) * 0.3
        nu = rng.normal(size=6)
        jet = rng.normal(size=(6, 5))
        p_c = pd.parameters(eta, nu, jet)
        tau, x_dot, e1, e2 = law(eta, nu, jet, np.zeros(0), p_c)
        e1_ref = jet[:, 0] - eta
        e2_ref = kin.J_inv(eta) @ jet[:, 1] - nu
        tau_ref = kin.J(eta).T @ (np.array(KP) * e1_ref) + np.array(KD) * e2_ref
        np.testing.assert_allclose(np.asarray(tau).ravel(), tau_ref, rtol=1e-12)
        np.testing.assert_allclose(np.asarray(e2).ravel(), e2_ref, rtol=1e-12, atol=1e-14)
        assert x_dot.shape == (0, 1)


def test_pd_from_config_simulated_on_the_paper_scenario(paper):
    pb = auvsym.build_problem(_with_controller(paper, {"type": "pd",
                                                       "settings": {"kp": KP, "kd": KD}}))
    assert pb.controller.name == "pd" and pb.closed_loop().n_x == 12
    run = simulate(pb)
    assert run.success
    # stays near the helix (a PD has a steady-state error under the disturbance)
    assert np.abs(run.e1).max() < 0.25 and np.abs(run.e1[run.t >= 90]).max() < 0.05
    # same law given through the API: the same run
    run2 = simulate(auvsym.build_problem(copy.deepcopy(paper), controller=PD(KP, KD)))
    np.testing.assert_allclose(run2.e1, run.e1, rtol=0, atol=1e-12)
    with pytest.raises(ConfigError, match="rise_nn"):
        pb.error_system  # noqa: B018  (the proof quantities are RISE + NN's)


@pytest.mark.slow
def test_pd_simulate_cli_runs_without_theorem_checks(paper, tmp_path, run_cli):
    cfg = tmp_path / "pd.yaml"
    d = _with_controller(paper, {"type": "pd", "settings": {"kp": KP, "kd": KD}})
    d["simulation"]["horizon"] = 10.0
    cfg.write_text(yaml.safe_dump(d))
    proc = run_cli("simulate", str(cfg), "--out", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    assert "theorem checks skipped" in proc.stderr
    assert (tmp_path / "out" / "fig2_tracking_errors.png").is_file()
    proc = run_cli("check-gains", str(cfg))
    assert proc.returncode == 2 and "rise_nn" in proc.stderr and "Traceback" not in proc.stderr


def test_rise_nn_step_is_euler_of_its_law_when_projection_is_inactive():
    pb = auvsym.build_problem(PAPER_CONFIG)
    c = pb.controller
    dt = 1e-3
    law, step = c.law(), c.step(dt)
    traj = pb.trajectories[0]
    jet = np.asarray(traj.jet_function(3.0, traj.nominal_vector))
    eta = jet[:, 0] + 0.01
    nu = np.full(6, 0.05)
    x_c = pb.initial_state()[12:]
    p_c = pb.parameter_vector()
    tau_l, xdot, *_ = law(eta, nu, jet, x_c, p_c)
    tau_s, x_next, *_ = step(eta, nu, jet, x_c, p_c)
    np.testing.assert_array_equal(np.asarray(tau_l), np.asarray(tau_s))
    np.testing.assert_allclose(np.asarray(x_next).ravel(),
                               x_c + dt * np.asarray(xdot).ravel(), rtol=1e-14, atol=1e-14)
    assert isinstance(law, ca.Function) and law.name_in() == ["eta", "nu", "jet", "x_c", "p_c"]
