"""The one way programs are scored on a condition's pairs, beside doing nothing.

Every figure that sets a program against a yardstick — the judged criterion (`monitorgp judge`),
the shares of the margin in the report, the yardsticks themselves, the atlas's transfer matrix —
is made here: the programs and doing nothing simulated together on the same trials (a condition's
training, test or judging pairs: ``Condition.trials``, ``Condition.test_trials``,
``Condition.judging_trials``), each program's per-trial fitness kept so that a share's standard
error is paired, and a share of a margin computed by one rule.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import strategies
from ..language import Genome, GenomeBatch, parse_program
from ..sim import DEFAULT_PARAMS, SimParams, Trials, evaluate, kernel


@dataclass(frozen=True)
class Scores:
    """Programs and doing nothing, scored on the same trials."""

    fitness: np.ndarray  # (programs,) each program's mean fitness, as the evaluator gives it
    per_trial: np.ndarray  # (programs, trials) each trial's fitness
    nothing: float  # doing nothing's mean fitness on the same trials
    nothing_per_trial: np.ndarray  # (trials,)

    def __len__(self) -> int:
        return len(self.fitness)

    def paired_error(self, program: int, against: np.ndarray) -> float:
        """Standard error of a program's mean minus ``against``'s, over the same trials."""
        return float(np.std(self.per_trial[program] - against, ddof=1) / np.sqrt(self.per_trial.shape[1]))


def score(programs: Sequence[Genome | str], trials: Trials, params: SimParams = DEFAULT_PARAMS,
          threads: int | None = None) -> Scores:
    """``programs`` (genomes, or program text) and doing nothing on ``trials``, in one evaluation."""
    genomes = [p if isinstance(p, Genome) else parse_program(p, "program", params.language) for p in programs]
    result = evaluate(GenomeBatch.from_genomes([*genomes, strategies.load("nothing")]), trials, params, threads)
    per_trial = result.measures[:, :, kernel.M_FITNESS]
    return Scores(fitness=result.fitness[:-1], per_trial=per_trial[:-1], nothing=float(result.fitness[-1]),
                  nothing_per_trial=per_trial[-1])


def nothing_fitness(trials: Trials, params: SimParams = DEFAULT_PARAMS, threads: int | None = None) -> float:
    """Doing nothing's mean fitness on ``trials``: 1000 plus the closeness reward of each start."""
    return float(evaluate(strategies.load("nothing"), trials, params, threads).fitness[0])


def share(fitness: float, nothing: float, best: float) -> float:
    """A program's gain over doing nothing as a share of a yardstick's margin (best − nothing).

    Where the margin is zero or less nothing beats standing still, so a program not worse than
    doing nothing has everything (1) and one worse has nothing (0).
    """
    margin = best - nothing
    if margin <= 0:
        return 1.0 if fitness >= nothing else 0.0
    return (fitness - nothing) / margin
