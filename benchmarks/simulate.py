"""Integration wall time of the paper's 100 s scenario, four ways, and the ratios.

The output grid is the config's (simulation.output_dt, 0.05 s for the paper: 2001 outputs); a
second compiled row uses 0.5 s to show what the output grid costs.

    .venv/bin/python benchmarks/simulate.py [--config examples/fischer2011.yaml] [--repeat 5]

1. compiled continuous: CVODES (Adams, functional iteration) on the compiled closed loop;
2. VM continuous: the same on CasADi's virtual machine;
3. sampled at 1 kHz: the compiled sampled-data loop (controller step + RK4 plant under ZOH);
4. baseline: the independent numpy closed loop (auvsym.sim.reference_numpy) on
   ``scipy.integrate.solve_ivp`` (RK45) at the same tolerances;
5. "as before" rows (issue 13), built in the same run: the continuous loop compiled with
   semantic interposition, and the sampled loop without merged subexpressions or shared
   sinusoids, compiled the same way: the baselines of the printed speed-ups.

Integration times only (the build, i.e. generate + compile or cache hit, is printed apart); the
best of ``--repeat`` runs for 1-3, one run for 4. Then a cross-check with the disturbance off
on a short horizon: CasADi path against the numpy baseline at tight tolerances. Goals (issue 4):
compiled continuous <= 20 ms and >= 50x faster than the baseline; sampled at 1 kHz >= 1000x
real time. The compiler flags come from AUVSYM_CFLAGS (default -O2).
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import yaml

import auvsym
from auvsym._casadi import compile_cache as codegen
from auvsym.sim import simulate
from auvsym.sim.reference_numpy import solve_reference

ROOT = Path(__file__).resolve().parents[1]


def _best(fn, repeat):
    times, last = [], None
    for _ in range(repeat):
        last = fn()
        times.append(last.integrate_seconds)
    return min(times), statistics.median(times), last


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "examples" / "fischer2011.yaml"))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--horizon", type=float, default=100.0)
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--atol", type=float, default=1e-8)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--check-horizon", type=float, default=5.0)
    ap.add_argument("--skip-baseline", action="store_true")
    args = ap.parse_args(argv)

    pb = auvsym.build_problem(args.config)
    H = args.horizon
    kw = {"horizon": H, "rtol": args.rtol, "atol": args.atol}
    print(f"# benchmarks/simulate.py: {Path(args.config).name}, horizon {H:g} s, "
          f"rtol {args.rtol:g}, atol {args.atol:g}, repeat {args.repeat}")
    print(f"# {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"casadi {__import__('casadi').__version__}, CFLAGS {' '.join(codegen.default_flags())}"
          f", cc {codegen.find_compiler()}")

    first = simulate(pb, **kw)  # builds or loads the library
    cc_best, cc_med, cc = _best(lambda: simulate(pb, **kw), args.repeat)
    c5_best, c5_med, c5 = _best(lambda: simulate(pb, output_dt=0.5, **kw), args.repeat)
    vm_best, vm_med, vm = _best(lambda: simulate(pb, compile=False, **kw), args.repeat)
    # as before issue 13: semantic interposition (CasADi's helpers through the PLT)
    old_flags = os.environ.get("AUVSYM_CFLAGS")
    os.environ["AUVSYM_CFLAGS"] = "-O2 -fsemantic-interposition"
    try:
        simulate(pb, **kw)
        cb_best, cb_med, cb = _best(lambda: simulate(pb, **kw), args.repeat)
    finally:
        if old_flags is None:
            del os.environ["AUVSYM_CFLAGS"]
        else:
            os.environ["AUVSYM_CFLAGS"] = old_flags
    s_first = simulate(pb, mode="sampled", rate=args.rate, horizon=H)
    s_best, s_med, s = _best(lambda: simulate(pb, mode="sampled", rate=args.rate, horizon=H),
                             args.repeat)
    sb_best, sb_x = _sampled_before(pb, args.rate, H, args.repeat)
    rows = [
        ("compiled continuous (CVODES Adams)", cc_best, cc_med, first.build_seconds,
         cc.stats.get("nsteps")),
        ("compiled continuous, output every 0.5 s", c5_best, c5_med, c5.build_seconds,
         c5.stats.get("nsteps")),
        ("VM continuous (CVODES Adams)", vm_best, vm_med, vm.build_seconds,
         vm.stats.get("nsteps")),
        ("compiled continuous, as before (PLT calls)", cb_best, cb_med, cb.build_seconds,
         cb.stats.get("nsteps")),
        (f"sampled {args.rate:g} Hz (compiled)", s_best, s_med, s_first.build_seconds,
         s.stats.get("samples")),
        (f"sampled {args.rate:g} Hz, as before (no CSE, PLT calls)", sb_best, sb_best,
         float("nan"), s.stats.get("samples")),
    ]
    base_t = None
    if not args.skip_baseline:
        t0 = time.perf_counter()
        _, Xb, base_t, sol = solve_reference(pb, H, rtol=args.rtol, atol=args.atol)
        rows.append(("numpy + scipy solve_ivp (RK45)", base_t, base_t,
                     time.perf_counter() - t0 - base_t, int(sol.nfev)))
        dev = np.abs(Xb[:, :12] - cc.x[:, :12]).max() if Xb.shape == cc.x.shape else float("nan")
    print()
    print("| run | integrate, best [s] | median [s] | build [s] | steps / samples / nfev |")
    print("|---|---|---|---|---|")
    for name, best, med, build, n in rows:
        print(f"| {name} | {best:.4f} | {med:.4f} | {build:.3f} | {n} |")
    print()
    print(f"- VM / compiled: {vm_best / cc_best:.1f}x")
    if base_t is not None:
        print(f"- baseline / compiled: {base_t / cc_best:.0f}x (goal >= 50x)")
        print(f"- baseline vs compiled, max plant-state difference over {H:g} s with the "
              f"disturbance on: {dev:.3g}")
    print(f"- compiled continuous: {cc_best * 1e3:.1f} ms with {cc.t.size} outputs, "
          f"{c5_best * 1e3:.1f} ms with {c5.t.size} outputs (goal <= 20 ms; stretch <= 10 ms: "
          f"{'met' if cc_best <= 0.010 else 'not met'}); as before in this run "
          f"{cb_best * 1e3:.1f} ms ({cb_best / cc_best:.2f}x); same states: "
          f"{np.abs(cb.x - cc.x).max():.1e}")
    print(f"- sampled {args.rate:g} Hz: {H / s_best:.0f}x real time (goal >= 1000x: "
          f"{'met' if H / s_best >= 1000 else 'not met'}), "
          f"{s_best / s.stats['samples'] * 1e6:.2f} us per sample; as before in this run: "
          f"{H / sb_best:.0f}x ({sb_best / s_best:.2f}x the time); final states differ by "
          f"{np.abs(sb_x - s.x[-1]).max():.1e}")
    print(f"- final max |e1_i|: compiled continuous "
          f"{_final_e1(pb, cc):.3g}, sampled {_final_e1(pb, s):.3g}")

    # cross-check with the disturbance off
    data = copy.deepcopy(yaml.safe_load(Path(args.config).read_text()))
    data["disturbance"] = {"model": "none"}
    pb0 = auvsym.build_problem(auvsym.config.from_dict(data, base_dir=Path(args.config).parent))
    hc = args.check_horizon
    a = simulate(pb0, horizon=hc, rtol=1e-10, atol=1e-12)
    _, Xr, _, _ = solve_reference(pb0, hc, rtol=1e-10, atol=1e-12)
    d_plant = np.abs(Xr[:, :12] - a.x[:, :12]).max()
    d_all = np.abs(Xr - a.x).max() / np.abs(a.x).max()
    print(f"- cross-check, disturbance off, {hc:g} s, rtol 1e-10: max |eta, nu| difference "
          f"{d_plant:.3g}, max state difference / max |x| {d_all:.3g}")
    return 0


def _sampled_before(pb, rate, horizon, repeat):
    """The sampled loop as it was built before issue 13, timed like ``simulate``: the same
    controller step and RK4 plant without common subexpressions merged, compiled at -O2 with
    semantic interposition (CasADi's helpers called through the PLT). Returns (best seconds,
    final state), the baseline of the sampled row."""
    import casadi as ca

    from auvsym.sim.closed_loop import DiagnosedLoop

    cl = DiagnosedLoop(pb, 0)
    dt = 1.0 / rate
    t, x, p = cl.symbols()
    eta, nu, x_c, _, p_c = cl.split(x, p)
    tau, x_c_next, _, _ = pb.controller.step(dt)(eta, nu, cl.jet(t, p), x_c, p_c)
    plant_next = pb.plant.rk4_step(t, cl.state_layout.get(x, "plant"), tau, dt, 1)
    one = ca.Function("cl_sample", [x, t, p], [ca.vertcat(plant_next, x_c_next)])
    xk = ca.SX.sym("xk", cl.n_x + 1 + cl.n_p)
    xs, k, ps = xk[0 : cl.n_x], xk[cl.n_x], xk[cl.n_x + 1 :]
    step = ca.Function("cl_step", [xk], [ca.vertcat(one(xs, k * dt, ps), k + 1, ps)])
    per_out = max(1, int(round(pb.simulation.output_dt * rate)))
    n_out = int(round(horizon * rate)) // per_out
    k_seg = min(n_out, int(round(10.0 / (per_out / rate))))
    seg = step.fold(per_out).mapaccum("cl_seg", k_seg)
    seg = ca.Function("cl_seg", seg.mx_in(), seg.call(seg.mx_in()), ["xk"], ["xk_out"])
    lib = codegen.compile_functions([seg], "bench_sampled_before",
                                    flags=["-O2", "-fsemantic-interposition"])
    f = lib["cl_seg"]
    n_row = cl.n_x + 1 + cl.n_p
    best, last = float("inf"), None
    for _ in range(repeat):
        xk0 = np.r_[cl.x0, 0.0, cl.p]
        t0 = time.perf_counter()
        for _ in range(n_out // k_seg):
            out = np.asarray(f(xk0)).reshape(n_row, k_seg, order="F")
            xk0 = out[:, -1]
        best = min(best, time.perf_counter() - t0)
        last = xk0[: cl.n_x]
    return best, last


def _final_e1(pb, res):
    jet = pb.trajectories[0].evaluate(res.t)
    e1 = jet[:, :, 0] - res.x[:, :6]
    return float(np.abs(e1[-1]).max())


if __name__ == "__main__":
    sys.exit(main())
