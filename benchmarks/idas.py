"""IDAS against CVODES on the paper's 100 s scenario, and IDAS as it was before issue 13.

    .venv/bin/python benchmarks/idas.py [--config examples/fischer2011.yaml] [--horizon 100]
        [--skip-before]

Rows (integration wall time, one run each, the same load): CVODES Adams (the default
integrator, the baseline of the ratios), IDAS with :data:`auvsym.sim.integrate.IDAS_OPTIONS`
(the algebraic z = nu_dot out of the error test), and IDAS with z in the error test (as before;
``--skip-before`` leaves this 30-60 s row out). Then the largest plant-state difference of each
IDAS run from CVODES. Goal (issue 13): IDAS within 5x of CVODES.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import warnings
from pathlib import Path

import numpy as np

import auvsym
from auvsym.sim import simulate
from auvsym.sim.integrate import IntegratorWarning

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "examples" / "fischer2011.yaml"))
    ap.add_argument("--horizon", type=float, default=100.0)
    ap.add_argument("--skip-before", action="store_true")
    args = ap.parse_args(argv)
    pb = auvsym.build_problem(args.config)
    H = args.horizon
    print(f"# benchmarks/idas.py: {Path(args.config).name}, horizon {H:g} s, rtol/atol of the "
          f"config; {platform.machine()}, {os.cpu_count()} CPUs, load "
          f"{os.getloadavg()[0]:.2f} at the start")
    simulate(pb, horizon=H)  # build or load the libraries first
    simulate(pb, horizon=1.0, integrator="idas")
    runs: list[tuple[str, dict]] = [("CVODES Adams (baseline)", {})]
    runs.append(("IDAS, z out of the error test (default)", {"integrator": "idas"}))
    if not args.skip_before:
        runs.append(("IDAS, z in the error test (as before)",
                     {"integrator": "idas", "idas_options": {"suppress_algebraic": False}}))
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegratorWarning)
        for name, kw in runs:
            r = simulate(pb, horizon=H, **kw)
            rows.append((name, r))
    base = rows[0][1]
    print()
    print("| run | integrate [s] | vs CVODES | steps | error-test failures | Jacobian setups "
          "| max plant-state diff. from CVODES |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, r in rows:
        st = r.stats
        diff = np.abs(r.x[:, :12] - base.x[:, :12]).max() if r.x.shape == base.x.shape \
            else float("nan")
        rel = r.integrate_seconds / base.integrate_seconds
        print(f"| {name} | {r.integrate_seconds:.3f} | {rel:.0f}x "
              f"| {st.get('nsteps')} | {st.get('netfails')} | {st.get('nlinsetups', 0)} "
              f"| {diff:.2e} |")
    idas = rows[1][1]
    ratio = idas.integrate_seconds / base.integrate_seconds
    print()
    print(f"- IDAS / CVODES: {ratio:.0f}x (goal <= 5x: {'met' if ratio <= 5 else 'not met'})")
    if len(rows) > 2:
        print(f"- IDAS before / now: {rows[2][1].integrate_seconds / idas.integrate_seconds:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
