"""Ctrl-C and SIGTERM: the command ends in one line saying what is stored and that the same
command resumes, with the shell's status for the signal (130 for SIGINT, 143 for SIGTERM).

Both signals become an exception in the main thread (SIGTERM as :class:`Terminated`), so both
unwind the same way: the workers are stopped (they ignore the signals themselves, see
experiment.executors), every store is closed with what it holds, and the top of the command line
prints the line. Nothing half-written is kept: a run's progress is stored at its checkpoints,
each in one transaction.

An exception raised by a signal handler can land where Python swallows it (a weakref callback,
a ``__del__``: "Exception ignored in …"). So the handler also records the signal, and the
commands call :func:`check` at safe points (after each chunk of work, each generation), which
raises it again if it was lost.
"""

from __future__ import annotations

import contextlib
import signal
import sys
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


_received: list[int] = []  # the signals received within signals_raise(), in order


def _interrupt(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _raise(signum, frame) -> None:
    _received.append(signum)
    raise _interrupt(signum)


def check() -> None:
    """Raise the interrupt of a signal received, if one was (it may have been swallowed where it
    was first raised)."""
    if _received:
        raise _interrupt(_received[-1])


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """Within the block, SIGINT raises KeyboardInterrupt and SIGTERM :class:`Terminated`, each
    recorded for :func:`check` (main thread only; the handlers before are restored after). A
    SIGINT ignored when the command started (a job started in the background) stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received.clear()
    signals = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signals.append(signal.SIGINT)
    before = {s: signal.signal(s, _raise) for s in signals}
    hook = sys.unraisablehook

    def quiet(unraisable) -> None:
        # An interrupt swallowed in a callback is raised again by check(): no traceback for it.
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            hook(unraisable)

    sys.unraisablehook = quiet
    try:
        yield
    finally:
        sys.unraisablehook = hook
        for s, handler in before.items():
            signal.signal(s, handler)
        _received.clear()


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
