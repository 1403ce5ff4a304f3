"""``auvsym design CONFIG --write-config OUT``: search the choices Theorem 2 leaves free for a
config that check-gains certifies, or show that none exists (:mod:`auvsym.verify.design`).

Exit 0: a config was found, check-gains certifies it (holds, certain) and it was written;
1: none exists (a certified lower bound blocks (35d)) or none was found in the searched space
(the JSON's ``exhaustive`` says which); 2: usage or configuration error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]


def _header(config: str, res) -> str:
    ch = res.chosen
    return (f"# Written by `auvsym design {config}`: the config of {config} with the choices\n"
            f"# the design search made (k1 = {ch['k1']:g}, alpha = {ch['alpha']:.6g}, beta = "
            f"{ch['beta']:.6g}, ks = {ch['ks']:.6g},\n# Gamma1 = {ch['Gamma1']:g}, Gamma2 = "
            f"{ch['Gamma2']:g}, W_B = {ch['W_B']:.6g}, V_B = {ch['V_B']:.6g}, R_op = "
            f"{ch['R_op']:.6g}).\n# `auvsym check-gains` on this file: holds, certain.\n")


def _print(res, config: str) -> None:
    print(f"auvsym design {config}\n")
    s = res.searched
    print(f"lambda_U1 = min(1, m_low) / 2 = {res.lambda_U1:.6g} (exact); (35d) is decided on "
          f"s_req = sqrt(V(y(0), 0) / lambda_U1)")
    print(f"s_req >= {s['s_required_lower_bound']:.6g} whatever the gains (certified: "
          f"V(y(0), 0) >= (||e1(0)||^2 + ||e2(0)||^2 + r(0)^T M r(0)) / 2, the least ||e2(0)|| "
          f"over k1 >= 0, the least r(0)^T M r(0) over scalar k1, alpha >= 0)")
    print(f"R_op < {s['R_op_limit']:.6g} (pitch singularity: acos(cos_min) - sup|theta_d|, "
          f"sup sampled)")
    if res.ideal_weights:
        iw = res.ideal_weights
        print(f"ideal weights: ||W||_F^2 = {iw['W_norm2']:.4g}, ||V||_F^2 = {iw['V_norm2']:.4g}"
              f" (residual eps rms {iw['eps_rms']:.3g} of f_d rms {iw['f_d_rms']:.3g}); "
              f"radii W_B = {iw['W_B']:.4g}, V_B = {iw['V_B']:.4g}")
    if res.feasible:
        ch = res.chosen
        print("\nfound (check-gains: holds, certain):")
        for k in ("k1", "alpha", "beta", "ks", "Gamma1", "Gamma2", "W_B", "V_B", "R_op",
                  "lambda1", "k_B", "s_required", "region_of_attraction_radius"):
            print(f"  {k:<28} {ch[k]:.6g}")
    else:
        print(f"\nblocking: {res.blocking}: lower bound {res.lower_bound:.6g} against the "
              f"limit {res.limit:.6g}")
    print(f"\n{res.message}")


def _run(args: argparse.Namespace) -> int:
    from auvsym._io import atomic_path, atomic_write_text, check_outputs
    from auvsym.verify import report as rep
    from auvsym.verify.design import design
    from auvsym.verify.write_config import _vehicle_path

    check_outputs(files=[("--write-config", args.write_config), ("--json", args.json)],
                  inputs=[("config file", args.config)])
    say = None if args.quiet else (lambda msg: print(f"design: {msg}", file=sys.stderr,
                                                     flush=True))
    kw = {}
    if args.k1:
        kw["k1_grid"] = args.k1
    if args.lambda1_fractions:
        kw["lambda_fractions"] = args.lambda1_fractions
    res = design(args.config, samples=args.samples, seed=args.seed, progress=say, **kw)
    if res.feasible:
        import yaml

        data = dict(res.config or {})
        if "vehicle" in data:
            data["vehicle"] = _vehicle_path(data["vehicle"], Path(args.config).resolve().parent,
                                            Path(args.write_config).parent)
        atomic_write_text(args.write_config,
                          _header(args.config, res) +
                          yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
    if args.json:
        with atomic_path(args.json) as tmp:
            rep.write_json(res.to_dict(), tmp)
    _print(res, args.config)
    if res.feasible:
        print(f"written: {args.write_config}")
    return 0 if res.feasible else 1


def _samples(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer; received {text!r}") from None
    if v < 100:
        raise argparse.ArgumentTypeError(f"expected an integer >= 100; received {v}")
    return v


def _positive_list(text: str) -> tuple[float, ...]:
    import math

    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers; received {text!r}") from None
    if not vals or not all(math.isfinite(v) and v > 0 for v in vals):
        raise argparse.ArgumentTypeError(f"expected positive finite numbers; received {text!r}")
    return vals


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer; received {text!r}") from None


def register(sub: Any) -> None:
    p = sub.add_parser(
        "design", help="search gains, adaptation gains, radii and region for a config that "
        "check-gains certifies, or show none exists",
        description="Search the choices Theorem 2 leaves free (k1, alpha, beta, beta2, k_B, "
        "k_s, Gamma1, Gamma2, W_B, V_B, R_op) for a config whose conditions (35) check-gains "
        "certifies; or state that none exists, naming the blocking condition and the certified "
        "lower bound that blocks it (docs/theorem-in-practice.md).")
    p.add_argument("config", help="path to a YAML config")
    p.add_argument("--write-config", required=True, metavar="FILE",
                   help="where the certified config is written (only when one is found)")
    p.add_argument("--json", metavar="FILE", help="write the answer as JSON: `feasible`, then "
                   "`chosen` or `blocking`, `lower_bound`, `limit`")
    p.add_argument("--samples", type=_samples, default=2000,
                   help="samples per figure while searching (default 2000; the final check "
                   "uses the config's estimation.samples)")
    p.add_argument("--seed", type=_int, default=0, help="sampler seed (default 0)")
    p.add_argument("--k1", type=_positive_list, metavar="LIST",
                   help="values of k1 to search (one value for the six axes; default "
                   "0.25,0.5,1,2,4)")
    p.add_argument("--lambda1-fractions", type=_positive_list, metavar="LIST",
                   help="lambda1 targets as fractions of min(k1, 1), each below 1 (default "
                   "0.1,0.3,0.6,0.9)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_run)
