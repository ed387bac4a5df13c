"""What every command that reads or writes a results database shares: the store and worker options.

The command modules (experiments, analysis, yardsticks, models, atlas) all depend on this one and
on ``common``; none depends on another command module (tests/test_cli_layers.py checks it).
"""

from __future__ import annotations

from pathlib import Path

import typer

from ..config import ConfigError
from ..sim import MODELS
from . import inputs
from .common import UserError

DEFAULT_DB = Path("results.db")
#: The most generations between two checkpoints (a run has at most a few thousand).
MAX_CHECKPOINT_EVERY = 1_000_000


def db_option(help: str = "SQLite results database."):
    return typer.Option(DEFAULT_DB, "--db", parser=inputs.STORE, metavar="FILE", help=help)


DB_OPTION = db_option()
WORKERS_OPTION = typer.Option(None, "--workers", "-j", parser=inputs.WORKERS, metavar="N",
                              help="Local worker processes (default: all cores).")
SCHEDULER_OPTION = typer.Option(None, "--scheduler", parser=inputs.SCHEDULER, metavar="ADDRESS",
                                help="Dask scheduler address tcp://HOST:PORT, or 'local' to start a LocalCluster.")
LISTEN_OPTION = typer.Option("127.0.0.1", "--listen", parser=inputs.INTERFACE, metavar="HOST",
                             help="Interface a LocalCluster's scheduler listens on.")
CHECKPOINT_OPTION = typer.Option(10, "--checkpoint-every", parser=inputs.count(MAX_CHECKPOINT_EVERY), metavar="N",
                                 help="Generations between checkpoints.")
EXPERIMENT_MODEL_OPTION = typer.Option(
    None, "--model", parser=inputs.OneOf(MODELS), metavar="NAME",
    help="Named model (default, small-obstacle): replaces the experiment file's model.")


def open_store(db: Path, create: bool = True, readonly: bool = False):
    """The results store at ``db``; a store error becomes a one-line user error."""
    from ..experiment import Store, StoreError

    try:
        return Store.open(db, create=create, readonly=readonly)
    except StoreError as exc:
        raise UserError(str(exc)) from None


def resolve_experiment(spec: str, model: str | None = None):
    """A preset name or an experiment file, as an Experiment; a bad file becomes a user error."""
    from ..experiment import resolve

    try:
        return resolve(spec, model)
    except ConfigError as exc:
        raise UserError(str(exc)) from None


def workers_for(workers: int | None, scheduler: str | None, listen: str = "127.0.0.1"):
    """The workers of ``--workers`` / ``--scheduler``; a scheduler that cannot be reached is a
    one-line user error.

    With Dask, distributed's own log lines are silenced: its client logs a traceback of every
    reconnection attempt when the scheduler goes away, and the command reports that in one line
    of its own (experiment.ExecutorLost) instead."""
    import logging

    from ..experiment import ExecutorError, make_executor

    try:
        made = make_executor(workers, scheduler, listen)
    except ExecutorError as exc:
        raise UserError(str(exc)) from None
    if scheduler is not None:
        for name in ("distributed", "distributed.client", "distributed.utils", "distributed.core"):
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    return made


def start_executor(db: Path, workers: int | None, scheduler: str | None, listen: str = "127.0.0.1"):
    """The workers for a command that writes ``db``, once the options and the store are known good:
    a bad store is refused before any worker starts, and nothing is written."""
    from ..experiment import Store, StoreError

    try:
        Store.check(db)
    except StoreError as exc:
        raise UserError(str(exc)) from None
    return workers_for(workers, scheduler, listen)
