"""Where work runs: in this process, in a local process pool, or on a Dask cluster.

All three have the same two-method seam — ``submit(fn, *args)`` returns a future, and
``wait_first(futures)`` returns those that are done — so the runner does not know which one it
drives. Work functions are pure and return their results; only the caller writes the store.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any


class ExecutorError(Exception):
    """The executor cannot be started (for example: an unreachable scheduler)."""


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


class SerialExecutor:
    """Runs each task at once, in this process (one worker; no start-up cost)."""

    workers = 1
    name = "in-process"

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        future: cf.Future = cf.Future()
        try:
            future.set_result(fn(*args))
        except BaseException as exc:  # delivered through the future, like a pool would
            future.set_exception(exc)
        return future

    def wait_first(self, futures: Iterable[cf.Future]) -> set[cf.Future]:
        return {f for f in futures if f.done()}

    def close(self) -> None:
        pass


def _exit_with(parent: int, period: float = 1.0) -> None:
    """Worker initializer: end this worker when the process that started it is gone.

    A pool's workers wait for tasks on a pipe they also hold open themselves, so a coordinator
    killed outright (SIGKILL, or a signal sent to it alone) would leave them waiting forever.
    """

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period)
        os._exit(0)

    threading.Thread(target=watch, name="monitorgp-parent-watch", daemon=True).start()


class ProcessExecutor:
    """A pool of ``workers`` local processes (spawned, so no threads are inherited); each ends
    when the coordinating process is gone."""

    name = "process pool"

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                           initializer=_exit_with, initargs=(os.getpid(),))

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        return self.pool.submit(fn, *args)

    def wait_first(self, futures: Iterable[cf.Future]) -> set[cf.Future]:
        done, _ = cf.wait(list(futures), return_when=cf.FIRST_COMPLETED)
        return set(done)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """A Dask distributed cluster: an existing scheduler's address, or ``"local"``.

    ``"local"`` starts a LocalCluster of ``workers`` single-threaded worker processes whose
    scheduler listens on ``host`` (loopback unless told otherwise) with no dashboard.
    """

    name = "dask"

    def __init__(self, address: str, workers: int, host: str = "127.0.0.1", timeout: float = 10.0) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - dask is a dependency
            raise ExecutorError("dask.distributed is not installed") from None
        self.cluster = None
        try:
            if address == "local":
                self.cluster = LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host=host,
                    dashboard_address=None, silence_logs=logging.ERROR,
                )
                self.client = Client(self.cluster, timeout=timeout)
            else:
                self.client = Client(address, timeout=timeout)
        except Exception as exc:  # OSError, TimeoutError, ValueError for a malformed address
            if self.cluster is not None:
                self.cluster.close()
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise ExecutorError(f"cannot reach the Dask scheduler at {address} ({reason})") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})) or workers)
        self.address = self.client.scheduler.address

    def submit(self, fn: Callable[..., Any], *args: Any):
        return self.client.submit(fn, *args, pure=False)

    def wait_first(self, futures: Iterable[Any]) -> set[Any]:
        from distributed import wait

        return set(wait(list(futures), return_when="FIRST_COMPLETED").done)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(workers: int | None = None, scheduler: str | None = None, host: str = "127.0.0.1"):
    """The executor for ``--workers`` / ``--scheduler``: Dask if a scheduler is given, else local."""
    count = workers if workers is not None else default_workers()
    if scheduler is not None:
        return DaskExecutor(scheduler, count, host)
    if count == 1:
        return SerialExecutor()
    return ProcessExecutor(count)
