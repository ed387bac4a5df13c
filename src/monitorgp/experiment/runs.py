"""One evolutionary run, defined by a :class:`RunSpec`, carried out in resumable pieces.

``advance`` is the pure unit of work (state in, state and logbook rows out) that any executor can
run anywhere; ``run_stored`` drives it in one process, saving a checkpoint every few generations
and the final result into a :class:`~monitorgp.experiment.store.Store`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..config import to_dict
from ..evolve import DEFAULT_GA, GAParams, GAState, LogRow, RunResult, evolve
from ..language import Genome, format_program
from ..sim import DEFAULT_PARAMS, Condition, SimParams, outcomes
from .store import RunRecord, Store


@dataclass(frozen=True)
class RunSpec:
    """Everything that determines a run and its retest."""

    condition: Condition
    seed: int
    params: GAParams = DEFAULT_GA
    sim: SimParams = DEFAULT_PARAMS
    test_seed: int = 0  # the condition's test pairs: the same for every run seed

    def definition(self) -> dict[str, Any]:
        return {
            "condition": self.condition.as_dict(),
            "seed": self.seed,
            "ga": to_dict(self.params),
            "sim": to_dict(self.sim),
            "test_seed": self.test_seed,
        }


def advance(
    spec: RunSpec,
    state: GAState | None,
    generations: int | None,
    on_generation: Callable[[GAState, LogRow], None] | None = None,
    threads: int | None = None,
) -> RunResult:
    """Continue ``spec``'s run from ``state`` (None: from the start) for ``generations``."""
    return evolve(spec.condition, spec.seed, spec.params, spec.sim, checkpoint=state,
                  on_generation=on_generation, threads=threads, max_new_generations=generations)


def retest(spec: RunSpec, genome: Genome) -> list[dict[str, Any]]:
    """Per-trial results of ``genome`` on the condition's test pairs."""
    trials = spec.condition.test_trials(spec.test_seed, spec.params.test_pairs, spec.sim)
    out = []
    # The measures only: outcomes() gives trace()'s measures without recording every command.
    for t in outcomes(genome, trials, spec.sim, threads=1):
        item = {"start_distance": t.start_distance}
        item.update(t.measures)
        out.append(item)
    return out


def until_next_checkpoint(state: GAState | None, every: int) -> int:
    """Generations to run so that the run pauses on a multiple of ``every``."""
    if state is None:
        return every + 1  # generation 0 (the initial population) and generations 1..every
    return every - state.generation % every


def run_stored(
    store: Store,
    spec: RunSpec,
    checkpoint_every: int = 10,
    on_generation: Callable[[GAState, LogRow], None] | None = None,
    on_resume: Callable[[GAState | None], None] | None = None,
    threads: int | None = None,
) -> RunRecord:
    """Run ``spec`` to the end, or pick it up where a killed process left it.

    A finished run is returned as stored. An unfinished one continues from its last checkpoint
    (its later logbook rows are dropped: they are recomputed identically).
    """
    if checkpoint_every < 1:
        raise ValueError("checkpoint_every must be at least 1")
    record = store.start_run(spec.definition())
    if record.finished:
        return record
    state = store.checkpoint(record.id)
    store.discard_after(record.id, state.generation if state is not None else -1)
    if on_resume is not None:
        on_resume(state)
    while True:
        result = advance(spec, state, until_next_checkpoint(state, checkpoint_every), on_generation, threads)
        state = result.state
        if result.finished:
            store.finish_run(record.id, result.logbook, state, result.stop_reason,
                             format_program(state.best_genome, spec.sim.language), spec.test_seed,
                             retest(spec, state.best_genome))
            return store.run_by_id(record.id)
        store.save_progress(record.id, result.logbook, state)
