"""The SQLite results store and resumable runs: transactions, refusal of foreign files, resume."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from dataclasses import replace

import pytest

from monitorgp.evolve import PAPER_LITERAL
from monitorgp.experiment import RunSpec, Store, StoreError, run_stored
from monitorgp.experiment.store import SCHEMA_VERSION
from monitorgp.sim import Condition

SPEC = RunSpec(Condition(0.2, (2.0, 10.0)), 9, replace(PAPER_LITERAL, population=60, max_generations=40))


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_new_store_has_the_schema_in_wal_mode(tmp_path):
    path = tmp_path / "r.db"
    with Store.open(path) as store:
        assert store.runs() == []
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    meta = dict(conn.execute("SELECT key, value FROM meta"))
    assert meta["application"] == "monitorgp" and meta["schema_version"] == str(SCHEMA_VERSION)


def test_a_finished_run_is_stored_whole(tmp_path):
    with Store.open(tmp_path / "r.db") as store:
        record = run_stored(store, SPEC, checkpoint_every=7)
        assert record.finished and record.generations == 40
        assert [r.generation for r in store.logbook(record.id)] == list(range(41))
        retest = store.retest(record.id)
        assert len(retest) == SPEC.params.test_pairs
        assert record.test_fitness == pytest.approx(sum(t["fitness"] for t in retest) / len(retest))
        assert store.checkpoint(record.id) is None  # dropped once the run is finished
        assert record.best_program.startswith("MAIN:")
        assert json.loads(json.dumps(record.best_genome))["pointers"]
        again = run_stored(store, SPEC)  # idempotent: nothing is recomputed
        assert again == record
        assert len(store.runs()) == 1


def test_a_store_from_before_the_trial_count_reads_it_as_unknown_and_gains_the_columns_on_write(tmp_path):
    path = tmp_path / "old.db"
    spec = replace(SPEC, params=replace(SPEC.params, max_generations=5, report_pairs=20))
    with Store.open(path) as store:
        record = run_stored(store, spec)
        assert record.trials > record.evaluations > 0 and record.reported_fitness is not None
    with sqlite3.connect(path) as conn:  # as a store written before the columns existed
        conn.execute("ALTER TABLE runs DROP COLUMN trials")
        conn.execute("ALTER TABLE runs DROP COLUMN reported_fitness")
    before = digest(path)
    with Store.open(path, readonly=True) as store:  # read as it is: not measured
        old = store.runs()[0]
        assert (old.trials, old.reported_fitness) == (None, None)
        assert old.picking_fitness == old.best_fitness == record.best_fitness
    assert digest(path) == before
    with Store.open(path) as store:  # opened to write, it gains them; the old run keeps NULL
        assert store.runs()[0].trials is None
        again = run_stored(store, replace(spec, seed=10))
        assert again.trials > 0 and again.picking_fitness == again.reported_fitness != again.best_fitness


class Crash(Exception):
    pass


def test_a_crashed_run_resumes_to_the_same_result(tmp_path):
    with Store.open(tmp_path / "straight.db") as store:
        straight = run_stored(store, SPEC, checkpoint_every=5)
        straight_rows = [r.deterministic() for r in store.logbook(straight.id)]

    def crash_at_23(state, row):
        if row.generation == 23:
            raise Crash

    with Store.open(tmp_path / "crashed.db") as store:
        with pytest.raises(Crash):
            run_stored(store, SPEC, checkpoint_every=5, on_generation=crash_at_23)
        record = store.runs()[0]
        assert record.status == "running"
        assert store.checkpoint(record.id).generation == 20
        assert max(r.generation for r in store.logbook(record.id)) == 20  # 21-23 were never committed
        resumed_from = []
        record = run_stored(store, SPEC, checkpoint_every=5, on_resume=resumed_from.append)
        assert resumed_from[0].generation == 20
        assert [r.deterministic() for r in store.logbook(record.id)] == straight_rows
        assert record.best_genome == straight.best_genome
        assert record.test_fitness == straight.test_fitness


def test_a_run_killed_at_every_checkpoint_counts_field_by_field_as_an_uninterrupted_one(tmp_path):
    """The default GA (racing, the archive, duplication, the final selection on unseen
    pairs and the reported fitness: every mechanism that counts evaluations and trials), killed
    after every checkpoint and once mid-chunk, and resumed each time from the store alone."""
    from monitorgp.evolve import DEFAULT_GA

    spec = RunSpec(Condition(1.0, (1.0, 4.0)), 11, replace(DEFAULT_GA, population=60, max_generations=13,
                                                          final_selection_pairs=40, report_pairs=60))
    every = 3
    with Store.open(tmp_path / "straight.db") as store:
        straight = run_stored(store, spec, checkpoint_every=1000)
        straight_rows = [r.deterministic() for r in store.logbook(straight.id)]
    killed_at: set[int] = set()

    def kill_after_each_checkpoint(state, row):
        # The first generation after each checkpoint, and once in the middle of a chunk.
        if (row.generation % every == 1 or row.generation == 8) and row.generation > 1 \
                and row.generation not in killed_at:
            killed_at.add(row.generation)
            raise Crash

    resumes = 0
    with Store.open(tmp_path / "killed.db") as store:
        while True:
            try:
                record = run_stored(store, spec, checkpoint_every=every, on_generation=kill_after_each_checkpoint)
                break
            except Crash:
                resumes += 1
        rows = [r.deterministic() for r in store.logbook(record.id)]
    assert resumes == len(killed_at) >= 4
    assert record.finished and straight.finished and straight.evaluations > 0 and straight.trials > 0
    assert straight.commands > straight.trials  # the machine-free cost, counted across every resume
    fields = ("status", "generations", "stop_reason", "evaluations", "trials", "commands", "best_fitness", "best_program",
              "best_genome", "test_seed", "test_fitness", "reported_fitness", "definition", "key")
    assert {f: getattr(record, f) for f in fields} == {f: getattr(straight, f) for f in fields}
    assert rows == straight_rows  # every generation's evaluations and running total among them


def test_foreign_files_are_refused_and_left_untouched(tmp_path):
    other = tmp_path / "other.db"
    conn = sqlite3.connect(other)
    conn.execute("CREATE TABLE people (name TEXT)")
    conn.commit()
    conn.close()
    text = tmp_path / "notes.txt"
    text.write_text("not a database\n")
    for path, fragment in ((other, "SQLite file of something else"), (text, "not an SQLite file")):
        before = digest(path)
        with pytest.raises(StoreError, match=fragment):
            Store.open(path)
        assert digest(path) == before
        assert not os.path.exists(f"{path}-wal")


def test_a_store_of_another_schema_version_is_refused(tmp_path):
    path = tmp_path / "r.db"
    Store.open(path).close()
    conn = sqlite3.connect(path)
    conn.execute("UPDATE meta SET value = '999' WHERE key = 'schema_version'")
    conn.commit()
    conn.close()
    before = digest(path)
    with pytest.raises(StoreError, match="schema version 999"):
        Store.open(path)
    assert digest(path) == before


def test_directories_and_missing_parents_are_refused(tmp_path):
    with pytest.raises(StoreError, match="is a directory"):
        Store.open(tmp_path)
    with pytest.raises(StoreError, match="does not exist"):
        Store.open(tmp_path / "nowhere" / "r.db")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write read-only files")
def test_a_read_only_store_is_refused(tmp_path):
    path = tmp_path / "r.db"
    Store.open(path).close()
    path.chmod(0o444)
    with pytest.raises(StoreError, match="read-only"):
        Store.open(path)


def test_a_corrupt_checkpoint_is_reported(tmp_path):
    with Store.open(tmp_path / "r.db") as store:
        with pytest.raises(Crash):
            run_stored(store, SPEC, checkpoint_every=5,
                       on_generation=lambda s, r: (_ for _ in ()).throw(Crash) if r.generation == 7 else None)
        store.conn.execute("UPDATE checkpoints SET state = ?", (b"\x05\x00\x00\x00{bad}junk",))
        with pytest.raises(StoreError, match="corrupt checkpoint"):
            run_stored(store, SPEC)


# ----------------------------------------------------------------------------- SIGKILL


def evolve_command(db, *extra):
    exe = os.path.join(os.path.dirname(sys.executable), "monitorgp")
    base = [exe] if os.path.exists(exe) else [sys.executable, "-m", "monitorgp"]
    return [*base, "evolve", "--noise", "1.0", "--distance", "2-10", "--seed", "4",
            "--population", "150", "--max-generations", "160", "--stagnation", "1000",
            "--checkpoint-every", "5", "--threads", "1", "--db", str(db), "--json", *extra]


def checkpoint_generation(db):
    if not db.exists():
        return -1
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
        try:
            row = conn.execute("SELECT max(generation) FROM checkpoints").fetchone()
        finally:
            conn.close()
    except sqlite3.Error:
        return -1
    return -1 if row is None or row[0] is None else row[0]


def stored_run(db):
    conn = sqlite3.connect(db)
    run = conn.execute("SELECT best_genome, best_fitness, test_fitness, generations, evaluations, status FROM runs").fetchall()
    rows = conn.execute("SELECT generation, best, mean, median, best_so_far, mutation_rate, crossover_rate,"
                        " evaluations, total_evaluations, stagnation FROM logbook ORDER BY generation").fetchall()
    retest = conn.execute("SELECT * FROM retests ORDER BY trial").fetchall()
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    return run, rows, retest


@pytest.mark.parametrize("kills", [1, 2])
def test_sigkill_and_restart_ends_bit_identical(tmp_path, kills):
    straight = tmp_path / "straight.db"
    done = subprocess.run(evolve_command(straight), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    killed = tmp_path / "killed.db"
    for k in range(kills):
        target = 10 + 25 * k
        process = subprocess.Popen(evolve_command(killed), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.time() + 300
        while checkpoint_generation(killed) < target and process.poll() is None and time.time() < deadline:
            time.sleep(0.01)
        assert process.poll() is None, "the run finished before it could be killed"
        process.send_signal(signal.SIGKILL)
        process.wait()
        assert stored_run(killed)[0][0][5] == "running"
    done = subprocess.run(evolve_command(killed), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert stored_run(killed) == stored_run(straight)
    assert json.loads(done.stdout)["best_program"].startswith("MAIN:")


def test_a_cell_picks_its_best_run_by_the_reported_fitness_where_runs_measured_it():
    from monitorgp.experiment import RunRecord, pick_best_run

    def record(run_id, train, reported=None):
        return RunRecord(run_id, str(run_id), {}, "finished", 1, "stagnation", 1, train, "MAIN:\n", None, 0, 0.0,
                         reported_fitness=reported)

    lucky, sound = record(1, 1200.0, 1050.0), record(2, 1150.0, 1100.0)
    assert pick_best_run([lucky, sound]) is sound  # the lucky fit of its pairs does not win
    assert pick_best_run([record(1, 1200.0), record(2, 1150.0)]).id == 1  # unmeasured: by training fitness
    assert pick_best_run([record(3, 1000.0, 1100.0), sound]).id == 2  # a tie: the earliest stored
