"""The results store: one SQLite file (WAL) with runs, logbooks, checkpoints and retests.

Safe by construction:

* nothing is pickled: definitions are JSON, genomes are JSON integer lists, checkpoints are the
  self-describing bytes of :meth:`GAState.to_bytes`; a database from elsewhere can at worst be
  refused;
* a file is inspected read-only before anything is written: a file that is not a monitorgp store,
  or one of another schema version, is refused and left untouched;
* every change is one transaction (``BEGIN IMMEDIATE … COMMIT``): a process killed at any moment
  leaves either the old or the new rows, never half of them.

Only one process writes a store (the coordinating one); workers return results to it.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..evolve import LOG_FIELDS, GAState, LogRow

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
    test_fitness REAL                   -- mean over the retest pairs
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

RETEST_FIELDS = ("start_distance", "final_distance", "hits", "monitors", "readings",
                 "monitor_cost", "energy", "steps", "moves", "distance_travelled", "pr_distance",
                 "pr_units", "end_reason", "fitness")


class StoreError(Exception):
    """The store cannot be used as asked; the message is one line naming the file."""


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def definition_key(definition: dict[str, Any]) -> str:
    canonical = json.dumps(definition, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


@dataclass(frozen=True)
class RunRecord:
    id: int
    key: str
    definition: dict[str, Any]
    status: str
    generations: int | None
    stop_reason: str | None
    evaluations: int | None
    best_fitness: float | None
    best_program: str | None
    best_genome: dict[str, Any] | None
    test_seed: int | None
    test_fitness: float | None

    @property
    def finished(self) -> bool:
        return self.status == "finished"


def inspect(path: Path) -> str:
    """'new' (absent or empty file), or 'ours'; raises StoreError for anything else."""
    if not path.exists():
        return "new"
    if path.is_dir():
        raise StoreError(f"{path}: is a directory, not a results database")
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


class Store:
    """A monitorgp results database. Use :meth:`open`; close with :meth:`close` or ``with``."""

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path = path
        self.conn = conn

    # ------------------------------------------------------------------ opening

    @staticmethod
    def check(path: str | os.PathLike[str], create: bool = True, readonly: bool = False) -> str:
        """What :meth:`open` would find ('new' or 'ours'), or its StoreError; writes nothing."""
        path = Path(path)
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

    @classmethod
    def open(cls, path: str | os.PathLike[str], create: bool = True, readonly: bool = False) -> Store:
        path = Path(path)
        kind = cls.check(path, create, readonly)
        uri = f"file:{path}?mode=ro" if readonly else f"file:{path}?mode=rwc"
        try:
            conn = sqlite3.connect(uri, uri=True, timeout=10, isolation_level=None)
            conn.execute("PRAGMA foreign_keys = ON")
            if not readonly:
                conn.execute("PRAGMA busy_timeout = 10000")
                if kind == "new":
                    cls._create(conn)
                for statement in ADDITIVE_SCHEMA.split(";"):
                    if statement.strip():
                        conn.execute(statement)
                if conn.execute("PRAGMA journal_mode = WAL").fetchone()[0].lower() != "wal":
                    raise StoreError(f"{path}: cannot switch the database to WAL mode")
                conn.execute("PRAGMA synchronous = NORMAL")
        except sqlite3.OperationalError as exc:
            raise StoreError(f"{path}: {_sqlite_reason(exc)}") from None
        return cls(path, conn)

    @staticmethod
    def _create(conn: sqlite3.Connection) -> None:
        conn.execute("BEGIN IMMEDIATE")
        try:
            for statement in SCHEMA.split(";"):
                if statement.strip():
                    conn.execute(statement)
            conn.executemany(
                "INSERT INTO meta (key, value) VALUES (?, ?)",
                [("application", APPLICATION), ("schema_version", str(SCHEMA_VERSION)), ("created", _now())],
            )
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        try:
            self.conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            raise StoreError(f"{self.path}: {_sqlite_reason(exc)}") from None
        try:
            yield self.conn
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        try:
            self.conn.execute("COMMIT")
        except sqlite3.OperationalError as exc:
            raise StoreError(f"{self.path}: {_sqlite_reason(exc)}") from None

    # ------------------------------------------------------------------ runs

    def run(self, key: str) -> RunRecord | None:
        row = self.conn.execute("SELECT * FROM runs WHERE key = ?", (key,)).fetchone()
        return None if row is None else self._record(row)

    def run_by_id(self, run_id: int) -> RunRecord:
        row = self.conn.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        if row is None:
            raise KeyError(run_id)
        return self._record(row)

    def runs(self) -> list[RunRecord]:
        return [self._record(r) for r in self.conn.execute("SELECT * FROM runs ORDER BY id")]

    def _record(self, row: sqlite3.Row | tuple) -> RunRecord:
        if not hasattr(self, "_run_columns"):
            self._run_columns = [d[0] for d in self.conn.execute("SELECT * FROM runs LIMIT 0").description]
        data = dict(zip(self._run_columns, row, strict=True))
        return RunRecord(
            id=data["id"], key=data["key"], definition=json.loads(data["definition"]),
            status=data["status"], generations=data["generations"], stop_reason=data["stop_reason"],
            evaluations=data["evaluations"], best_fitness=data["best_fitness"],
            best_program=data["best_program"],
            best_genome=json.loads(data["best_genome"]) if data["best_genome"] else None,
            test_seed=data["test_seed"], test_fitness=data["test_fitness"],
        )

    def start_run(self, definition: dict[str, Any]) -> RunRecord:
        """The run with this definition, created (status 'running') if it is new."""
        with self.transaction() as conn:
            run_id = self._ensure_run(conn, definition)
        return self.run_by_id(run_id)

    @staticmethod
    def _ensure_run(conn: sqlite3.Connection, definition: dict[str, Any]) -> int:
        key = definition_key(definition)
        row = conn.execute("SELECT id FROM runs WHERE key = ?", (key,)).fetchone()
        if row is not None:
            return row[0]
        condition = definition["condition"]
        cursor = conn.execute(
            "INSERT INTO runs (key, definition, noise, distance_lo, distance_hi, seed, status, created, updated)"
            " VALUES (?, ?, ?, ?, ?, ?, 'running', ?, ?)",
            (key, json.dumps(definition, sort_keys=True), condition["noise"],
             condition["distance"][0], condition["distance"][1], definition["seed"], _now(), _now()),
        )
        return int(cursor.lastrowid)

    # ------------------------------------------------------------------ experiments

    def register_experiment(
        self,
        definition: dict[str, Any],
        description: str,
        runs: Sequence[tuple[int, int, dict[str, Any]]],
    ) -> int:
        """Record an experiment and its runs (cell, replicate, run definition); returns its id.

        Registering the same definition again is a no-op. A different definition under a name
        already in the store is refused: results of two designs are never mixed.
        """
        name = definition["name"]
        with self.transaction() as conn:
            row = conn.execute("SELECT id, definition FROM experiments WHERE name = ?", (name,)).fetchone()
            if row is not None:
                stored = json.loads(row[1])
                if stored != json.loads(json.dumps(definition)):
                    # A study stored under another model resumes when asked for that model by name.
                    hint = (" (to resume it, ask for the model it was run with, e.g. --model small-obstacle)"
                            if stored.get("sim") != json.loads(json.dumps(definition.get("sim"))) else "")
                    raise StoreError(
                        f"{self.path}: experiment {name!r} is stored with a different definition "
                        f"({_first_difference(stored, definition)}){hint}; use another --db or rename the experiment"
                    )
                experiment_id = row[0]
            else:
                experiment_id = int(conn.execute(
                    "INSERT INTO experiments (name, definition, description, created) VALUES (?, ?, ?, ?)",
                    (name, json.dumps(definition, sort_keys=True), description, _now()),
                ).lastrowid)
            for cell, replicate, run_definition in runs:
                run_id = self._ensure_run(conn, run_definition)
                conn.execute(
                    "INSERT OR IGNORE INTO experiment_runs (experiment_id, cell, replicate, run_id) VALUES (?, ?, ?, ?)",
                    (experiment_id, cell, replicate, run_id),
                )
        return experiment_id

    def regroup_experiment(self, name: str) -> bool:
        """Forget the experiment ``name`` as a grouping, so that a new definition can take its name;
        its runs, their logbooks and retests, and the cached optima all stay (nothing computed is
        lost: a new definition that needs them finds them again). Returns whether it existed."""
        with self.transaction() as conn:
            row = conn.execute("SELECT id FROM experiments WHERE name = ?", (name,)).fetchone()
            if row is None:
                return False
            conn.execute("DELETE FROM experiment_runs WHERE experiment_id = ?", (row[0],))
            conn.execute("DELETE FROM yardsticks WHERE experiment_id = ?", (row[0],))
            conn.execute("DELETE FROM experiments WHERE id = ?", (row[0],))
        return True

    def experiments(self) -> list[dict[str, Any]]:
        rows = self.conn.execute("SELECT id, name, definition, description, created FROM experiments ORDER BY id")
        return [{"id": r[0], "name": r[1], "definition": json.loads(r[2]), "description": r[3], "created": r[4]}
                for r in rows]

    def experiment_runs(self, experiment_id: int) -> list[tuple[int, int, RunRecord]]:
        """(cell, replicate, run) of an experiment, in cell and replicate order."""
        rows = self.conn.execute(
            "SELECT e.cell, e.replicate, r.* FROM experiment_runs e JOIN runs r ON r.id = e.run_id"
            " WHERE e.experiment_id = ? ORDER BY e.cell, e.replicate", (experiment_id,)
        ).fetchall()
        return [(row[0], row[1], self._record(row[2:])) for row in rows]

    def save_yardsticks(self, experiment_id: int, cell: int, data: dict[str, Any]) -> None:
        with self.transaction() as conn:
            conn.execute("INSERT OR REPLACE INTO yardsticks (experiment_id, cell, data, created) VALUES (?, ?, ?, ?)",
                         (experiment_id, cell, json.dumps(data), _now()))

    def yardsticks(self, experiment_id: int) -> dict[int, dict[str, Any]]:
        """Stored yardsticks of an experiment, by cell (empty if none, or an older store)."""
        try:
            rows = self.conn.execute("SELECT cell, data FROM yardsticks WHERE experiment_id = ?", (experiment_id,))
            return {cell: json.loads(data) for cell, data in rows}
        except sqlite3.OperationalError:  # a read-only older store without the table
            return {}

    def save_optimum(self, definition: dict[str, Any], data: dict[str, Any]) -> None:
        """Keep the tuned optimum of one (condition, model) under its definition's key."""
        with self.transaction() as conn:
            conn.execute("INSERT OR REPLACE INTO optima (key, definition, data, created) VALUES (?, ?, ?, ?)",
                         (definition_key(definition), json.dumps(definition, sort_keys=True), json.dumps(data), _now()))

    def optimum(self, definition: dict[str, Any]) -> dict[str, Any] | None:
        """The stored optimum of this definition, or None (also for an older read-only store)."""
        try:
            row = self.conn.execute("SELECT data FROM optima WHERE key = ?", (definition_key(definition),)).fetchone()
        except sqlite3.OperationalError:
            return None
        if row is None:
            return None
        try:
            return json.loads(row[0])
        except json.JSONDecodeError:
            raise StoreError(f"{self.path}: a stored optimum is not valid JSON") from None

    def progress(self, run_id: int) -> tuple[int, float] | None:
        """(last stored generation, best fitness so far) of a run, or None before generation 0."""
        row = self.conn.execute(
            "SELECT generation, best_so_far FROM logbook WHERE run_id = ? ORDER BY generation DESC LIMIT 1",
            (run_id,),
        ).fetchone()
        return None if row is None else (row[0], row[1])

    def checkpoint(self, run_id: int) -> GAState | None:
        row = self.conn.execute("SELECT state FROM checkpoints WHERE run_id = ?", (run_id,)).fetchone()
        if row is None:
            return None
        try:
            return GAState.from_bytes(row[0])
        except ValueError as exc:
            raise StoreError(f"{self.path}: run {run_id}: {exc}") from None

    def discard_after(self, run_id: int, generation: int) -> None:
        """Drop logbook rows after ``generation`` (they are recomputed on resume)."""
        with self.transaction() as conn:
            conn.execute("DELETE FROM logbook WHERE run_id = ? AND generation > ?", (run_id, generation))

    def save_progress(self, run_id: int, rows: Sequence[LogRow], state: GAState, encoded: bytes | None = None) -> None:
        """Logbook rows and the checkpoint after them, in one transaction. ``encoded``: the
        state's ``to_bytes()`` if the caller has it already (a worker's result), not made again."""
        with self.transaction() as conn:
            self._insert_rows(conn, run_id, rows)
            conn.execute(
                "INSERT OR REPLACE INTO checkpoints (run_id, generation, state, created) VALUES (?, ?, ?, ?)",
                (run_id, state.generation, encoded if encoded is not None else state.to_bytes(), _now()),
            )
            conn.execute("UPDATE runs SET updated = ?, generations = ? WHERE id = ?", (_now(), state.generation, run_id))

    def finish_run(
        self,
        run_id: int,
        rows: Sequence[LogRow],
        state: GAState,
        stop_reason: str,
        best_program: str,
        test_seed: int,
        retest: Sequence[dict[str, Any]],
    ) -> None:
        """The last logbook rows, the result and the retest, in one transaction."""
        genome = {"commands": state.best_commands.tolist(), "pointers": state.best_pointers.tolist()}
        test_fitness = sum(t["fitness"] for t in retest) / len(retest)
        with self.transaction() as conn:
            self._insert_rows(conn, run_id, rows)
            conn.execute("DELETE FROM retests WHERE run_id = ?", (run_id,))
            conn.executemany(
                f"INSERT INTO retests (run_id, trial, {', '.join(RETEST_FIELDS)}) VALUES (?, ?{', ?' * len(RETEST_FIELDS)})",
                [(run_id, i, *(t[f] for f in RETEST_FIELDS)) for i, t in enumerate(retest)],
            )
            conn.execute(
                "UPDATE runs SET status = 'finished', updated = ?, generations = ?, stop_reason = ?,"
                " evaluations = ?, best_fitness = ?, best_program = ?, best_genome = ?, test_seed = ?,"
                " test_fitness = ? WHERE id = ?",
                (_now(), state.generation, stop_reason, state.evaluations, state.best_fitness,
                 best_program, json.dumps(genome), test_seed, test_fitness, run_id),
            )
            # The checkpoint is only needed to resume; a finished run keeps its result instead.
            conn.execute("DELETE FROM checkpoints WHERE run_id = ?", (run_id,))

    @staticmethod
    def _insert_rows(conn: sqlite3.Connection, run_id: int, rows: Sequence[LogRow]) -> None:
        conn.executemany(
            f"INSERT OR REPLACE INTO logbook (run_id, {', '.join(LOG_FIELDS)}) VALUES (?{', ?' * len(LOG_FIELDS)})",
            [(run_id, *r.as_dict().values()) for r in rows],
        )

    def logbook(self, run_id: int) -> list[LogRow]:
        cursor = self.conn.execute(
            f"SELECT {', '.join(LOG_FIELDS)} FROM logbook WHERE run_id = ? ORDER BY generation", (run_id,)
        )
        return [LogRow(*row) for row in cursor]

    def retest(self, run_id: int) -> list[dict[str, Any]]:
        cursor = self.conn.execute(
            f"SELECT {', '.join(RETEST_FIELDS)} FROM retests WHERE run_id = ? ORDER BY trial", (run_id,)
        )
        return [dict(zip(RETEST_FIELDS, row, strict=True)) for row in cursor]


def _first_difference(old: Any, new: Any, path: str = "") -> str:
    """A short description of the first place where two JSON values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new)):
            if old.get(key) != new.get(key):
                return _first_difference(old.get(key), new.get(key), f"{path}.{key}" if path else key)
    return f"{path or 'definition'}: stored {json.dumps(old)}, now {json.dumps(new)}"


def _sqlite_reason(exc: sqlite3.Error) -> str:
    text = str(exc)
    if "locked" in text or "busy" in text:
        return "the results database is locked by another process"
    if "readonly" in text or "read-only" in text:
        return "the results database is read-only"
    return text
