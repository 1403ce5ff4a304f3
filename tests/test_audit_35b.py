"""Audit reproducer (issue 17 audit, branch i17-audit): (35b) is reported `certain` although its
only figure, zeta5, is a sup over [0, T].

docs/derivation.md D10: "a condition that uses a [0, T] figure is never `certain`"; docs/
check-gains.md: "no condition that uses it is `certain`". verify/conditions.py builds the 35b
Condition with certain=True unconditionally. On examples/linear_hold_certified.yaml with
z_d = t/100 (nu(0) = [0, 0, 0.01, 0, 0, 0] so that the start stays near the trajectory), zeta5
has t_domain "[0, 20]" (its closed form uses sup ||gamma_d||, which grows without bound with
z_d: 3.3259360e-13 at horizon 20, 3.3259375e-13 at horizon 200, with sup ||gamma_d|| 1.085 ->
2.236), yet the 35b row says holds, certain.
Over every t >= 0 this zeta5 is unbounded, so no finite beta2 exceeds it. The overall verdict is
correctly `not certain` (35c and 35d carry the [0, T] figures), so only the row is wrong.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers import EXAMPLES, TOY_VEHICLE

pytestmark = pytest.mark.e2e

AUVSYM = [str(Path(sys.executable).parent / "auvsym")]


@pytest.mark.slow
def test_35b_not_certain_with_a_finite_horizon_zeta5(tmp_path):
    cfg = yaml.safe_load((EXAMPLES["linear_hold_certified"]).read_text())
    cfg["vehicle"] = str(TOY_VEHICLE)
    cfg["trajectories"][0]["eta_d"][2] = "t/100"
    cfg["initial_state"]["nu"] = [0, 0, 0.01, 0, 0, 0]
    path = tmp_path / "helix_z.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    env = dict(os.environ)
    env.setdefault("AUVSYM_CACHE", str(tmp_path / "cache"))
    cj = tmp_path / "cg.json"
    subprocess.run(AUVSYM + ["--quiet", "check-gains", str(path), "--json", str(cj)], env=env,
                   capture_output=True, text=True)
    js = json.loads(cj.read_text())
    assert js["bounds"]["zeta5"]["t_domain"] != "t >= 0"
    assert js["certain"] is False
    c35b = next(c for c in js["conditions"] if c["id"] == "35b")
    assert c35b["certain"] is False, c35b
