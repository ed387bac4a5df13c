"""Search GA settings with Optuna instead of hand-made sweeps.

Each trial is one GA setting, drawn by Optuna's TPE sampler from a few search levers (SPACE).
It runs on a grid of cells — by default six cells *outside* the paper's grid, so that the search
does not tune to the 15 — one replicate at a time: after replicate r the trial reports the mean
share of the margin over its runs so far (each share clipped to [−1, 1]: beating the best tuned
baseline earns no more than matching it, a disaster no more than one margin's loss), and the
median pruner stops a trial whose value falls below the median of earlier trials at the same step.

Everything is stored: the Optuna study in its own SQLite file (``--optuna``), the runs and the
cells' yardsticks in a monitorgp store (``--db``). Runs are shared by definition, so a setting
drawn twice, a trial's later replicates, and a killed and restarted search reuse every finished
run. The sampler is re-seeded for each trial from (``--seed``, trial number), so the settings it
proposes depend only on the stored history: a search resumed after a kill proposes what the
uninterrupted one would have. A trial left running by a kill is marked failed and its setting
queued again.

    python benchmarks/tune.py --study levers --trials 24
    python benchmarks/tune.py --study levers --trials 24 --fix training_pairs=120 --noise 0,1 --distances 2-6
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import optuna

from calibrate import experiment_text
from monitorgp.config import parse_scalar
from monitorgp.experiment import Store, make_executor, parse_experiment, run_experiment
from monitorgp.studies.margin import cell_margins, verdict

#: The levers and the values tried. Categorical values keep run definitions few and shared: a
#: setting drawn again finds its runs already stored.
SPACE: dict[str, list] = {
    "training_tail_weight": [0.0, 0.25, 0.5, 0.75],
    "archive_share": [0.0, 0.1, 0.2, 0.3],
    "training_pairs": [60, 90, 120],
    "final_selection_unseen": [False, True],
}
SHARE_CLIP = (-1.0, 1.0)


def arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", required=True, help="the study's name (letters, digits, '.', '_', '-')")
    parser.add_argument("--trials", type=int, default=20, help="trials to have in the study when done")
    parser.add_argument("--seeds", type=int, default=3, help="replicates per cell (one pruning step each)")
    parser.add_argument("--noise", default="0.0,0.5,2.0")
    parser.add_argument("--distances", default="3-7,12-16")
    parser.add_argument("--fix", action="append", default=[], help="key=value: a GA setting every trial uses")
    parser.add_argument("--startup", type=int, default=4, help="trials run in full before pruning starts")
    parser.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--db", default="tune.db", help="the monitorgp store of the runs")
    parser.add_argument("--optuna", default="tune-optuna.db", help="the Optuna study's SQLite file")
    return parser.parse_args(argv)


def trial_settings(trial: optuna.Trial, fixed: dict) -> list[str]:
    """The ``key=value`` GA overrides of a trial: the fixed ones, then the levers it draws."""
    sets = [f"{key}={value}" for key, value in fixed.items()]
    for key, values in SPACE.items():
        if key in fixed:
            continue
        value = trial.suggest_categorical(key, values)
        sets.append(f"{key}={str(value).lower() if isinstance(value, bool) else value}")
    return sets


def clipped_mean_share(margins) -> float:
    return float(np.mean(np.clip([s for m in margins for s in m.shares], *SHARE_CLIP)))


def make_objective(args: argparse.Namespace, store: Store, executor, fixed: dict):
    from monitorgp.yardsticks import study

    def objective(trial: optuna.Trial) -> float:
        sets = trial_settings(trial, fixed)
        started = time.perf_counter()
        for replicates in range(1, args.seeds + 1):
            name = f"{args.study}-t{trial.number}-r{replicates}"
            experiment = parse_experiment(experiment_text(name, replicates, sets, args.noise, args.distances),
                                          name, name)
            experiment_id = run_experiment(store, experiment, executor,
                                           side_tasks=study.side_tasks(store, experiment))
            study.compute(store, experiment_id, experiment, executor)
            margins = cell_margins(store, experiment_id, experiment)
            value = clipped_mean_share(margins)
            trial.report(value, replicates - 1)
            if replicates < args.seeds and trial.should_prune():
                raise optuna.TrialPruned()
        runs = [record for _, _, record in store.experiment_runs(experiment_id)]
        trial.set_user_attr("verdict", verdict(margins))
        trial.set_user_attr("mean_evaluations", float(np.mean([r.evaluations for r in runs])))
        trial.set_user_attr("wall_seconds", round(time.perf_counter() - started, 1))
        return value

    return objective


def requeue_interrupted(study: optuna.Study) -> None:
    """Trials a kill left running: marked failed, their settings queued to run again first."""
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(trial.params, skip_if_exists=False)


def summary(study: optuna.Study) -> dict:
    rows = []
    for t in study.trials:
        if t.state.name not in ("COMPLETE", "PRUNED"):
            continue
        rows.append({"trial": t.number, "state": t.state.name.lower(),
                     "value": round(t.value if t.value is not None else t.intermediate_values[max(t.intermediate_values)], 4),
                     "params": t.params, **{k: t.user_attrs[k] for k in ("verdict", "mean_evaluations") if k in t.user_attrs}})
    rows.sort(key=lambda r: (r["state"] != "complete", -r["value"]))
    return {"study": study.study_name, "trials": rows}


def main(argv: list[str] | None = None) -> dict:
    args = arguments(argv)
    fixed = {}
    for item in args.fix:
        key, _, value = item.partition("=")
        fixed[key] = parse_scalar(value)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(f"sqlite:///{args.optuna}")
    pruner = optuna.pruners.MedianPruner(n_startup_trials=args.startup, n_warmup_steps=0)
    study = optuna.create_study(study_name=args.study, storage=storage, direction="maximize",
                                pruner=pruner, load_if_exists=True)
    requeue_interrupted(study)
    executor = make_executor(args.workers)
    try:
        with Store.open(args.db) as store:
            objective = make_objective(args, store, executor, fixed)
            while len([t for t in study.trials if t.state.is_finished()
                       and t.state != optuna.trial.TrialState.FAIL]) < args.trials:
                # One trial at a time, each with a sampler seeded by its number (see the docstring).
                number = len(study.trials)
                study.sampler = optuna.samplers.TPESampler(seed=args.seed * 100_003 + number,
                                                           n_startup_trials=args.startup)
                study.optimize(objective, n_trials=1, catch=())
    finally:
        executor.close()
    result = summary(study)
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
