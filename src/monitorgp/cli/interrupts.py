"""Ctrl-C and SIGTERM: the command ends in one line saying what is stored and that the same
command resumes, with the shell's status for the signal (130 for SIGINT, 143 for SIGTERM).

SIGTERM is turned into an exception in the main thread, as Python already does for SIGINT, so
both unwind the same way: the workers are stopped (they ignore the signals themselves, see
experiment.executors), every store is closed with what it holds, and the top of the command line
prints the line. Nothing half-written is kept: a run's progress is stored at its checkpoints,
each in one transaction.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator

#: The exit status of a command ended by a signal: 128 + the signal's number, as a shell reports.
SIGINT_STATUS = 128 + signal.SIGINT
SIGTERM_STATUS = 128 + signal.SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread (a KeyboardInterrupt, so every cleanup for Ctrl-C runs)."""


class Interrupted(Exception):
    """A command stopped by a signal: the line to print and the status to exit with."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


def status_of(exc: BaseException) -> int:
    return SIGTERM_STATUS if isinstance(exc, Terminated) else SIGINT_STATUS


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` (main thread only; the handler before
    is restored after)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


@contextlib.contextmanager
def resumable(describe: Callable[[], str]) -> Iterator[None]:
    """An interrupt within the block becomes :class:`Interrupted`, its line
    ``"interrupted: " + describe()`` (what is stored, and how to resume)."""
    try:
        yield
    except KeyboardInterrupt as exc:
        status = status_of(exc)
        with _signals_ignored():
            text = describe()
        raise Interrupted(f"interrupted: {text}", status) from None


@contextlib.contextmanager
def running(executor) -> Iterator:
    """The executor for the block: closed when the block ends, stopped at once (its workers'
    work in flight dropped) when an interrupt ends it."""
    try:
        yield executor
    except KeyboardInterrupt:
        with _signals_ignored():  # a second Ctrl-C must not break the shutdown half-way
            executor.abort()
        raise
    except BaseException:
        executor.close()
        raise
    else:
        executor.close()


@contextlib.contextmanager
def _signals_ignored() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
