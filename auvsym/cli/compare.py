"""``auvsym compare CONFIG --out DIR``: RISE + NN against the controllers one would pick instead.

Every controller flies the config's scenario (:mod:`auvsym.sim.compare`); ``--model-error``
perturbs the plant while the controllers keep the nominal model, over ``--seeds`` plants. Writes
compare.json, compare.csv, compare.md and the figures compare_e1, compare_tau, compare_effort
to ``--out`` and prints the tables.

Exit codes: 0 every run finished, 2 configuration or usage error (``--out``, ``--settings``,
``--controllers`` and ``--model-error`` are checked before any work), 3 a run's integrator
failed (every file is written first; the table marks the row), 4 the C compiler failed.
"""

from __future__ import annotations

import json
import shlex
import sys
import warnings
from pathlib import Path

from auvsym.cli.common import Stages, add_config_command, int_at_least, positive_float
from auvsym.errors import ConfigError, IntegrationError, UsageError

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``compare`` subcommand to the CLI's subparsers."""
    from auvsym.sim.compare import DEFAULT_CONTROLLERS

    p = add_config_command(
        subparsers, "compare", "run RISE + NN and baseline controllers on one scenario",
        "Run several registered controllers (default: " + ", ".join(DEFAULT_CONTROLLERS)
        + ") on the same trajectory, disturbance, initial state and integrator settings, "
        "nominal or with the plant's parameters perturbed (--model-error), and write tables "
        "(compare.json, compare.csv, compare.md) and figures to --out (docs/compare.md).",
        out_help="output directory (created)")
    p.add_argument("--controllers", metavar="A,B,...",
                   help="registered controller names, comma-separated (default "
                   + ",".join(DEFAULT_CONTROLLERS) + ")")
    p.add_argument("--model-error", metavar="SPEC",
                   help="perturb the plant, e.g. mass=0.2,damping=0.3 (relative half-widths "
                   "of uniform draws; keys mass, damping); the controllers keep the nominal "
                   "model")
    p.add_argument("--seeds", type=int_at_least(1), default=None, metavar="N",
                   help="with --model-error: N perturbed plants, seeds 0..N-1 (default 1); the "
                   "table reports the worst case and the mean")
    p.add_argument("--settings", metavar="FILE",
                   help="YAML mapping controller name -> its settings (overrides the defaults "
                   "of docs/compare.md 'Gains')")
    p.add_argument("--settle-band", type=positive_float, metavar="E",
                   help="settling band |e1_i| <= E [m, rad] (default simulation.e1_threshold)")
    p.add_argument("--output-dt", type=positive_float, metavar="S",
                   help="output grid spacing [s] (default simulation.output_dt); saturation "
                   "time and total variation are measured on it")
    p.add_argument("--trajectory", type=int, default=0, metavar="INDEX",
                   help="index of the trajectory in the config (default 0)")
    p.add_argument("--svg", action="store_true", help="also write SVG figures")
    p.add_argument("--no-compile", action="store_true",
                   help="run CasADi's virtual machine instead of compiled C")
    p.set_defaults(func=_run)


def _controller_list(text: str | None) -> list[str]:
    from auvsym.control import controller_names
    from auvsym.sim.compare import DEFAULT_CONTROLLERS

    if text is None:
        return list(DEFAULT_CONTROLLERS)
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UsageError("--controllers: empty; expected names such as rise_nn,pid")
    known = controller_names()
    for n in names:
        if n not in known:
            raise UsageError(f"--controllers: unknown controller `{n}`; expected one of "
                             f"{', '.join(known)}")
    if len(set(names)) != len(names):
        raise UsageError("--controllers: a controller is named twice")
    return names


def _read_settings(path: str | None, names: list[str]) -> dict[str, dict]:
    from auvsym.config.schema import load_yaml, read_text

    if path is None:
        return {}
    data = load_yaml(read_text(path, "--settings"), path)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping controller name -> settings; received "
                          f"{type(data).__name__}")
    for key, value in data.items():
        if key not in names:
            raise ConfigError(f"{path}: `{key}` is not among the compared controllers "
                              f"({', '.join(names)})")
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: {key}: expected a mapping of settings; received "
                              f"{type(value).__name__}")
    return {str(k): dict(v) for k, v in data.items()}


def _run(args) -> int:
    from auvsym._io import check_outputs
    from auvsym.model.perturb import parse_model_error

    check_outputs(dirs=[("--out", args.out)], inputs=[("config file", args.config)])
    names = _controller_list(args.controllers)
    spec = None if args.model_error is None else parse_model_error(args.model_error)
    if args.seeds is not None and spec is None:
        raise UsageError("--seeds: only with --model-error (the nominal plant is one plant)")
    seeds = 1 if args.seeds is None else args.seeds
    settings = _read_settings(args.settings, names)
    n_plants = 1 if spec is None else seeds
    plan = ["building the problem"]
    plan += [f"{n}" + ("" if spec is None else f" (plant seed {s})")
             for n in names for s in range(n_plants)]
    plan += ["writing outputs and figures"]
    with Stages("compare", plan, quiet=args.quiet) as stages:
        return _cmd_compare(args, stages, names, spec, seeds, settings)


def _cmd_compare(args, stages, names, spec, seeds, settings) -> int:
    from auvsym._casadi.compile_cache import CompilerWarning
    from auvsym._io import staged_dir
    from auvsym.problem import build_problem
    from auvsym.sim import compare as cmp

    with stages.stage("building the problem"):
        problem = build_problem(args.config)
    if not 0 <= args.trajectory < len(problem.trajectories):
        raise ConfigError(f"--trajectory: index {args.trajectory} out of range; the config has "
                          f"{len(problem.trajectories)} trajectories")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CompilerWarning)
        res = cmp.compare(problem, names, index=args.trajectory, settings=settings,
                          model_error=spec, seeds=seeds, settle_band=args.settle_band,
                          output_dt=args.output_dt,
                          compile=not args.no_compile, config_path=str(args.config),
                          progress=stages.stage)
    shown = set()
    for w in caught:
        if issubclass(w.category, CompilerWarning) and str(w.message) not in shown:
            shown.add(str(w.message))
            print(f"auvsym: warning: {w.message}", file=sys.stderr)
    command = _command_line(args)
    out = Path(args.out)
    from auvsym.sim.outputs import json_default

    data = res.to_dict()
    data["command"] = command
    with stages.stage("writing outputs and figures"), staged_dir(out) as stage:
        (stage / "compare.json").write_text(json.dumps(data, indent=2, default=json_default))
        (stage / "compare.csv").write_text(cmp.csv_text(res))
        (stage / "compare.md").write_text(cmp.markdown_text(res, command))
        cmp.write_figures(stage, res, svg=args.svg)
    for title, rows in cmp.report_tables(res):
        print(title)
        print(cmp.text_table(rows))
        print()
    print(f"outputs       {out} (compare.json, compare.csv, compare.md, "
          f"{', '.join(f + '.png' for f in cmp.FIGURES)})")
    if not res.success:
        fails = res.failures()
        raise IntegrationError(f"compare: {len(fails)} run(s) failed: {fails[0]}"
                               + (f" (and {len(fails) - 1} more, see {out / 'compare.json'})"
                                  if len(fails) > 1 else ""))
    return 0


def _command_line(args) -> str:
    """The command that reproduces this run (recorded in compare.json and compare.md)."""
    parts = ["auvsym", "compare", str(args.config)]
    for opt, value in (("--controllers", args.controllers), ("--model-error", args.model_error),
                       ("--seeds", args.seeds), ("--settings", args.settings),
                       ("--settle-band", args.settle_band), ("--output-dt", args.output_dt),
                       ("--trajectory",
                                                            args.trajectory or None)):
        if value is not None:
            parts += [opt, str(value)]
    if args.no_compile:
        parts.append("--no-compile")
    parts += ["--out", str(args.out)]
    return " ".join(shlex.quote(p) for p in parts)
