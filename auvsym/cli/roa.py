"""``auvsym roa CONFIG --samples N --out DIR``: the region of attraction by Monte Carlo.

Runs N closed-loop simulations per radius on Dask (``--scheduler``: a local cluster by default,
``synchronous`` in-process, or a scheduler's address), from initial errors in random directions
scaled to the radius s of Theorem 2 (:mod:`auvsym.sim.roa`), and writes roa.json, roa.csv,
runs.csv and roa.png.

Exit codes: 0 done; 2 usage or configuration error (``--out`` and ``--check-json`` are checked
before any work); 3 a task failed for good, or the integrator could not finish a run inside the
certified radius (its prediction is then unchecked; the results are written first); 5 a run
inside the certified radius contradicts Theorem 2 (all outputs are written first); 6 a run
inside the certified radius did not converge in a mode the certificate does not cover (sampled:
"outside the certificate (sampled at R Hz)"; counted and named, outputs written first).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from auvsym.cli.common import add_config_command, int_at_least
from auvsym.cli.study import add_engine_options, open_study, write_study
from auvsym.errors import ConfigError, IntegrationError, PredictionError, TrackingError

if TYPE_CHECKING:
    from auvsym.verify.record import CheckRecord

__all__ = ["register", "parse_radii"]


def parse_radii(text: str) -> list[float]:
    """argparse type of ``--radii``: comma-separated positive finite numbers."""
    out = []
    for part in text.split(","):
        part = part.strip()
        try:
            v = float(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected numbers separated by commas; received "
                                             f"{part!r}") from None
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"every radius must be positive and finite; "
                                             f"received {part}")
        out.append(v)
    if not out:
        raise argparse.ArgumentTypeError("expected at least one radius")
    return out


def register(subparsers) -> None:
    """Add the ``roa`` subcommand."""
    p = add_config_command(
        subparsers, "roa", "region of attraction by Monte Carlo (converged fraction vs radius)",
        "Simulate N runs per radius from random initial errors scaled to the radius s of "
        "Theorem 2 (s = ||y(0)|| sqrt(2 max(m_high/2, 1) / min(1, m_low))), on Dask; write "
        "roa.json, roa.csv, runs.csv and roa.png. Runs inside a certified radius are checked "
        "against the theorem's predictions (exit 5 on a contradiction; exit 6 when, in "
        "sampled mode, which the certificate does not cover, such a run does not converge).",
        out_help="output directory (created)")
    p.add_argument("--samples", type=int_at_least(1), default=100, metavar="N",
                   help="runs per radius (default 100)")
    p.add_argument("--radii", type=parse_radii, metavar="R1,R2,...",
                   help="radii s (default: a geometric set around the certified radius, else "
                   "around the config's own s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the directions (default 0)")
    p.add_argument("--check-json", metavar="FILE",
                   help="check-gains results (`auvsym check-gains --json`) instead of running "
                   "the check; refused if made for another config")
    p.add_argument("--check-samples", type=int_at_least(1), metavar="N",
                   help="samples of the check-gains run when no --check-json is given "
                   "(default: the config's estimation.samples)")
    add_engine_options(p)
    p.set_defaults(func=_run)


def load_check(args, problem) -> tuple[CheckRecord | None, str]:
    """check-gains' result: ``--check-json`` (matched to the config) or a fresh run."""
    from auvsym.cli.simulate import check_made_for

    if args.check_json:
        check_made_for(args.check_data, problem, args)
        return args.check_data, f"read from {args.check_json}"
    from auvsym.cli.common import StageProgress
    from auvsym.verify import check_gains

    progress = StageProgress(enabled=not args.quiet)
    try:
        res = check_gains(problem, samples=args.check_samples, progress=progress)
        return res.record(), "auvsym.verify.check_gains" + (
            f" (samples {args.check_samples})" if args.check_samples else "")
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 -- no certified radius, the study still runs
        return None, f"auvsym.verify.check_gains failed: {type(exc).__name__}: {exc}"
    finally:
        progress.close()


def _run(args) -> int:
    from auvsym._io import check_outputs
    from auvsym.cli.simulate import read_check_json
    from auvsym.sim.montecarlo import Engine
    from auvsym.sim.roa import run_roa, write_outputs

    check_outputs(dirs=[("--out", args.out)],
                  inputs=[("config file", args.config), ("--check-json", args.check_json)])
    if args.check_json:
        args.check_data = read_check_json(args.check_json)
    source, problem, settings = open_study(args)
    if problem.analysis is None:
        raise ConfigError(f"roa: the radius of Theorem 2 is defined for the `rise_nn` "
                          f"controller; controller.type is `{problem.controller.name}`")
    if args.check_json:  # refused before the scheduler is contacted
        load_check(args, problem)
    with Engine(args.scheduler, args.workers, quiet=args.quiet) as engine:
        check, check_source = load_check(args, problem)  # the cluster is up meanwhile
        result = run_roa(source, engine, settings, samples=args.samples, radii=args.radii,
                         seed=args.seed, check=check, check_source=check_source,
                         batch=args.batch)
    out = write_study(args, result, write_outputs, print_table)
    for c in result["contradictions"]:
        print(f"auvsym: CONTRADICTION: run {c['run_index']} at radius {c['radius']:.6g} (seed "
              f"{c['seed']}, s = {c['s']:.6g}, eta(0) = {_vec(c['eta0'])}, nu(0) = "
              f"{_vec(c['nu0'])}): {'; '.join(c['reasons'])}", file=sys.stderr)
    for c in result["unresolved"]:
        print(f"auvsym: warning: run {c['run_index']} at radius {c['radius']:.6g} inside the "
              f"certified radius could not be checked (seed {c['seed']}, eta(0) = "
              f"{_vec(c['eta0'])}, nu(0) = {_vec(c['nu0'])}): {'; '.join(c['reasons'])}",
              file=sys.stderr)
    if result.get("unsettled"):
        print(f"auvsym: note: {len(result['unsettled'])} run(s) inside the certified radius "
              f"stayed in the region but have not converged by the horizon (no "
              f"contradiction: Theorem 2 gives e1 -> 0 with no rate; see roa.json "
              f"`unsettled`, or pass a longer --horizon)", file=sys.stderr)
    label = result.get("outside_certificate_label")
    for c in result.get("outside_certificate", []):
        print(f"auvsym: {label}: run {c['run_index']} at radius {c['radius']:.6g} (seed "
              f"{c['seed']}, s = {c['s']:.6g}, eta(0) = {_vec(c['eta0'])}, nu(0) = "
              f"{_vec(c['nu0'])}): {'; '.join(c['reasons'])}", file=sys.stderr)
    for f in result["failed_tasks"]:
        print(f"auvsym: task {f['task']} failed for good ({len(f['items'])} run(s) lost): "
              f"{f['error']}", file=sys.stderr)
    if result["contradictions"]:
        n = len(result["contradictions"])
        raise PredictionError(f"roa: {n} run(s) inside the certified radius contradict "
                              f"Theorem 2 (see {out / 'roa.json'} `contradictions`)")
    if result["failed_tasks"]:
        raise IntegrationError(f"roa: {len(result['failed_tasks'])} task(s) failed for good; "
                               f"partial results written to {out}")
    if result["unresolved"]:
        raise IntegrationError(f"roa: the integrator did not finish {len(result['unresolved'])} "
                               f"run(s) inside the certified radius, so Theorem 2's prediction "
                               f"could not be checked there (see {out / 'roa.json'} "
                               f"`unresolved`; the loop may be too stiff for CVODES at "
                               f"these gains: try looser simulation.rtol / atol)")
    if result.get("outside_certificate"):
        n = len(result["outside_certificate"])
        raise TrackingError(f"roa: {n} run(s) inside the certified radius did not converge, "
                            f"{label}: no contradiction, the certificate is about the "
                            f"continuous law (see {out / 'roa.json'} `outside_certificate`)")
    return 0


def _vec(v) -> str:
    return "[" + ", ".join(f"{float(x):.4g}" for x in v) + "]"


def _g(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    return f"{v:.4g}"


def print_table(result: dict, out: Path) -> None:
    """The terminal summary of a study."""
    st = result["settings"]
    print(f"roa           {st['samples']} runs per radius, seed {st['seed']}, {st['mode']}, "
          f"horizon {st['horizon']:g} s; scheduler {result['scheduler']}")
    cert = result["certified_radius"]
    if cert is not None:
        print(f"  certified radius   {cert:.6g} (check-gains verdict holds, certain)")
    else:
        raw = result.get("uncertified_radius")
        print("  certified radius   none (" + (result["check_source"] or "no check-gains")
              + ")" + ("" if raw is None else
                       f"; check-gains' radius {raw:.6g} is NOT certified"))
    print(f"  config's own s     {result['s_config']:.6g}; smallest reachable s "
          f"{result['s_floor']:.6g}")
    head = ("radius", "runs", "converged", "fraction", "lower95", "worst final |e1|",
            "tracked", "outside cert.", "note")
    rows = [(f"{r['radius']:.5g}", str(r["runs"]), str(r["converged"]), _g(r["fraction"]),
             _g(r["lower95"]), _g(r["worst_final_e1"]), str(r["tracked"]),
             str(r.get("outside_certificate", 0)), r["note"])
            for r in result["radii"]]
    w = [max(len(h), *(len(x[i]) for x in rows)) if rows else len(h)
         for i, h in enumerate(head)]
    print("  " + "  ".join(h.ljust(w[i]) for i, h in enumerate(head)).rstrip())
    for x in rows:
        print("  " + "  ".join(c.ljust(w[i]) for i, c in enumerate(x)).rstrip())
    rate = result.get("runs_per_second")
    print(f"  {sum(r['runs'] for r in result['radii'])} runs in {result['seconds']:.3g} s"
          + (f" ({rate:.1f} runs/s)" if rate else "") + f", {result['tasks']} tasks; "
          f"theorem-checked runs {result['theorem_checked_runs']}, contradictions "
          f"{len(result['contradictions'])}, unresolved {len(result['unresolved'])}, failed "
          f"tasks {len(result['failed_tasks'])}")
    if result.get("outside_certificate_label"):
        sc = result.get("sampled_condition") or {}
        print(f"  {result['outside_certificate_label']}: "
              f"{len(result.get('outside_certificate', []))} run(s) inside the certified "
              f"radius did not converge (not contradictions: the certificate is about the "
              f"continuous law; the sampled loop's necessary condition "
              f"{'holds' if sc.get('holds') else 'FAILS'}: fast mode {_g(sc.get('fast_mode'))} "
              f"against {_g(sc.get('limit'))})")
    else:
        print(f"  {result['theorem_checks_note']}")
    print("  converged: finished, max ||z|| <= R_op and final max |e1_i| < e1_threshold; "
          "tracked: finished and final max |e1_i| < e1_threshold (region not required)")
    print(f"  outputs     {out}")
