"""``auvsym check-gains CONFIG``: the bounds of Theorem 2 and its verdict.

Exit 0: every condition holds; 1: one fails; 2: usage or configuration error. Progress goes to
stderr, one step per stage of the bound registry (``--quiet`` silences it). Also
:func:`run_check_gains`, the check ``auvsym simulate`` compares its run with.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, Any

from auvsym.cli.common import StageProgress, config_fingerprint, int_at_least

if TYPE_CHECKING:
    from auvsym.verify.record import CheckRecord

__all__ = ["register", "run_check_gains"]


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer; received {text!r}") from None


def run_check_gains(problem: Any) -> tuple[CheckRecord | None, str]:
    """check-gains' result for ``problem`` and where it came from, or (None, why not): what
    ``auvsym simulate`` hands to :func:`auvsym.sim.validate.validate`."""
    from auvsym.verify import check_gains

    try:
        return check_gains(problem).record(), "auvsym.verify.check_gains"
    except Exception as exc:  # noqa: BLE001 -- a collaborator's failure must not stop the run
        return None, f"auvsym.verify.check_gains failed: {type(exc).__name__}: {exc}"


def _run(args: argparse.Namespace) -> int:
    from auvsym._io import atomic_path, atomic_write_text, check_outputs
    from auvsym.problem import build_problem
    from auvsym.verify import check_gains
    from auvsym.verify import report as rep

    check_outputs(files=[("--json", args.json), ("--markdown", args.markdown)],
                  inputs=[("config file", args.config)])
    if args.write_config:  # --write-config: checked like the other outputs, before any work
        check_outputs(files=[("--json", args.json), ("--markdown", args.markdown),
                             ("--write-config", args.write_config)],
                      inputs=[("config file", args.config)])
    problem = build_problem(args.config)
    progress = StageProgress(enabled=not args.quiet)
    try:
        res = check_gains(problem, samples=args.samples, seed=args.seed,
                          multistart=args.multistart,
                          decide_on="componentwise" if args.norm == "componentwise"
                          else "euclidean",
                          certify=not args.no_certify, compile=not args.no_compile,
                          progress=progress)
    finally:
        progress.close()
    res.config_path = str(args.config)
    d = res.to_dict()
    if args.norm == "euclidean":
        d["per_axis"] = []
    # which config this result is for: `simulate --check-json` refuses it for another one
    fp = config_fingerprint(problem.config)
    d["config_sha256"], d["config_sections_sha256"] = fp["sha256"], fp["sections"]
    if args.json:
        with atomic_path(args.json) as tmp:
            rep.write_json(d, tmp)
    if args.markdown:
        atomic_write_text(args.markdown, rep.markdown(d, res.registry))
    if args.write_config:
        _write_config(args, d["suggested"], atomic_write_text)
    print(rep.terminal(d, res.registry))
    return 0 if res.holds else 1


def _write_config(args: argparse.Namespace, suggested: dict, write) -> None:
    """--write-config FILE: the config with the suggested gains (``auvsym.verify.write_config``);
    one line on stderr when it will not pass (35d)."""
    from pathlib import Path

    import yaml

    from auvsym.verify.write_config import config_with_suggested_gains, render

    data = yaml.safe_load(Path(args.config).read_text())
    sc = config_with_suggested_gains(data, suggested, source=args.config,
                                     target=args.write_config)
    write(args.write_config, render(sc, args.config))
    if sc.warning:
        print(f"auvsym: warning: --write-config {args.write_config}: {sc.warning}",
              file=sys.stderr)


def register(sub: Any) -> None:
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
    p.add_argument("--samples", type=int_at_least(10), default=None,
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
    p.add_argument("--quiet", action="store_true",
                   help="no progress display on stderr (one step per stage of the bounds)")
    p.add_argument("--write-config", metavar="FILE",
                   help="write CONFIG with the suggested gains (alpha, beta, k_s; k1 "
                   "unchanged) to FILE; says on stderr when it will not pass (35d)")
    p.set_defaults(func=_run)
