"""Shared helpers: run a small program text on hand-placed trials and look at its trace."""

from __future__ import annotations

import pytest

from monitorgp.language import parse_program
from monitorgp.sim import DEFAULT_PARAMS, fixed_trials, place_pairs, trace


def program(source: str) -> str:
    """Program text from a compact form: commands separated by ';'."""
    return "\n".join(part.strip() for part in source.split(";")) + "\n"


def run(source, distances=5.0, faces=0, headings=None, noise=0.0, normals=None, params=DEFAULT_PARAMS):
    """Trace ``source`` (compact or full text) on trials placed at ``distances``."""
    text = program(source) if ";" in source else source
    genome = parse_program(text)
    trials = fixed_trials(place_pairs(distances, faces, headings, params), noise, normals, params)
    return trace(genome, trials, params)


def ops(trial) -> list[str]:
    return [e["command"] for e in trial.events]


@pytest.fixture
def runner():
    return run


@pytest.fixture(scope="session")
def atlas_store(tmp_path_factory):
    """A tiny study with yardsticks and a tiny strategy atlas (tests/tiny_atlas.py), built once.

    Once for the whole run, not once per pytest-xdist worker: the first worker to ask builds it in
    the directory the workers share, under a file lock, and the others read what it built (the
    tests only read the store)."""
    import fcntl
    import json
    import os

    from tiny_atlas import SOURCE, build_atlas_store, tiny_design

    base = tmp_path_factory.getbasetemp()
    # Under xdist each worker's base is a directory of the run's own; alone, the base is the run's.
    shared = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "atlas-store"
    shared.mkdir(exist_ok=True)
    db, done = shared / "a.db", shared / "built.json"
    with open(shared / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            _, _, source_id, seen = build_atlas_store(db)
            done.write_text(json.dumps({"source_id": source_id, "seen": seen}))
    built = json.loads(done.read_text())
    return db, tiny_design(SOURCE), built["source_id"], [tuple(p) for p in built["seen"]]


#: Session fixtures that are dear to build: every test using one runs on the same pytest-xdist
#: worker (``--dist loadgroup``), so each is built once, and no other worker idles waiting for it.
_SHARED_FIXTURES = {"atlas_store": "atlas", "report_dir": "report"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        for fixture, group in _SHARED_FIXTURES.items():
            if fixture in getattr(item, "fixturenames", ()):
                item.add_marker(pytest.mark.xdist_group(group))
                break
