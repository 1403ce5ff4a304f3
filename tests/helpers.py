"""Shared test helpers, imported as a module (``from helpers import ...``): paths of the
repository, the example configs and the toy config.

No test file imports another test file; what two of them need lives here or in conftest.py.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: test data (vehicles and configs made for the tests)
DATA = ROOT / "tests" / "data"
EXAMPLES_DIR = ROOT / "examples"
#: every example config of the repository, by short name
EXAMPLES = {
    "fischer2011": EXAMPLES_DIR / "fischer2011.yaml",
    "bluerov2_heavy": EXAMPLES_DIR / "bluerov2_heavy.yaml",
    "bluerov2_station": EXAMPLES_DIR / "bluerov2_station.yaml",
    "linear_hold": EXAMPLES_DIR / "linear_hold.yaml",
    "linear_hold_certified": EXAMPLES_DIR / "linear_hold_certified.yaml",
}
#: the paper's configuration (Fischer, Bhasin & Dixon 2011)
PAPER_CONFIG = EXAMPLES["fischer2011"]
#: the 1-DOF linear vehicle of the examples (M = 2 I, D = 3 I)
TOY_VEHICLE = EXAMPLES_DIR / "vehicles" / "toy_linear.yaml"


def auvsym_cmd() -> list[str]:
    """The installed ``auvsym`` console script of this interpreter (or ``python -m``)."""
    exe = shutil.which("auvsym", path=str(Path(sys.executable).parent))
    return [exe] if exe else [sys.executable, "-m", "auvsym.cli.main"]


# --- the 1-DOF toy of test_bounds.py ------------------------------------------------------
#: mass, damping of tests/data/toy_linear.yaml; amplitude and frequency of the toy trajectory
M_TOY, D_TOY, A_TOY, W_TOY = 2.0, 3.0, 0.5, 0.8


def toy_config(amplitude=A_TOY, **over):
    """The toy config: x_d = amplitude sin(W_TOY t) on the linear toy vehicle, no disturbance;
    keyword arguments replace whole sections (``gains`` and ``network``: rise_nn's, under
    ``controller.settings``)."""
    cfg = {
        "vehicle": str(DATA / "toy_linear.yaml"),
        "trajectories": [{"name": "sine", "eta_d": [f"{amplitude}*sin({W_TOY}*t)", "0", "0",
                                                     "0", "0", "0"], "horizon": 20.0}],
        "disturbance": {"model": "none"},
        "controller": {"type": "rise_nn", "settings": {
            "gains": {"k1": 2.0, "ks": 50.0, "alpha": 3.0, "beta": 2.0},
            "network": {"hidden": 2, "Gamma1": 0.1, "Gamma2": 0.1, "W_B": 0.01, "V_B": 0.01,
                        "W_hat0": {"kind": "zeros"}, "V_hat0": {"kind": "zeros"}}}},
        "initial_state": {"eta": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
        "region": {"R_op": 0.3, "r_dot_max": 1.0},
        "estimation": {"samples": 2000, "seed": 0, "multistart": 4},
    }
    for k, v in over.items():
        if k in ("gains", "network"):  # rise_nn's settings
            cfg["controller"]["settings"][k] = v
        else:
            cfg[k] = v
    return cfg


#: a certified config (the linear vehicle, k_s = 30.76, certified on 2026-12-15) whose sampled
#: loop fails its necessary condition at low rates; conftest's ``certified_check`` is its real
#: ``auvsym check-gains --json``
CERTIFIED_LINEAR = DATA / "linear_hold_ks30_certified.yaml"
