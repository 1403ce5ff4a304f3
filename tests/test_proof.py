"""The proof quantities of auvsym/analysis/proof.py (r, P(0), Q(0), y(0), V(0)) against
independent computations.

- r(0) = e2_dot(0) + alpha e2(0): e2_dot by central finite differences of the controller's own
  e2(t, x) along the loop's vector field (no error-system AD involved), on the paper's vehicle
  and on the BlueROV2 with its thrusters.
- r(t) of the simulator's diagnostics the same way at states of a run.
- The gains are Function inputs: y(0) and V(0) at other gains equal those of a problem rebuilt
  with them (a second assembly path).
- P(0) is affine in beta with slope sum |e2(0)| (37); Q(0)'s coefficient against the
  closed form at Gamma = gamma I.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from helpers import EXAMPLES

import auvsym
from auvsym.analysis import proof
from auvsym.errors import ConfigError

pytestmark = pytest.mark.integration

def _e2_of_state(loop):
    """(t, x, p) -> e2 of the controller's law (the tracking error the controller sees)."""
    t, x, p = loop.symbols()
    e2 = loop.law(t, x, p)[3]
    return ca.Function("e2", [t, x, p], [e2])


def _r_by_differences(loop, t0, x0, p, alpha, h=1e-6):
    e2f = _e2_of_state(loop)
    xd = np.asarray(loop.ode(t0, x0, p)).ravel()
    e2p = np.asarray(e2f(t0 + h, x0 + h * xd, p)).ravel()
    e2m = np.asarray(e2f(t0 - h, x0 - h * xd, p)).ravel()
    e2c = np.asarray(e2f(t0, x0, p)).ravel()
    return (e2p - e2m) / (2 * h) + alpha * e2c


@pytest.mark.parametrize("name", ["fischer2011", "bluerov2_heavy"])
def test_r0_against_finite_differences(name):
    pb = auvsym.build_problem(EXAMPLES[name])
    ie = pb.initial_errors(0)
    loop = pb.closed_loop(0)
    r_fd = _r_by_differences(loop, 0.0, pb.initial_state(0), pb.parameter_vector(0),
                             pb.gains["alpha"])
    scale = max(1.0, float(np.abs(r_fd).max()))
    assert np.abs(ie["r"] - r_fd).max() <= 1e-6 * scale
    assert ie["z_norm"] == pytest.approx(
        math.sqrt(ie["e1"] @ ie["e1"] + ie["e2"] @ ie["e2"] + ie["r"] @ ie["r"]), rel=1e-14)


def test_diagnostics_r_against_finite_differences():
    """r in the simulator's diagnostics at off-nominal states (errors, weights away from 0)."""
    from auvsym.sim.closed_loop import DiagnosedLoop

    pb = auvsym.build_problem(EXAMPLES["fischer2011"])
    loop = DiagnosedLoop(pb, 0)
    rng = np.random.default_rng(5)
    p = pb.parameter_vector(0)
    for t0 in (0.0, 3.7, 41.0):
        x0 = pb.initial_state(0) + 0.05 * rng.standard_normal(loop.n_x)
        r = loop.evaluate_diagnostics(np.array([t0]), x0[None, :], p)["r"].ravel()
        r_fd = _r_by_differences(loop, t0, x0, p, pb.gains["alpha"])
        assert np.abs(r - r_fd).max() <= 1e-6 * max(1.0, float(np.abs(r_fd).max()))


def test_gains_as_inputs_match_a_rebuilt_problem():
    """initial_function at other gains = the quantities of the problem with those gains."""
    from auvsym.verify.conditions import initial_y

    pb = auvsym.build_problem(EXAMPLES["linear_hold"])
    new = {"k1": np.full(6, 0.9), "alpha": np.full(6, 1.7), "beta": np.full(6, 0.3),
           "ks": np.full(6, 12.0)}
    other = pb.with_gains(**new)
    an = pb.analysis
    qc = an.q0_coefficients()[0]
    v = an.initial_values(pb.closed_loop(0), 0, pb.eta0, pb.nu0, other.gain_vector, 0.3, 1.7,
                          qc)
    ref = initial_y(other, None, 0.3, 1.7)
    for key, ref_key in (("P0", "P0"), ("Q0", "Q0_bound"), ("y0_norm", "y0_norm"),
                         ("V0", "V0"), ("z_norm", "z0_norm")):
        assert v[key] == pytest.approx(ref[ref_key], rel=1e-12, abs=1e-14)
    ie = other.initial_errors(0)
    assert np.allclose(v["r"], ie["r"], rtol=1e-12, atol=1e-14)
    # and the gains do move r(0) (the check above is not of a constant)
    base = pb.initial_errors(0)
    assert np.abs(base["r"] - ie["r"]).max() > 1e-3


def test_P0_affine_in_beta_and_Q0_closed_form():
    pb = auvsym.build_problem(EXAMPLES["fischer2011"])
    an = pb.analysis
    loop, g = pb.closed_loop(0), pb.gain_vector
    args = (loop, 0, pb.eta0, pb.nu0, g)
    a = an.initial_values(*args, 0.0, 0.0, 0.0)
    b = an.initial_values(*args, 2.5, 0.0, 0.0)
    assert b["P0"] - a["P0"] == pytest.approx(2.5 * np.abs(a["e2"]).sum(), rel=1e-12)
    # per-axis beta: the same slope axis by axis
    beta = np.arange(1.0, 7.0)
    c = an.initial_values(*args, beta, 0.0, 0.0)
    assert c["P0"] - a["P0"] == pytest.approx(float(beta @ np.abs(a["e2"])), rel=1e-12)
    # -e2^T N(0) by its own pieces: N_d(0) + N_B(0) from the error system's Functions
    assert a["P0"] == pytest.approx(-float(a["e2"] @ a["N0"]), rel=1e-12, abs=1e-15)
    c_ = pb.controller
    g1 = float(np.linalg.eigvalsh(c_.Gamma1).min())
    g2 = float(np.linalg.eigvalsh(c_.Gamma2).min())
    closed = ((math.sqrt(c_.W_B) + np.linalg.norm(c_.W_hat0)) ** 2 / g1
              + (math.sqrt(c_.V_B) + np.linalg.norm(c_.V_hat0)) ** 2 / g2)
    assert an.q0_coefficients()[0] == pytest.approx(closed, rel=1e-14)
    q = an.initial_values(*args, 0.0, 3.0, closed)
    assert q["Q0"] == pytest.approx(1.5 * closed, rel=1e-14)
    M = np.asarray(pb.vehicle.M, float)
    kinetic = 0.5 * (a["e1"] @ a["e1"] + a["e2"] @ a["e2"] + a["r"] @ M @ a["r"])
    assert q["V0"] == pytest.approx(kinetic + max(a["P0"], 0.0) + 1.5 * closed, rel=1e-12)


def test_no_analysis_for_a_controller_without_a_proof(tmp_path):
    import yaml

    data = yaml.safe_load((EXAMPLES["fischer2011"]).read_text())
    data["controller"] = {"type": "pid", "settings": {"kp": 1.0, "ki": 0.1, "kd": 1.0}}
    pb = auvsym.build_problem(data)
    assert pb.analysis is None
    with pytest.raises(ConfigError, match="rise_nn"):
        pb.initial_errors(0)
    assert proof.filtered(1.0, 2.0, 0.5) == 2.0
