"""``auvsym sweep CONFIG --grid ks=100,1000 --grid alpha=1,2 --out DIR``: a gain grid.

Simulates the config's initial state (and optionally N random initial states at radius S) for
every grid point on Dask, and with ``--check`` also runs check-gains at every point (reduced
samples), so the table shows the simulated behaviour beside where (35) certifies. Writes
sweep.json, sweep.csv and sweep.png.

Exit codes: 0 done; 2 usage or configuration error (``--out`` is checked before any work); 3 a
task failed for good (the partial results are written first).
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

from auvsym.cli.common import add_config_command, fmt_value, int_at_least, positive_float
from auvsym.cli.study import add_engine_options, open_study, write_study
from auvsym.errors import ConfigError, IntegrationError

__all__ = ["register", "check_point"]

#: Default samples of the per-point check-gains run.
CHECK_SAMPLES = 1000


def register(subparsers) -> None:
    """Add the ``sweep`` subcommand."""
    p = add_config_command(
        subparsers, "sweep", "simulate a grid of RISE gains (and check (35) at each point)",
        "For every point of the grid (the cartesian product of the --grid axes; a value sets "
        "all six entries of that gain) simulate the config's initial state, optionally N "
        "random initial states at radius S, and with --check run check-gains there; write "
        "sweep.json, sweep.csv and sweep.png.",
        out_help="output directory (created)")
    p.add_argument("--grid", action="append", required=True, metavar="NAME=V1,V2,...",
                   help="a gain axis: k1, ks, alpha or beta with its values (repeatable)")
    p.add_argument("--samples", type=int_at_least(1), metavar="N",
                   help="random initial states per point, at --radius")
    p.add_argument("--radius", type=positive_float, metavar="S",
                   help="radius s of Theorem 2 of the random initial states")
    p.add_argument("--seed", type=int, default=0, help="seed of the random directions")
    p.add_argument("--check", action="store_true",
                   help="also run check-gains at every grid point (reduced samples)")
    p.add_argument("--check-samples", type=int_at_least(1), default=CHECK_SAMPLES, metavar="N",
                   help=f"samples of each check-gains run (default {CHECK_SAMPLES})")
    add_engine_options(p)
    p.set_defaults(func=_run)


def check_point(ctx: tuple, point: dict) -> dict:
    """check-gains at one grid point (an engine task body, on a worker): verdict, certainty,
    whether (35) certifies, the failing conditions and the region-of-attraction radius."""
    import numpy as np

    from auvsym.sim.montecarlo import problem_for
    from auvsym.verify import check_gains
    from auvsym.verify.conditions import REPORTED_ONLY

    source, samples = ctx
    pb = problem_for(source).with_gains(**{k: np.full(6, float(v)) for k, v in point.items()})
    d = check_gains(pb, samples=samples, multistart=1, suggest=False).to_dict()
    ch = d["choices"]
    return {"verdict": d["verdict"], "certain": d["certain"],
            "certified": bool(d["verdict"] == "holds" and d["certain"]),
            "failing": [c["id"] for c in d["conditions"]
                        if not c["holds"] and c["id"] not in REPORTED_ONLY],
            "region_of_attraction_radius": ch.get("region_of_attraction_radius"),
            "s_required": ch.get("s_required"), "samples": samples}


def _run(args) -> int:
    from auvsym._io import check_outputs
    from auvsym.sim.montecarlo import Engine
    from auvsym.sim.sweep import parse_grid, run_sweep, write_outputs

    check_outputs(dirs=[("--out", args.out)], inputs=[("config file", args.config)])
    grid = parse_grid(args.grid)
    if (args.samples is None) != (args.radius is None):
        raise ConfigError("sweep: --samples N and --radius S go together (N random initial "
                          "states at radius S)")
    source, _problem, settings = open_study(args)
    check_fn = functools.partial(check_point, (source, args.check_samples)) if args.check \
        else None
    with Engine(args.scheduler, args.workers, quiet=args.quiet) as engine:
        result = run_sweep(source, engine, settings, grid=grid, samples=args.samples or 0,
                           radius=args.radius, seed=args.seed, check_fn=check_fn,
                           batch=args.batch)
    out = write_study(args, result, write_outputs, print_table)
    for f in result["failed_tasks"]:
        print(f"auvsym: {f['kind']} task {f['task']} failed for good ({len(f['items'])} "
              f"item(s) lost): {f['error']}", file=sys.stderr)
    if result["failed_tasks"]:
        raise IntegrationError(f"sweep: {len(result['failed_tasks'])} task(s) failed for good; "
                               f"partial results written to {out}")
    return 0


_g = fmt_value


def print_table(result: dict, out: Path) -> None:
    """The terminal table: one row per grid point."""
    from auvsym.sim.sweep import table_rows

    st = result["settings"]
    print(f"sweep         {len(result['points'])} grid points, {st['mode']}, horizon "
          f"{st['horizon']:g} s; scheduler {result['scheduler']}")
    keys, rows = table_rows(result)
    show = [k for k in keys if not (k.startswith("random") and not st["samples"])
            and not (k in ("verdict", "certain", "certified") and not st["checked"])]
    cells = [[_g(r[k]) for k in show] for r in rows]
    w = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(show)]
    print("  " + "  ".join(k.ljust(w[i]) for i, k in enumerate(show)).rstrip())
    for c in cells:
        print("  " + "  ".join(x.ljust(w[i]) for i, x in enumerate(c)).rstrip())
    rate = result.get("runs_per_second")
    print(f"  {result['runs']} runs in {result['seconds']:.3g} s"
          + (f" ({rate:.1f} runs/s)" if rate else "")
          + (f"; check-gains {result['check_seconds']:.3g} s" if result["check_seconds"]
             else "") + f"; failed tasks {len(result['failed_tasks'])}")
    print(f"  outputs     {out}")
