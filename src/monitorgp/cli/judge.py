"""The judge command: an experiment's runs against the best program known for each cell."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from .common import MAX_TEST_PAIRS, UserError, app, command_count, count_option
from .store import DB_OPTION, open_store

# studies.JUDGING_PAIRS, written out so that the command line does not import the studies to start
# (tests/test_judge.py checks that they agree).
JUDGING_PAIRS = 5000

@app.command()
def judge(
    db: Path = DB_OPTION,
    name: str | None = typer.Option(None, "--experiment", help="The experiment (default: the only one)."),
    pairs: int = count_option(JUDGING_PAIRS, "--pairs", MAX_TEST_PAIRS,
                              "Judging pairs per cell: fresh pairs no run or tuning saw."),
    as_json: bool = typer.Option(False, "--json", help="Print the cells and the verdict as JSON."),
) -> None:
    """Judge each cell's runs on fresh pairs against the best program known for the cell: the best of
    its tuned baselines and of every run stored for the same condition and model, under any GA
    setting, chosen on as many other fresh pairs (so that the bar is not the luckiest of many means
    on the pairs that measure it). Prints the share of the best known margin reached by the run the
    cell picks and by the median run (each ± one standard error), how much the picking fitness
    flattered the pick, and the cost of a run: trials, and the commands they executed (a cost no
    machine changes).

    Docs: docs/trust.md.
    """
    from ..experiment import StoreError
    from ..studies import judge_cells, judged_verdict, select_experiment

    with open_store(db, create=False, readonly=True) as store:
        try:
            experiment_id, experiment = select_experiment(store, name)
            cells = judge_cells(store, experiment_id, experiment, pairs)
        except StoreError as exc:
            raise UserError(str(exc)) from None
    if not cells:
        raise UserError(f"{db}: experiment {experiment.name!r} has no cell with both finished runs and yardsticks "
                        "(run `monitorgp yardsticks` first)")
    verdict = judged_verdict(cells)
    if as_json:
        typer.echo(json.dumps({"experiment": experiment.name, "pairs": pairs, "cells": [c.row() for c in cells],
                               "verdict": verdict}, indent=2))
        return
    typer.echo(f"{experiment.name}: each cell's runs on {pairs} judging pairs, as shares of the best known margin "
               "(best known - doing nothing)")
    header = f"{'cell':<18} {'runs':>4} {'margin':>7}  {'best known':<20} {'picked':>13} {'median':>13} " \
             f"{'picked by':<9} {'optimism':>8} {'trials/run':>10} {'commands/run':>12}"
    typer.echo(header)
    for c in cells:
        trials = "-" if c.mean_trials is None else f"{c.mean_trials / 1e6:.1f} M"
        commands = "-" if c.mean_commands is None else command_count(c.mean_commands)
        typer.echo(f"{c.condition.label():<18} {len(c.shares):>4} {c.margin:>7.1f}  {c.best_known_source:<20} "
                   f"{c.picked_share:>6.0%} ± {c.picked_share_se:>4.0%} {c.median_share:>6.0%} ± {c.median_share_se:>4.0%} "
                   f"{'reported' if c.picked_reported else 'training':<9} {c.optimism:>+8.1f} {trials:>10} {commands:>12}")
    v = verdict
    typer.echo(f"picked run >= {v['picked_target']:.0%}: {v['picked_run_reaches']} of {v['cells']} cells; "
               f"median run >= {v['median_target']:.0%}: {v['median_run_reaches']}; "
               f"picked run below {v['picked_floor']:.0%}: {v['picked_below_floor']}")
    typer.echo(f"mean share: picked {v['mean_picked_share']:.3f}, median {v['mean_median_share']:.3f}")
    if v["mean_commands_per_run"] is not None:
        typer.echo(f"cost of a run (mean over the cells): {v['mean_trials_per_run'] / 1e6:.1f} M trials, "
                   f"{command_count(v['mean_commands_per_run'])} commands executed (the model's count, the same "
                   "on any machine)")
    typer.echo(f"best known chosen on {pairs} other pairs; chosen on the judging pairs themselves the bar would "
               f"read {v['mean_bar_flattery']:+.2f} higher, on average over the cells")
    if v["optimism_se"] is not None:
        honest = "within" if v["optimism_within_two_se"] else "beyond"
        typer.echo(f"picking fitness - judged fitness of the picked runs: {v['mean_optimism']:+.2f} ± "
                   f"{v['optimism_se']:.2f} ({honest} two standard errors of 0)")
