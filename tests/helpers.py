"""Shared test helpers, imported as a module (``from helpers import ...``): paths of the
repository, the example configs, the toy config and a hand-made check-gains result.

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
    keyword arguments replace whole sections."""
    cfg = {
        "vehicle": str(DATA / "toy_linear.yaml"),
        "trajectories": [{"name": "sine", "eta_d": [f"{amplitude}*sin({W_TOY}*t)", "0", "0",
                                                     "0", "0", "0"], "horizon": 20.0}],
        "disturbance": {"model": "none"},
        "gains": {"k1": 2.0, "ks": 50.0, "alpha": 3.0, "beta": 2.0},
        "network": {"hidden": 2, "Gamma1": 0.1, "Gamma2": 0.1, "W_B": 0.01, "V_B": 0.01,
                    "W_hat0": {"kind": "zeros"}, "V_hat0": {"kind": "zeros"}},
        "initial_state": {"eta": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
        "region": {"R_op": 0.3, "r_dot_max": 1.0},
        "estimation": {"samples": 2000, "seed": 0, "multistart": 4},
    }
    for k, v in over.items():
        cfg[k] = v
    return cfg


# --- a hand-made check-gains result (of test_sim_validate.py) -----------------------------
def fig(value, method="estimate", validation=None):
    """One figure of check-gains' ``bounds`` section."""
    return {"value": value, "method": method, "estimate": value if method == "estimate" else None,
            "bound": value if method == "bound" else None, "validation": validation}


def hook(signal, label, statistic="sup_norm", params=None):
    """A validation hook as check-gains writes it (auvsym.verify.registry.Validation)."""
    return {"signal": signal, "statistic": statistic, "label": label, "params": params or {}}


def check_dict(zeta1=100.0, zeta1_method="bound", verdict="fails", beta2=0.01, certain=True):
    return {
        "bounds": {"zeta1": fig(zeta1, zeta1_method, hook("N_d", "sup ||N_d|| <= zeta1")),
                   "zeta2": fig(1e5, validation=hook("N_B", "sup ||N_B|| <= zeta2")),
                   "zeta3": fig(1e4, validation=hook("N_d_dot", "sup ||N_d_dot|| <= zeta3")),
                   "zeta4": fig(1e6, validation=hook("N_B_dot",
                                                     "||N_B_dot|| - zeta5 ||e2|| <= zeta4",
                                                     "sup_norm_minus",
                                                     {"figure": "zeta5", "signal": "e2"})),
                   "zeta5": fig(1e3),
                   "rho": {"s": [0.1, 1.0, 10.0], "value": [1e6, 1e6, 2e6],
                           "method": "estimate",
                           "validation": hook("N_tilde", "||N_tilde|| / (rho(||z||) ||z||) <= 1",
                                              "sup_ratio_to_curve", {"argument": "z_norm"})},
                   "Jbar": fig(1.5), "m_low": fig(10.0, "bound"), "m_high": fig(100.0, "bound")},
        "conditions": [{"id": "35a", "lhs": 0.3, "rhs": 1.0, "holds": False}],
        "verdict": verdict,
        "certain": certain,
        "choices": {"k_B": 0.25, "beta2": beta2, "lambda1": 0.01},
    }
