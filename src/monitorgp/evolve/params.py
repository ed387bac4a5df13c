"""The genetic algorithm's parameter set.

The defaults are the *calibrated* settings, chosen by experiment (docs/calibration.md) because
with the paper's settings evolution does not find proportional reduction. The paper's values stay
reachable as :data:`PAPER_LITERAL` ("paper-literal"), and the calibrated settings before issue
15's search work as :data:`CALIBRATED_V1` ("calibrated-v1"); each calibrated default says what it was.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from ..config import added_later

TRAINING_NOISE_MODES = ("fixed", "resample")
SELECTION_METHODS = ("tournament", "lexicase")


#: Upper bounds that keep a run's memory bounded (about 1 GiB of measures a generation; trial
#: sets within the evaluator's noise-table limit at the default step budget).
MAX_POPULATION_TRIALS = 10_000_000
MAX_PAIRS = 100_000
MAX_GENOME_LENGTH = 10_000


@dataclass(frozen=True)
class GAParams:
    """Every setting of one evolutionary run; each is overridable by config file or ``--set``."""

    population: int = 800
    genome_length: int = 30
    elite_fraction: float = 0.1  # the best 10% are copied unchanged
    # A niche for reading-driven movement: besides the elite, this share of the population is the
    # best of the genomes that move by a range reading (inside a LOOP EVA 3 whose count came from
    # a reading) on at least half the training trials, copied unchanged. Coupling a reading to
    # movement is the hard step (SPEC §9): its first forms score below the blind approaches that
    # lead early, and without a niche they die out (paper-literal: 0, no niche).
    reading_niche_fraction: float = field(default=0.05, metadata=added_later(0.0))
    tournament_size: int = 2  # tournament selection with replacement for the rest of the population
    # How the parents of the offspring are chosen: "tournament" (of tournament_size, on mean
    # training fitness, as in the paper) or "lexicase" (ε-lexicase over the training trials,
    # evolve.operators.lexicase: each parent is best within ε on a random sequence of trials).
    selection: Literal["tournament", "lexicase"] = field(default="tournament", metadata=added_later("tournament"))
    mutation_rate: float = 1 / 50  # per command (paper-literal: 1/500)
    crossover_rate: float = 0.1  # initial probability, per individual, of segment crossover
    rate_growth: float = 50.0  # after s stagnant generations, rates × (1 + s / rate_growth)
    max_mutation_rate: float = 1 / 30
    max_crossover_rate: float = 0.5
    stagnation_limit: int = 300  # stop after this many generations without improvement (paper: 120)
    max_generations: int = 1000
    # Fixed for the run (paper: 15; calibrated-v1: 60). 120: with 60, at w = 0 and long range the
    # winners stop reading too early, and the median run falls short in more cells (docs/calibration.md).
    training_pairs: int = 120
    test_pairs: int = 30
    training_noise: Literal["fixed", "resample"] = "fixed"
    # With resampled noise, generations between fresh draws: the draw of generation g is the one
    # of g − g mod interval. Within a draw fitness stays valid, so the behaviour cache works and
    # only a fresh draw re-evaluates everyone (1: a fresh draw every generation, as before).
    resample_interval: int = field(default=1, metadata=added_later(1))
    # Relative weights of the mutation kinds: replace the command, raise/lower one operand,
    # move a handler pointer by one, raise/lower the opcode (paper-literal: 0).
    replace_weight: float = 1.0
    operand_weight: float = 1.0
    pointer_weight: float = 1.0
    opcode_weight: float = 1.0
    # Linear-GP insertion / deletion: a random command enters at a position, the commands after it
    # shift one place (the last falls off), or one is removed and a NOP appended (paper-literal: 0).
    insert_weight: float = 1.0
    delete_weight: float = 1.0
    initial_nop_share: float = 1 / 11  # probability of NOP in a random command
    eva3_share: float = 0.5  # probability that a random EVA operand is EVA 3 (paper-literal: 1/4, uniform)
    # Search shaping: the closeness scale of the *training* fitness (None: the model's; paper-literal).
    # Retests, reports and yardsticks always use the model's fitness.
    training_closeness_scale: float | None = 3.0
    # A shaped tail instead of a flatter reward everywhere: with a weight a > 0 the training
    # closeness is the model's near the goal and flatter far from it,
    # closeness · max(exp(−d/model scale), a · exp(−d/training_closeness_scale)), so a path that
    # ends far away still earns something (what shaping is for) while the trade between the last
    # steps and their energy stays the model's (0: the flatter reward everywhere, as before).
    # (calibrated-v1: 0, the flatter reward everywhere.)
    training_tail_weight: float = field(default=0.5, metadata=added_later(0.0))
    # At the end, pick the run's result among its final elite by fitness on this many pairs of
    # its training stream (0: the best by training fitness, as in the paper).
    final_selection_pairs: int = 300
    # Whether those pairs are all unseen by the search (the training stream's pairs after the
    # training pairs) or begin with the training pairs themselves (False, as before issue 15).
    # Scores on the pairs a program was fitted to flatter it, and the run's result with its score
    # is what picks the cell's best run: on pairs the run never trained on, that score is an
    # honest estimate, and the choice among runs is not a choice of the best-fitted one.
    final_selection_unseen: bool = field(default=False, metadata=added_later(False))
    # Shaping ends: after this many generations without improvement under the shaped training
    # reward, the population is re-scored by the model's own fitness and the search goes on
    # under it, stagnation counted afresh (None: shaped to the end). The shaped reward helps the
    # search towards the goal, but its best program is not the model's (docs/evolution.md).
    shaping_patience: int | None = field(default=None, metadata=added_later(None))
    # Quality diversity: keep an archive of the best genome seen in each cell of a grid of generic
    # behaviour descriptors (evolve.archive: readings per trial, share of the distance moved by a
    # reading, trials ended by a STOP); this share of each generation's offspring descends from
    # archive members drawn uniformly among the filled cells, the rest from tournaments (0: no
    # archive, as in calibrated-v1).
    archive_share: float = field(default=0.2, metadata=added_later(0.0))
    # Islands: the population splits into this many equal demes, each with its own elite,
    # tournaments, crossover and mutation; every migration_interval generations the
    # `migrants` best of each island replace the worst of the next one (a ring). Separate
    # demes keep several lines of descent alive, so one early leader does not take over the
    # whole population (1: one panmictic population, as before).
    islands: int = field(default=1, metadata=added_later(1))
    migration_interval: int = field(default=20, metadata=added_later(20))
    migrants: int = field(default=2, metadata=added_later(2))

    def __post_init__(self) -> None:
        if self.population < 2:
            raise ValueError(f"population must be at least 2, got {self.population}")
        if not 1 <= self.genome_length <= MAX_GENOME_LENGTH:
            raise ValueError(f"genome_length must be in 1..{MAX_GENOME_LENGTH}, got {self.genome_length}")
        if not 0 <= self.elite_fraction < 1:
            raise ValueError(f"elite_fraction must be in [0, 1), got {self.elite_fraction}")
        if not 0 <= self.reading_niche_fraction < 1 - self.elite_fraction:
            raise ValueError("reading_niche_fraction must be in [0, 1 - elite_fraction), "
                             f"got {self.reading_niche_fraction}")
        if self.tournament_size < 1:
            raise ValueError(f"tournament_size must be at least 1, got {self.tournament_size}")
        for name in ("mutation_rate", "crossover_rate", "max_mutation_rate", "max_crossover_rate",
                     "initial_nop_share", "eva3_share", "archive_share"):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value}")
        if self.eva3_share < 0.25:
            raise ValueError(f"eva3_share can only raise EVA 3's share above uniform (1/4), got {self.eva3_share}")
        if not self.rate_growth > 0:
            raise ValueError(f"rate_growth must be positive, got {self.rate_growth}")
        if self.stagnation_limit < 1:
            raise ValueError(f"stagnation_limit must be at least 1, got {self.stagnation_limit}")
        if self.max_generations < 0:
            raise ValueError(f"max_generations must be non-negative, got {self.max_generations}")
        if self.final_selection_pairs < 0:
            raise ValueError(f"final_selection_pairs must be non-negative, got {self.final_selection_pairs}")
        if self.training_pairs < 1 or self.test_pairs < 1:
            raise ValueError("training_pairs and test_pairs must be at least 1")
        # Bounded memory: each generation keeps population × training pairs of measures (13 numbers).
        if self.population * self.training_pairs > MAX_POPULATION_TRIALS:
            raise ValueError(f"population × training_pairs must be at most {MAX_POPULATION_TRIALS} "
                             f"(the measures of a generation), got {self.population} × {self.training_pairs}")
        for name in ("training_pairs", "test_pairs", "final_selection_pairs"):
            if getattr(self, name) > MAX_PAIRS:
                raise ValueError(f"{name} must be at most {MAX_PAIRS}, got {getattr(self, name)}")
        if not 0 <= self.training_tail_weight <= 1:
            raise ValueError(f"training_tail_weight must be in [0, 1], got {self.training_tail_weight}")
        if self.shaping_patience is not None and self.shaping_patience < 1:
            raise ValueError(f"shaping_patience must be at least 1 (or unset), got {self.shaping_patience}")
        if self.islands < 1 or self.population % self.islands:
            raise ValueError(f"islands must be at least 1 and divide the population ({self.population}), got {self.islands}")
        if self.population // self.islands < 2:
            raise ValueError(f"each island needs at least 2 individuals, got {self.population} / {self.islands}")
        if self.migration_interval < 1:
            raise ValueError(f"migration_interval must be at least 1, got {self.migration_interval}")
        if not 0 <= self.migrants < self.population // self.islands:
            raise ValueError(f"migrants must be in [0, island size), got {self.migrants}")
        if self.selection not in SELECTION_METHODS:
            raise ValueError(f"selection must be 'tournament' or 'lexicase', got {self.selection!r}")
        if self.resample_interval < 1:
            raise ValueError(f"resample_interval must be at least 1, got {self.resample_interval}")
        if self.training_noise not in TRAINING_NOISE_MODES:
            raise ValueError(f"training_noise must be 'fixed' or 'resample', got {self.training_noise!r}")
        if min(self.mutation_weights) < 0 or sum(self.mutation_weights) <= 0:
            raise ValueError("mutation weights must be non-negative and not all zero")
        if self.training_closeness_scale is not None and not self.training_closeness_scale > 0:
            raise ValueError(f"training_closeness_scale must be positive, got {self.training_closeness_scale}")

    @property
    def command_distribution(self):
        from .operators import CommandDistribution

        return CommandDistribution(self.initial_nop_share, self.eva3_share)

    @property
    def mutation_weights(self) -> tuple[float, ...]:
        """Weights of the mutation kinds, in the order of evolve.operators.MUTATION_KINDS."""
        return (self.replace_weight, self.operand_weight, self.pointer_weight, self.opcode_weight,
                self.insert_weight, self.delete_weight)

    @property
    def island_size(self) -> int:
        return self.population // self.islands

    @property
    def elite_count(self) -> int:
        """Elites of each island (of the population, with one island)."""
        return int(round(self.elite_fraction * self.island_size))

    @property
    def reading_niche_count(self) -> int:
        """Reading-niche survivors of each island."""
        return int(round(self.reading_niche_fraction * self.island_size))

    def rates(self, stagnation: int) -> tuple[float, float]:
        """(mutation, crossover) rates after ``stagnation`` generations without improvement.

        Each grows as initial × (1 + s / rate_growth) up to its cap (a cap below the initial
        rate leaves the initial rate unchanged); an improvement resets s, and so the rates, to 0.
        """
        growth = 1.0 + stagnation / self.rate_growth
        mutation_cap = max(self.max_mutation_rate, self.mutation_rate)
        crossover_cap = max(self.max_crossover_rate, self.crossover_rate)
        return (
            min(mutation_cap, self.mutation_rate * growth),
            min(crossover_cap, self.crossover_rate * growth),
        )


CALIBRATED = GAParams()

#: The calibrated settings before issue 15 (docs/calibration.md): 60 training pairs, the flatter
#: shaped reward everywhere, no behaviour archive.
CALIBRATED_V1 = GAParams(training_pairs=60, training_tail_weight=0.0, archive_share=0.0)
#: The calibrated settings with the training noise drawn afresh every 10 generations and the final
#: elite judged on pairs the search never saw. Better than the default outside the paper's grid
#: (mid-noise cells at short to middle range, where fixed-noise winners fit their pairs' noise) and
#: equal on the grid judged on 5000 pairs, but behind on the grid's 30 test pairs and 1.3 times the
#: cost, so not the default (docs/calibration.md).
RESAMPLED = GAParams(training_noise="resample", resample_interval=10, final_selection_unseen=True)

#: The paper's GA exactly (SPEC §6): mutation 1/500, 15 fixed training pairs, stop after 120
#: stagnant generations, the four original mutation kinds, uniform random commands, no shaping,
#: no niche. It holds every added-later setting at its neutral value, whatever today's default:
#: stored definitions are read on top of it (config.added_later).
PAPER_LITERAL = GAParams(
    mutation_rate=1 / 500, stagnation_limit=120, training_pairs=15, opcode_weight=0.0, insert_weight=0.0,
    delete_weight=0.0, eva3_share=0.25, training_closeness_scale=None, final_selection_pairs=0,
    reading_niche_fraction=0.0, training_tail_weight=0.0, archive_share=0.0,
)


#: Named GA settings (``--ga-settings``, ``ga_settings`` in experiment files).
GA_SETTINGS = {"calibrated": CALIBRATED, "calibrated-v1": CALIBRATED_V1, "resampled": RESAMPLED,
               "paper-literal": PAPER_LITERAL}
