"""Faults of a cluster: a worker killed mid-run, a scheduler lost mid-experiment.

Both on a real local Dask cluster. A lost worker is the scheduler's business: its tasks run again
elsewhere (they are pure) and a nanny starts a new worker, so the experiment ends bit-identical to
a local run. A lost scheduler ends the command in one line (exit status 1, the store as it was
after the last stored chunk), and the same command on a new cluster resumes and ends identical.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from monitorgp.experiment import DaskExecutor, SerialExecutor, Store, run_experiment
from test_experiment import TINY, snapshot, tiny


def _reference(tmp_path: Path) -> dict:
    with Store.open(tmp_path / "serial.db") as store:
        run_experiment(store, tiny(), SerialExecutor(), checkpoint_every=4)
    return snapshot(tmp_path / "serial.db")


def test_a_worker_killed_mid_run_is_replaced_and_the_experiment_ends_bit_identical(tmp_path):
    from distributed import LocalCluster

    killed = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, worker_dashboard_address=None) as cluster:
        executor = DaskExecutor(cluster.scheduler_address, 2)

        def kill_a_busy_worker(progress):
            if killed or progress.done < 1:
                return
            busy = [w for w, keys in executor.client.processing().items() if keys]
            if busy:
                pid = executor.client.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)  # while a chunk of some run is assigned to it
                killed.append(busy[0])

        try:
            with Store.open(tmp_path / "dask.db") as store:
                run_experiment(store, tiny(), executor, checkpoint_every=4, on_progress=kill_a_busy_worker)
            executor.client.wait_for_workers(2, timeout=60)  # the nanny started a new one
            workers = set(executor.client.scheduler_info()["workers"])
        finally:
            executor.close()
    assert len(killed) == 1 and killed[0] not in workers and len(workers) == 2
    assert snapshot(tmp_path / "dask.db") == _reference(tmp_path)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_cluster(port: int, env: dict) -> tuple[subprocess.Popen, subprocess.Popen]:
    """A scheduler and a single-threaded worker, each in a process group of its own (one worker:
    each new worker process compiles the kernel once, and one is enough to lose a scheduler)."""
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env, "start_new_session": True}
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", str(port), "--no-dashboard"], **quiet)
    workers = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                                "--nthreads", "1", "--nworkers", "1", "--no-dashboard"], **quiet)
    from distributed import Client

    deadline = time.time() + 60
    while True:  # until the scheduler answers and the worker joined it
        try:
            with Client(f"tcp://127.0.0.1:{port}", timeout=5) as client:
                client.wait_for_workers(1, timeout=30)
            return scheduler, workers
        except OSError:
            if time.time() > deadline:
                raise
            time.sleep(0.5)


def _stop(*processes: subprocess.Popen) -> None:
    for process in processes:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def _stored_progress(db: Path) -> int:
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
        try:
            return (conn.execute("SELECT COUNT(*) FROM checkpoints").fetchone()[0]
                    + conn.execute("SELECT COUNT(*) FROM runs WHERE status = 'finished'").fetchone()[0])
        finally:
            conn.close()
    except sqlite3.Error:
        return 0


def test_a_scheduler_lost_mid_experiment_is_said_in_one_line_and_a_restart_resumes(tmp_path):
    spec, db = tmp_path / "tiny.toml", tmp_path / "lost.db"
    spec.write_text(TINY)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[1] / "src"),
                                                         os.environ.get("PYTHONPATH", "")])}
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    command = [sys.executable, "-m", "monitorgp", "experiment", str(spec), "--db", str(db), "--scheduler", address,
               "--checkpoint-every", "4", "--quiet"]
    scheduler, workers = _start_cluster(port, env)
    try:
        cli = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        deadline = time.time() + 120
        while _stored_progress(db) == 0 and cli.poll() is None and time.time() < deadline:
            time.sleep(0.2)
        assert cli.poll() is None, "the experiment ended before the scheduler could be lost"
        os.killpg(scheduler.pid, signal.SIGKILL)
        _, err = cli.communicate(timeout=120)
    finally:
        _stop(scheduler, workers)
    assert cli.returncode == 1, err
    assert err.count("\n") == 1 and err.startswith(f"monitorgp: error: lost the Dask scheduler at {address}"), err
    assert "run the same command again to resume" in err and "Traceback" not in err
    with Store.open(db, create=False, readonly=True) as store:
        assert any(not r.finished for r in store.runs()) or len(store.runs()) < len(tiny().runs())

    scheduler, workers = _start_cluster(port, env)  # a new cluster at the same address
    try:
        again = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    finally:
        _stop(scheduler, workers)
    assert again.returncode == 0, again.stderr
    assert snapshot(db) == _reference(tmp_path)


def test_a_full_disk_stops_the_experiment_in_one_line_and_keeps_everything_stored_before(tmp_path):
    """A full disk, made by SQLite's own page limit once the experiment is registered: the write
    in progress rolls back as a whole, the store stays consistent, and a restart with room ends
    identical to an uninterrupted run."""
    import pytest

    from monitorgp.experiment import StoreError

    db = tmp_path / "full.db"
    limited = []

    def fill_the_disk(progress):
        if not limited:
            pages = store.conn.execute("PRAGMA page_count").fetchone()[0]
            store.conn.execute(f"PRAGMA max_page_count = {pages + 2}")
            limited.append(pages)

    with Store.open(db) as store, pytest.raises(StoreError, match="the disk is full") as caught:
        run_experiment(store, tiny(), SerialExecutor(), checkpoint_every=4, on_progress=fill_the_disk)
    assert "\n" not in str(caught.value) and limited
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        finished = conn.execute("SELECT COUNT(*) FROM runs WHERE status = 'finished'").fetchone()[0]
    finally:
        conn.close()
    assert finished < len(tiny().runs())
    with Store.open(db) as store:  # room again: the same experiment resumes
        run_experiment(store, tiny(), SerialExecutor(), checkpoint_every=4)
    assert snapshot(db) == _reference(tmp_path)


def test_two_coordinators_started_a_second_apart_on_one_store_both_end_and_store_each_run_once(tmp_path):
    spec, db = tmp_path / "tiny.toml", tmp_path / "shared.db"
    spec.write_text(TINY)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[1] / "src"),
                                                         os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "monitorgp", "experiment", str(spec), "--db", str(db), "--workers", "1",
               "--checkpoint-every", "4", "--quiet"]
    first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(1.0)
    second = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    results = [p.communicate(timeout=300) for p in (first, second)]
    assert first.returncode == 0 and second.returncode == 0, results
    conn = sqlite3.connect(db)
    try:
        keys = [k for (k,) in conn.execute("SELECT key FROM runs")]
    finally:
        conn.close()
    assert len(keys) == len(set(keys)) == len(tiny().runs())
    assert snapshot(db) == _reference(tmp_path)


def test_a_truncated_store_is_refused_in_one_line_and_left_as_it_is(tmp_path, capsys):
    from monitorgp.cli import run

    with Store.open(tmp_path / "whole.db") as store:
        run_experiment(store, tiny(), SerialExecutor(), checkpoint_every=4)
    whole = (tmp_path / "whole.db").read_bytes()
    for fraction in (0.9, 0.5, 0.2):
        db = tmp_path / f"cut{fraction}.db"
        db.write_bytes(whole[: int(len(whole) * fraction) // 4096 * 4096])
        cut = db.read_bytes()
        for argv in (["status"], ["export", "--out", str(tmp_path / "x")], ["experiment", "quick"], ["judge"]):
            assert run([*argv, "--db", str(db)]) == 2, argv
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and "cannot read as a results database" in err, (fraction, argv, err)
        assert db.read_bytes() == cut and not (tmp_path / "x").exists()


WORKER_LOGS = """
import logging
from monitorgp.experiment import DaskExecutor

def complain():
    # What a worker logs when its scheduler is stopped before it, during an interrupt.
    logging.getLogger("distributed.worker").error("Failed to communicate with scheduler during heartbeat.")
    return 1

executor = DaskExecutor("local", 1)
task = executor.submit(complain)
executor.wait_first([task])
print(task.result())
executor.close()
"""


def test_the_workers_of_a_local_cluster_log_nothing_the_command_does_not_say():
    """A local cluster's workers write to the command's stderr: an error line of their own (with
    its traceback) would stand beside the command's one line, as it did when an interrupt stopped
    the scheduler before a worker's heartbeat."""
    done = subprocess.run([sys.executable, "-c", WORKER_LOGS], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "1"
    assert "Failed to communicate" not in done.stderr and "ERROR" not in done.stderr, done.stderr
