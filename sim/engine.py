"""A generic batched task map on Dask (no dependency on the rest of auvsym).

:class:`Engine` maps a picklable function over a list of task items on a Dask scheduler,
*batched* into tasks of many items each (scheduling overhead per item stays small), with
results in item order, automatic retries of a failed task (``distributed``'s ``retries=``) and
every task that still fails reported with its error text (:class:`TaskFailure`; never silently
dropped). ``scheduler=None`` starts a :class:`distributed.LocalCluster` of single-threaded
worker processes, one per core; ``"synchronous"`` runs the same batches in this process
(tests, debugging); ``"tcp://host:port"`` connects to a running scheduler.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, TypeVar

__all__ = ["Engine", "MapResult", "TaskFailure"]

_E = TypeVar("_E", bound="Engine")


# ---------------------------------------------------------------------- engine
@dataclass(frozen=True)
class TaskFailure:
    """A task that failed for good (after its retries).

    Attributes
    ----------
    task : int
        Index of the task (batch) in submission order.
    items : list of int
        Indices of the items it held (their results are None).
    error : str
        ``ExceptionType: message`` of the last attempt.
    traceback : str
        The traceback text of the last attempt (may be empty for a lost worker).
    """

    task: int
    items: list[int]
    error: str
    traceback: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class MapResult:
    """The outcome of :meth:`Engine.map`.

    Attributes
    ----------
    results : list
        One entry per item, in item order; None for an item of a failed task.
    failures : list of TaskFailure
    tasks : int
        Number of tasks the items were batched into.
    seconds : float
        Wall time of the map.
    """

    results: list
    failures: list[TaskFailure] = field(default_factory=list)
    tasks: int = 0
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failures


def _run_batch(fn: Callable[[Any], Any], items: Sequence[Any]) -> list:
    """A task: ``fn`` over one batch of items. Module level, so it pickles by reference."""
    return [fn(item) for item in items]


def _error_text(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class Engine:
    """A Dask scheduler to map batched tasks on; use as a context manager.

    Parameters
    ----------
    scheduler : str or None
        None: a :class:`distributed.LocalCluster` with ``workers`` single-threaded worker
        processes (default ``os.cpu_count()``); ``"synchronous"``: no cluster, every batch runs
        in this process through the same code path; ``"tcp://host:port"`` (or any address
        :class:`distributed.Client` accepts): a running scheduler.
    workers : int, optional
        Worker processes of the local cluster (ignored otherwise).
    quiet : bool
        No progress bar (tqdm on stderr, one tick per finished task).
    retries : int
        Automatic retries of a failed task before it is reported.

    Examples
    --------
    >>> with Engine("synchronous", quiet=True) as eng:
    ...     eng.map(abs, [-1, 2, -3]).results
    [1, 2, 3]
    """

    #: The exception class of a usage error (a bad scheduler address, worker count); a
    #: subclass sets its own.
    usage_error: type[Exception] = ValueError

    def __init__(self, scheduler: str | None = None, workers: int | None = None, *,
                 quiet: bool = False, retries: int = 1) -> None:
        if scheduler is not None and not isinstance(scheduler, str):
            raise self.usage_error(f"--scheduler: expected an address or `synchronous`; received "
                             f"{scheduler!r}")
        if workers is not None and workers < 1:
            raise self.usage_error(f"workers: expected a positive number; received {workers}")
        self.scheduler = scheduler
        self.quiet = quiet
        self.retries = int(retries)
        self._workers = workers
        self._cluster: Any = None
        self._client: Any = None
        self._stack = contextlib.ExitStack()

    # -------------------------------------------------------------- lifecycle
    @property
    def synchronous(self) -> bool:
        return self.scheduler == "synchronous"

    @property
    def n_workers(self) -> int:
        """Worker processes (threads of the remote workers, 1 in synchronous mode)."""
        if self.synchronous or self._client is None:
            return 1
        info = self._client.scheduler_info()
        return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))

    def describe(self) -> str:
        """The scheduler in words, for outputs (``roa.json`` ``scheduler``)."""
        if self.synchronous:
            return "synchronous"
        if self.scheduler is None:
            return f"LocalCluster ({self.n_workers} single-threaded worker processes)"
        return f"{self.scheduler} ({self.n_workers} worker threads)"

    def __enter__(self: _E) -> _E:
        if self.synchronous:
            return self
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - dask[distributed] is a dependency
            raise self.usage_error(f"--scheduler: dask.distributed is not installed ({exc}); use "
                             f"`--scheduler synchronous`") from None
        try:
            if self.scheduler is None:
                n = self._workers or os.cpu_count() or 1
                self._cluster = self._stack.enter_context(LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=logging.ERROR))
                self._client = self._stack.enter_context(Client(self._cluster))
            else:
                self._client = self._stack.enter_context(
                    Client(self.scheduler, timeout="10s"))
        except (OSError, TimeoutError, ValueError) as exc:
            self._stack.close()
            where = "a local cluster" if self.scheduler is None else f"`{self.scheduler}`"
            raise self.usage_error(f"--scheduler: cannot connect to {where}: {_error_text(exc)}; "
                             f"expected `synchronous` or a running scheduler's address "
                             f"(tcp://host:port)") from None
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._stack.close()
        self._client = self._cluster = None

    def on_every_worker(self, fn: Callable[..., Any], *args: Any) -> list:
        """``fn(*args)`` once in every worker process (synchronous: once here), outside the
        task queue; e.g. to build each worker's kernel before a timed map. Returns the
        results (one per worker)."""
        if self.synchronous or self._client is None:
            return [fn(*args)]
        return list(self._client.run(fn, *args).values())

    # -------------------------------------------------------------- map
    def batch_size(self, n_items: int, batch: int | None = None) -> int:
        """Items per task: ``batch``, else about four tasks per worker, at most 200 items."""
        if batch is not None:
            return max(1, int(batch))
        return max(1, min(200, math.ceil(n_items / (4 * self.n_workers))))

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], *, batch: int | None = None,
            label: str = "auvsym") -> MapResult:
        """``fn(item)`` for every item, batched into tasks; results in item order.

        Parameters
        ----------
        fn : callable
            Picklable (a module-level function or a :func:`functools.partial` of one); it runs
            on the workers.
        items : sequence
            Picklable task items.
        batch : int, optional
            Items per task (default :meth:`batch_size`).
        label : str
            Prefix of the task keys and the progress bar's description.

        Returns
        -------
        MapResult
            A task that raised is retried ``retries`` times; if it still fails its items are
            None and it is listed in ``failures`` with the error text.
        """
        start = time.perf_counter()
        items = list(items)
        size = self.batch_size(len(items), batch)
        chunks = [list(range(i, min(i + size, len(items)))) for i in range(0, len(items), size)]
        results: list = [None] * len(items)
        failures: list[TaskFailure] = []
        if not chunks:
            return MapResult(results, failures, 0, 0.0)
        with self._progress(len(chunks), label) as bar:
            if self.synchronous or self._client is None:
                for ti, idx in enumerate(chunks):
                    out, fail = self._attempt(fn, [items[i] for i in idx], ti, idx)
                    self._store(results, ti, idx, out, fail, failures)
                    bar.update(1)
            else:
                self._distributed(fn, items, chunks, label, results, failures, bar)
        failures.sort(key=lambda f: f.task)
        return MapResult(results, failures, len(chunks), time.perf_counter() - start)

    def _attempt(self, fn, batch_items, ti, idx):
        """Synchronous: run one batch with up to ``retries`` retries."""
        last: BaseException | None = None
        tb = ""
        for _ in range(self.retries + 1):
            try:
                return _run_batch(fn, batch_items), None
            except Exception as exc:  # noqa: BLE001 -- a task's error is data, reported below
                last, tb = exc, traceback.format_exc()
        assert last is not None
        return None, TaskFailure(ti, list(idx), _error_text(last), tb)

    @staticmethod
    def _store(results, ti, idx, out, fail, failures) -> None:
        if fail is not None:
            failures.append(fail)
            return
        if out is None or len(out) != len(idx):
            failures.append(TaskFailure(ti, list(idx), f"the task returned "
                                        f"{'no' if out is None else len(out)} results for "
                                        f"{len(idx)} items"))
            return
        for i, r in zip(idx, out, strict=True):
            results[i] = r

    def _distributed(self, fn, items, chunks, label, results, failures, bar) -> None:
        from distributed import as_completed

        client = self._client
        token = uuid.uuid4().hex[:8]
        futures = []
        where: dict[str, tuple[int, list[int]]] = {}
        for ti, idx in enumerate(chunks):
            fut = client.submit(_run_batch, fn, [items[i] for i in idx], pure=False,
                                retries=self.retries, key=f"{label}-{token}-{ti}")
            futures.append(fut)
            where[fut.key] = (ti, idx)
        for fut in as_completed(futures):
            ti, idx = where[fut.key]
            if fut.status == "finished":
                self._store(results, ti, idx, fut.result(), None, failures)
            else:
                try:
                    exc = fut.exception()
                    tb_obj = fut.traceback()
                    tb = "".join(traceback.format_tb(tb_obj)) if tb_obj is not None else ""
                    text = _error_text(exc) if exc is not None else f"task {fut.status}"
                except Exception as err:  # noqa: BLE001 -- e.g. a lost worker's CancelledError
                    text, tb = _error_text(err), ""
                failures.append(TaskFailure(ti, list(idx), text, tb))
            bar.update(1)
            fut.release()

    @contextlib.contextmanager
    def _progress(self, total: int, label: str) -> Iterator[Any]:
        if self.quiet:
            yield _NoBar()
            return
        from tqdm import tqdm

        with tqdm(total=total, desc=label, unit="task", file=sys.stderr, leave=False,
                  dynamic_ncols=True) as bar:
            yield bar


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass
