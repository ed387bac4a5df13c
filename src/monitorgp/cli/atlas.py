"""The atlas command: which strategy is best where, where evolution finds it, how winners transfer."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from .common import UserError, app
from .inputs import DIRECTORY
from .interrupts import check, resumable, running
from .store import (
    CHECKPOINT_OPTION,
    LISTEN_OPTION,
    SCHEDULER_OPTION,
    WORKERS_OPTION,
    db_option,
    open_store,
    start_executor,
)


@app.command()
def atlas(
    quick: bool = typer.Option(False, "--quick", help="A small atlas (under a minute on two cores; docs/atlas.md, \"Cost\")."),
    db: Path = db_option("SQLite results database (the atlas resumes in it)."),
    out: Path = typer.Option(Path("atlas"), "--out", parser=DIRECTORY, metavar="DIR",
                             help="Directory for the atlas's tables, figures and atlas.md."),
    workers: int | None = WORKERS_OPTION,
    scheduler: str | None = SCHEDULER_OPTION,
    listen: str = LISTEN_OPTION,
    checkpoint_every: int = CHECKPOINT_OPTION,
) -> None:
    """Map the best tuned strategy over noise × distance × monitoring cost, evolve on a subgrid, and
    score each paper cell's winner on every other cell; resumable (killed, it continues).

    Docs: docs/atlas.md.
    """
    from ..atlas import FULL, QUICK, run_atlas
    from ..experiment import StoreError
    from ..report import write_atlas
    from ..studies import read_atlas, summary_lines

    design = QUICK if quick else FULL
    executor = start_executor(db, workers, scheduler, listen)
    console = Console(stderr=True, highlight=False)
    bar = Progress(TextColumn(f"{design.name}"), BarColumn(), MofNCompleteColumn(), TextColumn("units"),
                   TimeElapsedColumn(), TimeRemainingColumn(), console=console, disable=not console.is_terminal)
    task = bar.add_task("atlas", total=None)
    done: list[int] = [0, 0]  # units finished, of all

    def progress(p) -> None:
        check()  # an interrupt lost where it was first raised
        done[:] = [p.done, p.total]
        bar.update(task, completed=p.done, total=p.total)

    def stored() -> str:
        return (f"{done[0]} of {done[1] or '?'} units of the atlas {design.name!r} are finished and stored in {db} "
                "(runs in progress from their last checkpoint); the same command resumes")

    try:
        with resumable(stored), running(executor), open_store(db) as store:
            with bar:
                run_atlas(store, design, executor, checkpoint_every, progress)
            reading = read_atlas(store, design)
    except StoreError as exc:
        raise UserError(str(exc)) from None
    try:
        made = write_atlas(reading, out)
    except OSError as exc:
        raise UserError(f"--out: cannot write to {out} ({exc.strerror or exc})") from None
    for line in summary_lines(reading):
        typer.echo(line)
    typer.echo(f"atlas written to {made['markdown']} (tables and figures beside it)")
