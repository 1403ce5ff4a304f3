"""Monte Carlo throughput: simulations per second, serial in-process against a Dask cluster.

    .venv/bin/python benchmarks/montecarlo.py [--config examples/fischer2011.yaml]
                                              [--serial 100] [--runs 400] [--workers 2]

The workload is ``auvsym roa``'s: run k draws a unit direction of R^12, scales the initial
errors to the radius s (default: the config's own s, i.e. errors of the paper's size) and
simulates the full horizon (100 s for the paper) with the fast kernel (CVODES Adams on the
compiled ODE, statistics on the 2001-point output grid). Rows:

1. serial: a plain loop in this process (``sim.roa.run_at_radius``, no Dask);
2. cluster: the same runs mapped by :class:`auvsym.sim.montecarlo.Engine` on a LocalCluster of
   ``--workers`` single-threaded processes, timed after every worker has built its kernel
   (``Engine.on_every_worker``; the cluster start and that one-off build are printed apart);
3. bare processes: the same runs split into ``--workers`` chunks on a
   ``concurrent.futures.ProcessPoolExecutor`` (kernels built by its initializer), no Dask:
   the ceiling the machine allows at that moment, so that the cluster's own overhead
   (row 3 / row 2) is told apart from the load other processes put on the shared cores.

Goal (issue 13): >= 100 simulations per second of the paper's scenario on 2 workers (the limit
is about 2 cores / 14 ms = 140/s). The first ``--serial`` runs of both rows are compared: the
results must be identical.
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from auvsym.sim.montecarlo import Engine, KernelSettings, ProblemSource, problem_for
from auvsym.sim.roa import _roa_task, radius_map_for

ROOT = Path(__file__).resolve().parents[1]

_FN = None


def _init(fn, item) -> None:
    """ProcessPoolExecutor initializer: build this process's kernel (one run)."""
    global _FN
    _FN = fn
    fn(item)


def _chunk(items) -> list:
    assert _FN is not None
    return [_FN(it) for it in items]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "examples" / "fischer2011.yaml"))
    ap.add_argument("--serial", type=int, default=100, help="runs of the serial loop")
    ap.add_argument("--runs", type=int, default=400, help="runs on the cluster")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--radius", type=float, help="radius s (default: the config's own s)")
    ap.add_argument("--horizon", type=float, help="[s] (default: the config's)")
    args = ap.parse_args(argv)

    src = ProblemSource.of(args.config)
    pb = problem_for(src)
    settings = KernelSettings.resolve(pb, horizon=args.horizon)
    rmap = radius_map_for(src)
    ie = pb.initial_errors()
    radius = args.radius or rmap.s_of_errors(ie["e1"], ie["e2"], pb.gain_vector)
    fn = functools.partial(_roa_task, (src, settings, 0, None))
    items = [(0, k, radius) for k in range(max(args.runs, args.serial))]
    print(f"# benchmarks/montecarlo.py: {Path(args.config).name}, horizon {settings.horizon:g} s, "
          f"{settings.mode}, rtol {settings.rtol:g}, atol {settings.atol:g}, output_dt "
          f"{settings.output_dt:g} s, radius s = {radius:.6g}")
    print(f"# {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} at start")

    fn(items[0])  # builds this process's kernel and radius map (compile cache)
    t0 = time.perf_counter()
    serial = [fn(it) for it in items[: args.serial]]
    t_serial = time.perf_counter() - t0

    t0 = time.perf_counter()
    with Engine(None, args.workers, quiet=True) as eng:
        t_start = time.perf_counter() - t0
        t1 = time.perf_counter()
        eng.on_every_worker(fn, items[0])  # each worker builds its kernel (compile cache)
        t_warm = time.perf_counter() - t1
        t2 = time.perf_counter()
        res = eng.map(fn, items[: args.runs])
        t_cluster = time.perf_counter() - t2
        tasks = res.tasks
    bad = len(res.failures)
    n_w = args.workers
    chunks = [items[i :: n_w] for i in range(n_w)]
    with ProcessPoolExecutor(n_w, initializer=_init, initargs=(fn, items[0])) as pool:
        list(pool.map(time.sleep, [0.5] * n_w))  # every process started and initialised
        t3 = time.perf_counter()
        bare = [r for chunk in pool.map(_chunk, [c[: args.runs // n_w] for c in chunks])
                for r in chunk]
        t_bare = time.perf_counter() - t3
    same = all(a == {**b, "seconds": a["seconds"]} for a, b in
               zip(serial, res.results[: args.serial], strict=False) if b is not None)
    conv = sum(1 for r in res.results if r and r.get("converged"))
    s_rate, c_rate = args.serial / t_serial, args.runs / t_cluster
    print()
    print("| run | simulations | wall [s] | simulations / s |")
    print("|---|---|---|---|")
    print(f"| serial loop in this process | {args.serial} | {t_serial:.3f} | {s_rate:.1f} |")
    print(f"| LocalCluster, {args.workers} workers ({tasks} tasks) | {args.runs} | "
          f"{t_cluster:.3f} | {c_rate:.1f} |")
    b_rate = len(bare) / t_bare
    print(f"| {n_w} bare processes, no Dask | {len(bare)} | {t_bare:.3f} | {b_rate:.1f} |")
    print()
    print(f"- cluster / serial: {c_rate / s_rate:.2f}x (ideal {args.workers}x); cluster / bare "
          f"processes: {c_rate / b_rate:.2f}x (the engine's overhead; 1 = none)")
    print(f"- cluster start {t_start:.2f} s; warm-up (each worker builds its kernel from the "
          f"config and loads the compiled code) {t_warm:.2f} s")
    print(f"- per run, serial: {1e3 * t_serial / args.serial:.1f} ms; kernel integrate+stats "
          f"median {1e3 * float(np.median([r['seconds'] for r in serial])):.1f} ms")
    print(f"- goal >= 100 simulations/s on 2 workers: {'met' if c_rate >= 100 else 'NOT met'} "
          f"({c_rate:.1f}/s)")
    print(f"- identical results serial vs cluster (first {args.serial} runs): {same}; failed "
          f"tasks {bad}; converged {conv} of {args.runs}")
    print(f"- load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} at the end "
          f"(the machine is shared: other processes lower both rows)")
    return 0 if bad == 0 and same else 1


if __name__ == "__main__":
    sys.exit(main())
