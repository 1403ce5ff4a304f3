"""ns per controller step: the exported C (double, float) against the same step from Python.

    .venv/bin/python benchmarks/controller_step/run.py [--config FILE] [--rate HZ]
        [--steps N] [--repeats R] [--rounds K] [--extra-cflags "-O3 -march=native"]
        [--markdown FILE]

For each scalar type and step kernel (``loops``, the default, and ``casadi``, the straight-line
CasADi step as before issue 13) the script exports the controller with
``auvsym.export.embedded.export`` into a temporary folder (2 s of test vectors), compiles
``bench.c`` with the folder's sources and flags (``-std=c99 -O2 ...``), and runs the timing
loop: passes over the first 2 s of vectors from the recorded initial state (so the state
follows the recorded run), for the API step and for the minimal arithmetic kernel of bench.c
(the same operations written directly, checked against the step); K rounds over all variants in
turn, best of each. The Python figure is ``problem.controller.step(1/rate)`` called once
per step through CasADi's SX virtual machine, with ``casadi.DM`` arguments (the cheapest way to
call it from Python) and with numpy arguments. The compiler is the one
``auvsym._casadi.compile_cache.find_compiler`` picks (``AUVSYM_CC``, ``CC``, cc, gcc, clang).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

import auvsym
from auvsym._casadi.compile_cache import find_compiler
from auvsym.errors import CodegenError
from auvsym.export import embedded

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def c_build(problem, real, rate, tmp, extra_cflags="", kernel="auto"):
    """Export and compile ``bench.c`` for one variant: (executable, vectors, export result)."""
    folder = Path(tmp) / f"c_{real}_{kernel}_{abs(hash(extra_cflags))}"
    res = embedded.export(problem, folder, real=real, rate=rate, vectors_horizon=2.0,
                          kernel=kernel)
    exe = folder / "bench"
    cc = find_compiler()
    if cc is None:
        raise CodegenError("benchmark: no C compiler found; install gcc or set AUVSYM_CC")
    ctrl = problem.controller
    cmd = [cc, *embedded.CFLAGS.split(), *extra_cflags.split(),
           f"-DBENCH_HEADER=\"{res.prefix}.h\"", f"-DBENCH_P={res.prefix}",
           f"-DBENCH_PU={res.prefix.upper()}", f"-DBENCH_G1={float(ctrl.Gamma1[0, 0])!r}",
           f"-DBENCH_G2={float(ctrl.Gamma2[0, 0])!r}",
           *(["-DBENCH_FLOAT"] if real == "float" else []),
           "-I", str(folder), str(HERE / "bench.c"), str(folder / f"{res.prefix}.c"),
           str(folder / f"{res.prefix}_gen.c"), "-lm", "-o", str(exe)]
    subprocess.run(cmd, check=True)
    return exe, folder / "vectors.bin", res


def c_run(exe, vectors, steps, repeats, real):
    """(API ns/step, minimal-kernel ns/step, kernel-vs-step differences) of one run."""
    out = subprocess.run([str(exe), str(vectors), str(steps), str(repeats)],
                         check=True, capture_output=True, text=True).stdout
    m = re.search(r"ns_per_step ([\d.]+) kernel_ns_per_step ([\d.]+) .* failures (\d+) "
                  r"kernel_diff (\S+) (\S+) (\S+)", out)
    if not m or int(m.group(3)):
        raise RuntimeError(f"bench failed: {out}")
    diffs = [float(m.group(k)) for k in (4, 5, 6)]
    gate = 1e-9 if real == "double" else 1e-3
    if not all(d <= gate for d in diffs):  # the kernel must compute the same step
        raise RuntimeError(f"bench: minimal kernel differs from the step by {diffs}")
    return float(m.group(1)), float(m.group(2)), diffs


def python_ns_per_step(problem, rate, calls, repeats):
    f = problem.controller.step(1.0 / rate)
    loop = problem.closed_loop(0)
    x0, p = problem.initial_state(0), problem.parameter_vector(0)
    sl = loop.state_layout
    jet = np.asarray(loop.trajectory.jet_function(1.0, loop.param_layout.get(p, "trajectory")))
    args_np = [sl.get(x0, "plant.eta"), sl.get(x0, "plant.nu"), jet, sl.get(x0, "controller"),
               loop.param_layout.get(p, "controller")]
    args_dm = [ca.DM(a) for a in args_np]
    out = {}
    for label, args in (("DM", args_dm), ("numpy", args_np)):
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter_ns()
            for _ in range(calls):
                f(*args)
            best = min(best, (time.perf_counter_ns() - t0) / calls)
        out[label] = best
    return out, f.n_instructions()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "examples" / "fischer2011.yaml"))
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=5,
                    help="rounds over all variants in turn (best per variant)")
    ap.add_argument("--python-calls", type=int, default=2000)
    ap.add_argument("--extra-cflags", default="",
                    help="also time a build with these extra flags (e.g. '-O3 -march=native')")
    ap.add_argument("--markdown", metavar="FILE", help="also write the table as Markdown")
    args = ap.parse_args(argv)

    problem = auvsym.build_problem(args.config)
    variants = [(real, kernel, "") for real in ("double", "float")
                for kernel in ("loops", "casadi")]
    if args.extra_cflags:
        variants += [(real, "loops", args.extra_cflags) for real in ("double", "float")]
    c: dict[tuple[str, str, str], list] = {}
    built = {}
    with tempfile.TemporaryDirectory(prefix="auvsym-bench-") as tmp:
        for v in variants:
            built[v] = c_build(problem, v[0], args.rate, tmp, v[2], v[1])
        # rounds over the variants in turn, so that a change of load hits every variant alike
        for _ in range(args.rounds):
            for v in variants:
                exe, vec, _ = built[v]
                ns, kns, diffs = c_run(exe, vec, args.steps, args.repeats, v[0])
                if v not in c:
                    c[v] = [ns, kns, diffs, built[v][2]]
                else:
                    c[v][0], c[v][1] = min(c[v][0], ns), min(c[v][1], kns)
    kern = {real: min(c[real, "loops", ""][1], c[real, "casadi", ""][1])
            for real in ("double", "float")}
    py, n_instr = python_ns_per_step(problem, args.rate, args.python_calls, args.repeats)
    res = c["double", "loops", ""][3]
    opt = embedded.CFLAGS.split()[1]
    lines = [
        f"controller step, {problem.controller.n_state} states, "
        f"{res.operations['total']} operations (CasADi SX of the step: {n_instr} instructions), "
        f"{args.rate:g} Hz",
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.2f}, Python {platform.python_version()}, casadi "
        f"{ca.__version__}, cc {find_compiler()} {opt}; best of {args.rounds} rounds x "
        f"{args.repeats} x {args.steps} C steps (passes over the first 2 s of vectors), "
        f"{args.repeats} x "
        f"{args.python_calls} Python calls",
        "",
        "| variant | double ns/step | vs kernel | vs casadi | float ns/step | vs kernel "
        "| vs casadi |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]

    def row(name, d, f):
        cells = []
        for real, ns in (("double", d), ("float", f)):
            k, cas = kern[real], c[real, "casadi", ""][0]
            cells.append(f"{ns:,.0f} | {ns / k:.2f} | {ns / cas:.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")

    row(f"C step, kernel `loops` (default, {opt})", c["double", "loops", ""][0],
        c["float", "loops", ""][0])
    row(f"C step, kernel `casadi` (before, {opt})", c["double", "casadi", ""][0],
        c["float", "casadi", ""][0])
    row("minimal arithmetic kernel (bench.c)", kern["double"], kern["float"])
    if args.extra_cflags:
        xf = args.extra_cflags
        row(f"C step `loops`, {opt} {xf}", c["double", "loops", xf][0],
            c["float", "loops", xf][0])
    for label, key in (("DM", "DM"), ("numpy", "numpy")):
        row(f"Python -> CasADi SX VM, {label} args", py[key], py[key])
    lines.append("")
    for real in ("double", "float"):
        ns, k = c[real, "loops", ""][0], kern[real]
        lines.append(f"{real}: {ns:.0f} ns/step, {ns / k:.2f}x the minimal kernel, "
                     f"{ns / c[real, 'casadi', ''][0]:.2f}x the CasADi step (goal <= 300 ns: "
                     f"{'met' if ns <= 300 else 'not met'}, stretch 200 ns: "
                     f"{'met' if ns <= 200 else 'not met'}; <= 1.5x the kernel: "
                     f"{'met' if ns <= 1.5 * k else 'not met'}); kernel vs step, max relative "
                     "difference tau/e2/x_c over 2 s: "
                     + "/".join(f"{d:.1e}" for d in c[real, "loops", ""][2]))
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
