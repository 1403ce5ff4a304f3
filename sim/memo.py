"""The per-process memo of the Monte Carlo workers: every object a worker builds once from its
key (the Problem of a config hash, a kernel per (config, settings), a radius map per (config,
trajectory, compile)) lives here, in one dictionary per kind.

Entries are only ever built from their key, never from settings toggled at run time; a new
config or new settings make a new entry, and the entries live as long as the process.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any, TypeVar

__all__ = ["memoized", "clear"]

_T = TypeVar("_T")
_MEMO: dict[str, dict[Hashable, Any]] = {}


def memoized(kind: str, key: Hashable, build: Callable[[], _T]) -> _T:
    """The process's object of ``kind`` for ``key``, built by ``build()`` on first use."""
    table = _MEMO.setdefault(kind, {})
    if key not in table:
        table[key] = build()
    return table[key]


def clear() -> None:
    """Forget every entry (tests)."""
    _MEMO.clear()
