"""Ctrl-C and SIGTERM, sent as a terminal sends them (to the whole process group), during a real
command: one line on stderr saying what is stored and that the same command resumes, the shell's
status (130 / 143), no traceback, no warning from a worker or from multiprocessing's resource
tracker, and the store left whole: the same command then finishes it, equal to a run never
interrupted."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from monitorgp.experiment import SerialExecutor, Store, parse_experiment, run_experiment
from test_experiment import snapshot

pytestmark = pytest.mark.slow

EXPERIMENT = """
[experiment]
name = "halted"
noise = [0.2, 1.0]
distances = ["2-10"]
seeds = 4
seed = 3
test_pairs = 12
ga_settings = "paper-literal"

[ga]
population = 60
max_generations = 120
stagnation_limit = 120
"""


def _start(*args: str, cwd: Path) -> subprocess.Popen:
    # A process group of its own, as a shell gives a pipeline; SIGINT at its default, as in a
    # terminal (a shell starting a job in the background would have it ignored).
    return subprocess.Popen([sys.executable, "-m", "monitorgp", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _count(db: Path, sql: str) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as conn:
            return conn.execute(sql).fetchone()[0] or 0
    except sqlite3.OperationalError:  # the tables are not there yet
        return 0


def _interrupt_when(process: subprocess.Popen, ready, sig: int, timeout: float = 240.0) -> tuple[int, str]:
    deadline = time.monotonic() + timeout
    while not ready():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the command never reached the moment to interrupt it"
        time.sleep(0.05)
    os.killpg(process.pid, sig)
    _, err = process.communicate(timeout=120)
    return process.returncode, err


def _no_process_left(group: int, timeout: float = 20.0) -> None:
    """No worker (nor resource tracker) of the command outlives it for long."""
    deadline = time.monotonic() + timeout
    while (left := subprocess.run(["ps", "-o", "pid=,args=", "-g", str(group)], capture_output=True,
                                  text=True).stdout.strip()):
        assert time.monotonic() < deadline, left
        time.sleep(0.1)


def _clean_one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    for noise in ("Traceback", "resource_tracker", "leaked", "Warning", "KeyboardInterrupt"):
        assert noise not in err, err
    return lines[0]


@pytest.mark.parametrize("sig, status, where", [(signal.SIGINT, 130, ()), (signal.SIGTERM, 143, ()),
                                               (signal.SIGINT, 130, ("--scheduler", "local"))])
def test_an_interrupted_experiment_says_what_is_stored_and_the_same_command_finishes_it(tmp_path, sig, status, where):
    (tmp_path / "halted.toml").write_text(EXPERIMENT)
    db = tmp_path / "halted.db"
    command = ("experiment", "halted.toml", "--db", str(db), "--workers", "2", "--quiet", "--checkpoint-every", "5",
               *where)
    finished = "SELECT count(*) FROM runs WHERE status = 'finished'"
    process = _start(*command, cwd=tmp_path)
    code, err = _interrupt_when(process, lambda: _count(db, finished) >= 1 and _count(db, "SELECT count(*) FROM "
                                                                                       "checkpoints") >= 1, sig)
    line = _clean_one_line(err)
    assert code == status, err
    stored = _count(db, finished)
    assert stored < 8, "interrupted too late to tell"
    assert line == (f"monitorgp: interrupted: {stored} of 8 runs of 'halted' are finished and stored in {db} (the "
                    "others resume from their last checkpoint); the same command resumes")
    _no_process_left(process.pid)
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    again = subprocess.run([sys.executable, "-m", "monitorgp", *command], cwd=tmp_path, capture_output=True,
                           text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    with Store.open(tmp_path / "straight.db") as store:
        run_experiment(store, parse_experiment(EXPERIMENT, "halted.toml", "halted"), SerialExecutor(),
                       checkpoint_every=5)
    assert snapshot(db) == snapshot(tmp_path / "straight.db")


def test_an_interrupted_evolve_says_where_its_run_stands(tmp_path):
    db = tmp_path / "one.db"
    command = ("evolve", "-w", "0.2", "-d", "2-10", "-s", "4", "--ga-settings", "paper-literal", "--population", "80",
               "--max-generations", "400", "--stagnation", "400", "--db", str(db), "--checkpoint-every", "5",
               "--threads", "1")
    process = _start(*command, cwd=tmp_path)
    code, err = _interrupt_when(process, lambda: _count(db, "SELECT max(generation) FROM logbook") >= 10,
                                signal.SIGINT)
    line = _clean_one_line(err)
    assert code == 130, err
    generation = _count(db, "SELECT max(generation) FROM logbook")
    assert generation < 400 and generation % 5 == 0  # checkpoints every 5 generations
    assert line == (f"monitorgp: interrupted: the run is stored in {db} up to its last checkpoint (generation "
                    f"{generation}, every 5 generations); the same command resumes")


def test_a_signal_swallowed_where_it_was_raised_is_raised_again_at_the_next_safe_point():
    """A signal's exception can land in a weakref callback or a __del__, where Python prints
    "Exception ignored" and goes on; the commands check again after each chunk of work."""
    from monitorgp.cli.interrupts import Terminated, check, signals_raise

    with signals_raise():
        check()  # nothing received: nothing raised
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)  # the handler runs here and raises
        except Terminated:
            pass  # as Python does in a weakref callback: swallowed
        with pytest.raises(Terminated):
            check()
    check()  # outside the block nothing is pending any more


def test_an_interrupt_swallowed_in_a_callback_prints_no_traceback_but_other_errors_do():
    from types import SimpleNamespace

    from monitorgp.cli.interrupts import Terminated, signals_raise

    reported = []
    before, sys.unraisablehook = sys.unraisablehook, reported.append
    try:
        with signals_raise():
            for error in (KeyboardInterrupt(), Terminated(), ValueError("a real one")):
                sys.unraisablehook(SimpleNamespace(exc_type=type(error), exc_value=error, exc_traceback=None,
                                                   err_msg=None, object=None))
        assert [type(u.exc_value) for u in reported] == [ValueError]
        assert sys.unraisablehook == reported.append  # restored after the block
    finally:
        sys.unraisablehook = before


def test_a_local_cluster_started_beside_another_prints_no_port_warning():
    """Its scheduler's HTTP endpoints move to another port when 8787 is taken, with a UserWarning
    that would be one more line on stderr."""
    import contextlib
    import socket
    import warnings

    from monitorgp.experiment import DaskExecutor

    with contextlib.ExitStack() as stack:
        holder = stack.enter_context(socket.socket())
        with contextlib.suppress(OSError):  # taken already (another cluster): taken either way
            holder.bind(("", 8787))
            holder.listen()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            DaskExecutor("local", 1).close()
    assert not [w for w in caught if "already in use" in str(w.message)]


def test_a_dask_sync_interrupted_before_it_starts_logs_no_traceback_but_other_errors_do():
    """distributed's sync(), interrupted before its coroutine has bound its future, logs the
    NameError of its cancel callback from the event loop: a traceback beside the one line."""
    import logging

    from monitorgp.experiment import DaskExecutor

    def unbound_future():
        future: object

        def cancel():
            return future  # noqa: F821 - read before it is bound, as distributed's cancel does

        return cancel

    try:
        unbound_future()()
    except NameError as exc:
        upstream = exc
    DaskExecutor("local", 1).close()
    logger, records = logging.getLogger("tornado.application"), []
    handler = logging.Handler()
    handler.emit = records.append
    logger.addHandler(handler)
    try:
        for error in (upstream, NameError("name 'x' is not defined"), ValueError("a real one")):
            logger.error("Exception in callback", exc_info=(type(error), error, None))
    finally:
        logger.removeHandler(handler)
    assert [type(r.exc_info[1]) for r in records] == [NameError, ValueError]
    assert "'x'" in str(records[0].exc_info[1])


def test_a_ctrl_c_during_a_compiled_call_that_takes_a_generator_lands_after_it():
    """Numba unboxes a Generator by calling into Python without checking for an error: a Ctrl-C
    raised there crashed the process. The operators hold the signal's handler back for the call."""
    import numpy as np

    from monitorgp.evolve.operators import _signals_deferred, crossover

    received = []
    before = signal.signal(signal.SIGINT, lambda signum, frame: received.append("delivered"))
    try:
        with _signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(20):  # held, however long the call takes
                time.sleep(0.001)
            received.append("inside")
        assert received == ["inside", "delivered"]  # handed to the handler as the call ends
        os.kill(os.getpid(), signal.SIGINT)  # and the handler is back in place
        for _ in range(1000):
            if received.count("delivered") == 2:
                break
            time.sleep(0.001)
        assert received == ["inside", "delivered", "delivered"]
    finally:
        signal.signal(signal.SIGINT, before)
    # the operators still vary as before
    commands = np.zeros((4, 5, 3), dtype=np.int64)
    commands[:, :, 0] = np.arange(4)[:, None]
    assert crossover(np.random.default_rng(1), commands, 1.0).all()
