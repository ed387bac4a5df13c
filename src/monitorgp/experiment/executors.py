"""Where work runs: in this process, in a local process pool, or on a Dask cluster.

All three have the same two-method seam — ``submit(fn, *args)`` returns a future, and
``wait_first(futures)`` returns those that are done — so the runner does not know which one it
drives. Work functions are pure and return their results; only the caller writes the store.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import os
import signal
import threading
import time
import warnings
from collections.abc import Callable, Iterable
from typing import Any


class ExecutorError(Exception):
    """The executor cannot be started (for example: an unreachable scheduler)."""


class ExecutorLost(ExecutorError):
    """The executor went away while work was in flight (a Dask scheduler lost mid-experiment).

    What the caller stored before is kept; the work in flight is lost and is redone when the
    command runs again (a run resumes from its last checkpoint)."""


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

    def abort(self) -> None:
        """Stop at once (an interrupt): nothing runs elsewhere."""


def _exit_with(parent: int, period: float = 1.0) -> None:
    """Worker initializer: leave interrupts to the coordinator, and end this worker when the
    process that started it is gone.

    Ctrl-C in a terminal (or a signal sent to the process group) reaches every worker too; the
    coordinator alone decides what happens (it stores what is done, ends the workers and says how
    to resume), so a worker ignores SIGINT and SIGTERM rather than dying mid-task with a traceback
    of its own. A pool's workers wait for tasks on a pipe they also hold open themselves, so a
    coordinator killed outright (SIGKILL, or a signal sent to it alone) would leave them waiting
    forever: the watch ends them.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)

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

    def abort(self) -> None:
        """Stop at once (an interrupt): the workers are killed mid-task, their work lost (each run
        resumes from its last stored checkpoint), and the pool shut down, its queues released."""
        for process in list((getattr(self.pool, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):
                process.kill()
        with contextlib.suppress(Exception):
            self.pool.shutdown(wait=True, cancel_futures=True)


@contextlib.contextmanager
def _sigint_ignored():
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


class _InterruptedSyncFilter(logging.Filter):
    """Drops the one error distributed's ``sync`` logs when Ctrl-C lands before its coroutine has
    started: its cancel callback then reads a variable not yet bound and the event loop logs a
    NameError traceback (distributed 2026.11), a second message beside the interrupt's one line.
    Every other record passes."""

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        return not (isinstance(error, NameError) and "free variable 'future'" in str(error))


_INTERRUPTED_SYNC = _InterruptedSyncFilter()


def _quiet_interrupted_sync() -> None:
    logger = logging.getLogger("tornado.application")
    if _INTERRUPTED_SYNC not in logger.filters:
        logger.addFilter(_INTERRUPTED_SYNC)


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
        _quiet_interrupted_sync()
        try:
            if address == "local":
                # The workers start with SIGINT ignored (a disposition a new process inherits), so
                # Ctrl-C reaches only this process, which stops them: each would print its own
                # traceback otherwise.
                # Its scheduler's HTTP endpoints take port 8787 if free, else another one with a
                # UserWarning: a line the user need not see (no dashboard is served). The workers'
                # own log lines are silenced below CRITICAL: a worker whose scheduler is stopped
                # first (an interrupt) logs an ERROR with a traceback for its failed heartbeat, and
                # whatever goes wrong in a task reaches this process through its future.
                with _sigint_ignored(), warnings.catch_warnings():
                    warnings.filterwarnings("ignore", message=r"Port \d+ is already in use", category=UserWarning)
                    self.cluster = LocalCluster(
                        n_workers=workers, threads_per_worker=1, processes=True, host=host,
                        dashboard_address=None, worker_dashboard_address=None, silence_logs=logging.CRITICAL,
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

    def submit(self, fn: Callable[..., Any], *args: Any) -> _DaskTask:
        try:
            return _DaskTask(self.client.submit(fn, *args, pure=False))
        except Exception as exc:  # the client closed after losing the scheduler
            raise self._lost(exc) from None

    def wait_first(self, futures: Iterable[_DaskTask]) -> set[_DaskTask]:
        """The tasks done, their results fetched; ExecutorLost if the scheduler is gone.

        A lost *worker* is not an error: the scheduler runs its tasks again elsewhere (the work
        functions are pure), and a nanny starts a new worker in its place. Results are fetched
        here, where a scheduler lost between a task's end and the fetch is caught too."""
        from distributed import wait

        tasks = {task.future: task for task in futures}
        try:
            done = wait(list(tasks), return_when="FIRST_COMPLETED").done
            for future in done:
                tasks[future].fetch()
        except Exception as exc:  # FuturesCancelledError, CommClosedError, OSError, TimeoutError
            raise self._lost(exc) from None
        return {tasks[future] for future in done}

    def _lost(self, exc: BaseException) -> ExecutorLost:
        text = " ".join(str(exc).split())
        if "connection" in text.lower() or "cancelled" in text.lower() or isinstance(exc, OSError | TimeoutError) \
                or type(exc).__name__ in ("CommClosedError", "CancelledError", "FuturesCancelledError"):
            reason = "the connection to it was lost"
        else:
            reason = text[:120] or type(exc).__name__
        return ExecutorLost(f"lost the Dask scheduler at {self.address} ({reason}); what is stored is kept: "
                            "run the same command again to resume")

    def close(self) -> None:
        with contextlib.suppress(Exception):  # a client whose scheduler is gone may fail to close: nothing to keep
            self.client.close(timeout=5)
        if self.cluster is not None:
            self.cluster.close()

    def abort(self) -> None:
        """Stop (an interrupt): the client closed, a cluster started here shut down; the
        scheduler drops the tasks of a client that left."""
        with contextlib.suppress(Exception):
            self.close()


class _DaskTask:
    """A Dask future with its result fetched once, when :meth:`DaskExecutor.wait_first` reports it
    done: ``result()`` then returns it (or raises the work function's own error) without asking
    the scheduler again."""

    def __init__(self, future) -> None:
        self.future = future
        self._value: Any = None
        self._error: BaseException | None = None
        self._fetched = False

    def fetch(self) -> None:
        if self._fetched:
            return
        if self.future.status == "cancelled":
            raise RuntimeError("its tasks were cancelled")
        if self.future.status == "error":
            self._error = self.future.exception()  # the work function's exception, as raised
        else:
            self._value = self.future.result()
        self._fetched = True

    def result(self) -> Any:
        if not self._fetched:
            self.fetch()
        if self._error is not None:
            raise self._error
        return self._value

    def cancel(self) -> None:
        with contextlib.suppress(Exception):  # nothing to cancel once the scheduler is gone
            self.future.cancel()


def make_executor(workers: int | None = None, scheduler: str | None = None, host: str = "127.0.0.1"):
    """The executor for ``--workers`` / ``--scheduler``: Dask if a scheduler is given, else local."""
    count = workers if workers is not None else default_workers()
    if scheduler is not None:
        return DaskExecutor(scheduler, count, host)
    if count == 1:
        return SerialExecutor()
    return ProcessExecutor(count)
