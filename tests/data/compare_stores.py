"""Compare two results stores field by field, wall times aside.

    python tests/data/compare_stores.py BEFORE.db AFTER.db

Used to show that a change alters no result: every row of every table must be equal,
except the columns that record when or how long (``created``, ``updated``, ``seconds``, and the
``seconds`` inside stored yardstick JSON). Exit status 0 when equal, 1 otherwise, with the
first differences printed.
"""

from __future__ import annotations

import json
import sqlite3
import sys

WALL_TIME_COLUMNS = {"created", "updated", "seconds"}


def _strip(value):
    """JSON text with its wall-time keys removed, recursively; anything else unchanged."""
    if isinstance(value, str) and value[:1] in "{[":
        try:
            return json.dumps(_strip(json.loads(value)), sort_keys=True)
        except ValueError:
            return value
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in WALL_TIME_COLUMNS}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def table_rows(conn: sqlite3.Connection, table: str) -> tuple[list[str], list[tuple]]:
    """A table's rows without wall times, in a canonical order. Run ids depend on the order in
    which workers finished, so a run is named by its key (the hash of its definition) instead."""
    columns = [row[1] for row in conn.execute(f"PRAGMA table_info({table})")]
    kept = [c for c in columns if c not in WALL_TIME_COLUMNS and not (table == "runs" and c == "id")]
    selected = ["(SELECT key FROM runs WHERE runs.id = t.run_id)" if c == "run_id" else f"t.{c}" for c in kept]
    rows = conn.execute(f"SELECT {', '.join(selected)} FROM {table} AS t").fetchall()
    if table == "meta":  # the store's creation time is a row of its own
        rows = [row for row in rows if row[0] != "created"]
    return kept, sorted((tuple(_strip(v) for v in row) for row in rows), key=repr)


def compare(before: str, after: str) -> list[str]:
    a, b = sqlite3.connect(before), sqlite3.connect(after)
    tables = [r[0] for r in a.execute("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
    other = [r[0] for r in b.execute("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
    problems = [] if tables == other else [f"tables differ: {tables} vs {other}"]
    for table in sorted(set(tables) & set(other)):
        columns, rows_a = table_rows(a, table)
        columns_b, rows_b = table_rows(b, table)
        if columns != columns_b:
            problems.append(f"{table}: columns differ: {columns} vs {columns_b}")
            continue
        if len(rows_a) != len(rows_b):
            problems.append(f"{table}: {len(rows_a)} rows vs {len(rows_b)}")
        for row_a, row_b in zip(rows_a, rows_b, strict=False):
            for column, x, y in zip(columns, row_a, row_b, strict=True):
                if x != y:
                    problems.append(f"{table}.{column}: {str(x)[:120]!r} vs {str(y)[:120]!r}")
    return problems


def main(argv: list[str]) -> int:
    before, after = argv
    problems = compare(before, after)
    for line in problems[:20]:
        print(line)
    if not problems:
        print(f"equal: every table of {before} and {after}, field by field (wall times aside)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
