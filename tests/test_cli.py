"""End-to-end runs of the installed `auvsym` command, the way a user runs it."""

import copy
import json

import pytest
from conftest import PAPER_CONFIG

from auvsym import __version__


def test_version(run_cli):
    res = run_cli("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"auvsym {__version__}"


def test_info_on_the_paper_config(run_cli, tmp_path):
    out = tmp_path / "info.json"
    res = run_cli("info", PAPER_CONFIG, "--json", out)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    assert "nps_auv" in res.stdout and "149 (closed loop)" in res.stdout
    info = json.loads(out.read_text())
    assert info["state_dimension"] == {"plant": 12, "controller": 137, "closed_loop": 149}
    assert info["network"]["Gamma2_shape"] == [19, 19]
    assert info["network"]["W_hat_shape"] == [6, 6] and info["network"]["V_hat_shape"] == [19, 5]
    lo, hi = info["vehicle"]["m_low"], info["vehicle"]["m_high"]
    assert abs(lo - 4154.7) < 0.1 and abs(hi - 50309.5) < 0.1
    # e1(0) = 0 on the paper's initial state; e2(0) = the helix's body velocity
    assert max(abs(v) for v in info["initial_errors"]["e1"]) < 1e-12
    assert info["initial_errors"]["e2"] == pytest.approx([0.2, 0, 0.05, 0, 0, -0.1], abs=1e-12)
    grow = {tuple(g) for g in info["trajectories"][0]["growing_components"]}
    assert (2, 0) in grow and (5, 0) in grow


def test_no_command_is_a_usage_error(run_cli):
    res = run_cli()
    assert res.returncode == 2


def test_missing_file(run_cli, tmp_path):
    res = run_cli("info", tmp_path / "nope.yaml")
    assert res.returncode == 2 and "not found" in res.stderr and "Traceback" not in res.stderr


def _mutations():
    """(section, mutation, text that must appear in the message): one per config section."""
    def m(path, value):
        def apply(d):
            cur = d
            for k in path[:-1]:
                cur = cur[k]
            if value is KeyError:
                del cur[path[-1]]
            else:
                cur[path[-1]] = value
        return apply

    return [
        ("vehicle", m(["vehicle"], "no_such_vehicle"), "no_such_vehicle"),
        ("trajectories", m(["trajectories", 0, "eta_d", 5], "-tt/10"), "trajectories[0].eta_d[5]"),
        ("trajectories", m(["trajectories", 0, "eta_d", 0], "__import__('os')"),
         "trajectories[0].eta_d[0]"),
        ("disturbance", m(["disturbance", "model"], "gale"), "disturbance.model"),
        ("gains", m(["gains", "k1"], [1, 1, -0.5, 3, 3, 5]), "gains.k1"),
        ("gains", m(["gains", "alpah"], 0.1), "did you mean `alpha`"),
        ("network", m(["network", "Gamma2"], [[1.0] * 6] * 6), "network.Gamma2"),
        ("network", m(["network", "V_B"], 1.0), "network.V_hat0"),
        ("initial_state", m(["initial_state", "eta"], [0, 2, 0, 0, 0]), "initial_state.eta"),
        ("region", m(["region", "R_op"], KeyError), "region.R_op"),
        ("estimation", m(["estimation", "samples"], "many"), "estimation.samples"),
        ("simulation", m(["simulation", "integrator"], "euler"), "simulation.integrator"),
    ]


@pytest.mark.parametrize("section,mutate,needle", _mutations(),
                         ids=[f"{s}-{i}" for i, (s, _, _) in enumerate(_mutations())])
def test_config_errors_exit_2_and_name_the_key(run_cli, paper_config_dict, write_config,
                                               section, mutate, needle):
    data = copy.deepcopy(paper_config_dict)
    mutate(data)
    res = run_cli("info", write_config(data))
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    assert needle in res.stderr, res.stderr
    assert res.stderr.count("\n") <= 2


def test_bad_yaml_names_the_line(run_cli, tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("vehicle: nps_auv\ngains: [1, 2\n")
    res = run_cli("info", p)
    assert res.returncode == 2 and "line" in res.stderr and "Traceback" not in res.stderr
