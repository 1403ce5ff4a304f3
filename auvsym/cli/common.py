"""Pieces shared by the ``auvsym`` subcommands: parser helpers, the exit-code table and its
``--help`` epilogs, the options every command takes (``--quiet``, ``--traceback``), the stage
progress of long steps, and the config fingerprint the check-gains JSON records."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from collections.abc import Iterator, Sequence
from typing import Any, TextIO

from tqdm import tqdm

__all__ = [
    "CONFIG_HELP",
    "EXIT_CODES",
    "COMMAND_EXIT_CODES",
    "add_config_command",
    "StageProgress",
    "int_at_least",
    "exit_epilog",
    "HelpFormatter",
    "add_common_options",
    "positive_float",
    "Stages",
    "config_fingerprint",
    "fmt_value",
]

#: Every exit status of ``auvsym`` (README "Commands", every ``--help``).
EXIT_CODES: dict[int, str] = {
    0: "success (check-gains: every condition of Theorem 2 holds; design: a certified "
       "config was found and written)",
    1: "check-gains: a condition of Theorem 2 fails; design: no certified config exists in "
       "the searched space",
    2: "usage or configuration error: one line on stderr naming the key or argument",
    3: "the integrator failed (partial results are written first)",
    4: "the C compiler or code generation failed",
    5: "a prediction of Theorem 2 failed along a run (a contradiction: a bug or an unsound "
       "certificate)",
    6: "a run did not track (diverged, left the region, final error above the threshold) "
       "and no certificate covers it (check-gains fails or is not certain, no results, or "
       "outside the certificate, e.g. sampled)",
    70: "internal error (a bug): one line naming the file with the traceback "
        "(--traceback prints it)",
    130: "interrupted (Ctrl-C)",
}

#: The statuses each command can end with.
COMMAND_EXIT_CODES: dict[str | None, tuple[int, ...]] = {
    None: (0, 1, 2, 3, 4, 5, 6, 70, 130),
    "info": (0, 2, 70, 130),
    "check-gains": (0, 1, 2, 4, 70, 130),
    "simulate": (0, 2, 3, 4, 5, 6, 70, 130),
    "codegen": (0, 2, 4, 70, 130),
    "design": (0, 1, 2, 4, 70, 130),
    "roa": (0, 2, 3, 4, 5, 6, 70, 130),
    "sweep": (0, 2, 3, 4, 70, 130),
    "compare": (0, 2, 3, 4, 70, 130),
    "schema": (0, 2, 70, 130),
}


def exit_epilog(command: str | None = None) -> str:
    """The "exit status" block of ``auvsym [COMMAND] --help`` (lines kept as written)."""
    codes = COMMAND_EXIT_CODES.get(command, COMMAND_EXIT_CODES[None])
    lines = ["exit status:"]
    lines += [f"  {code:<4} {EXIT_CODES[code]}" for code in codes]
    return "\n".join(lines) + "\n"


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, except that a text with line breaks (the exit-status epilog) is
    printed line by line instead of re-wrapped into one paragraph."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text:
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def add_common_options(parser: argparse.ArgumentParser, *, top_level: bool = False) -> None:
    """``--quiet`` and ``--traceback`` on ``parser``, unless it has them already.

    On the top-level parser they default to False; on a subcommand they default to
    ``argparse.SUPPRESS``, so ``auvsym --quiet simulate ...`` and ``auvsym simulate ...
    --quiet`` both work (a subcommand's default would otherwise overwrite the global flag).
    """
    default: Any = False if top_level else argparse.SUPPRESS
    have = {s for a in parser._actions for s in a.option_strings}
    for action in parser._actions:  # an existing --quiet (check-gains) must not overwrite either
        if not top_level and action.dest in ("quiet", "traceback"):
            action.default = argparse.SUPPRESS
    if "--quiet" not in have:
        parser.add_argument("--quiet", action="store_true", default=default,
                            help="no progress display on stderr")
    if "--traceback" not in have:
        parser.add_argument("--traceback", action="store_true", default=default,
                            help="on an internal error, print the Python traceback instead of "
                            "writing it to a file")


def int_at_least(minimum: int = 1):
    """argparse type: a whole number >= ``minimum`` (the one parser of the commands' counts)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a whole number; received {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}; "
                                             f"received {value}")
        return value

    parse.__name__ = "whole number"  # argparse names the type in its messages
    return parse


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number; received {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive finite number; received {text}")
    return value


class StageProgress:
    """check-gains' progress on stderr, one step per stage of the registry (tqdm); the
    :class:`auvsym.verify.registry.Progress` protocol (plan, begin, end) and ``close``.

    On a terminal: a bar that names the running stage and ends at the last one. Elsewhere
    (a log, a pipe): one line per finished stage. ``enabled=False`` (``--quiet``) prints
    nothing. ``name`` labels the bar and the lines (the other commands reuse this class through
    :class:`auvsym.cli.common.Stages`).
    """

    _FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}"

    def __init__(self, stream: TextIO | None = None, *, enabled: bool = True,
                 tty: bool | None = None, name: str = "check-gains") -> None:
        self.stream = sys.stderr if stream is None else stream
        self.name = name
        self.enabled = enabled
        self.tty = bool(self.stream.isatty()) if tty is None else tty
        self.total = 0
        self.done = 0
        self.t0 = time.perf_counter()
        self._bar: tqdm | None = None

    def plan(self, stages: Sequence[str]) -> None:
        self.total = len(stages)
        if self.enabled and self.tty:
            self._bar = tqdm(total=self.total, file=self.stream, desc=self.name,
                             bar_format=self._FORMAT + "{postfix}]", ncols=100, leave=True)

    def begin(self, stage: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(stage)

    def end(self, stage: str) -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.update(1)
        elif self.enabled:
            line = tqdm.format_meter(self.done, max(self.total, self.done),
                                     time.perf_counter() - self.t0, ncols=60, ascii=True,
                                     prefix=self.name, bar_format=self._FORMAT + "]")
            print(f"{line} {stage}", file=self.stream, flush=True)

    def set_total(self, total: int) -> None:
        """Change the number of stages planned (a stage added or skipped on the way)."""
        self.total = max(int(total), self.done)
        if self._bar is not None:
            self._bar.total = self.total
            self._bar.refresh()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str("done")
            self._bar.close()
            self._bar = None


class Stages:
    """The progress of a command's long steps on stderr, drawn by
    :class:`StageProgress` (a bar on a terminal, one line per finished step
    elsewhere; nothing with ``quiet``).

    ``stages`` is the plan; a step not in it extends it, and :meth:`close` after a complete run
    drops the planned steps that did not happen (a skipped check), so the bar ends full.
    """

    def __init__(self, command: str, stages: Sequence[str], *, quiet: bool = False,
                 stream: TextIO | None = None, tty: bool | None = None) -> None:
        self.progress = StageProgress(stream, enabled=not quiet, tty=tty, name=command)
        self.planned = list(stages)
        self.progress.plan(self.planned)

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Show ``name`` as running during the block and as done after it."""
        p = self.progress
        if p.done >= p.total:
            p.set_total(p.done + 1)
        p.begin(name)
        yield
        p.end(name)

    def finish(self) -> None:
        """The command completed: the bar ends at the steps that ran."""
        self.progress.set_total(self.progress.done)
        self.progress.close()

    def close(self) -> None:
        self.progress.close()

    def __enter__(self) -> Stages:
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.finish()
        else:
            self.close()


def config_fingerprint(config: Any) -> dict[str, Any]:
    """:func:`auvsym.config.fingerprint.fingerprint` of ``config`` with the content of its
    vehicle file (a built-in vehicle's data file, or the file the config names)."""
    from auvsym.config.fingerprint import fingerprint
    from auvsym.errors import AuvsymError
    from auvsym.model.vehicles import locate

    content: bytes | None = None
    try:
        content = locate(config.vehicle, config.base_dir).read_bytes()
    except (OSError, AuvsymError):
        content = None
    return fingerprint(config, content)

#: Help text of the positional CONFIG argument.
CONFIG_HELP = "path to a YAML config (e.g. examples/fischer2011.yaml)"


def add_config_command(subparsers, name: str, summary: str, description: str,
                       out_help: str) -> argparse.ArgumentParser:
    """Add subcommand ``name`` taking ``CONFIG`` and ``--out DIR`` (required); return its parser.

    ``summary`` is the one-line help of the ``auvsym`` command list, ``description`` the text of
    ``auvsym NAME --help``, ``out_help`` what ``--out`` receives.
    """
    p = subparsers.add_parser(name, help=summary, description=description)
    p.add_argument("config", help=CONFIG_HELP)
    p.add_argument("--out", required=True, metavar="DIR", help=out_help)
    return p


def fmt_value(v) -> str:
    """A table cell: '-' for None, yes/no for a bool, 4 significant digits for a float."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
