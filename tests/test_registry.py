"""The bound registry: one registered spec reaches the bounds, the reports, the JSON, the
progress display and the simulation's theorem table; runs keep no module state."""

import io
import json

import numpy as np
import pytest
from helpers import toy_config

import auvsym
from auvsym.cli.common import StageProgress
from auvsym.sim import outputs, simulate, validate
from auvsym.verify import (
    DEFAULT_REGISTRY,
    BoundSpec,
    Figure,
    Progress,
    Registry,
    Stage,
    Validation,
    check_gains,
    sampling,
)
from auvsym.verify import report as rep
from auvsym.verify.record import CheckRecord

pytestmark = pytest.mark.e2e

QUICK = {"samples": 300, "multistart": 1, "certify": False}


def toy_certifier(ctx, _shared, estimate):
    R = ctx.problem.region.R_op
    return Figure.combine("toy", estimate=estimate, bound=R,
                          bound_method="||e1|| <= ||z|| <= R_op", note="a toy figure")


def toy_estimator(ctx, _shared):
    return 0.5 * ctx.problem.region.R_op


TOY = BoundSpec("toy", "sup ||e1||", "the operating region ||z|| <= R_op",
                certifier=toy_certifier, estimator=toy_estimator,
                validation=Validation("e1", "sup_norm", "sup ||e1|| <= toy"))


class Recorder(Progress):
    def __init__(self):
        self.events = []

    def plan(self, stages):
        self.events.append(("plan", tuple(stages)))

    def begin(self, stage):
        self.events.append(("begin", stage))

    def end(self, stage):
        self.events.append(("end", stage))


@pytest.fixture(scope="module")
def toy_problem():
    return auvsym.build_problem(toy_config())


def test_a_registered_spec_reaches_report_json_progress_and_validation(toy_problem, tmp_path):
    reg = DEFAULT_REGISTRY.with_spec(TOY, before="Jbar")
    assert "toy" not in DEFAULT_REGISTRY and "toy" in reg  # the default is not changed
    rec = Recorder()
    res = check_gains(toy_problem, suggest=False, compile=False, progress=rec, registry=reg,
                      **QUICK)
    # bounds: computed by its own stage, after the registered ones
    f = res.bounds["toy"]
    assert f.value == toy_problem.region.R_op and f.method == "bound"
    assert f.estimate == 0.5 * toy_problem.region.R_op
    # progress: planned, begun and ended, last
    plan = rec.events[0]
    assert plan[0] == "plan" and plan[1][-1] == "toy"
    assert rec.events[-2:] == [("begin", "toy"), ("end", "toy")]
    # JSON, with the validation hook as data and in the registry's order
    d = res.to_dict()
    path = tmp_path / "r.json"
    rep.write_json(d, path)
    dj = json.loads(path.read_text())
    assert dj["bounds"]["toy"]["validation"] == {"signal": "e1", "statistic": "sup_norm",
                                                 "label": "sup ||e1|| <= toy", "params": {}}
    keys = list(dj["bounds"])
    assert keys.index("zeta5") < keys.index("toy") < keys.index("Jbar")
    # terminal and Markdown reports
    text = rep.terminal(dj, res.registry)
    row = next(line for line in text.splitlines() if line.startswith("toy "))
    assert "bound" in row and "a toy figure" in row
    assert text.index("\nzeta5 ") < text.index("\ntoy ") < text.index("\nJbar ")
    assert "| toy |" in rep.markdown(dj, res.registry)
    # the simulation's theorem table, from the JSON alone
    run = simulate(toy_problem, horizon=1.0, compile=False)
    series = outputs.time_series(run)
    table = validate.validate(run, series, CheckRecord.from_json(dj), check_source="test")
    by = {r["check"]: r for r in table["rows"]}
    toy_row = by["sup ||e1|| <= toy"]
    assert toy_row["realized"] == pytest.approx(np.linalg.norm(series["e1"], axis=1).max())
    assert toy_row["predicted"] == toy_problem.region.R_op and toy_row["holds"] is True
    labels = [r["check"] for r in table["rows"]]
    assert labels.index("sup ||N_d_dot|| <= zeta3") < labels.index("sup ||e1|| <= toy")


def test_default_registry_order_and_hooks(certified_check):
    assert DEFAULT_REGISTRY.keys() == ("zeta1", "zeta2", "zeta3", "zeta4", "zeta5", "Jbar",
                                       "delta", "m_low", "m_high", "rho")
    assert [s.name for s in DEFAULT_REGISTRY.stages] == [
        "m_low, m_high", "trajectory sups", "Jbar, delta", "zeta1, zeta3",
        "zeta2, zeta4, zeta5", "rho"]
    hooked = {s.key: s.validation.to_dict() for s in DEFAULT_REGISTRY if s.validation}
    # check-gains writes them into its JSON (a real result), where simulate reads them
    written = {k: f["validation"]
               for k, f in json.loads(certified_check.read_text())["bounds"].items()
               if isinstance(f, dict) and f.get("validation")}
    assert hooked == written


def test_registry_rejects_inconsistent_specs():
    with pytest.raises(ValueError, match="duplicate"):
        DEFAULT_REGISTRY.with_spec(TOY).with_spec(TOY)
    with pytest.raises(ValueError, match="no stage"):
        Registry(specs=(BoundSpec("x", "", "", certifier=toy_certifier, stage="nowhere"),))
    with pytest.raises(ValueError, match="statistic"):
        Validation("e1", "median", "x")
    reg = Registry().with_stage(Stage("a")).with_stage(Stage("b"), before="a")
    assert [s.name for s in reg.stages] == ["b", "a"]


def test_compile_setting_belongs_to_one_check(toy_problem, monkeypatch):
    """Two checks in one process with different compile settings do not affect each other:
    the setting and the caches live in each check's evaluator, not in a module."""
    from auvsym._casadi import compile_cache

    built = []

    class Fake:
        def __init__(self, functions):
            self.functions = {f.name(): f for f in functions}

    def fake_compile(functions, name, **kw):
        built.append(name)
        return Fake(functions)

    monkeypatch.setattr(compile_cache, "compile_functions", fake_compile)
    for name in ("set_compile", "_COMPILE", "_FAST", "_BUFFERS"):
        assert not hasattr(sampling, name), name
    vm = check_gains(toy_problem, suggest=False, compile=False, **QUICK)
    assert built == []
    compiled = check_gains(toy_problem, suggest=False, compile=True, **QUICK)
    n_compiled = len(built)
    assert n_compiled > 0
    vm2 = check_gains(toy_problem, suggest=False, compile=False, **QUICK)
    assert len(built) == n_compiled  # the compiled check left nothing switched on
    compiled2 = check_gains(toy_problem, suggest=False, compile=True, **QUICK)
    assert len(built) == 2 * n_compiled  # and nothing cached for the next check
    for other in (compiled, vm2, compiled2):
        for k, f in vm.bounds.figures.items():
            assert other.bounds[k].value == f.value, k


def test_stage_progress_lines_when_not_a_terminal():
    out = io.StringIO()
    p = StageProgress(out, tty=False)
    stages = ["a", "b b", "c (suggested gains)"]
    p.plan(stages)
    for s in stages:
        p.begin(s)
        p.end(s)
    p.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 3
    assert all(line.endswith(s) for line, s in zip(lines, stages, strict=True))
    assert "3/3" in lines[-1] and "100%" in lines[-1]
    quiet = io.StringIO()
    q = StageProgress(quiet, enabled=False, tty=False)
    q.plan(stages)
    for s in stages:
        q.begin(s)
        q.end(s)
    q.close()
    assert quiet.getvalue() == ""


def test_stage_progress_bar_on_a_terminal_reaches_the_last_stage():
    out = io.StringIO()
    p = StageProgress(out, tty=True)
    stages = [s.name for s in DEFAULT_REGISTRY.stages]
    p.plan(stages)
    for s in stages:
        p.begin(s)
        p.end(s)
    p.close()
    text = out.getvalue()
    assert f"{len(stages)}/{len(stages)}" in text and "100%" in text


@pytest.mark.slow
def test_check_gains_cli_progress_and_quiet(run_cli, write_config):
    cfg = toy_config()
    path = write_config(cfg, "toy.yaml")
    args = ("check-gains", path, "--samples", "300", "--multistart", "1", "--no-certify",
            "--no-compile")
    loud = run_cli(*args)
    assert loud.returncode in (0, 1), loud.stderr
    lines = [ln for ln in loud.stderr.splitlines() if ln.startswith("check-gains")]
    # stderr is a pipe here: one line per stage, the last one reached
    n = len(DEFAULT_REGISTRY.stages) + len(DEFAULT_REGISTRY.plan(
        auvsym.build_problem(cfg), reuse=True))
    assert len(lines) == n and f"{n}/{n}" in lines[-1], loud.stderr
    assert lines[-1].endswith("rho (suggested gains)")
    quiet = run_cli(*args, "--quiet")
    assert quiet.returncode == loud.returncode and quiet.stderr == ""
    assert quiet.stdout == loud.stdout
