"""The model-select command: which candidate model's optimum agrees best with the paper."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from ..config import ConfigError
from .common import (
    JSON_OPTION,
    MAX_TEST_PAIRS,
    MAX_TRAINING_PAIRS,
    UserError,
    app,
    count_option,
    seed_option,
)
from .inputs import DIRECTORY
from .interrupts import running
from .store import SCHEDULER_OPTION, WORKERS_OPTION, db_option, open_store, workers_for

#: The default candidates of studies.model_selection.default_candidates, in words (a test holds
#: the two together; the study itself is imported only when the command runs).
DEFAULT_CANDIDATES_TEXT = ("32 candidates: obstacle sizes 1, 2, 3, 5, 7, 10 × goal spreads 0, 0.5, 0.9, and monitoring "
                           "costs 5 and 20 for the small obstacle and for sizes 5, 7, 10 with spreads 0.5, 0.9")


@app.command("model-select")
def model_select(
    candidates: list[str] = typer.Option([], "--candidate", "-c",
                                         help="A candidate model as FIELD=VALUE[,FIELD=VALUE] changes to the "
                                              "small-obstacle model (repeatable; default: "
                                              f"{DEFAULT_CANDIDATES_TEXT})."),
    db: Path = db_option("SQLite store: tuned cells are kept and reused."),
    out: Path | None = typer.Option(None, "--out", parser=DIRECTORY, metavar="DIR",
                                    help="Write model_selection.md and .json to this directory."),
    pairs: int = count_option(150, "--pairs", MAX_TRAINING_PAIRS, "Training pairs each family is tuned on, per cell.",
                              "-n"),
    test_pairs: int = count_option(300, "--test-pairs", MAX_TEST_PAIRS, "Test pairs the winners are scored on."),
    seed: int = seed_option(1993, "Seed of every cell's training and test pairs."),
    replicates: int = count_option(2, "--replicates", 10,
                                   "Draws of every cell's pairs; those after the first are tuned only for the "
                                   "candidates within one cell of the best count (the contenders)."),
    workers: int | None = WORKERS_OPTION,
    scheduler: str | None = SCHEDULER_OPTION,
    bayes: bool = typer.Option(True, "--bayes/--no-bayes",
                               help="Also score the Bayes policy under the chosen model and name the families that beat it."),
    as_json: bool = JSON_OPTION,
) -> None:
    """Tune every baseline family in every cell of the paper's grid under each candidate model and
    count the cells whose best family agrees with Table 1; resumable (the store keeps each cell).

    Docs: docs/model.md.
    """
    from ..experiment import StoreError
    from ..studies import model_selection as ms

    try:
        chosen = [ms.Candidate.parse(text) for text in candidates] or ms.default_candidates()
    except ConfigError as exc:
        raise UserError(str(exc) if str(exc).startswith("--candidate") else f"--candidate: {exc}") from None
    executor = workers_for(workers, scheduler)
    console = Console(stderr=True, highlight=False)
    progress = Progress(TextColumn("model selection"), BarColumn(), MofNCompleteColumn(), TextColumn("cells"),
                        TimeElapsedColumn(), console=console, disable=as_json or not console.is_terminal)
    task = progress.add_task("cells", total=None)
    try:
        with running(executor), open_store(db) as store, progress:
            selection = ms.select(store, executor, chosen, seed, pairs, test_pairs,
                                  on_cell=lambda done, total: progress.update(task, completed=done, total=total),
                                  replicates=replicates)
            comparisons = (ms.compare_with_bayes(store, executor, selection.chosen.candidate, seed, pairs, test_pairs)
                           if bayes else [])
    except StoreError as exc:
        raise UserError(str(exc)) from None
    text = ms.markdown(selection)
    data = selection.as_dict()
    if comparisons:
        text += "\n" + ms.bayes_markdown(selection.chosen.candidate, comparisons)
        data["bayes"] = [c.as_dict() for c in comparisons]
    if out is not None:
        try:
            out.mkdir(parents=True, exist_ok=True)
            (out / "model_selection.md").write_text(text)
            (out / "model_selection.json").write_text(json.dumps(data, indent=1))
        except OSError as exc:
            raise UserError(f"--out: cannot write to {out} ({exc.strerror or exc})") from None
    if as_json:
        typer.echo(json.dumps(data, indent=1))
        return
    say = Console(highlight=False)
    say.print(text, markup=False, soft_wrap=True, end="")
    say.print(f"{selection.computed} cells tuned now, {selection.cells - selection.computed} read from {db}; "
              f"{selection.seconds:.0f} s", markup=False)
