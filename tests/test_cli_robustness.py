"""The command line's contract: exit codes, one-line errors, no traceback, output paths checked
before any work and written atomically, progress on stderr, and check-gains results tied to
the config they were made for. Mostly in process (``auvsym.cli.main.main``)."""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os
import re
from pathlib import Path

import pytest
import yaml
from helpers import PAPER_CONFIG, ROOT

from auvsym import _io
from auvsym import errors as E
from auvsym.cli import main as cli_main
from auvsym.cli.common import COMMAND_EXIT_CODES, EXIT_CODES, Stages, config_fingerprint
from auvsym.config.schema import rise_section
from auvsym.errors import ConfigError

pytestmark = pytest.mark.e2e


def run_main(*args):
    """``auvsym ARGS`` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli_main.main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("auvsym: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("AUVSYM_CACHE", str(tmp_path / "cache"))


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if a command gets as far as building the problem."""
    import auvsym.problem

    def refuse(*a, **k):
        raise AssertionError("the command built the problem before checking its arguments")

    monkeypatch.setattr(auvsym.problem, "build_problem", refuse)


# --------------------------------------------------------------------------- exit codes
def test_every_error_class_has_its_exit_code():
    assert [c.exit_code for c in (E.AuvsymError, ConfigError, E.ModelError, E.SingularityError,
                                  E.UsageError)] == [2] * 5
    assert E.IntegrationError.exit_code == 3 and E.CodegenError.exit_code == 4
    assert E.PredictionError.exit_code == 5 and issubclass(E.PredictionError, E.AuvsymError)
    assert E.TrackingError.exit_code == 6 and issubclass(E.TrackingError, E.AuvsymError)
    assert set(EXIT_CODES) == {0, 1, 2, 3, 4, 5, 6, 70, 130}


@pytest.mark.parametrize("exc,code", [(ConfigError("gains.k1: bad"), 2),
                                      (E.IntegrationError("t = 1 s"), 3),
                                      (E.CodegenError("no C compiler"), 4),
                                      (E.PredictionError("e1 -> 0 failed"), 5),
                                      (E.TrackingError("did not track"), 6)])
def test_an_auvsym_error_is_one_line_and_its_exit_code(monkeypatch, exc, code):
    import auvsym.problem

    def fail(*a, **k):
        raise exc

    monkeypatch.setattr(auvsym.problem, "build_problem", fail)
    status, _, err = run_main("info", PAPER_CONFIG)
    assert status == code and one_error_line(err) == f"auvsym: error: {exc}"


def test_a_multi_line_config_error_is_printed_on_one_line(monkeypatch):
    import auvsym.problem

    def fail(*a, **k):
        raise ConfigError("vehicle.yaml: bad\n  in line 3")

    monkeypatch.setattr(auvsym.problem, "build_problem", fail)
    status, _, err = run_main("info", PAPER_CONFIG)
    assert status == 2 and one_error_line(err) == "auvsym: error: vehicle.yaml: bad in line 3"


@pytest.mark.parametrize("argv", [[], ["nope"], ["info"], ["simulate", PAPER_CONFIG],
                                  ["check-gains", PAPER_CONFIG, "--samples", "many"],
                                  ["simulate", PAPER_CONFIG, "--out", "x", "--rtol", "nan"],
                                  ["simulate", PAPER_CONFIG, "--out", "x", "--horizon", "-1"],
                                  ["codegen", PAPER_CONFIG, "--out", "x", "--rate", "0"],
                                  ["info", PAPER_CONFIG, "--bogus"]])
def test_usage_errors_exit_2_without_traceback(no_work, argv):
    code, _, err = run_main(*argv)
    assert code == 2 and "Traceback" not in err and err.strip(), err


def test_a_bad_number_option_names_the_option(no_work):
    code, _, err = run_main("simulate", PAPER_CONFIG, "--out", "x", "--rtol", "nan")
    assert code == 2 and "--rtol" in err and "positive finite number" in err


@pytest.mark.parametrize("command", [None, "info", "check-gains", "design", "simulate", "roa",
                                     "sweep", "compare", "codegen", "schema"])
def test_every_help_lists_its_exit_codes(command):
    code, out, _ = run_main(*([command] if command else []), "--help")
    assert code == 0
    block = out[out.index("exit status:"):]
    for status in COMMAND_EXIT_CODES[command]:
        assert re.search(rf"^  {status}\s+{re.escape(EXIT_CODES[status][:30])}", block, re.M), \
            (status, block)
    assert "--quiet" in out and "--traceback" in out


def test_readme_documents_every_exit_code():
    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("## Commands"):readme.index("## Where things are")]
    for status in EXIT_CODES:
        assert re.search(rf"\| `?{status}`? \|", table), status


def test_quiet_and_traceback_are_global_and_per_command():
    parse = cli_main._parser().parse_args
    for argv in (["--quiet", "check-gains", "c.yaml"], ["check-gains", "c.yaml", "--quiet"],
                 ["--quiet", "simulate", "c.yaml", "--out", "d"], ["codegen", "c.yaml", "--out",
                                                                   "d", "--quiet"]):
        assert parse(argv).quiet is True, argv
    assert parse(["check-gains", "c.yaml"]).quiet is False
    assert parse(["info", "c.yaml"]).traceback is False
    assert parse(["--traceback", "info", "c.yaml"]).traceback is True
    assert parse(["info", "c.yaml", "--traceback"]).traceback is True


# ------------------------------------------------------------------------ internal errors
def _boom(monkeypatch):
    import auvsym.problem

    def fail(*a, **k):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr(auvsym.problem, "build_problem", fail)


def test_an_internal_error_is_one_line_naming_the_traceback_file(monkeypatch, tmp_path):
    _boom(monkeypatch)
    code, _, err = run_main("info", PAPER_CONFIG)
    assert code == 70 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "internal error" in lines[0] and "RuntimeError: boom" in lines[0]
    m = re.search(r"the traceback is in (\S+auvsym-traceback-\S+\.txt)", lines[0])
    assert m, lines[0]
    path = Path(m.group(1))
    assert path.parent == tmp_path / "cache"  # $AUVSYM_CACHE
    text = path.read_text()
    assert "Traceback (most recent call last)" in text and "RuntimeError: boom" in text
    assert "command: auvsym info" in text


def test_an_internal_error_without_cache_goes_to_the_temp_folder(monkeypatch, tmp_path):
    import tempfile

    monkeypatch.delenv("AUVSYM_CACHE")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    _boom(monkeypatch)
    code, _, err = run_main("info", PAPER_CONFIG)
    assert code == 70 and f"the traceback is in {tmp_path}" in err, err


@pytest.mark.parametrize("flag_first", [True, False])
def test_traceback_flag_prints_it(monkeypatch, flag_first):
    _boom(monkeypatch)
    argv = ["--traceback", "info", PAPER_CONFIG] if flag_first else \
        ["info", PAPER_CONFIG, "--traceback"]
    code, _, err = run_main(*argv)
    assert code == 70 and "Traceback (most recent call last)" in err and "boom" in err


# --------------------------------------------------------------------------- output paths
def test_info_json_into_a_directory_is_refused_before_work(no_work, tmp_path):
    code, _, err = run_main("info", PAPER_CONFIG, "--json", tmp_path)
    line = one_error_line(err)
    assert code == 2 and "--json" in line and "is a directory" in line


def test_info_json_under_a_file_is_refused(no_work, tmp_path):
    (tmp_path / "f").write_text("x")
    code, _, err = run_main("info", PAPER_CONFIG, "--json", tmp_path / "f" / "info.json")
    line = one_error_line(err)
    assert code == 2 and "--json" in line and "is a file, not a folder" in line


@pytest.mark.parametrize("name", ["out/", "."])
def test_info_json_naming_a_folder_is_refused(no_work, tmp_path, name):
    code, _, err = run_main("info", PAPER_CONFIG, "--json", f"{tmp_path}/{name}")
    assert code == 2 and "--json" in one_error_line(err)


def test_info_json_over_the_config_is_refused(no_work, tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(PAPER_CONFIG.read_text())
    code, _, err = run_main("info", cfg, "--json", cfg)
    assert code == 2 and "is the config file" in one_error_line(err)
    assert cfg.read_text() == PAPER_CONFIG.read_text()


def test_info_json_creates_missing_parents(tmp_path):
    target = tmp_path / "a" / "b" / "info.json"
    code, _, err = run_main("info", PAPER_CONFIG, "--json", target)
    assert code == 0, err
    assert json.loads(target.read_text())["state_dimension"]["closed_loop"] == 149
    assert sorted(p.name for p in target.parent.iterdir()) == ["info.json"]  # no temp left


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_unwritable_folder_is_refused(no_work, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, _, err = run_main("info", PAPER_CONFIG, "--json", ro / "info.json")
        assert code == 2 and "cannot write" in one_error_line(err)
        code, _, err = run_main("codegen", PAPER_CONFIG, "--out", ro / "c")
        assert code == 2 and "--out" in one_error_line(err)
    finally:
        ro.chmod(0o700)


def test_an_impossible_location_is_refused(no_work):
    code, _, err = run_main("info", PAPER_CONFIG, "--json", "/proc/auvsym-no/info.json")
    assert code == 2 and "cannot create the folder" in one_error_line(err)


def test_check_gains_outputs_are_checked_before_work(no_work, tmp_path):
    code, _, err = run_main("check-gains", PAPER_CONFIG, "--json", tmp_path / "r.json",
                            "--markdown", tmp_path)
    assert code == 2 and "--markdown" in one_error_line(err)
    code, _, err = run_main("check-gains", PAPER_CONFIG, "--json", tmp_path / "r.json",
                            "--markdown", tmp_path / "r.json")
    assert code == 2 and "name the same file" in one_error_line(err)


def test_simulate_out_is_checked_before_work(no_work, tmp_path):
    (tmp_path / "f").write_text("x")
    code, _, err = run_main("simulate", PAPER_CONFIG, "--out", tmp_path / "f")
    assert code == 2 and "--out" in one_error_line(err) and "is a file" in err
    code, _, err = run_main("simulate", PAPER_CONFIG, "--out", tmp_path / "f" / "run")
    assert code == 2 and "--out" in one_error_line(err)


@pytest.mark.parametrize("content,needle", [(None, "not found"), ("dir", "is a directory"),
                                            ("{not json", "not valid JSON"),
                                            ("[1, 2]", "not a check-gains result"),
                                            ("{\"bounds\": 3}", "not a check-gains result"),
                                            (b"\xff\xfe", "not valid JSON")])
def test_simulate_check_json_is_read_before_work(no_work, tmp_path, content, needle):
    f = tmp_path / "check.json"
    if content == "dir":
        f.mkdir()
    elif isinstance(content, bytes):
        f.write_bytes(content)
    elif content is not None:
        f.write_text(content)
    code, _, err = run_main("simulate", PAPER_CONFIG, "--out", tmp_path / "run",
                            "--check-json", f)
    line = one_error_line(err)
    assert code == 2 and "--check-json" in line and needle in line, line


def test_codegen_outputs_are_checked_before_work(no_work, tmp_path):
    (tmp_path / "f").write_text("x")
    code, _, err = run_main("codegen", PAPER_CONFIG, "--out", tmp_path / "f")
    assert code == 2 and "--out" in one_error_line(err)
    code, _, err = run_main("codegen", PAPER_CONFIG, "--out", tmp_path / "c", "--json", tmp_path)
    assert code == 2 and "--json" in one_error_line(err)


# ---------------------------------------------------------------------------- atomic writes
def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if ".tmp" in p.name or "auvsym-" in p.name]


def test_atomic_write_replaces_and_leaves_nothing_behind(tmp_path):
    f = tmp_path / "r.json"
    f.write_text("old")
    _io.atomic_write_text(f, "new")
    assert f.read_text() == "new" and _leftovers(tmp_path) == []
    assert (f.stat().st_mode & 0o777) == 0o666 & ~_umask()


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_a_failed_atomic_write_keeps_the_old_file(tmp_path):
    f = tmp_path / "r.npz"
    f.write_text("old")
    with pytest.raises(RuntimeError), _io.atomic_path(f) as tmp:
        assert tmp.suffix == ".npz" and tmp.parent == tmp_path
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert f.read_text() == "old" and _leftovers(tmp_path) == []


def test_atomic_write_goes_through_a_symlink(tmp_path):
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    _io.check_output_file(link, "--json")
    _io.atomic_write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_staged_dir_moves_files_on_success_and_nothing_on_failure(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.c").write_text("old a")
    with pytest.raises(RuntimeError), _io.staged_dir(out) as stage:
        (stage / "a.c").write_text("new a")
        raise RuntimeError("compiler crashed")
    assert (out / "a.c").read_text() == "old a" and sorted(os.listdir(out)) == ["a.c"]
    with _io.staged_dir(out) as stage:
        (stage / "a.c").write_text("new a")
        (stage / "b.h").write_text("b")
    assert (out / "a.c").read_text() == "new a" and sorted(os.listdir(out)) == ["a.c", "b.h"]


# ------------------------------------------------------------------------------- progress
def test_stages_lines_off_a_terminal_and_silent_when_quiet():
    err = io.StringIO()
    with Stages("simulate", ["a", "b", "c"], stream=err, tty=False) as st:
        with st.stage("a"):
            pass
        with st.stage("b"):
            pass
    lines = err.getvalue().splitlines()
    assert [ln.split()[-1] for ln in lines] == ["a", "b"] and "1/3" in lines[0]
    quiet = io.StringIO()
    with Stages("simulate", ["a"], stream=quiet, tty=False, quiet=True) as st:
        with st.stage("a"):
            pass
    assert quiet.getvalue() == ""


def test_stages_bar_on_a_terminal_ends_full_when_a_step_is_skipped():
    err = io.StringIO()
    with Stages("codegen", ["a", "b", "c"], stream=err, tty=True) as st:
        with st.stage("a"):
            pass
        with st.stage("c"):
            pass
    assert "2/2" in err.getvalue() and "100%" in err.getvalue()


def test_codegen_progress_and_quiet(tmp_path):
    code, out, err = run_main("codegen", PAPER_CONFIG, "--out", tmp_path / "c",
                              "--vectors-seconds", "0.2", "--json", tmp_path / "c" / "e.json")
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if ln.startswith("codegen:")]
    assert len(lines) == 2 and "2/2" in lines[-1] and lines[-1].endswith("test vectors"), err
    manifest = json.loads((tmp_path / "c" / "manifest.json").read_text())
    assert manifest["out_dir"] == str(tmp_path / "c")
    assert json.loads((tmp_path / "c" / "e.json").read_text())["out_dir"] == str(tmp_path / "c")
    assert not [p for p in os.listdir(tmp_path / "c") if p.startswith(".")]
    code, out2, err2 = run_main("--quiet", "codegen", PAPER_CONFIG, "--out", tmp_path / "c",
                                "--vectors-seconds", "0.2")
    assert code == 0 and err2 == "" and out2.splitlines()[1:] == out.splitlines()[1:]


def test_simulate_progress_and_quiet(tmp_path):
    args = ("simulate", PAPER_CONFIG, "--out", tmp_path / "run", "--horizon", "0.2",
            "--no-validate", "--no-compile")
    code, _, err = run_main(*args)
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if ln.startswith("simulate:")]
    assert [ln.split("] ", 1)[1] for ln in lines][:2] == ["building the problem",
                                                          "compiling and integrating"], err
    code, _, err = run_main(*args, "--quiet")
    assert code == 0 and err == ""


# ------------------------------------------------------------------- the config fingerprint
def test_the_fingerprint_follows_the_config_not_its_folder(tmp_path, paper_config_dict):
    from auvsym.config import from_dict

    a = config_fingerprint(from_dict(paper_config_dict, base_dir="/a"))
    b = config_fingerprint(from_dict(copy.deepcopy(paper_config_dict), base_dir="/b"))
    assert a == b and len(a["sha256"]) == 64
    d = copy.deepcopy(paper_config_dict)
    rise_section(d, "gains")["k1"] = [2 * v for v in rise_section(d, "gains")["k1"]]
    c = config_fingerprint(from_dict(d))
    assert c["sha256"] != a["sha256"]
    assert [k for k in a["sections"] if a["sections"][k] != c["sections"][k]] == ["gains"]


def test_the_fingerprint_follows_the_vehicle_file(tmp_path, paper_config_dict):
    from auvsym.config import from_dict

    src = ROOT / "auvsym" / "model" / "vehicles" / "data" / "nps_auv.yaml"
    veh = tmp_path / "veh.yaml"
    veh.write_text(src.read_text())
    d = dict(paper_config_dict, vehicle="veh.yaml")
    a = config_fingerprint(from_dict(d, base_dir=tmp_path))
    veh.write_text(src.read_text() + "\n# edited\n")
    b = config_fingerprint(from_dict(d, base_dir=tmp_path))
    assert [k for k in a["sections"] if a["sections"][k] != b["sections"][k]] == ["vehicle"]


def _fake_check(sections: dict) -> dict:
    return {"bounds": {}, "choices": {}, "conditions": [], "verdict": "fails", "certain": True,
            "config_sha256": "x", "config_sections_sha256": sections}


def _stop_integration(monkeypatch):
    import auvsym.sim.integrate as integrate

    def stop(*a, **k):
        raise E.IntegrationError("stopped by the test")

    monkeypatch.setattr(integrate, "simulate", stop)


def test_simulate_refuses_a_check_made_for_another_config(monkeypatch, tmp_path,
                                                         paper_config_dict, write_config):
    from auvsym.config import load

    _stop_integration(monkeypatch)
    fp = config_fingerprint(load(PAPER_CONFIG))
    check = tmp_path / "check.json"
    check.write_text(json.dumps(_fake_check(fp["sections"])))
    d = copy.deepcopy(paper_config_dict)
    rise_section(d, "gains")["k1"] = [2 * v for v in rise_section(d, "gains")["k1"]]
    d["region"]["R_op"] = 0.5
    code, _, err = run_main("simulate", write_config(d), "--out", tmp_path / "run",
                            "--check-json", check)
    line = err.strip().splitlines()[-1]
    assert code == 2 and "made for another config" in line, err
    assert "`gains`" in line and "`region`" in line and "`network`" not in line
    # the same config passes (and reaches the integrator), as does one differing in
    # `simulation` only (check-gains does not read it)
    code, _, err = run_main("simulate", PAPER_CONFIG, "--out", tmp_path / "run",
                            "--check-json", check)
    assert code == 3 and "stopped by the test" in err, err
    d = copy.deepcopy(paper_config_dict)
    d["simulation"]["horizon"] = 5.0
    code, _, err = run_main("simulate", write_config(d), "--out", tmp_path / "run",
                            "--check-json", check)
    assert code == 3 and "stopped by the test" in err, err


def test_a_check_without_hash_is_used_with_a_warning(monkeypatch, tmp_path):
    _stop_integration(monkeypatch)
    check = tmp_path / "check.json"
    check.write_text(json.dumps({"bounds": {}, "choices": {}, "verdict": "fails",
                                 "certain": True}))
    code, _, err = run_main("simulate", PAPER_CONFIG, "--out", tmp_path / "run",
                            "--check-json", check)
    assert code == 3 and "records no config hash" in err, err


@pytest.mark.slow
def test_check_gains_records_the_hash_and_simulate_refuses_it_after_k1_doubles(
        tmp_path, paper_config_dict, write_config):
    """The scenario of the reliability issue, end to end."""
    check = tmp_path / "out" / "check.json"
    code, _, err = run_main("check-gains", PAPER_CONFIG, "--samples", "10", "--multistart", "0",
                            "--no-certify", "--json", check, "--quiet")
    assert code in (0, 1), err
    d = json.loads(check.read_text())
    from auvsym.config import load

    fp = config_fingerprint(load(PAPER_CONFIG))
    assert d["config_sha256"] == fp["sha256"] and d["config_sections_sha256"] == fp["sections"]
    doubled = copy.deepcopy(paper_config_dict)
    rise_section(doubled, "gains")["k1"] = [2 * v for v in rise_section(doubled, "gains")["k1"]]
    code, _, err = run_main("simulate", write_config(doubled), "--out", tmp_path / "run",
                            "--check-json", check, "--quiet")
    assert code == 2 and "section `gains`" in one_error_line(err), err


# --------------------------------------------------------------------------- one subprocess
def test_the_installed_command_refuses_an_output_directory_in_one_line(run_cli, tmp_path):
    res = run_cli("info", PAPER_CONFIG, "--json", tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.count("\n") == 1 and "--json" in res.stderr


def test_yaml_dump_of_the_paper_config_round_trips(paper_config_dict, write_config):
    """The fixtures above rely on it: safe_dump then our loader gives the same config."""
    from auvsym.config import load

    p = write_config(paper_config_dict)
    assert load(p).model_dump() == load(PAPER_CONFIG).model_dump()
    assert yaml.safe_load(p.read_text()) == paper_config_dict


def test_a_dotdot_path_is_checked_again_once_its_folder_exists(tmp_path):
    """`new/../x` names `x` once `new` exists: a directory or a dangling link there is seen."""
    quick = tmp_path / "q.yaml"
    cfg = yaml.safe_load(PAPER_CONFIG.read_text())
    cfg["disturbance"] = {"model": "none"}
    quick.write_text(yaml.safe_dump(cfg))
    (tmp_path / "adir").mkdir()
    code, _, err = run_main("info", quick, "--json", tmp_path / "new" / ".." / "adir")
    assert code == 2 and "is a directory" in one_error_line(err)
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere" / "x.json")
    code, _, err = run_main("info", quick, "--json", tmp_path / "new2" / ".." / "dangling")
    assert code == 0, err
    assert json.loads((tmp_path / "nowhere" / "x.json").read_text())["state_dimension"]
