"""``auvsym simulate CONFIG --out DIR``: run the closed loop, write series, summary and figures.

Exit codes: 0 the run finished and every applicable prediction held, 2 configuration or usage
error (``--out`` and ``--check-json`` are checked before any work, and a ``--check-json`` made
for another config is refused), 3 the integrator failed (partial results are written first),
4 the C compiler failed, 5 the run finished but a prediction of a certificate that covers it
failed (a contradiction), 6 the run did not track (diverged, left the region, final error above
the threshold; in sampled mode a state that became non-finite) and no certificate covers it
(docs/simulate.md, "Outcome"). Progress of the long steps goes to stderr (``--quiet`` silences
it).
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from auvsym.cli.common import Stages, add_config_command, fmt_value, positive_float
from auvsym.errors import ConfigError, IntegrationError, PredictionError, TrackingError
from auvsym.layout import DOF_NAMES

if TYPE_CHECKING:
    from auvsym.verify.record import CheckRecord

__all__ = ["register", "read_check_json", "check_made_for"]

_DOF = DOF_NAMES


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand to the CLI's subparsers."""
    p = add_config_command(
        subparsers, "simulate", "simulate the closed loop; write time series, summary and figures",
        "Simulate the RISE + NN closed loop of a config on compiled C (CVODES/IDAS or sampled "
        "data), write timeseries.npz/.csv, summary.json and figures to --out, and check the "
        "predictions of Theorem 2 along the run. Exit 3 if the integrator fails, 5 if a "
        "prediction of a certificate that covers the run fails, 6 if the run does not track "
        "and no certificate covers it.",
        out_help="output directory (created)")
    p.add_argument("--integrator", choices=("cvodes", "idas"), help="continuous mode solver")
    p.add_argument("--method", choices=("adams", "bdf"),
                   help="CVODES method (default adams: functional iteration, no Jacobian)")
    p.add_argument("--mode", choices=("continuous", "sampled"), help="controller mode")
    p.add_argument("--rtol", type=positive_float, help="relative tolerance (continuous)")
    p.add_argument("--atol", type=positive_float, help="absolute tolerance (continuous)")
    p.add_argument("--rate", type=positive_float, help="controller rate [Hz] (sampled)")
    p.add_argument("--horizon", type=positive_float, help="simulated time [s]")
    p.add_argument("--output-dt", type=positive_float, help="output grid spacing [s]")
    p.add_argument("--trajectory", type=int, default=0, metavar="INDEX",
                   help="index of the trajectory in the config (default 0)")
    p.add_argument("--no-validate", action="store_true", help="skip the theorem checks")
    p.add_argument("--check-json", metavar="FILE",
                   help="read check-gains results from this JSON (from `auvsym check-gains "
                   "--json`) instead of computing them; refused if made for another config "
                   "(any section but `simulation` differs)")
    p.add_argument("--svg", action="store_true", help="also write SVG figures")
    p.add_argument("--no-compile", action="store_true",
                   help="run CasADi's virtual machine instead of compiled C")
    p.set_defaults(func=_run)


_fmt = fmt_value


def _print_summary(summary: dict, out: Path) -> None:
    run = summary["run"]
    lib = run.get("library") or {}
    backend = "compiled C" if run["compiled"] else "CasADi VM"
    if not run["success"]:
        print(f"FAILED        {run['message']}")
    print(f"simulate      {run['mode']} / {run['integrator']} ({run['method']}), {backend}; "
          f"t = 0 .. {run['t_end_s']:g} s of {run['horizon_s']:g} s")
    if lib.get("path"):
        print(f"  library     {lib['path']} ({'built' if lib.get('rebuilt') else 'cached'})")
    wt = run["wall_time_s"]
    print(f"  wall time   build {wt['build']:.3f} s, integrate {wt['integrate']:.3f} s")
    st = run["stats"]
    if st:
        print("  stats       " + ", ".join(f"{k} {v}" for k, v in st.items()))
    te = summary["tracking_error"]
    unit = dict(zip(_DOF, ("m", "m", "m", "rad", "rad", "rad"), strict=True))
    print("  |e1| final  " + "  ".join(f"{k} {te[k]['final_abs_e1']:.3g} {unit[k]}" for k in _DOF))
    print("  |e1| max    " + "  ".join(f"{k} {te[k]['max_abs_e1']:.3g} {unit[k]}" for k in _DOF))
    if "max_W_hat_fro" in summary:
        print(f"  weights     max ||W_hat||_F {summary['max_W_hat_fro']:.4g}, "
              f"max ||V_hat||_F {summary['max_V_hat_fro']:.4g}")
    print(f"  outputs     {out}")


def _print_table(table: dict) -> None:
    print("theorem checks (sim/validate.py):")
    rows = table["rows"]
    w = max(len(r["check"]) for r in rows) if rows else 10
    for r in rows:
        mark = {True: "held", False: "FAILED", None: "n/a"}[r["holds"]]
        if r["holds"] is False and not r["predicted_by_theorem"]:
            mark = "no*"
        if r.get("applies") is False:
            mark = "n/a"
        print(f"  {r['check']:<{w}}  {mark:<6}  realized {_fmt(r['realized']):>10}  "
              f"predicted {_fmt(r['predicted']):>10}  {r['note']}")
    if any(r["holds"] is False and not r["predicted_by_theorem"] and r.get("applies", True)
           for r in rows):
        print("  no* = did not hold, but no certificate predicts it for this run (Theorem 2 "
              "predicts it only when (35) holds for certain, in continuous time; check-gains "
              f"verdict: {table.get('verdict')})")
    secs = table.get("check_seconds")
    took = f" ({secs:.1f} s; pass --check-json FILE to reuse a saved result)" \
        if secs is not None and secs > 1 else ""
    print(f"  check-gains results: {table.get('check_source')}{took}")
    na = table.get("not_applicable") or []
    if na:
        print(f"  not applicable (the run left the region the bounds hold on): {'; '.join(na)}")
    outcome = table.get("outcome")
    if table.get("failures"):
        tail = f": {len(table['failures'])} failed prediction(s)"
    elif table.get("not_tracking"):
        tail = f": {'; '.join(table['not_tracking'])}"
    else:
        tail = " (every applicable check held)"
    print(f"  outcome: {_outcome_label(table)}{tail}")
    if outcome == "outside the certificate":
        for why in table.get("outside_certificate") or []:
            print(f"  outside the certificate: {why}")
    for line in table.get("warnings", []):
        print(f"  WARNING: {line}")


def _outcome_label(table: dict) -> str:
    """The outcome with the mode it is about, e.g. "outside the certificate (sampled at
    500 Hz)"."""
    outcome = str(table.get("outcome"))
    sampled = table.get("sampled")
    if outcome == "outside the certificate" and sampled:
        return f"{outcome} (sampled at {sampled['rate']:g} Hz)"
    return outcome


def read_check_json(path: str) -> CheckRecord | None:
    """The check-gains result in ``path`` (read before any work), or a ConfigError. JSON
    ``null`` stands for "no results" (the theorem table then says so)."""
    from auvsym.verify.record import CheckRecord

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except IsADirectoryError:
        raise ConfigError(f"--check-json: `{path}` is a directory; expected the JSON file of "
                          f"`auvsym check-gains --json`") from None
    except FileNotFoundError:
        raise ConfigError(f"--check-json: file `{path}` not found") from None
    except OSError as exc:
        raise ConfigError(f"--check-json: cannot read `{path}`: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"--check-json: `{path}` is not valid JSON: "
                          f"{' '.join(str(exc).split())}") from None
    if data is None:
        return None
    return CheckRecord.from_json(data, f"--check-json: `{path}`")


def check_made_for(data: CheckRecord | None, problem, args) -> None:
    """Refuse a check-gains result recorded for another config (its section hashes differ)."""
    from auvsym.cli.common import config_fingerprint
    from auvsym.config.fingerprint import differing_sections

    if data is None:
        return
    recorded = data.sections
    if recorded is None:
        print(f"auvsym: warning: --check-json `{args.check_json}` records no config hash "
              f"(`config_sha256`); cannot tell which config it was made for", file=sys.stderr)
        return
    diff = differing_sections(recorded, config_fingerprint(problem.config)["sections"])
    if diff:
        names = ", ".join(f"`{k}`" for k in diff)
        raise ConfigError(f"--check-json: `{args.check_json}` was made for another config: "
                          f"section{'s' if len(diff) > 1 else ''} {names} of {args.config} "
                          f"differ{'' if len(diff) > 1 else 's'} from the one checked; rerun "
                          f"`auvsym check-gains {args.config} --json {args.check_json}`")


def _stage(args, name: str):
    """The progress step ``name`` of this run (a no-op outside :func:`_run`)."""
    stages = getattr(args, "stages", None)
    return stages.stage(name) if stages is not None else contextlib.nullcontext()


def _load_check(args, problem):
    if args.check_json:
        if hasattr(args, "check_data"):  # read (and matched to the config) by _run
            return args.check_data, f"read from {args.check_json}"
        return read_check_json(args.check_json), f"read from {args.check_json}"
    from auvsym.cli.check import run_check_gains

    with _stage(args, "check-gains (pass --check-json FILE to reuse a saved result)"):
        return run_check_gains(problem)


def _run(args) -> int:
    """Check the outputs and inputs before any work, then run with a progress display."""
    from auvsym._io import check_outputs

    check_outputs(dirs=[("--out", args.out)])
    if args.check_json and not args.no_validate:
        args.check_data = read_check_json(args.check_json)
    validating = not args.no_validate
    plan = ["building the problem", "compiling and integrating"]
    if validating and not args.check_json:
        plan.append("check-gains (pass --check-json FILE to reuse a saved result)")
    plan += ["theorem checks"] * validating + ["writing outputs and figures"]
    with Stages("simulate", plan, quiet=args.quiet) as stages:
        args.stages = stages
        return _cmd_simulate(args)


def _cmd_simulate(args) -> int:
    from auvsym._io import staged_dir
    from auvsym.problem import build_problem
    from auvsym.sim import integrate, outputs, plots

    with _stage(args, "building the problem"):
        problem = build_problem(args.config)
    if not 0 <= args.trajectory < len(problem.trajectories):
        raise ConfigError(f"--trajectory: index {args.trajectory} out of range; the config has "
                          f"{len(problem.trajectories)} trajectories")
    if hasattr(args, "check_data") and problem.analysis is not None:
        check_made_for(args.check_data, problem, args)
    from auvsym._casadi.compile_cache import CompilerWarning

    with warnings.catch_warnings(record=True) as caught, \
            _stage(args, "compiling and integrating"):
        warnings.simplefilter("always", CompilerWarning)
        result = integrate.simulate(
            problem, args.trajectory, mode=args.mode, integrator=args.integrator,
            method=args.method, rtol=args.rtol, atol=args.atol, rate=args.rate,
            horizon=args.horizon, output_dt=args.output_dt, compile=not args.no_compile)
    for w in caught:
        if issubclass(w.category, CompilerWarning):
            print(f"auvsym: warning: {w.message}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    out = Path(args.out)
    series = outputs.time_series(result)
    summary = outputs.summarize(result, series)
    table = None
    if problem.analysis is None and not args.no_validate:
        print(f"auvsym: note: theorem checks skipped: Theorem 2 is about the rise_nn controller "
              f"(controller.type is `{problem.controller.name}`)", file=sys.stderr)
    elif not args.no_validate:
        import auvsym.sim.validate as validate

        start = time.perf_counter()
        check, source = _load_check(args, problem)
        check_seconds = time.perf_counter() - start
        sc = problem.simulation
        with _stage(args, "theorem checks"):
            table = validate.validate(result, series, check, check_source=source,
                                      e1_threshold=sc.e1_threshold,
                                      final_window=sc.final_window)
        table["check_seconds"] = check_seconds
        summary["theorem_checks"] = table
    # the run's outcome: the integrator's and the theorem table's (docs/simulate.md, "Outcome")
    outcome = "not checked" if table is None else table["outcome"]
    diverged = not result.success and result.mode == "sampled"
    if diverged:
        # the sampled loop is a fixed-step map: a non-finite state is the discrete loop
        # diverging, not an integrator giving up; no certificate covers the sampled loop
        outcome = _sampled_divergence(table)
        if table is not None and outcome != "failed":
            table["outcome"] = outcome
            table.setdefault("not_tracking", []).insert(0, f"diverged: {result.message}")
    elif not result.success:
        outcome = "integrator failed"
    summary["success"] = bool(result.success and outcome in ("held", "not checked"))
    summary["verdict"] = outcome
    summary["verdict_detail"] = None if table is None else _outcome_label(table)
    summary["failures"] = [] if table is None else table["failures"]
    summary["not_tracking"] = (([f"diverged: {result.message}"] if diverged else [])
                               if table is None else table.get("not_tracking", []))
    with _stage(args, "writing outputs and figures"), staged_dir(out) as stage:
        outputs.write_outputs(stage, result, series, summary)
        if series["t"].size >= 2:
            plots.write_figures(stage, series, svg=args.svg)
    _print_summary(summary, out)
    if table is not None:
        _print_table(table)
    if not result.success:
        print(f"partial results (t <= {series['t'][-1]:g} s) written to {out}", file=sys.stderr)
        if not diverged:
            raise IntegrationError(result.message)
    if outcome == "failed":
        fails = summary["failures"]
        raise PredictionError(f"simulate: {len(fails)} prediction(s) failed: {fails[0]}"
                              + (f" (and {len(fails) - 1} more, see {out / 'summary.json'})"
                                 if len(fails) > 1 else ""))
    if outcome in ("did not track", "outside the certificate"):
        why = summary["not_tracking"]
        label = ("no certificate covers this run" if outcome == "did not track"
                 else summary["verdict_detail"] or outcome)
        raise TrackingError(f"simulate: did not track, {label}: {why[0]}"
                            + (f" (and {len(why) - 1} more, see {out / 'summary.json'})"
                               if len(why) > 1 else ""))
    return 0


def _sampled_divergence(table: dict | None) -> str:
    """The outcome of a sampled run whose state became non-finite: "outside the certificate"
    when check-gains certifies the continuous loop, else "did not track"."""
    if table is None:
        return "did not track"
    if table["outcome"] == "failed":  # a certified figure exceeded before: a contradiction
        return "failed"
    return "outside the certificate" if table.get("outside_certificate") else "did not track"
