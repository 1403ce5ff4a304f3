"""``auvsym check-gains CONFIG``: the bounds of Theorem 2 and its verdict.

Exit 0: every condition holds; 1: one fails; 2: usage or configuration error.
"""

from __future__ import annotations

import argparse
import sys
import time

__all__ = ["register"]


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a positive integer; received {text!r}") from None
    if v < 10:
        raise argparse.ArgumentTypeError(f"expected an integer >= 10; received {v}")
    return v


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer; received {text!r}") from None


class _Progress:
    """A one-line progress display on a terminal (stderr); silent when not a TTY."""

    def __init__(self):
        self.enabled = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.steps = ["trajectory sups", "Jbar", "zeta1, zeta3", "zeta2, zeta4, zeta5", "rho"]
        self.n = 0

    def __call__(self, label: str):
        self.n += 1
        if self.enabled:
            total = 2 * len(self.steps)
            done = min(self.n, total)
            bar = "#" * done + "." * (total - done)
            print(f"\r[{bar}] {label:<22} {time.perf_counter() - self.t0:6.1f} s", end="",
                  file=sys.stderr, flush=True)

    def close(self):
        if self.enabled:
            print("\r" + " " * 60 + "\r", end="", file=sys.stderr, flush=True)


def _run(args) -> int:
    from auvsym.problem import build_problem
    from auvsym.verify import check_gains
    from auvsym.verify import report as rep
    from auvsym.verify.sampling import set_compile

    set_compile(not args.no_compile)
    problem = build_problem(args.config)
    progress = _Progress()
    try:
        res = check_gains(problem, samples=args.samples, seed=args.seed,
                          multistart=args.multistart,
                          decide_on="componentwise" if args.norm == "componentwise"
                          else "euclidean",
                          certify=not args.no_certify, progress=progress)
    finally:
        progress.close()
    res.config_path = str(args.config)
    d = res.to_dict()
    if args.norm == "euclidean":
        d["per_axis"] = []
    if args.json:
        rep.write_json(d, args.json)
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write(rep.markdown(d))
    print(rep.terminal(d))
    return 0 if res.holds else 1


def register(sub) -> None:
    p = sub.add_parser(
        "check-gains",
        help="bound zeta1..zeta5 and rho, check the conditions (35) of Theorem 2",
        description="Estimate (and where possible certify) the bounds of the stability proof "
        "over the trajectory set and the operating region, then check the gain conditions of "
        "Theorem 2. Exit 0: every condition holds; 1: one fails; 2: usage or config error.")
    p.add_argument("config", help="path to a YAML config")
    p.add_argument("--json", metavar="FILE", help="write the full result as JSON "
                   "(schema: docs/check-gains.md)")
    p.add_argument("--markdown", metavar="FILE", help="write the report as Markdown")
    p.add_argument("--samples", type=_positive_int, default=None,
                   help="random samples per figure (default: estimation.samples)")
    p.add_argument("--seed", type=_int, default=None, help="sampler seed "
                   "(default: estimation.seed)")
    p.add_argument("--multistart", type=_int, default=None,
                   help="local maximisations per figure (default: estimation.multistart)")
    p.add_argument("--norm", choices=("euclidean", "componentwise", "both"), default="both",
                   help="which norms to report; the verdict uses the Euclidean ones unless "
                   "`componentwise` (default: both, verdict Euclidean)")
    p.add_argument("--no-certify", action="store_true",
                   help="skip interval arithmetic (estimates only; faster)")
    p.add_argument("--no-compile", action="store_true",
                   help="evaluate samples on CasADi's virtual machine instead of compiled C")
    p.set_defaults(func=_run)
