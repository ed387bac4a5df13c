"""Commands on experiments: experiment, status, export, reproduce."""

from __future__ import annotations

import math
import time
from pathlib import Path

import typer
from rich import box
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from .common import UserError, app, command_count
from .inputs import DIRECTORY, EXPERIMENT, OneOf
from .interrupts import check, resumable, running
from .store import (
    CHECKPOINT_OPTION,
    DB_OPTION,
    EXPERIMENT_MODEL_OPTION,
    LISTEN_OPTION,
    SCHEDULER_OPTION,
    WORKERS_OPTION,
    open_store,
    resolve_experiment,
    start_executor,
)
from .study import compute_yardsticks, write_study_report


def _clock(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def _fmt(value: float | None, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.{digits}f}"


class GridDisplay:
    """Live view of an experiment: runs done / total, in flight, per-cell best so far, ETA."""

    def __init__(self, console: Console, experiment, executor, enabled: bool) -> None:
        self.console = console
        self.experiment = experiment
        self.executor = executor
        self.enabled = enabled and console.is_terminal
        self.live = Live(console=console, refresh_per_second=4, transient=False) if self.enabled else None
        self.last = None

    def __enter__(self):
        if self.live is not None:
            self.live.__enter__()
        return self

    def __exit__(self, *exc):
        if self.live is not None:
            self.live.__exit__(*exc)

    def update(self, progress) -> None:
        self.last = progress
        if self.live is not None:
            self.live.update(self.render(progress))

    def render(self, progress) -> Group:
        elapsed = time.perf_counter() - progress.started
        head = Text(
            f"{self.experiment.name}: {progress.done}/{progress.total} runs done, "
            f"{progress.in_flight} in flight on {self.executor.workers} {self.executor.name} worker(s); "
            f"elapsed {_clock(elapsed)}, ETA ~{_clock(progress.eta_seconds(self.executor.workers))}"
        )
        table = Table(title="best training fitness so far (test fitness of the cell's best, when done)",
                      title_justify="left")
        table.add_column("distance")
        for w in self.experiment.noise_levels:
            table.add_column(f"w={w:g}", justify="right")
        cells = self.experiment.cells()
        per_row = len(self.experiment.noise_levels)
        for r, (lo, hi) in enumerate(self.experiment.distance_ranges):
            row = [f"{lo:g}-{hi:g}"]
            for cell in cells[r * per_row : (r + 1) * per_row]:
                best = progress.cell_best.get(cell.index)
                test = progress.cell_test.get(cell.index)
                row.append(_fmt(best) + (f" ({_fmt(test)})" if test is not None else ""))
            table.add_row(*row)
        return Group(head, table)


def print_summary(console: Console, experiment, cells) -> None:
    from ..studies import summary_rows

    picked_by = "reported fitness" if experiment.ga.report_pairs else "training fitness"
    console.print(f"{experiment.name}: the best run of each cell (by {picked_by}), retested on "
                  f"the cell's {experiment.ga.test_pairs} test pairs; 'nothing' = doing nothing there",
                  markup=False, soft_wrap=True)
    table = Table(box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    for column in ("w", "distance", "runs", "train", "test", "nothing", "reads", "mon.cost", "%PR", "PR c", "cmd"):
        table.add_column(column, justify="right", no_wrap=True, min_width=len(column))
    for row in summary_rows(cells):
        done = f"{row['finished']}/{row['runs']}"
        table.add_row(
            f"{row['noise']:g}", f"{row['distance_lo']:g}-{row['distance_hi']:g}", done,
            _fmt(row["train_fitness"]), _fmt(row["test_fitness"]), _fmt(row["nothing_fitness"]),
            _fmt(row["readings"], 2), _fmt(row["monitor_cost"]),
            _fmt(None if row["pr_share"] is None else 100 * row["pr_share"], 0), _fmt(row["pr_constant"], 2),
            "-" if row["mean_commands"] is None else command_count(row["mean_commands"]),
        )
    console.print(table)
    console.print("cmd: the commands a finished run's trials executed, on average (the model's count: a cost "
                  "that is the same on any machine)", markup=False, soft_wrap=True)



def run_experiment_command(spec: str, db: Path, workers: int | None, scheduler: str | None,
                           listen: str, checkpoint_every: int, quiet: bool, model: str | None = None,
                           with_yardsticks: bool = False):
    """Shared by ``experiment`` and ``reproduce``: run, then return (store, id, experiment).
    ``with_yardsticks``: compute the cells' yardsticks on the same workers while the runs run."""
    from ..experiment import StoreError, run_experiment

    experiment = resolve_experiment(spec, model)
    executor = start_executor(db, workers, scheduler, listen)
    try:
        store = open_store(db)
    except UserError:
        executor.close()
        raise
    console = Console(stderr=True, highlight=False)
    try:
        with resumable(lambda: runs_stored(db, experiment)), running(executor), \
                GridDisplay(console, experiment, executor, enabled=not quiet) as display:
            side = None
            if with_yardsticks:
                from ..experiment import tracer_warm_up
                from ..yardsticks import study

                yardsticks = study.side_tasks(store, experiment)

                def side(experiment_id: int) -> list:
                    # the report traces programs: its compiled code, built on a worker at the end
                    return yardsticks(experiment_id) + [tracer_warm_up()]
            def update(progress) -> None:
                check()  # an interrupt lost where it was first raised
                display.update(progress)

            experiment_id = run_experiment(store, experiment, executor, checkpoint_every, update, side)
    except StoreError as exc:
        store.close()
        raise UserError(str(exc)) from None
    except BaseException:
        store.close()
        raise
    return store, experiment_id, experiment


def runs_stored(db: Path, experiment) -> str:
    """What an interrupted experiment leaves: its finished runs in the store (read afresh, so
    the count is what a resume will find), and how to go on."""
    from ..experiment import Store, StoreError

    total = len(experiment.runs())
    try:
        with Store.open(db, create=False, readonly=True) as store:
            found = [e for e in store.experiments() if e["name"] == experiment.name]
            finished = sum(1 for _, _, run in store.experiment_runs(found[0]["id"]) if run.finished) if found else 0
    except (StoreError, OSError):
        return f"what was finished is stored in {db}; the same command resumes"
    return (f"{finished} of {total} runs of {experiment.name!r} are finished and stored in {db} (the others "
            "resume from their last checkpoint); the same command resumes")


@app.command()
def experiment(
    spec: str = typer.Argument(..., parser=EXPERIMENT, metavar="EXPERIMENT",
                               help="A preset (`monitorgp presets` lists them) or an experiment file (.toml)."),
    db: Path = DB_OPTION,
    workers: int | None = WORKERS_OPTION,
    scheduler: str | None = SCHEDULER_OPTION,
    listen: str = LISTEN_OPTION,
    checkpoint_every: int = CHECKPOINT_OPTION,
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No live display."),
    model: str | None = EXPERIMENT_MODEL_OPTION,
) -> None:
    """Run every (cell, seed) of an experiment; resumes, skipping finished runs.

    Docs: docs/experiments.md.
    """
    from ..studies import summarize

    store, experiment_id, design = run_experiment_command(spec, db, workers, scheduler, listen,
                                                          checkpoint_every, quiet, model)
    with store:
        print_summary(Console(highlight=False), design, summarize(store, experiment_id, design))


@app.command()
def presets() -> None:
    """List the experiment presets: name, number of runs and what each is for.

    A preset is an experiment file shipped with monitorgp; `monitorgp experiment NAME` runs it.

    Docs: docs/experiments.md.
    """
    from ..experiment import load_preset, preset_names

    names = preset_names()
    width = max(len(name) for name in names)
    for name in names:
        design = load_preset(name)
        runs = len(design.runs())
        typer.echo(f"{name:<{width}} {runs:>4} runs  {design.description}")


@app.command()
def reproduce(
    quick: bool = typer.Option(False, "--quick", help="The small 'quick' preset instead of 'paper'."),
    db: Path = DB_OPTION,
    out: Path = typer.Option(Path("report"), "--out", parser=DIRECTORY, metavar="DIR", help="Directory for the report."),
    workers: int | None = WORKERS_OPTION,
    scheduler: str | None = SCHEDULER_OPTION,
    listen: str = LISTEN_OPTION,
    checkpoint_every: int = CHECKPOINT_OPTION,
    model: str | None = EXPERIMENT_MODEL_OPTION,
) -> None:
    """Reproduce the study: run the paper's grid (or --quick), summarise every cell, write the report.

    Docs: docs/reproducing.md.
    """
    from ..studies import summarize

    store, experiment_id, design = run_experiment_command("quick" if quick else "paper", db, workers,
                                                          scheduler, listen, checkpoint_every, False, model,
                                                          with_yardsticks=True)
    with store, resumable(lambda: f"{runs_stored(db, design)}; the yardsticks computed are stored too"):
        print_summary(Console(highlight=False), design, summarize(store, experiment_id, design))
        compute_yardsticks(store, design.name, workers, scheduler)  # prints them; computes any still missing
        path = write_study_report(store, design.name, out)
    typer.echo(f"report written to {path} (figures and summary.md beside it)")


@app.command()
def status(
    db: Path = DB_OPTION,
    name: str | None = typer.Option(None, "--experiment", help="Only this experiment."),
) -> None:
    """What is done, running and left, per experiment and cell.

    Docs: docs/experiments.md.
    """
    from ..atlas import is_atlas_experiment
    from ..experiment import StoreError, stored_experiment
    from ..studies import summarize

    console = Console(highlight=False)
    with open_store(db, create=False, readonly=True) as store:
        found = store.experiments()
        if name is not None:
            found = [e for e in found if e["name"] == name]
            if not found:
                raise UserError(f"{db}: no experiment named {name!r}")
        standalone = len(store.runs()) - len({r.id for e in store.experiments()
                                              for _, _, r in store.experiment_runs(e["id"])})
        if not found:
            console.print(f"{db}: no experiments; {len(store.runs())} stand-alone run(s)", markup=False)
            return
        for entry in found:
            try:
                design = stored_experiment(store, entry)
            except StoreError as exc:
                raise UserError(str(exc)) from None
            if is_atlas_experiment(design.name) and design.seeds_per_cell == 0:
                points = len(design.cells())
                console.print(f"atlas grid {design.name}: {len(store.yardsticks(entry['id']))} of {points} points "
                              f"computed (resume with `monitorgp atlas`)", markup=False, soft_wrap=True)
                continue
            try:
                cells = summarize(store, entry["id"], design)
            except StoreError as exc:
                raise UserError(str(exc)) from None
            done = sum(c.finished for c in cells)
            running = sum(c.started for c in cells)
            total = sum(c.runs for c in cells)
            console.print(
                f"experiment {design.name}: {done} of {total} runs finished, {running} started and "
                f"unfinished (resume with `monitorgp experiment`), {total - done - running} not started",
                markup=False, soft_wrap=True,
            )
            print_summary(console, design, cells)
        if standalone > 0 and name is None:
            console.print(f"and {standalone} stand-alone run(s) from `monitorgp evolve`", markup=False)


@app.command()
def export(
    db: Path = DB_OPTION,
    fmt: str = typer.Option("csv", "--format", parser=OneOf(("csv", "parquet")), metavar="FORMAT",
                            help="csv or parquet."),
    out: Path = typer.Option(..., "--out", parser=DIRECTORY, metavar="DIR",
                             help="Directory to write runs, logbooks, retests, cells."),
) -> None:
    """Export runs, logbooks, retests and per-cell summaries as CSV or Parquet tables.

    Docs: docs/experiments.md.
    """
    from ..experiment import StoreError
    from ..report import export_tables

    with open_store(db, create=False, readonly=True) as store:
        try:
            written = export_tables(store, out, fmt)
        except OSError as exc:
            raise UserError(f"--out: cannot write to {out} ({exc.strerror or exc})") from None
        except StoreError as exc:
            raise UserError(str(exc)) from None
    console = Console(highlight=False)
    for path, rows in written:
        console.print(f"{path}: {rows} rows", markup=False)
