"""The results database as a file: its schema, how a file is recognised, and opening it.

A file is inspected read-only before anything is written (:func:`inspect`): a file that is not a
monitorgp store, or one of another schema version, is refused with a :class:`StoreError` and
left untouched. :func:`connect` then opens it (creating the schema in a new file, adding the
tables of :data:`ADDITIVE_SCHEMA` to an older one) in WAL mode. The records in it are read and
written by :class:`monitorgp.experiment.store.Store`.
"""

from __future__ import annotations

import os
import sqlite3
import time
from pathlib import Path

from ..files import path_problem

APPLICATION = "monitorgp"
SCHEMA_VERSION = 2
SQLITE_MAGIC = b"SQLite format 3\x00"

SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (
    id INTEGER PRIMARY KEY,
    key TEXT NOT NULL UNIQUE,           -- sha256 of the canonical JSON definition
    definition TEXT NOT NULL,           -- JSON: condition, seed, GA and simulator parameters
    noise REAL NOT NULL,
    distance_lo REAL NOT NULL,
    distance_hi REAL NOT NULL,
    seed INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('running', 'finished')),
    created TEXT NOT NULL,
    updated TEXT NOT NULL,
    generations INTEGER,
    stop_reason TEXT,
    evaluations INTEGER,
    best_fitness REAL,                  -- training fitness of the best genome
    best_program TEXT,                  -- canonical text
    best_genome TEXT,                   -- JSON {"commands": [[op, a, b], ...], "pointers": [...]}
    test_seed INTEGER,
    test_fitness REAL,                  -- mean over the retest pairs
    trials INTEGER,                     -- trials simulated (genomes x pairs of every scoring), NULL before they were counted
    reported_fitness REAL,              -- the result's fitness on pairs the search never saw (GAParams.report_pairs)
    commands INTEGER                    -- commands those trials executed (the model's count), NULL before they were counted
);
CREATE TABLE logbook (
    run_id INTEGER NOT NULL REFERENCES runs(id),
    generation INTEGER NOT NULL,
    best REAL NOT NULL, mean REAL NOT NULL, median REAL NOT NULL, best_so_far REAL NOT NULL,
    mutation_rate REAL NOT NULL, crossover_rate REAL NOT NULL,
    evaluations INTEGER NOT NULL, total_evaluations INTEGER NOT NULL,
    stagnation INTEGER NOT NULL, seconds REAL NOT NULL,
    PRIMARY KEY (run_id, generation)
);
CREATE TABLE checkpoints (
    run_id INTEGER PRIMARY KEY REFERENCES runs(id),
    generation INTEGER NOT NULL,
    state BLOB NOT NULL,
    created TEXT NOT NULL
);
CREATE TABLE retests (
    run_id INTEGER NOT NULL REFERENCES runs(id),
    trial INTEGER NOT NULL,
    start_distance REAL NOT NULL,
    final_distance REAL NOT NULL, hits INTEGER NOT NULL, monitors INTEGER NOT NULL,
    readings INTEGER NOT NULL, monitor_cost REAL NOT NULL, energy REAL NOT NULL,
    steps INTEGER NOT NULL, moves INTEGER NOT NULL, distance_travelled REAL NOT NULL,
    pr_distance REAL NOT NULL, pr_units REAL NOT NULL, end_reason TEXT NOT NULL,
    fitness REAL NOT NULL,
    PRIMARY KEY (run_id, trial)
);
CREATE TABLE experiments (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    definition TEXT NOT NULL,           -- JSON: the grid, seeds, GA and simulator parameters
    description TEXT NOT NULL,
    created TEXT NOT NULL
);
CREATE TABLE experiment_runs (
    experiment_id INTEGER NOT NULL REFERENCES experiments(id),
    cell INTEGER NOT NULL,              -- index in Experiment.cells()
    replicate INTEGER NOT NULL,
    run_id INTEGER NOT NULL REFERENCES runs(id),
    PRIMARY KEY (experiment_id, cell, replicate)
);
"""

#: Tables added after schema 2 was released, created on first use (older stores lack them).
ADDITIVE_SCHEMA = """
CREATE TABLE IF NOT EXISTS yardsticks (
    experiment_id INTEGER NOT NULL REFERENCES experiments(id),
    cell INTEGER NOT NULL,
    data TEXT NOT NULL,                 -- JSON of monitorgp.yardsticks.CellYardsticks
    created TEXT NOT NULL,
    PRIMARY KEY (experiment_id, cell)
);
CREATE TABLE IF NOT EXISTS optima (
    key TEXT PRIMARY KEY,               -- sha256 of the canonical JSON definition
    definition TEXT NOT NULL,           -- JSON: condition, model, training and test pairs, baselines version
    data TEXT NOT NULL,                 -- JSON: every tuned baseline family of the condition (yardsticks.optimum)
    created TEXT NOT NULL
)
"""

#: Columns added to tables of schema 2 after it was released, added on first write (older stores
#: lack them and read them as NULL): (table, column, declaration).
ADDITIVE_COLUMNS = (
    ("runs", "trials", "INTEGER"),
    ("runs", "reported_fitness", "REAL"),
    ("runs", "commands", "INTEGER"),
)

RETEST_FIELDS = ("start_distance", "final_distance", "hits", "monitors", "readings",
                 "monitor_cost", "energy", "steps", "moves", "distance_travelled", "pr_distance",
                 "pr_units", "end_reason", "fitness")


class StoreError(Exception):
    """The store cannot be used as asked; the message is one line naming the file."""


def now() -> str:
    """The time as the ``created`` and ``updated`` columns hold it (UTC, ISO 8601)."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def inspect(path: Path) -> str:
    """'new' (absent or empty file), or 'ours'; raises StoreError for anything else."""
    if not path.exists():
        return "new"
    problem = path_problem(path)  # a directory, a FIFO (opening it would block), a device
    if problem is not None:
        raise StoreError(f"{path} {problem}, not a results database")
    try:
        with open(path, "rb") as handle:
            head = handle.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise StoreError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not head:
        return "new"
    if head != SQLITE_MAGIC:
        raise StoreError(f"{path}: not a monitorgp results database (not an SQLite file)")
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5)
        try:
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if "meta" not in tables:
                raise StoreError(f"{path}: not a monitorgp results database (an SQLite file of something else)")
            meta = dict(conn.execute("SELECT key, value FROM meta"))
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        raise StoreError(f"{path}: cannot read as a results database ({exc})") from None
    if meta.get("application") != APPLICATION:
        raise StoreError(f"{path}: not a monitorgp results database (application {meta.get('application')!r})")
    version = meta.get("schema_version")
    if version != str(SCHEMA_VERSION):
        raise StoreError(
            f"{path}: results database of schema version {version}, this monitorgp reads version {SCHEMA_VERSION}"
        )
    return "ours"


def check(path: Path, create: bool = True, readonly: bool = False) -> str:
    """What :func:`connect` would find ('new' or 'ours'), or its StoreError; writes nothing."""
    kind = inspect(path)
    if kind == "new":
        if not create or readonly:
            raise StoreError(f"{path}: no such results database")
        parent = path.parent if str(path.parent) else Path(".")
        if not parent.is_dir():
            raise StoreError(f"{path}: directory {parent} does not exist")
        if not os.access(parent, os.W_OK):
            raise StoreError(f"{path}: cannot create a database in {parent} (read-only)")
    elif not readonly and not (os.access(path, os.W_OK) and os.access(path.parent if str(path.parent) else ".", os.W_OK)):
        raise StoreError(f"{path}: the results database is read-only")
    return kind


def connect(path: Path, create: bool = True, readonly: bool = False) -> sqlite3.Connection:
    """A connection to the results database at ``path``, a new one created with its schema.

    The connection is in autocommit mode: the store opens each transaction itself.
    """
    kind = check(path, create, readonly)
    uri = f"file:{path}?mode=ro" if readonly else f"file:{path}?mode=rwc"
    try:
        conn = sqlite3.connect(uri, uri=True, timeout=10, isolation_level=None)
        conn.execute("PRAGMA foreign_keys = ON")
        if not readonly:
            conn.execute("PRAGMA busy_timeout = 10000")
            if kind == "new":
                _create(conn)
            for statement in ADDITIVE_SCHEMA.split(";"):
                if statement.strip():
                    conn.execute(statement)
            _add_columns(conn)
            if conn.execute("PRAGMA journal_mode = WAL").fetchone()[0].lower() != "wal":
                raise StoreError(f"{path}: cannot switch the database to WAL mode")
            conn.execute("PRAGMA synchronous = NORMAL")
    except sqlite3.OperationalError as exc:
        raise StoreError(f"{path}: {sqlite_reason(exc)}") from None
    return conn


def _add_columns(conn: sqlite3.Connection) -> None:
    """Add the ADDITIVE_COLUMNS an older store lacks, in one transaction (each is NULL in the rows
    it already holds, which is what they mean: not measured)."""
    missing = []
    for table, column, declaration in ADDITIVE_COLUMNS:
        present = {row[1] for row in conn.execute(f"PRAGMA table_info({table})")}
        if column not in present:
            missing.append(f"ALTER TABLE {table} ADD COLUMN {column} {declaration}")
    if not missing:
        return
    conn.execute("BEGIN IMMEDIATE")
    try:
        for statement in missing:
            conn.execute(statement)
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise


def _create(conn: sqlite3.Connection) -> None:
    conn.execute("BEGIN IMMEDIATE")
    try:
        for statement in SCHEMA.split(";"):
            if statement.strip():
                conn.execute(statement)
        conn.executemany(
            "INSERT INTO meta (key, value) VALUES (?, ?)",
            [("application", APPLICATION), ("schema_version", str(SCHEMA_VERSION)), ("created", now())],
        )
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise


def sqlite_reason(exc: sqlite3.Error) -> str:
    """The cause of an SQLite error, in words for the user when it is a usual one."""
    text = str(exc)
    if "locked" in text or "busy" in text:
        return "the results database is locked by another process"
    if "readonly" in text or "read-only" in text:
        return "the results database is read-only"
    if "full" in text:  # SQLITE_FULL: the disk, or a size limit
        return ("the disk is full: the write in progress was rolled back and everything stored before it is "
                "kept; free some space and run the same command again to resume")
    return text
