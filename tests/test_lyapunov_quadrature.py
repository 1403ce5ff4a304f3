"""P(t) of (37) along a chattering run: the sign term integrated by parts (sim/validate.py)
against the direct trapezoid rule on a 50 times finer output grid, on the certified example
examples/linear_hold_certified.yaml (the sign term makes e2 chatter from the first second)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import EXAMPLES
from scipy.integrate import cumulative_trapezoid

from auvsym.problem import build_problem
from auvsym.sim import outputs
from auvsym.sim import validate as val
from auvsym.sim.integrate import simulate
from auvsym.verify import check_gains

pytestmark = pytest.mark.integration


def _direct_P(prob, res, series, beta2):
    """P(0) - int L with L = r^T (N_B1 + N_d - beta sgn(e2)) + e2_dot^T N_B2 - beta2 ||e2||^2
    integrated as it stands. W_hat stays 0 and V_hat at its ball of radius 1e-6 here, so N_B1
    and N_B2 are read from the validation's own split (they are 1e-11 or less)."""
    t, e2, r = series["t"], series["e2"], series["r"]
    beta, alpha = prob.gains["beta"], prob.gains["alpha"]
    L = np.sum(r * (series["N_d"] + series["N_B"] - beta * np.sign(e2)), 1) \
        - beta2 * np.sum(e2**2, 1)
    P0 = float(np.sum(beta * np.abs(e2[0])) - e2[0] @ (series["N_d"][0] + series["N_B"][0]))
    assert np.all(alpha > 0)
    return t, P0 - cumulative_trapezoid(L, t, initial=0.0)


@pytest.mark.slow
def test_p_by_parts_matches_a_fine_direct_quadrature_and_v_does_not_rise():
    prob = build_problem(EXAMPLES["linear_hold_certified"])
    chk = check_gains(prob, samples=2000).to_dict()
    assert chk["verdict"] == "holds" and chk["certain"]
    beta2 = chk["choices"]["beta2"]
    coarse = simulate(prob, output_dt=0.01, horizon=4.0, rtol=1e-6, atol=1e-8)
    fine = simulate(prob, output_dt=0.0002, horizon=4.0, rtol=1e-6, atol=1e-8)
    sc, sf = outputs.time_series(coarse), outputs.time_series(fine)
    P_c, V_c, _, quad_err = val._lyapunov(prob, coarse.closed_loop, sc, beta2)
    t_f, P_direct = _direct_P(prob, fine, sf, beta2)
    scale = abs(P_c[0])
    err = np.max(np.abs(np.interp(sc["t"], t_f, P_direct) - P_c))
    assert err <= 1e-3 * scale, (err, scale)
    assert 0 < quad_err <= 1e-3 * scale
    # the direct rule on the coarse grid is what the by-parts form replaces: far worse there
    t_c, P_direct_c = _direct_P(prob, coarse, sc, beta2)
    err_direct = np.max(np.abs(np.interp(t_c, t_f, P_direct) - P_direct_c))
    assert err_direct > 5 * err
    # (39) non-increasing on the coarse grid, to a tenth of the check's tolerance
    rise = float(np.max(V_c - np.minimum.accumulate(V_c)))
    assert rise <= 0.1 * val.V_RTOL * np.max(np.abs(V_c)), rise
