"""Benchmark of `auvsym check-gains` on the paper config: cold and warm wall time, and the
sampling rate of the zeta estimators, compiled against CasADi's virtual machine (the baseline).

    .venv/bin/python benchmarks/check_gains.py [--samples N] [--config PATH]

Rows: a cold run as before issue 13 (every source at -O2 with semantic interposition, through
``AUVSYM_CFLAGS``, into its own empty cache: the baseline of "vs before"), a cold run with the
default flags (empty cache), a warm run (the same cache), the virtual machine. Prints a table;
asserts nothing (the goals are in docs/performance.md).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _cli(config, cache, extra=(), env_extra=None):
    exe = Path(sys.executable).parent / "auvsym"
    env = {**os.environ, "AUVSYM_CACHE": str(cache), **(env_extra or {})}
    t0 = time.perf_counter()
    res = subprocess.run([str(exe), "check-gains", str(config), *extra], env=env,
                         capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if res.returncode not in (0, 1):
        raise SystemExit(f"check-gains failed ({res.returncode}): {res.stderr}")
    return dt


def _sampling_rate(config, n: int):
    """Samples per second of the mapped estimators (trajectory jet and N_d), compiled vs VM."""
    import casadi as ca

    import auvsym
    from auvsym.control.rise_nn import gain_vector
    from auvsym.verify import sampling as smp

    problem = auvsym.build_problem(config)
    traj = problem.trajectories[0]
    es = problem.error_system
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", traj.n_parameters)
    z = ca.SX.sym("z", 18)
    jet = traj.jet_expr(t, p)
    F_jet = ca.Function("bench_jet", [t, p], [ca.vec(jet[:, 0:4])])
    N_d = es.N_d_function(t, z[0:6], z[6:12], z[12:18], ca.DM.zeros(6), jet,
                          ca.DM(gain_vector(problem.gains)))[0]
    F_nd = ca.Function("bench_N_d", [t, p, z], [N_d])
    rng = np.random.default_rng(0)
    cols_jet = [rng.uniform(0, traj.horizon, (1, n)), np.zeros((traj.n_parameters, n))]
    cols_nd = [*cols_jet, rng.normal(size=(18, n)) * 0.05]
    out = {}
    for label, F, cols in (("trajectory jet", F_jet, cols_jet), ("N_d (zeta1)", F_nd, cols_nd)):
        rates = {}
        for compiled in (True, False):
            ev = smp.Evaluator(compile=compiled)
            ev.evaluate(F, [c[:, :8192] for c in cols])  # build / load once
            t0 = time.perf_counter()
            ev.evaluate(F, cols)
            rates[compiled] = n / (time.perf_counter() - t0)
        out[label] = rates
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "examples" / "fischer2011.yaml"))
    ap.add_argument("--samples", type=int, default=200_000, help="samples for the rate test")
    args = ap.parse_args()
    cache = Path(tempfile.mkdtemp(prefix="auvsym-bench-"))
    before = Path(tempfile.mkdtemp(prefix="auvsym-bench-before-"))
    try:
        # the baseline: every source at -O2, as before issue 13 (AUVSYM_CFLAGS always wins)
        cold_before = _cli(args.config, before,
                           env_extra={"AUVSYM_CFLAGS": "-O2 -fsemantic-interposition"})
        cold = _cli(args.config, cache)
        warm = _cli(args.config, cache)
        vm = _cli(args.config, cache, ["--no-compile"])
        rates = _sampling_rate(args.config, args.samples)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
        shutil.rmtree(before, ignore_errors=True)
    print(f"check-gains on {Path(args.config).name}, default settings "
          f"({os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} at the end)")
    print(f"{'run':<40}{'wall [s]':>10}{'vs warm':>10}{'vs before':>11}")
    for label, v in (("cold, as before (every source -O2)", cold_before),
                     ("cold (empty compile cache)", cold), ("warm (cache filled)", warm),
                     ("virtual machine (--no-compile)", vm)):
        print(f"{label:<40}{v:>10.2f}{v / warm:>10.2f}{v / cold_before:>11.2f}")
    print(f"goal: cold <= 10 s: {'met' if cold <= 10 else 'not met'} ({cold:.1f} s)")
    print()
    print(f"{'sampling rate [samples/s]':<34}{'compiled':>12}{'VM':>12}{'ratio':>8}")
    for label, r in rates.items():
        print(f"{label:<34}{r[True]:>12.3g}{r[False]:>12.3g}{r[True] / r[False]:>8.1f}")


if __name__ == "__main__":
    main()
