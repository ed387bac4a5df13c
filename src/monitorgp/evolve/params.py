"""The genetic algorithm's parameters: one table, every named setting in full.

:data:`TABLE` has one row per parameter: what it means, what values it may take, its value in
each named setting (``--ga-settings``, ``ga_settings`` in experiment files), and the value that a
stored definition lacking it means. Everything else is read off the table: the fields' defaults
(the *polished* column, :data:`DEFAULT_SETTING`), the named settings (:data:`GA_SETTINGS`),
validation, the CLI's help and the table of docs/evolution.md (:func:`settings_markdown`, checked
by a test).

The default is *polished*. Its ancestry, each step measured (docs/calibration.md): *calibrated*
(chosen by experiment, because with the paper's settings evolution does not find proportional
reduction); *raced-dup*, with racing over the training pairs (a third of the trials), a fitness
reported on pairs the search never saw and a mutation that duplicates a command (a blind approach
grows a step at a time); *resampled-raced*, with the training noise drawn afresh and raced on each
draw, variation that keeps the code, training starts in strata and the final choice over an
archive (a typical run nearer the cell's best); and *confirmed*, in which a new best counts only
if 1000 pairs of its own confirm it and a block of commands can be duplicated (the same typical
run at raced-dup's wall time); and *polished*, confirmed with its result and three other final
candidates tuned after the search by hill climbing over their constants (evolve.polish): the
median run nearer the cell's best, at raced-dup's wall time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

from ..config import ConfigError, added_later, build
from ..sim import SimParams, check_table_size

#: Upper bounds that keep a run's memory bounded (about 1 GiB of measures a generation; trial
#: sets within the evaluator's noise-table limit at the default step budget).
MAX_POPULATION_TRIALS = 10_000_000
MAX_PAIRS = 100_000
MAX_GENOME_LENGTH = 10_000
#: A population's genomes are held in memory together (30 commands × 3 integers each).
MAX_POPULATION = 100_000

#: The named settings, in the order of the table's columns.
SETTING_NAMES = ("paper-literal", "calibrated-v1", "calibrated", "resampled", "raced", "raced-dup", "resampled-raced",
                 "confirmed", "polished")
SETTING_MEANINGS = {
    "paper-literal": "the paper's GA exactly (docs/spec.md §6): 15 training pairs, mutation 1/500, patience 120",
    "calibrated-v1": "calibrated on 60 training pairs, without the shaped tail or the behaviour archive",
    "calibrated": "chosen by experiment (docs/calibration.md): 120 fixed training pairs, a shaped tail, a reading "
                  "niche and a behaviour archive",
    "resampled": "calibrated with training noise drawn afresh every 10 generations and the final pick "
                 "made on unseen pairs",
    "raced": "calibrated with racing over the training pairs (about a third of its trials) and a fitness "
             "reported on unseen pairs, by which a cell picks its run",
    "raced-dup": "raced with a mutation that duplicates a command, so that a blind run of MOVEs "
                 "grows a step at a time",
    "resampled-raced": "raced-dup with training noise drawn afresh every 20 generations and raced on each draw, "
                       "variation that keeps the code, starts in strata, a straight tail of the reward, a larger "
                       "archive rescored on every draw and the final choice over it: a typical run nearer the "
                       "cell's best, at more wall time (docs/calibration.md)",
    "confirmed": "resampled-raced in which a new best counts only if 1000 pairs of its own confirm it, and a "
                 "block of commands can be duplicated: its median run as near the cell's best as resampled-raced's, "
                 "at raced-dup's wall time and fewer trials (docs/calibration.md)",
    "polished": "the default: confirmed whose result is polished: the result and the three other final candidates best on 1000 "
                "pairs of their own are tuned by hill climbing over their constants (an operand ±1, a command "
                "deleted or duplicated, a MOVE inserted, each step confirmed on fresh pairs), and the best of the "
                "four is the result: its median run nearer the cell's best at 1.04-1.06 times confirmed's "
                "trials and 0.88-0.97 times raced-dup's wall time (docs/calibration.md, \"Polishing the result\")",
}
#: Named settings written as another's column with a few values changed: (that setting, the changes).
DERIVED_SETTINGS: dict[str, tuple[str, dict[str, Any]]] = {
    "confirmed": ("resampled-raced", {"confirmation_pairs": 1000, "block_duplicate_weight": 1.0}),
    "polished": ("confirmed", {"polish_pairs": 1000, "polish_steps": 20, "polish_candidates": 4}),
}
DEFAULT_SETTING = "polished"

# ----------------------------------------------------------------------------- what a value may be

Check = Callable[[Any], str | None]  # None: acceptable; otherwise what was expected


def at_least(least: int | float, most: int | float | None = None) -> Check:
    def check(value):
        if not value >= least or (most is not None and value > most):  # "not >=": nan is refused
            return f"at least {least}" + (f" and at most {most}" if most is not None else "")
        return None
    return check


def within(lo: float, hi: float, *, open_hi: bool = False) -> Check:
    def check(value):
        if not (lo <= value < hi if open_hi else lo <= value <= hi):
            return f"in [{lo:g}, {hi:g}{')' if open_hi else ']'}"
        return None
    return check


def positive(value) -> str | None:
    return None if value > 0 else "positive"


def positive_or_unset(value) -> str | None:
    return None if value is None or value > 0 else "positive (or unset)"


def one_of(*allowed: str) -> Check:
    def check(value):
        return None if value in allowed else "one of " + ", ".join(map(repr, allowed))
    return check


def boolean(value) -> str | None:
    return None if isinstance(value, bool) else "true or false"


PROBABILITY = within(0, 1)

# ----------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class Parameter:
    """One row of :data:`TABLE`."""

    name: str
    values: tuple  # in the named settings, in the order of SETTING_NAMES
    meaning: str
    check: Check
    # What a stored definition without the field means: the behaviour from before the field
    # existed. Frozen: it never follows a named setting's values.
    stored: Any
    # Whether the field was added after stores existed: then a definition leaves it out while it
    # has its ``stored`` value, so that the keys of runs stored before it stay the same
    # (config.added_later, config.to_dict).
    added_later: bool = False

    def value(self, setting: str) -> Any:
        return self.values[SETTING_NAMES.index(setting)]


def _added_later(name, values, meaning, check, neutral):
    """A parameter added after stores existed: ``neutral`` behaves as stored runs did."""
    return Parameter(name, values, meaning, check, stored=neutral, added_later=True)


# The columns written out (DERIVED_SETTINGS adds the rest):
#                      paper-literal  calibrated-v1  calibrated  resampled  raced  raced-dup  resampled-raced
_WRITTEN: tuple[Parameter, ...] = (
    Parameter("population", (800, 800, 800, 800, 800, 800, 800), "individuals in each generation", at_least(2, MAX_POPULATION),
              stored=800),
    Parameter("genome_length", (30, 30, 30, 30, 30, 30, 30), "commands in a genome", at_least(1, MAX_GENOME_LENGTH), stored=30),
    Parameter("elite_fraction", (0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1), "share of the best copied unchanged into the next generation",
              within(0, 1, open_hi=True), stored=0.1),
    _added_later("reading_niche_fraction", (0.0, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05),
                 "besides the elite, this share of the population is the best of the genomes that move by a range "
                 "reading (inside a LOOP EVA 3 whose count came from a reading) on at least half the training "
                 "trials, copied unchanged: coupling a reading to movement is the hard step (docs/spec.md §9), and its "
                 "first forms die out without a niche", within(0, 1, open_hi=True), neutral=0.0),
    Parameter("tournament_size", (2, 2, 2, 2, 2, 2, 2), "tournament size, drawn with replacement, for the other parents",
              at_least(1), stored=2),
    Parameter("mutation_rate", (1 / 500, 1 / 50, 1 / 50, 1 / 50, 1 / 50, 1 / 50, 1 / 50), "initial mutation probability per command",
              PROBABILITY, stored=1 / 500),
    Parameter("crossover_rate", (0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1), "initial probability of segment crossover per individual",
              PROBABILITY, stored=0.1),
    Parameter("rate_growth", (50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0), "after s stagnant generations, rates × (1 + s / rate_growth)",
              positive, stored=50.0),
    Parameter("max_mutation_rate", (1 / 30, 1 / 30, 1 / 30, 1 / 30, 1 / 30, 1 / 30, 1 / 30), "cap of the growing mutation rate",
              PROBABILITY, stored=1 / 30),
    Parameter("max_crossover_rate", (0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5), "cap of the growing crossover rate", PROBABILITY,
              stored=0.5),
    Parameter("stagnation_limit", (120, 300, 300, 300, 300, 300, 300), "stop after this many generations without improvement",
              at_least(1), stored=120),
    Parameter("max_generations", (1000, 1000, 1000, 1000, 1000, 1000, 1000), "stop at this generation", at_least(0), stored=1000),
    Parameter("training_pairs", (15, 60, 120, 120, 120, 120, 120),
              "training pairs, fixed for the run (with 60, at w = 0 and long range the winners stop reading "
              "too early: docs/calibration.md)", at_least(1, MAX_PAIRS), stored=15),
    Parameter("test_pairs", (30, 30, 30, 30, 30, 30, 30), "the condition's test pairs of the retest", at_least(1, MAX_PAIRS),
              stored=30),
    Parameter("training_noise", ("fixed", "fixed", "fixed", "resample", "fixed", "fixed", "resample"),
              "the training pairs' reading errors: the same in every generation, or drawn afresh",
              one_of("fixed", "resample"), stored="fixed"),
    _added_later("resample_interval", (1, 1, 1, 10, 1, 1, 20),
                 "with resampled noise, generations between fresh draws (within a draw the behaviour cache works)",
                 at_least(1), neutral=1),
    _added_later("fitness_memory", (False, False, False, False, False, False, False),
                 "with resampled noise, an unchanged survivor's fitness is the mean over every draw it has met "
                 "(implicit averaging with memory: a lucky draw is found out by the next), not the last draw's",
                 boolean, neutral=False),
    _added_later("training_strata", (False, False, False, False, False, False, True),
                 "whether the training starts are spread over strata of the distance range, one start in each "
                 "n-th of it (with racing, each of the raced parts covers the range), instead of "
                 "i.i.d.; faces, headings and reading errors stay as drawn, and every other set of pairs "
                 "(selection, report, test, judging) stays i.i.d.", boolean, neutral=False),
    _added_later("race_pairs", (0, 0, 0, 0, 15, 15, 15),
                 "with fixed noise, racing: a new behaviour is scored first on this many of the training pairs, and "
                 "on the rest only if its mean there plus two standard errors reaches the elite's worst fitness; a "
                 "clear loser keeps its mean on the first pairs (0, at least the training pairs, or resampled "
                 "noise: every new behaviour on every pair)", lambda v: None if v != 1 and v >= 0 else
                 "0 or at least 2", neutral=0),
    _added_later("race_resampled", (False, False, False, False, False, False, True),
                 "with resampled noise, race too: on each fresh draw the survivors are scored on every pair first "
                 "and the elite's worst of them there is the cut the new behaviours are raced against (within a "
                 "draw, as with fixed noise); false: racing only with fixed noise", boolean, neutral=False),
    _added_later("race_doubling", (False, False, False, False, False, False, True),
                 "racing in doubling parts: a genome that passes the first race_pairs is scored on as many pairs "
                 "again and raced again after each doubling (15, 30, 60, … then the rest), so that one only "
                 "a little short of the cut stops halfway; false: after the first pairs, on all the rest",
                 boolean, neutral=False),
    _added_later("champion_cache", (False, False, False, False, False, False, True),
                 "with resampled noise, the champion pool's fitness on the fixed training trials is kept by "
                 "behaviour, so a member of the last pools is not scored there again (the same results, fewer "
                 "trials); false: the pool is scored every generation", boolean, neutral=False),
    Parameter("replace_weight", (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0), "weight of mutation by a new random command", at_least(0),
              stored=1.0),
    Parameter("operand_weight", (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0), "weight of mutation of one operand by ±1", at_least(0),
              stored=1.0),
    Parameter("pointer_weight", (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0), "weight of mutation of a handler pointer by ±1",
              at_least(0), stored=1.0),
    Parameter("opcode_weight", (0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0), "weight of mutation of the opcode by ±1", at_least(0),
              stored=0.0),
    Parameter("insert_weight", (0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
              "weight of linear-GP insertion: a random command enters, the ones after it shift (the last falls off)",
              at_least(0), stored=0.0),
    Parameter("delete_weight", (0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
              "weight of linear-GP deletion: a command is removed and a NOP appended", at_least(0), stored=0.0),
    _added_later("duplicate_weight", (0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0),
                 "weight of duplication: a copy of the command enters beside it, the ones after shift (the last "
                 "falls off); a run of MOVEs, a blind approach, grows a step at a time", at_least(0), neutral=0.0),
    _added_later("transpose_weight", (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
                 "weight of block transposition: the command and up to three after it, within its segment, move "
                 "to another place of the same segment (a loop's body is the rest of its segment, so order is "
                 "meaning)", at_least(0), neutral=0.0),
    _added_later("unroll_weight", (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
                 "weight of unrolling and rolling: a LOOP k TIMES that ends its segment, over commands without a "
                 "loop, written out as its k copies (room from NOPs elsewhere), or such copies rolled back into a "
                 "loop; the same moves, turns and readings, so a shape that fills the genome can change form in "
                 "one step", at_least(0), neutral=0.0),
    _added_later("block_duplicate_weight", (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                 "weight of block duplication: the command and up to three after it, within its segment, copied "
                 "and entering before them (shifting as an insertion does), so that a step of several commands "
                 "— three more blind MOVEs before a reduction of gain 3 — is one mutation", at_least(0),
                 neutral=0.0),
    _added_later("insertion_room", ("last", "last", "last", "last", "last", "last", "nop"),
                 "how an insertion or a duplication makes room: the genome's last command falls off ('last'), or "
                 "the first NOP at or after it is overwritten and the code after that NOP is kept ('nop'; the last "
                 "falls off only in a genome with no NOP there)", one_of("last", "nop"), neutral="last"),
    _added_later("pointer_ends", ("wrap", "wrap", "wrap", "wrap", "wrap", "wrap", "reflect"),
                 "a handler pointer mutated past an end of 0..L: wraps to the other end ('wrap': L + 1 becomes 0, "
                 "which empties the main program) or reflects ('reflect': L + 1 becomes L − 1)",
                 one_of("wrap", "reflect"), neutral="wrap"),
    Parameter("initial_nop_share", (1 / 11, 1 / 11, 1 / 11, 1 / 11, 1 / 11, 1 / 11, 1 / 11), "probability of NOP in a random command",
              PROBABILITY, stored=1 / 11),
    Parameter("eva3_share", (0.25, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5),
              "probability that a random EVA operand is EVA 3 (1/4: uniform)", within(0.25, 1), stored=0.25),
    Parameter("training_closeness_scale", (None, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0),
              "closeness scale of the training fitness, a flatter reward that pays getting closer from further "
              "away (unset: the model's); retests, reports and yardsticks always use the model's fitness",
              positive_or_unset, stored=None),
    _added_later("training_tail_weight", (0.0, 0.0, 0.5, 0.5, 0.5, 0.5, 0.0),
                 "a > 0: the flatter reward only as a tail, closeness · max(exp(−d/model scale), a · exp(−d/"
                 "training_closeness_scale)), so the trade of the last steps against their energy stays the "
                 "model's (0: the flatter reward everywhere)", PROBABILITY, neutral=0.0),
    _added_later("shaping_generations", (0, 0, 0, 0, 0, 0, 0),
                 "g > 0: the training reward is shaped (training_closeness_scale, the tails) only before generation "
                 "g, or with resampled noise before the first fresh draw at or after it; from then on the search "
                 "trains on the model's fitness, and what it keeps (the best so far, the archive) is rescored by it: "
                 "shaping finds the way to the goal, the model settles the trade near it (0: the whole run)",
                 at_least(0), neutral=0),
    _added_later("training_tail_slope", (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04),
                 "g > 0: a straight tail: within j = training_tail_join of the goal the model's closeness "
                 "exp(−d/model scale), beyond it exp(−j/model scale) − g·(d − j), below zero far enough, so that "
                 "every step nearer pays g · closeness_reward · step_length however far the start while the trade "
                 "near the goal stays the model's (0: none; with training_tail_weight > 0 the higher of the two "
                 "tails)", PROBABILITY, neutral=0.0),
    _added_later("training_tail_join", (2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 3.0),
                 "where the straight tail (training_tail_slope) leaves the model's reward: the distance from the "
                 "goal within which the reward is the model's", positive, neutral=2.0),
    Parameter("final_selection_pairs", (0, 300, 300, 300, 300, 300, 300),
              "at the end, the run's result is the best of its final elite on this many pairs of its training "
              "stream, by the model's fitness (0: the best by training fitness)", at_least(0, MAX_PAIRS), stored=0),
    _added_later("final_selection_rounds", (1, 1, 1, 1, 1, 1, 1),
                 "rounds of the final selection, successive halving: round r scores the candidates still in on "
                 "final_selection_pairs · 2^r further pairs and keeps the better half by their mean over every pair "
                 "so far, so the last few are told apart on thousands of pairs for little more than the first "
                 "round's cost (1: one round, the best on final_selection_pairs)", at_least(1, 12), neutral=1),
    _added_later("final_selection_unseen", (False, False, False, True, False, False, False),
                 "whether those pairs are all unseen by the search, so that the result's score is an honest "
                 "estimate (false: they begin with the training pairs)", boolean, neutral=False),
    _added_later("final_selection_archive", (False, False, False, False, False, False, True),
                 "whether the final selection's candidates include the behaviour archive's members (the best "
                 "genome of each behaviour cell) beside the final elite and the best so far (with archive_share 0 "
                 "there is no archive)", boolean, neutral=False),
    _added_later("report_pairs", (0, 0, 0, 0, 5000, 5000, 5000),
                 "at the end, the run's result is also scored on this many pairs of its training stream that "
                 "neither the search nor the final selection saw: its reported fitness, an honest estimate by which "
                 "a cell picks its best run (0: none; the cell picks by training fitness)", at_least(0, MAX_PAIRS),
                 neutral=0),
    _added_later("archive_share", (0.0, 0.0, 0.2, 0.2, 0.2, 0.2, 0.6),
                 "share of the offspring bred from a behaviour archive, the best genome of each cell of a grid of "
                 "sensing and acting descriptors (evolve.archive)", PROBABILITY, neutral=0.0),
    _added_later("confirmation_pairs", (0, 0, 0, 0, 0, 0, 0),
                 "n > 0: a new best counts — becomes the best so far and resets the patience — only if, on n "
                 "pairs of the training stream that no training, final selection or report uses, it beats the "
                 "best so far by two standard errors of their per-pair difference; a challenger that failed is "
                 "not tried again. Thousands of behaviours are scored on the same training pairs, so their "
                 "record climbs by chance and would prolong the run (0: every record counts)",
                 lambda v: None if (v == 0 or 2 <= v <= MAX_PAIRS) else f"0 or at least 2 and at most {MAX_PAIRS}",
                 neutral=0),
    _added_later("polish_pairs", (0, 0, 0, 0, 0, 0, 0),
                 "n > 0: after the final selection the result is polished (evolve.polish): each step scores every "
                 "genome one change away (an operand ±1, a command deleted or duplicated, a MOVE inserted, a "
                 "handler pointer ±1) on n pairs of the training stream that nothing else uses, and the first of "
                 "its three best there that beats the result by two standard errors on 1000 fresh pairs becomes the "
                 "result — the shape the search found, with its constants tuned (0: no polishing)", at_least(0, MAX_PAIRS), neutral=0),
    _added_later("polish_steps", (0, 0, 0, 0, 0, 0, 0),
                 "the most steps polishing takes (it stops earlier when no neighbour is confirmed)",
                 at_least(0, 1000), neutral=0),
    _added_later("polish_candidates", (1, 1, 1, 1, 1, 1, 1),
                 "k > 1: polishing tunes the result and the k − 1 other candidates of the final selection (the "
                 "elite, the archive) best on the polishing pairs, and the best of them on 2000 further pairs is the "
                 "result: the best shape may be one whose constants the search never tuned (1: the result alone)",
                 at_least(1, 1000), neutral=1),
    _added_later("polish_by_cell", (False, False, False, False, False, False, False),
                 "with polish_candidates k > 1, whether the k − 1 others are the best of behaviour cells other "
                 "than the result's, one a cell (the archive's cells, read on the polishing pairs), before the "
                 "best of the rest: other shapes rather than near-clones of the result (false: the best on the "
                 "polishing pairs, whatever their cell)", boolean, neutral=False),
    _added_later("archive_rescore", (False, False, False, False, False, False, True),
                 "with resampled training noise, whether every fresh draw rescores the archive's members on it, so "
                 "that a member a lucky draw (or a short race) flattered stops holding its cell against newcomers "
                 "scored on other noise (false: a member keeps the score it entered with)", boolean, neutral=False),
)


def _derived(p: Parameter) -> Parameter:
    """``p`` with the values of the derived settings appended, in the order of SETTING_NAMES."""
    values = p.values
    for name in SETTING_NAMES[len(values):]:
        base, changes = DERIVED_SETTINGS[name]
        values = (*values, changes.get(p.name, values[SETTING_NAMES.index(base)]))
    return replace(p, values=values)


TABLE: tuple[Parameter, ...] = tuple(_derived(p) for p in _WRITTEN)
PARAMETERS = {p.name: p for p in TABLE}
for _name, (_base, _changes) in DERIVED_SETTINGS.items():
    # A misspelt change would otherwise leave the derived setting its base's copy, silently.
    if not set(_changes) <= set(PARAMETERS):
        raise RuntimeError(f"derived setting {_name!r} changes unknown fields {sorted(set(_changes) - set(PARAMETERS))}")

#: Levers that did not earn their place (docs/calibration.md has their measurements): removed,
#: with the value at which they changed nothing. A stored definition holding that value opens; one
#: that used the lever is refused.
REMOVED_LEVERS = {"selection": "tournament", "islands": 1, "migration_interval": 20, "migrants": 2,
                  "shaping_patience": None}


def _default(name: str) -> Any:
    return PARAMETERS[name].value(DEFAULT_SETTING)


def _field(name: str) -> Any:
    parameter = PARAMETERS[name]
    return field(default=_default(name), metadata=added_later(parameter.stored) if parameter.added_later else {})


@dataclass(frozen=True)
class GAParams:
    """Every setting of one evolutionary run (meanings in :data:`TABLE`); defaults: the default setting's."""

    population: int = _field("population")
    genome_length: int = _field("genome_length")
    elite_fraction: float = _field("elite_fraction")
    reading_niche_fraction: float = _field("reading_niche_fraction")
    tournament_size: int = _field("tournament_size")
    mutation_rate: float = _field("mutation_rate")
    crossover_rate: float = _field("crossover_rate")
    rate_growth: float = _field("rate_growth")
    max_mutation_rate: float = _field("max_mutation_rate")
    max_crossover_rate: float = _field("max_crossover_rate")
    stagnation_limit: int = _field("stagnation_limit")
    max_generations: int = _field("max_generations")
    training_pairs: int = _field("training_pairs")
    test_pairs: int = _field("test_pairs")
    training_noise: Literal["fixed", "resample"] = _field("training_noise")
    resample_interval: int = _field("resample_interval")
    fitness_memory: bool = _field("fitness_memory")
    training_strata: bool = _field("training_strata")
    race_pairs: int = _field("race_pairs")
    race_resampled: bool = _field("race_resampled")
    race_doubling: bool = _field("race_doubling")
    champion_cache: bool = _field("champion_cache")
    replace_weight: float = _field("replace_weight")
    operand_weight: float = _field("operand_weight")
    pointer_weight: float = _field("pointer_weight")
    opcode_weight: float = _field("opcode_weight")
    insert_weight: float = _field("insert_weight")
    delete_weight: float = _field("delete_weight")
    duplicate_weight: float = _field("duplicate_weight")
    transpose_weight: float = _field("transpose_weight")
    unroll_weight: float = _field("unroll_weight")
    block_duplicate_weight: float = _field("block_duplicate_weight")
    insertion_room: Literal["last", "nop"] = _field("insertion_room")
    pointer_ends: Literal["wrap", "reflect"] = _field("pointer_ends")
    initial_nop_share: float = _field("initial_nop_share")
    eva3_share: float = _field("eva3_share")
    training_closeness_scale: float | None = _field("training_closeness_scale")
    training_tail_weight: float = _field("training_tail_weight")
    shaping_generations: int = _field("shaping_generations")
    training_tail_slope: float = _field("training_tail_slope")
    training_tail_join: float = _field("training_tail_join")
    final_selection_pairs: int = _field("final_selection_pairs")
    final_selection_rounds: int = _field("final_selection_rounds")
    final_selection_unseen: bool = _field("final_selection_unseen")
    final_selection_archive: bool = _field("final_selection_archive")
    report_pairs: int = _field("report_pairs")
    archive_share: float = _field("archive_share")
    confirmation_pairs: int = _field("confirmation_pairs")
    polish_pairs: int = _field("polish_pairs")
    polish_steps: int = _field("polish_steps")
    polish_candidates: int = _field("polish_candidates")
    polish_by_cell: bool = _field("polish_by_cell")
    archive_rescore: bool = _field("archive_rescore")

    def __post_init__(self) -> None:
        for parameter in TABLE:
            value = getattr(self, parameter.name)
            expected = parameter.check(value)
            if expected is not None:
                raise ValueError(f"{parameter.name} must be {expected}, got {value!r}")
        if self.reading_niche_fraction >= 1 - self.elite_fraction:
            raise ValueError("reading_niche_fraction must be in [0, 1 - elite_fraction), "
                             f"got {self.reading_niche_fraction}")
        # Bounded memory: each generation keeps population × training pairs of measures (13 numbers).
        if self.population * self.training_pairs > MAX_POPULATION_TRIALS:
            raise ValueError(f"population × training_pairs must be at most {MAX_POPULATION_TRIALS} "
                             f"(the measures of a generation), got {self.population} × {self.training_pairs}")
        if self.final_selection_pairs * 2 ** (self.final_selection_rounds - 1) > MAX_PAIRS:
            raise ValueError(f"final_selection_rounds must be few enough to keep the last round (final_selection_pairs × "
                             f"2^(rounds − 1)) at most {MAX_PAIRS} pairs, got {self.final_selection_pairs} × "
                             f"2^{self.final_selection_rounds - 1}")
        if sum(self.mutation_weights) <= 0:
            raise ValueError("mutation weights must not all be zero")

    def check_fits(self, sim: SimParams) -> None:
        """Refuse (ValueError) a run whose trial sets would not fit the evaluator's noise-table
        limit under ``sim``'s step budget."""
        for name in ("training_pairs", "test_pairs", "final_selection_pairs", "report_pairs", "confirmation_pairs"):
            # the final selection's largest block is its last round's
            count = self.final_selection_pairs * 2 ** (self.final_selection_rounds - 1) \
                if name == "final_selection_pairs" else getattr(self, name)
            if count:
                try:
                    check_table_size(count, sim.step_budget)
                except ValueError as exc:
                    raise ValueError(f"{name}: {exc}") from None

    @property
    def command_distribution(self):
        from .operators import CommandDistribution

        return CommandDistribution(self.initial_nop_share, self.eva3_share)

    @property
    def mutation_weights(self) -> tuple[float, ...]:
        """Weights of the mutation kinds, in the order of evolve.operators.MUTATION_KINDS."""
        return (self.replace_weight, self.operand_weight, self.pointer_weight, self.opcode_weight,
                self.insert_weight, self.delete_weight, self.duplicate_weight, self.transpose_weight,
                self.unroll_weight, self.block_duplicate_weight)

    @property
    def selection_span(self) -> int:
        """Pairs of the training stream after the training pairs that the final selection may use:
        the reported fitness's pairs come after them (evolve.scoring)."""
        return self.final_selection_pairs * (2**self.final_selection_rounds - 1)

    @property
    def racing(self) -> bool:
        """Whether new behaviours are raced: only under fixed noise, and on fewer pairs than all."""
        return 2 <= self.race_pairs < self.training_pairs and (self.training_noise == "fixed" or self.race_resampled)

    @property
    def race_parts(self) -> tuple[int, ...]:
        """The sizes of the consecutive parts of the training pairs a race scores, in order (one
        part, all of them, without racing)."""
        if not self.racing:
            return (self.training_pairs,)
        parts = [self.race_pairs]
        if self.race_doubling:
            while 2 * sum(parts) < self.training_pairs:
                parts.append(sum(parts))
        return (*parts, self.training_pairs - sum(parts))

    @property
    def elite_count(self) -> int:
        return int(round(self.elite_fraction * self.population))

    @property
    def reading_niche_count(self) -> int:
        return int(round(self.reading_niche_fraction * self.population))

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


def _column(values: Callable[[Parameter], Any]) -> GAParams:
    return GAParams(**{p.name: values(p) for p in TABLE})


#: Named GA settings: every value from its column of the table.
GA_SETTINGS: dict[str, GAParams] = {name: _column(lambda p, name=name: p.value(name)) for name in SETTING_NAMES}
CALIBRATED = GA_SETTINGS["calibrated"]
CALIBRATED_V1 = GA_SETTINGS["calibrated-v1"]
RESAMPLED = GA_SETTINGS["resampled"]
RACED = GA_SETTINGS["raced"]
RACED_DUP = GA_SETTINGS["raced-dup"]
RESAMPLED_RACED = GA_SETTINGS["resampled-raced"]
CONFIRMED = GA_SETTINGS["confirmed"]
POLISHED = GA_SETTINGS["polished"]
#: The default setting's parameters (``GAParams()`` equals it).
DEFAULT_GA = GA_SETTINGS[DEFAULT_SETTING]
PAPER_LITERAL = GA_SETTINGS["paper-literal"]

#: What a stored definition's missing fields mean (its own base, not a named setting's).
STORED_BASE = _column(lambda p: p.stored)


def without_removed_levers(mapping: Mapping[str, Any], where: str) -> dict[str, Any]:
    """``mapping`` without the removed levers it holds at their neutral value; a lever used at
    any other value is refused (ConfigError naming it), since this version cannot run it."""
    out = dict(mapping)
    for name, neutral in REMOVED_LEVERS.items():
        if name in out:
            value = out.pop(name)
            if value != neutral:
                raise ConfigError(f"{where}: {name} = {value!r} uses a lever that was removed (it did not earn its "
                                  f"place, docs/calibration.md); only {neutral!r} is understood")
    return out


def build_params(mapping: Mapping[str, Any], where: str, base: GAParams = DEFAULT_GA) -> GAParams:
    """GA parameters from untyped values (a TOML table, ``--set``, a stored definition) on ``base``:
    the one way they are read, so every source reports a mistake the same way (ConfigError
    naming ``where`` and the field)."""
    return build(GAParams, without_removed_levers(mapping, where), where, base)


def stored_params(mapping: Mapping[str, Any], where: str = "stored [ga]") -> GAParams:
    """The GA parameters of a stored definition: its fields on :data:`STORED_BASE`."""
    return build_params(mapping, where, STORED_BASE)


def values_in_settings(name: str) -> str:
    """A field's values across the named settings, for help texts: "300; 120 in paper-literal"."""
    parameter = PARAMETERS[name]
    default = parameter.value(DEFAULT_SETTING)
    others = [f"{_show(parameter.value(s))} in {s}" for s in SETTING_NAMES if parameter.value(s) != default]
    return "; ".join([_show(default), *others])


_FRACTIONS = {1 / n: f"1/{n}" for n in (11, 30, 50, 500)}


def _show(value: Any) -> str:
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return _FRACTIONS.get(value, f"{value:g}")
    return str(value)


def settings_markdown() -> str:
    """The table of docs/evolution.md: every field's value in every named setting, what a stored
    definition without it means, and its meaning."""
    head = "| field | " + " | ".join(SETTING_NAMES) + " | stored, if absent | meaning |"
    rows = [head, "|" + "---|" * (len(SETTING_NAMES) + 3)]
    for p in TABLE:
        cells = []
        for name in SETTING_NAMES:
            shown = _show(p.value(name))
            cells.append(f"**{shown}**" if p.value(name) != p.value(DEFAULT_SETTING) else shown)
        rows.append(f"| `{p.name}` | " + " | ".join(cells) + f" | {_show(p.stored)} | {p.meaning} |")
    return "\n".join(rows) + "\n"
