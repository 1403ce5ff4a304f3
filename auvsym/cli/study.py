"""What ``roa`` and ``sweep`` share: the engine and simulation options, the problem and
kernel settings a study runs on, and the staged writing of its outputs."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from auvsym.cli.common import int_at_least, positive_float

__all__ = ["add_engine_options", "open_study", "write_study"]


def add_engine_options(p: argparse.ArgumentParser) -> None:
    """The options ``roa`` and ``sweep`` share: scheduler, workers, batch, simulation."""
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="`synchronous` (in this process), or a Dask scheduler address "
                   "(tcp://host:port); default: a local cluster, one single-threaded worker "
                   "process per core")
    p.add_argument("--workers", type=int_at_least(1),
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--batch", type=int_at_least(1),
                   help="simulations per task (default: about four tasks per worker)")
    p.add_argument("--horizon", type=positive_float, help="simulated time [s]")
    p.add_argument("--mode", choices=("continuous", "sampled"), help="controller mode")
    p.add_argument("--trajectory", type=int, default=0, metavar="INDEX",
                   help="index of the trajectory in the config (default 0)")
    p.add_argument("--no-compile", action="store_true",
                   help="run CasADi's virtual machine instead of compiled C")


def open_study(args) -> tuple[Any, Any, Any]:
    """(source, problem, settings) of the study: the config as the workers rebuild it, its
    Problem in this process, and the kernel settings from the engine options."""
    from auvsym.sim.montecarlo import KernelSettings, ProblemSource, problem_for

    source = ProblemSource.of(args.config)
    problem = problem_for(source)
    settings = KernelSettings.resolve(problem, args.trajectory, horizon=args.horizon,
                                      mode=args.mode, compile=not args.no_compile)
    return source, problem, settings


def write_study(args, result: dict, write_outputs: Callable[[Path, dict], Any],
                print_table: Callable[[dict, Path], None]) -> Path:
    """Write the study's outputs into ``--out`` (staged: all files or none), then print its
    table; returns the output folder."""
    from auvsym._io import staged_dir

    out = Path(args.out)
    with staged_dir(out) as stage:
        write_outputs(stage, result)
    print_table(result, out)
    return out
