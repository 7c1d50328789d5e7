"""Where work runs: one interface, three engines (this process, a local process pool, a Dask cluster).

An executor maps a picklable top-level function over tasks and yields results as they finish, in any order.
Callers never branch on the engine: results carry what they need to be put in place.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

from qbot_lab.errors import QbotLabError

__all__ = ["Executor", "InlineExecutor", "ProcessExecutor", "DaskExecutor", "make_executor"]


class Executor(Protocol):
    """Runs ``fn(task)`` for every task; yields the results as they complete."""

    def map_unordered(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Any]: ...

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc: object) -> None: ...


class _Engine:
    """Entering opens the engine once: nested ``with`` blocks (a command's, then each stage's) share it, and the
    outermost one closes it, so a command can connect first and fail before it writes anything."""

    workers = 1
    _depth = 0

    def __enter__(self):
        if self._depth == 0:
            self._open()
        self._depth += 1
        return self

    def __exit__(self, *exc):
        self._depth -= 1
        if self._depth == 0:
            self._close(exc[0] is None)

    def _open(self) -> None:
        pass

    def _close(self, clean: bool) -> None:
        pass


class InlineExecutor(_Engine):
    """Runs every task in this process, one after another (``--workers 1``)."""

    def map_unordered(self, fn, tasks):
        for task in tasks:
            yield fn(task)


class ProcessExecutor(_Engine):
    """A local pool of ``workers`` processes (started with ``spawn``: no state leaks from this process)."""

    def __init__(self, workers: int):
        self.workers = workers

    def _open(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))

    def map_unordered(self, fn, tasks):
        from concurrent.futures import as_completed

        futures = [self._pool.submit(fn, task) for task in tasks]
        for future in as_completed(futures):
            yield future.result()

    def _close(self, clean):
        self._pool.shutdown(wait=clean, cancel_futures=True)


class DaskExecutor(_Engine):
    """Tasks on a Dask cluster: the scheduler at ``address``, or a new local cluster of ``workers`` single-thread
    worker processes bound to 127.0.0.1."""

    def __init__(self, address: str | None = None, workers: int = 1):
        self.address, self.workers = address, workers

    def _open(self):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise QbotLabError("the dask executor needs dask.distributed: pip install 'qbot_lab[dask]'") from None
        self._cluster = None
        if self.address is None:
            self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                         host="127.0.0.1", dashboard_address=None)
        try:
            self._client = Client(self.address or self._cluster, timeout="10s")
        except OSError as exc:
            raise QbotLabError(f"cannot reach the Dask scheduler at {self.address}: {exc}") from None
        if self.address is not None:  # a cluster's size: what a batch is shared out over
            self.workers = max(1, sum(w.get("nthreads", 1) for w in self._client.scheduler_info()["workers"].values()))

    def map_unordered(self, fn, tasks):
        from distributed import as_completed

        futures = [self._client.submit(fn, task, pure=False) for task in tasks]
        for future in as_completed(futures):
            yield future.result()

    def _close(self, clean):
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind: str, workers: int, scheduler: str | None = None) -> Executor:
    """The executor for ``--executor kind``: ``process`` (inline when ``workers == 1``) or ``dask``."""
    if workers < 1:
        raise QbotLabError(f"--workers must be at least 1, got {workers}")
    if kind == "dask":
        return DaskExecutor(scheduler, workers)
    if kind != "process":
        raise QbotLabError(f"unknown executor {kind!r}; known: process, dask")
    if scheduler is not None:
        raise QbotLabError("--scheduler goes with --executor dask")
    return InlineExecutor() if workers == 1 else ProcessExecutor(workers)
