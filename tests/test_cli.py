"""End-to-end runs of the installed `auvsym` command, the way a user runs it."""

import copy
import json

import pytest
from helpers import PAPER_CONFIG

from auvsym import __version__
from auvsym.config.schema import rise_section

pytestmark = pytest.mark.e2e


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


#: where a rise_nn config holds its gains and network
RISE = ["controller", "settings"]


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
        ("gains", m(RISE + ["gains", "k1"], [1, 1, -0.5, 3, 3, 5]),
         "controller.settings.gains.k1"),
        ("gains", m(RISE + ["gains", "alpah"], 0.1),
         "controller.settings.gains: unknown key `alpah`; did you mean `alpha`"),
        ("controller", m(RISE + ["gainz"], {"k1": 1}),
         "controller.settings: unknown key `gainz` of rise_nn; did you mean "
         "`controller.settings.gains`"),
        ("network", m(RISE + ["network", "Gamma2"], [[1.0] * 6] * 6),
         "controller.settings.network.Gamma2"),
        ("network", m(RISE + ["network", "V_B"], 1.0), "controller.settings.network.V_hat0"),
        ("network", m(RISE + ["network"], KeyError), "controller.settings.network: missing"),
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


def test_the_old_spelling_is_read_with_one_line_of_notice(run_cli, paper_config_dict,
                                                         write_config):
    """Top-level `gains` and `network` (before 2026-12-25) give the same config, a note, and
    messages that name the keys where the file has them."""
    data = copy.deepcopy(paper_config_dict)
    data.update(data.pop("controller")["settings"])
    new = run_cli("info", "--json", write_config(paper_config_dict, "new.yaml").with_suffix(
        ".json"), write_config(paper_config_dict, "new.yaml"))
    old = run_cli("info", "--json", write_config(data, "old.yaml").with_suffix(".json"),
                  write_config(data, "old.yaml"))
    assert new.returncode == old.returncode == 0 and "note" not in new.stderr
    notes = [ln for ln in old.stderr.splitlines() if ln.startswith("auvsym: note:")]
    assert len(notes) == 1 and "controller.settings" in notes[0], old.stderr
    assert new.stdout.replace("new.yaml", "old.yaml") == old.stdout
    data["gains"]["k1"] = -1.0
    bad = run_cli("info", write_config(data, "bad.yaml"))
    assert bad.returncode == 2 and "gains.k1" in bad.stderr
    assert "controller.settings.gains" not in bad.stderr
    both = copy.deepcopy(paper_config_dict)
    both["gains"] = both["controller"]["settings"]["gains"]
    twice = run_cli("info", write_config(both, "both.yaml"))
    assert twice.returncode == 2 and "given twice" in twice.stderr


def test_bad_yaml_names_the_line(run_cli, tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("vehicle: nps_auv\ngains: [1, 2\n")
    res = run_cli("info", p)
    assert res.returncode == 2 and "line" in res.stderr and "Traceback" not in res.stderr


# ------------------------------------------------------------------ config and input messages
# (in process: auvsym.cli.main.main with stdout/stderr captured)

def _main(*args):
    """``auvsym ARGS`` in this process: (exit status, stdout, stderr)."""
    import contextlib
    import io

    from auvsym.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def _one_error_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("auvsym: error: "), err
    assert "Traceback" not in err
    return lines[0]


def test_non_utf8_config_is_one_line_exit_2(tmp_path):
    p = tmp_path / "latin1.yaml"
    p.write_bytes(PAPER_CONFIG.read_text().replace("# The simulation", "# Café: the simulation")
                  .encode("latin-1"))
    code, _, err = _main("info", p)
    line = _one_error_line(err)
    assert code == 2 and "UTF-8" in line and "byte 0xe9 at line 1" in line, line


def test_a_directory_as_config_is_reported_as_a_directory(tmp_path):
    code, _, err = _main("info", tmp_path)
    line = _one_error_line(err)
    assert code == 2 and "is a directory" in line and "not found" not in line, line


def test_duplicate_top_level_key_is_an_error_naming_key_and_lines(tmp_path):
    text = PAPER_CONFIG.read_text() + "\nregion:\n  R_op: 0.5\n"
    p = tmp_path / "dup.yaml"
    p.write_text(text)
    first = 1 + next(i for i, ln in enumerate(text.splitlines()) if ln.startswith("region:"))
    second = len(text.splitlines()) - 1
    code, _, err = _main("info", p)
    line = _one_error_line(err)
    assert code == 2 and "duplicate key `region`" in line, line
    assert f"line {second}" in line and f"first at line {first}" in line, line


def test_duplicate_nested_key_names_its_mapping(tmp_path):
    p = tmp_path / "dup.yaml"
    p.write_text(PAPER_CONFIG.read_text().replace("      k1: [1, 1, 0.5, 3, 3, 5]\n",
                                                  "      k1: [1, 1, 0.5, 3, 3, 5]\n"
                                                  "      k1: 2\n"))
    code, _, err = _main("info", p)
    line = _one_error_line(err)
    assert code == 2 and "duplicate key `k1` in `controller.settings.gains`" in line, line


def test_yaml_tags_are_never_evaluated(tmp_path):
    p = tmp_path / "tag.yaml"
    p.write_text("vehicle: !!python/object/apply:os.system ['echo pwned']\n")
    code, out, err = _main("info", p)
    line = _one_error_line(err)
    assert code == 2 and "invalid YAML" in line and "pwned" not in out, line


def _set(d, path, value):
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


@pytest.mark.parametrize("path,value,needle", [
    (["region", "R_op"], float("inf"), "region.R_op"),
    (RISE + ["network", "V_hat0", "high"], float("inf"), "controller.settings.network.V_hat0.high"),
    (RISE + ["gains", "k1"], [1, 1, float("nan"), 3, 3, 5], "controller.settings.gains.k1[2]"),
    (RISE + ["gains", "beta"], float("nan"), "controller.settings.gains.beta"),
    (["simulation", "rtol"], float("nan"), "simulation.rtol"),
    (["initial_state", "eta"], [float("nan"), 2, 0, 0, 0, 0], "initial_state.eta[0]"),
    (["trajectories", 0, "horizon"], float("inf"), "trajectories[0].horizon"),
    (RISE + ["network", "Gamma1"], float("-inf"), "controller.settings.network.Gamma1"),
    (["disturbance", "noise", "bandwidth"], float("nan"), "disturbance.noise.bandwidth"),
    (["region", "r_dot_max"], float("inf"), "region.r_dot_max"),
], ids=lambda v: None)
def test_non_finite_numbers_are_refused_naming_the_key(paper_config_dict, write_config, path,
                                                      value, needle):
    data = copy.deepcopy(paper_config_dict)
    _set(data, path, value)
    code, _, err = _main("info", write_config(data))
    line = _one_error_line(err)
    assert code == 2 and f"{needle}: expected a finite number" in line, line


def test_uniform_interval_that_overflows_is_refused(paper_config_dict, write_config):
    data = copy.deepcopy(paper_config_dict)
    rise_section(data, "network")["V_hat0"].update(low=-1e308, high=1e308)
    code, _, err = _main("info", write_config(data))
    line = _one_error_line(err)
    assert code == 2 and "network.V_hat0" in line and "overflows" in line, line


@pytest.mark.parametrize("path,n,what", [
    (["initial_state", "eta"], 5, "values"),
    (["initial_state", "nu"], 7, "values"),
    (RISE + ["gains", "k1"], 5, "values"),
    (["trajectories", 0, "eta_d"], 5, "expressions"),
])
def test_wrong_length_says_exactly_6_once(paper_config_dict, write_config, path, n, what):
    data = copy.deepcopy(paper_config_dict)
    _set(data, path, (["0"] if what == "expressions" else [1.0]) * n)
    code, _, err = _main("info", write_config(data))
    line = _one_error_line(err)
    assert code == 2 and f"expected exactly 6 {what}; received {n}" in line, line
    assert "at least" not in line and "at most" not in line and "valid number" not in line
    assert line.count("received") == 1, line


def test_a_union_type_mismatch_is_one_message(paper_config_dict, write_config):
    data = copy.deepcopy(paper_config_dict)
    rise_section(data, "gains")["alpha"] = "fast"
    code, _, err = _main("info", write_config(data))
    line = _one_error_line(err)
    assert code == 2 and "gains.alpha: expected a number or a list of numbers; received 'fast'" \
        in line, line


def test_numbers_in_eta_d_are_constants(paper_config_dict, write_config):
    data = copy.deepcopy(paper_config_dict)
    data["trajectories"][0]["eta_d"] = ["2*sin(t/10)", "2*cos(t/10)", "t/20", 0, 1.5e-3, -1]
    code, out, err = _main("info", write_config(data))
    assert code == 0, err
    assert "eta_d = [2*sin(t/10), 2*cos(t/10), t/20, 0, 0.0015, -1]" in out, out
