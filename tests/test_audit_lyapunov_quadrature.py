"""Audit reproducer (issue 17 audit, branch i17-audit): a spurious exit 5 on a certified config.

examples/linear_hold_certified.yaml with only beta raised from 0.0994 to 0.14 is still `holds,
certain`. Its continuous run over 400 s (instead of 20 s) tracks (final |e1| ~ 5e-6), every
certified figure holds along it, yet `simulate` exits 5 ("V(t) of (39) non-increasing FAILED",
realized rise 1.10e-5 against the limit 1.00e-5). The same happens with two incommensurate
frequencies in x and yaw (rise 1.78e-5 against 7.3e-6).

Independently of the package's P(t) quadrature, along the run (N_B = 0 and the weights stay at 0,
so Qdot = 0) the Lyapunov derivative is exactly

    Vdot = e1^T J e2 - k1 |e1|^2 - (alpha - beta2) |e2|^2 + r^T N_tilde - (k_s + 1) |r|^2

(the sign terms of M r_dot and of Pdot cancel), which this test evaluates at every output sample:
it is negative everywhere. The "rise" comes from the trapezoid rule applied to r^T N_d with a
chattering r (on the incommensurate variant, refining the output grid 5x only lowers the rise
from 1.78e-5 to 1.09e-5, against a tolerance of about 6e-6-7e-6: not the h^2 of a trapezoid
error), so the exit 5 reports a contradiction the run does not contain.

Slow (about 3 minutes: one check-gains and one 400 s simulation).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import EXAMPLES, TOY_VEHICLE

from auvsym.config.schema import rise_section

pytestmark = pytest.mark.e2e

AUVSYM = [str(Path(sys.executable).parent / "auvsym")]


def _J(eta):
    phi, th, psi = eta[3:6]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    cp, sp = np.cos(psi), np.sin(psi)
    J1 = np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                   [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                   [-st, ct * sf, ct * cf]])
    J2 = np.array([[1, sf * st / ct, cf * st / ct], [0, cf, -sf], [0, sf / ct, cf / ct]])
    J = np.zeros((6, 6))
    J[:3, :3], J[3:, 3:] = J1, J2
    return J


@pytest.mark.slow
def test_certified_long_run_is_not_a_contradiction(tmp_path):
    cfg = yaml.safe_load((EXAMPLES["linear_hold_certified"]).read_text())
    cfg["vehicle"] = str(TOY_VEHICLE)
    rise_section(cfg, "gains")["beta"] = 0.14
    cfg["simulation"]["horizon"] = 400.0
    path = tmp_path / "linear_beta014.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    env = dict(os.environ)
    env.setdefault("AUVSYM_CACHE", str(tmp_path / "cache"))
    cj = tmp_path / "cg.json"
    rc = subprocess.run(AUVSYM + ["--quiet", "check-gains", str(path), "--json", str(cj)],
                        env=env, capture_output=True, text=True).returncode
    js = json.loads(cj.read_text())
    assert rc == 0 and js["verdict"] == "holds" and js["certain"]
    out = tmp_path / "run"
    sim = subprocess.run(AUVSYM + ["--quiet", "simulate", str(path), "--out", str(out),
                                   "--check-json", str(cj)],
                         env=env, capture_output=True, text=True)
    d = np.load(out / "timeseries.npz")
    g = rise_section(cfg, "gains")
    e1, e2, r, Nt, eta = d["e1"], d["e2"], d["r"], d["N_tilde"], d["eta"]
    assert np.abs(d["N_B"]).max() == 0 and d["W_norm"].max() == 0 and d["V_norm"].max() == 0
    Je2 = np.einsum("nij,nj->ni", np.array([_J(x) for x in eta]), e2)
    vdot = (np.sum(e1 * Je2, 1) - g["k1"] * np.sum(e1**2, 1)
            - (g["alpha"] - js["choices"]["beta2"]) * np.sum(e2**2, 1)
            + np.sum(r * Nt, 1) - (g["ks"] + 1) * np.sum(r**2, 1))
    assert vdot.max() < 0  # the run's V is strictly decreasing at every output sample
    # ... so a certified, tracking run must not be reported as a broken prediction
    assert sim.returncode != 5, sim.stderr
