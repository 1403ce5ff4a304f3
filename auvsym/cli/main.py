"""The ``auvsym`` command line. Thin: parse, call, print, exit code.

Exit codes (:data:`auvsym.cli.common.EXIT_CODES`): 0 success (check-gains: every condition
holds), 1 a condition of Theorem 2 fails, 2 usage or configuration error (one line naming the
key or argument; argparse's usage errors too), 3 integration failure, 4 code generation /
compiler failure, 5 a prediction failed along a simulation (a contradiction), 6 a run did not
track and no certificate covers it, 70 internal error, 130 interrupted.
An :class:`~auvsym.errors.AuvsymError` becomes one line on stderr and its ``exit_code``; any
other exception is a bug: one line saying so and naming the file the traceback was written to
(``$AUVSYM_CACHE`` if set, else the system temp folder), or the traceback itself with
``--traceback``. No traceback reaches the user otherwise.
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import json
import os
import platform
import sys
import tempfile
import traceback
import warnings

import numpy as np

from auvsym import __version__
from auvsym.cli.common import HelpFormatter, add_common_options, exit_epilog
from auvsym.errors import AuvsymError
from auvsym.layout import DOF_NAMES

__all__ = ["main"]


def _fmt_vec(v, fmt="{:.6g}") -> str:
    return "[" + ", ".join(fmt.format(float(x)) for x in np.asarray(v).ravel()) + "]"


def _print_info(info: dict) -> None:
    veh = info["vehicle"]
    print(f"vehicle        {veh['name']}: {veh['description'].splitlines()[0]}")
    print(f"  mass         {veh['mass_kg']:.6g} kg")
    print(f"  M eigenvalues {_fmt_vec(veh['M_eigenvalues'], '{:.6g}')}")
    print(f"  m_low, m_high {veh['m_low']:.6g}, {veh['m_high']:.6g}  (Property 1, exact)")
    for tr in info["trajectories"]:
        print(f"trajectory     {tr['name']}: eta_d = [{', '.join(tr['eta_d'])}]")
        print(f"  horizon      [0, {tr['horizon_s']:g}] s")
        if tr["parameters"]:
            boxes = ", ".join(f"{k} in [{a:g}, {b:g}]" for k, (a, b) in tr["parameters"].items())
            print(f"  parameters   {boxes}")
        grow = tr["growing_components"]
        if grow:
            names = DOF_NAMES
            items = ", ".join(f"{names[i]}" + ("" if k == 0 else f"^({k})") for i, k in grow)
            print(f"  not certified bounded in t: {items} (the NN input is not compact)")
        pt = tr.get("pitch")
        if pt and pt.get("min_abs_cos_theta_d") is None:
            print(f"  WARNING: pitch: {pt['method']}")
        elif pt:
            where = f"at t = {pt['t']:.4g} s (theta_d = {pt['theta_d']:.4g} rad)"
            if pt["within_cos_min"]:
                print(f"  WARNING: reaches the pitch singularity {where}: min |cos(theta_d)| = "
                      f"{pt['min_abs_cos_theta_d']:.3g} < region.cos_min; simulate will lose "
                      f"control there and check-gains refuses it (keep |theta_d| below 90 deg)")
            elif pt["region_reaches_cos_min"]:
                print(f"  WARNING: the operating region (|e1| <= R_op) reaches the pitch "
                      f"singularity near {where}: {pt['margin_rad']:.3g} rad from +-90 deg, less "
                      f"than R_op; check-gains refuses it (reduce region.R_op)")
            else:
                print(f"  pitch        closest to +-90 deg {where}: {pt['margin_rad']:.3g} rad "
                      f"away (sampled)")
    print(f"disturbance    {info['disturbance']}")
    if not info["assumption2_holds"]:
        print("  WARNING: Assumption 2 (tau_d, tau_d_dot, tau_d_ddot bounded) does not hold")
    ctrl = info.get("controller", {})
    print(f"controller     {ctrl.get('name', '?')}: state {ctrl.get('state_size')}, parameters "
          f"{ctrl.get('parameter_size')}")
    for k, v in info.get("gains", {}).items():
        print(f"gain {k:<9} {_fmt_vec(v)}")
    if "network" not in info:  # not the RISE + NN law: no network, no proof quantities
        sd = info["state_dimension"]
        print(f"state          plant {sd['plant']} + controller {sd['controller']} = "
              f"{sd['closed_loop']} (closed loop)")
        return
    net = info["network"]
    print(f"network        N2 = {net['N2']}, W_hat {net['W_hat_shape'][0]}x{net['W_hat_shape'][1]}"
          f", V_hat {net['V_hat_shape'][0]}x{net['V_hat_shape'][1]}, Gamma1 "
          f"{net['Gamma1_shape'][0]}x{net['Gamma1_shape'][1]}, Gamma2 "
          f"{net['Gamma2_shape'][0]}x{net['Gamma2_shape'][1]}")
    print(f"  balls        W_B = {net['W_B']:.6g} (||W_hat(0)||_F^2 = {net['W_hat0_norm2']:.6g}), "
          f"V_B = {net['V_B']:.6g} (||V_hat(0)||_F^2 = {net['V_hat0_norm2']:.6g})")
    sd = info["state_dimension"]
    print(f"state          plant {sd['plant']} + controller {sd['controller']} = "
          f"{sd['closed_loop']} (closed loop)")
    ie = info["initial_errors"]
    print(f"initial errors e1(0) = {_fmt_vec(ie['e1'])}")
    print(f"               e2(0) = {_fmt_vec(ie['e2'])}")
    print(f"               r(0)  = {_fmt_vec(ie['r'])}")
    print(f"               ||z(0)|| = {ie['z_norm']:.6g}  (z = [e1; e2; r])")
    reg = info["region"]
    print(f"region         ||z|| <= R_op = {reg['R_op']:g}, |cos(theta)| >= {reg['cos_min']:g}")


def _cmd_info(args) -> int:
    from auvsym._io import atomic_write_text, check_outputs
    from auvsym.problem import build_problem

    check_outputs(files=[("--json", args.json)], inputs=[("config file", args.config)])
    problem = build_problem(args.config)
    info = problem.info()
    if args.json:
        atomic_write_text(args.json, json.dumps(info, indent=2))
    _print_info(info)
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="auvsym",
        description="RISE + NN control of AUVs (Fischer, Bhasin & Dixon): model, gain check, "
        "simulation, C export.",
        epilog=exit_epilog(), formatter_class=HelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"auvsym {__version__}")
    add_common_options(p, top_level=True)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    pi = sub.add_parser("info", help="describe the problem a config defines")
    pi.add_argument("config", help="path to a YAML config (e.g. examples/fischer2011.yaml)")
    pi.add_argument("--json", metavar="FILE", help="also write the summary as JSON")
    pi.set_defaults(func=_cmd_info)
    for register in _extra_commands():
        register(sub)
    for name, sp in sub.choices.items():  # every command: exit codes in --help, common options
        sp.epilog = exit_epilog(name)
        sp.formatter_class = HelpFormatter
        add_common_options(sp)
    return p


def _extra_commands():
    """Subcommands that live in their own modules (check-gains, design, simulate, roa, sweep,
    compare, codegen, schema)."""
    regs = []
    for modname in ("auvsym.cli.check", "auvsym.cli.design", "auvsym.cli.simulate",
                    "auvsym.cli.roa", "auvsym.cli.sweep", "auvsym.cli.compare",
                    "auvsym.cli.codegen", "auvsym.cli.schema"):
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name != modname:
                raise
            continue
        regs.append(mod.register)
    return regs


def _traceback_folder() -> str:
    cache = os.environ.get("AUVSYM_CACHE")
    if cache:
        try:
            os.makedirs(cache, exist_ok=True)
            return cache
        except OSError:
            pass
    return tempfile.gettempdir()


def _write_traceback(text: str, argv: list[str]) -> str | None:
    """Write ``text`` to ``auvsym-traceback-<time>-<random>.txt``; its path, or None."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    header = (f"auvsym {__version__}, Python {platform.python_version()} on "
              f"{platform.platform()}\ncommand: auvsym {' '.join(argv)}\n"
              f"time: {datetime.datetime.now().isoformat(timespec='seconds')}\n\n")
    for folder in dict.fromkeys((_traceback_folder(), tempfile.gettempdir())):
        try:
            fd, path = tempfile.mkstemp(prefix=f"auvsym-traceback-{stamp}-", suffix=".txt",
                                        dir=folder)
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(header + text)
            return path
        except OSError:
            continue
    return None


def _internal_error(exc: BaseException, argv: list[str], show: bool) -> int:
    """A bug: one line on stderr and the traceback in a file (or on stderr with --traceback)."""
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    first = (str(exc).strip().splitlines() or [""])[0]
    what = f"{type(exc).__name__}: {first}" if first else type(exc).__name__
    what = what if len(what) <= 160 else what[:157] + "..."
    if show:
        sys.stderr.write(text)
        print(f"auvsym: internal error (a bug in auvsym): {what}", file=sys.stderr)
        return 70
    path = _write_traceback(text, argv)
    where = (f"the traceback is in {path}" if path else
             "the traceback could not be written to a file")
    print(f"auvsym: internal error (a bug in auvsym): {what}; {where} (rerun with --traceback "
          f"to print it; please report it)", file=sys.stderr)
    return 70


def _status(code) -> int:
    """The exit status a SystemExit (argparse: 0 for --help/--version, 2 for usage) stands for."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(f"auvsym: error: {code}", file=sys.stderr)
    return 2


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line, ``auvsym: warning: ...`` (not Python's two-line form that quotes
    the source line)."""
    from auvsym.config.schema import ConfigDeprecation

    if issubclass(category, ConfigDeprecation):  # about the user's file, not auvsym's code
        print(f"auvsym: note: {_one_line(str(message))}", file=sys.stderr if file is None
              else file)
        return
    where = f"{os.path.basename(str(filename))}:{lineno}"
    print(f"auvsym: warning: {category.__name__}: {_one_line(str(message))} ({where})",
          file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    """Run ``auvsym`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _main(argv)


def _main(argv: list[str]) -> int:
    args: argparse.Namespace | None = None
    try:
        parser = _parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help(sys.stderr)
            return 2
        return int(args.func(args))
    except AuvsymError as exc:
        code = int(getattr(exc, "exit_code", 2))
        text = str(exc) if code != 2 else _one_line(str(exc))  # 2: always one line
        print(f"auvsym: error: {text}", file=sys.stderr)
        return code
    except KeyboardInterrupt:
        print("auvsym: interrupted", file=sys.stderr)
        return 130
    except SystemExit as exc:
        return _status(exc.code)
    except Exception as exc:  # noqa: BLE001 -- a bug: reported in one line, traceback to a file
        show = bool(getattr(args, "traceback", False)) or "--traceback" in argv
        return _internal_error(exc, argv, show)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
