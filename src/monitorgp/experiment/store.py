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

The schema, and how a file is recognised and opened, are in :mod:`.database`; this module holds
:class:`Store`, the reading and writing of its records (runs, experiments, yardsticks, optima,
logbooks, checkpoints, retests). The public names of :mod:`.database` can be imported from here
too.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sqlite3
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..evolve import LOG_FIELDS, GAState, LogRow
from . import database
from .database import (
    ADDITIVE_SCHEMA,
    APPLICATION,
    RETEST_FIELDS,
    SCHEMA,
    SCHEMA_VERSION,
    SQLITE_MAGIC,
    StoreError,
    inspect,
    now,
    sqlite_reason,
)

__all__ = [
    "ADDITIVE_SCHEMA",
    "APPLICATION",
    "RETEST_FIELDS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "SQLITE_MAGIC",
    "RunRecord",
    "Store",
    "StoreError",
    "definition_key",
    "inspect",
    "pick_best_run",
]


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
    trials: int | None = None  # trials simulated (None: stored before they were counted)
    reported_fitness: float | None = None  # on pairs the search never saw (None: not measured)
    # Commands those trials executed, by the model's count: the run's cost on no machine in
    # particular (None: stored before they were counted)
    commands: int | None = None

    @property
    def finished(self) -> bool:
        return self.status == "finished"

    @property
    def picking_fitness(self) -> float | None:
        """The fitness by which a cell picks its best run: the reported one where the run measured
        it (pairs the search did not fit, so a lucky fit cannot win), else the training fitness."""
        return self.best_fitness if self.reported_fitness is None else self.reported_fitness


def pick_best_run(records: Sequence[RunRecord]) -> RunRecord:
    """A cell's best run: the highest :attr:`RunRecord.picking_fitness`, the earliest stored on a tie."""
    return max(records, key=lambda r: (r.picking_fitness, -r.id))


class Store:
    """A monitorgp results database. Use :meth:`open`; close with :meth:`close` or ``with``."""

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path = path
        self.conn = conn

    # ------------------------------------------------------------------ opening

    @staticmethod
    def check(path: str | os.PathLike[str], create: bool = True, readonly: bool = False) -> str:
        """What :meth:`open` would find ('new' or 'ours'), or its StoreError; writes nothing."""
        return database.check(Path(path), create, readonly)

    @classmethod
    def open(cls, path: str | os.PathLike[str], create: bool = True, readonly: bool = False) -> Store:
        path = Path(path)
        return cls(path, database.connect(path, create, readonly))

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
            raise StoreError(f"{self.path}: {sqlite_reason(exc)}") from None
        try:
            yield self.conn
        except BaseException as exc:
            # SQLite may have rolled the transaction back itself (a full disk does): then there
            # is nothing left to roll back, and the original error is the one to report.
            with contextlib.suppress(sqlite3.Error):
                self.conn.execute("ROLLBACK")
            if isinstance(exc, sqlite3.OperationalError):  # a full disk, an I/O error: one line
                raise StoreError(f"{self.path}: {sqlite_reason(exc)}") from None
            raise
        try:
            self.conn.execute("COMMIT")
        except sqlite3.OperationalError as exc:
            with contextlib.suppress(sqlite3.Error):
                self.conn.execute("ROLLBACK")
            raise StoreError(f"{self.path}: {sqlite_reason(exc)}") from None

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
            trials=data.get("trials"), reported_fitness=data.get("reported_fitness"),
            commands=data.get("commands"),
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
             condition["distance"][0], condition["distance"][1], definition["seed"], now(), now()),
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
                stored, asked = json.loads(row[1]), json.loads(json.dumps(definition))
                if stored != asked:
                    # A study stored under another model resumes when asked for that model by name.
                    hint = (" (to resume it, ask for the model it was run with, e.g. --model small-obstacle)"
                            if stored.get("sim") != asked.get("sim") else "")
                    raise StoreError(
                        f"{self.path}: experiment {name!r} is stored with a different definition "
                        f"({_first_difference(stored, asked)}){hint}; use another --db or rename the experiment"
                    )
                experiment_id = row[0]
            else:
                experiment_id = int(conn.execute(
                    "INSERT INTO experiments (name, definition, description, created) VALUES (?, ?, ?, ?)",
                    (name, json.dumps(definition, sort_keys=True), description, now()),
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

    def finished_runs(self, experiment_id: int) -> dict[int, list[RunRecord]]:
        """An experiment's finished runs by cell, each cell's in replicate order."""
        out: dict[int, list[RunRecord]] = {}
        for cell, _replicate, record in self.experiment_runs(experiment_id):
            if record.finished:
                out.setdefault(cell, []).append(record)
        return out

    def save_yardsticks(self, experiment_id: int, cell: int, data: dict[str, Any]) -> None:
        with self.transaction() as conn:
            conn.execute("INSERT OR REPLACE INTO yardsticks (experiment_id, cell, data, created) VALUES (?, ?, ?, ?)",
                         (experiment_id, cell, json.dumps(data), now()))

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
                         (definition_key(definition), json.dumps(definition, sort_keys=True), json.dumps(data), now()))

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
                (run_id, state.generation, encoded if encoded is not None else state.to_bytes(), now()),
            )
            conn.execute("UPDATE runs SET updated = ?, generations = ? WHERE id = ?", (now(), state.generation, run_id))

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
                " test_fitness = ?, trials = ?, reported_fitness = ?, commands = ? WHERE id = ?",
                (now(), state.generation, stop_reason, state.evaluations, state.best_fitness,
                 best_program, json.dumps(genome), test_seed, test_fitness, state.trials,
                 state.reported_fitness, state.executed_commands, run_id),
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


_ABSENT = object()


def _differences(old: Any, new: Any, path: str = "") -> list[tuple[str, Any, Any]]:
    """Every (path, stored, now) where two JSON values differ, keys in sorted order; a key one
    side lacks is _ABSENT there."""
    if isinstance(old, dict) and isinstance(new, dict):
        found = []
        for key in sorted(set(old) | set(new)):
            here, there = old.get(key, _ABSENT), new.get(key, _ABSENT)
            if here != there:
                found += _differences(here, there, f"{path}.{key}" if path else key)
        return found
    return [(path or "definition", old, new)]


def _first_difference(old: Any, new: Any) -> str:
    """A short description of the first place where two JSON values differ, and how many more
    there are (a changed default GA changes many fields at once)."""
    differences = _differences(old, new)
    path, stored, now = differences[0]
    before = "not stored" if stored is _ABSENT else f"stored {json.dumps(stored)}"
    after = "now not set" if now is _ABSENT else f"now {json.dumps(now)}"
    more = len(differences) - 1
    return f"{path}: {before}, {after}" + (f"; and {more} more field{'s' * (more > 1)}" if more else "")
