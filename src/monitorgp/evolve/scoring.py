"""The GA's one way to score genomes: the evaluation seam.

Every genome the GA scores — the initial population, the offspring, the champion's pool, the
final choice — is scored by a :class:`Scorer`. It owns what scoring needs and what it saves:

* the trials: the run's training pairs (with fixed noise, or a fresh draw every few generations)
  and the final selection's pairs, each built once;
* the training reward: the model's fitness, or the shaped one the GA trains on
  (``training_closeness_scale``, ``training_tail_weight``, ``training_tail_slope``), by the model's rule
  (:func:`monitorgp.sim.trial_fitness`);
* the behaviour cache: under unchanged noise a genome that runs the same commands as one already
  scored takes its score instead of being evaluated again;
* the count of what scoring spent: evaluations (one per genome evaluated over a set of trials,
  however it is asked), trials simulated, and the commands they executed (the model's count: the
  cost no machine, and no exact shortcut of the evaluator, changes).

The evaluator is called here and nowhere else in the GA, so this is also the only place its
parallelism enters.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from ..language import GenomeBatch, behaviour_keys
from ..sim import (
    DEFAULT_PARAMS,
    TRAIN_STREAM,
    Condition,
    Evaluation,
    SimParams,
    Trials,
    closeness,
    evaluate,
    stratified,
    trial_fitness,
)
from .archive import Archive, cell_measures, cells_of
from .params import DEFAULT_GA, GAParams
from .polish import POLISH_CHOICE_PAIRS, POLISH_CONFIRMATION_PAIRS
from .state import GAState

#: Training noise of generation g in "resample" mode comes from noise stream RESAMPLE_BASE + g.
RESAMPLE_BASE = 1_000_000
#: In "resample" mode, how many of a generation's best are re-scored on the fixed training trials.
CHAMPION_POOL = 8
#: With GAParams.champion_cache, how many behaviours of the last champion pools keep their score
#: on the fixed training trials: the elite persists, so the pool changes slowly.
CHAMPIONS_KEPT = 4 * CHAMPION_POOL

#: Training trial sets kept by this process, the most recently used last: a run resumed from a
#: checkpoint (every few generations, in whichever worker) scores on the same trials, and drawing
#: them is a noise table of step-budget normals per pair. At most this many sets (about 1 MB each
#: at the default size) are kept.
TRIAL_SETS_KEPT = 16
_trial_sets: OrderedDict[tuple, Trials] = OrderedDict()


def _training_set(condition: Condition, seed: int, pairs: int, sim: SimParams, noise_stream: int | None,
                  strata: tuple[int, ...] = (), same_pairs: Trials | None = None) -> Trials:
    """``condition.trials(seed, pairs, sim, TRAIN_STREAM, noise_stream)``, its starts spread over
    ``strata`` if any are given (sim.stratified), drawn once per process with every reading's error.

    ``same_pairs``: these trials with other noise (the fixed training trials, whose pairs every
    draw of resampled noise shares), so that only the reading errors are drawn."""
    def draw() -> Trials:
        if same_pairs is not None:
            return same_pairs.renoised(noise_stream)
        found = condition.trials(seed, pairs, sim, TRAIN_STREAM, noise_stream=noise_stream)
        if strata:
            found = stratified(found, condition.distance, strata, seed)
        # Drawn in full at once: the run scores thousands of batches on these trials, and a batch
        # with a trial that reads beyond a narrow table is run again (and a race's parts, views
        # of the table, would each be widened apart).
        return found.widened()

    return _kept((condition, seed, pairs, sim, noise_stream, strata), draw)


def _kept(key: tuple, draw: Callable[[], Trials]) -> Trials:
    """The trials kept under ``key`` by this process, drawn by ``draw()`` the first time."""
    found = _trial_sets.get(key)
    if found is None:
        found = _trial_sets[key] = draw()
        while len(_trial_sets) > TRIAL_SETS_KEPT:
            _trial_sets.popitem(last=False)
    else:
        _trial_sets.move_to_end(key)
    return found


class Scored(NamedTuple):
    """What the GA keeps of each scored genome, one row per genome."""

    fitness: np.ndarray  # training fitness
    reading_driven: np.ndarray  # share of trials moved by a reading (GAState.reading_driven)
    cells: np.ndarray  # behaviour cell (evolve.archive)
    draws: np.ndarray  # draws of training noise the fitness averages (GAParams.fitness_memory; else 1)

    def rows(self, index) -> Scored:
        return Scored(*(v[index] for v in self))


def _scored(fitness: np.ndarray, measures: np.ndarray) -> Scored:
    """What the GA keeps of genomes scored once on one set of trials, from their measures."""
    return _scored_from(fitness, cell_measures(measures))


def _scored_from(fitness: np.ndarray, looks: np.ndarray) -> Scored:
    """:func:`_scored` from the measures' :func:`~monitorgp.evolve.archive.cell_measures`."""
    return Scored(fitness, (looks[..., 2] > 0).mean(axis=1), cells_of(looks), np.ones(len(fitness), dtype=np.int64))


def _draws(state: GAState) -> np.ndarray:
    """Draws each member's fitness averages (all 1 in a state that keeps no memory)."""
    return state.draws if state.draws is not None else np.ones(len(state.fitness), dtype=np.int64)


def _beats(difference: np.ndarray) -> bool:
    """Whether per-pair differences show a gain: their mean above two standard errors."""
    return bool(difference.mean() > 2.0 * difference.std(ddof=1) / np.sqrt(len(difference)))


class Spent(NamedTuple):
    """What scoring spent: genomes evaluated, trials simulated, commands those trials executed."""

    evaluations: int
    trials: int
    commands: int


class Offspring(NamedTuple):
    """The next population as bred from the last one, before it is scored."""

    sources: np.ndarray  # for each member, the index in the last population it was copied from
    commands: np.ndarray
    pointers: np.ndarray
    varied: np.ndarray  # which members crossover or mutation changed (or came from the archive)


@dataclass
class Scorer:
    """Scores genomes for one run (condition, seed, parameters); counts every evaluation."""

    condition: Condition
    seed: int
    params: GAParams = DEFAULT_GA
    sim: SimParams = DEFAULT_PARAMS
    threads: int | None = None
    evaluations: int = 0  # genomes evaluated so far, each over the trials it was scored on
    trials: int = 0  # trials simulated so far: each evaluation's genomes × its trials (the cost no machine changes)
    commands: int = 0  # commands those trials executed (the model's count, whatever the evaluator skips)
    _fixed: Trials | None = field(default=None, repr=False)
    _drawn: tuple[int, Trials] | None = field(default=None, repr=False)  # (draw, its trials): resampled noise
    _race: tuple[Trials, tuple[Trials, ...]] | None = field(default=None, repr=False)  # racing: the trials, their parts
    # (generation, behaviour keys of its population): carried from one generation to the next, so
    # only the varied genomes' keys are computed; rebuilt from the state after a resume.
    _keys: tuple[int, list[bytes]] | None = field(default=None, repr=False)
    _confirmation: Trials | None = field(default=None, repr=False)
    _polish: Trials | None = field(default=None, repr=False)  # polishing's pairs, built once (each candidate scores on them)

    # ------------------------------------------------------------------------- trials

    def fixed_trials(self) -> Trials:
        """The run's training pairs with its fixed noise (noise stream 0)."""
        if self._fixed is None:
            self._fixed = _training_set(self.condition, self.seed, self.params.training_pairs, self.sim, None,
                                        self._strata())
        return self._fixed

    def training_trials(self, generation: int) -> Trials:
        """The trials generation ``generation`` is scored on."""
        if self.params.training_noise == "fixed":
            return self.fixed_trials()
        draw = generation - generation % self.params.resample_interval
        if self._drawn is None or self._drawn[0] != draw:
            self._drawn = (draw, _training_set(self.condition, self.seed, self.params.training_pairs, self.sim,
                                               RESAMPLE_BASE + draw, self._strata(), self.fixed_trials()))
        return self._drawn[1]

    def _strata(self) -> tuple[int, ...]:
        """The groups the training starts are spread over (none: i.i.d.): with racing, each part a
        race scores, so that the first pairs cover the range as the whole does."""
        p = self.params
        if not p.training_strata:
            return ()
        return p.race_parts

    def race_trials(self, generation: int = 0) -> tuple[Trials, ...]:
        """Racing's parts of generation ``generation``'s training trials, consecutive, of the sizes
        GAParams.race_parts gives (views of :meth:`training_trials`)."""
        whole = self.training_trials(generation)
        if self._race is None or self._race[0] is not whole:
            bounds = np.cumsum((0, *self.params.race_parts)).tolist()
            self._race = (whole, tuple(whole.rows(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)))
        return self._race[1]

    def fresh_noise(self, generation: int) -> bool:
        """Whether generation ``generation`` is scored on other noise than the one before it."""
        return self.params.training_noise == "resample" and generation % self.params.resample_interval == 0

    def selection_trials(self, round_: int = 0) -> Trials:
        """The final selection's pairs of the training stream in round ``round_``.

        Round 0: after the training pairs if they must be unseen, else beginning with them.
        Round r > 0 (successive halving): the next final_selection_pairs · 2^r pairs after
        round r − 1's, so no pair is scored twice and all lie within GAParams.selection_span of
        the training pairs' end (the reported fitness's pairs begin after it).
        """
        p = self.params
        base = p.training_pairs if p.final_selection_unseen else 0
        first_round = p.final_selection_pairs if p.final_selection_unseen else max(p.final_selection_pairs,
                                                                                    p.training_pairs)
        if round_ == 0:
            return self.condition.trials(self.seed, first_round, self.sim, first=base)
        block = p.final_selection_pairs * 2**round_
        first = base + first_round + p.final_selection_pairs * (2**round_ - 2)
        return self.condition.trials(self.seed, block, self.sim, first=first)

    def report_trials(self) -> Trials:
        """The reported fitness's pairs: of the training stream, after the training pairs and the
        final selection's, so that neither the search nor the final choice saw them."""
        p = self.params
        return self.condition.trials(self.seed, p.report_pairs, self.sim,
                                     first=p.training_pairs + p.selection_span)

    def confirmation_trials(self) -> Trials:
        """GAParams.confirmation_pairs pairs of the training stream after the report's, which only
        the confirmation of a new best scores on."""
        p = self.params
        if self._confirmation is None:
            first = p.training_pairs + p.selection_span + p.report_pairs
            # Kept with the training sets: a run resumed at every checkpoint would draw them again.
            self._confirmation = _kept(
                ("confirmation", self.condition, self.seed, p.confirmation_pairs, self.sim, first),
                lambda: self.condition.trials(self.seed, p.confirmation_pairs, self.sim, first=first).widened())
        return self._confirmation

    def _polish_base(self) -> int:
        """Where polishing's pairs begin in the training stream: after the confirmation's."""
        p = self.params
        return p.training_pairs + p.selection_span + p.report_pairs + p.confirmation_pairs

    def polish_trials(self) -> Trials:
        """GAParams.polish_pairs pairs of the training stream after every other use of it: the
        pairs polishing (evolve.polish) scores each step's neighbours on."""
        if self._polish is None:
            self._polish = self.condition.trials(self.seed, self.params.polish_pairs, self.sim,
                                                 first=self._polish_base())
        return self._polish

    def polish_choice_trials(self) -> Trials:
        """POLISH_CHOICE_PAIRS pairs after the polishing pairs, on which the best of several
        polished candidates is chosen."""
        return self.condition.trials(self.seed, POLISH_CHOICE_PAIRS, self.sim,
                                     first=self._polish_base() + self.params.polish_pairs)

    def polish_confirms(self, challenger: tuple[np.ndarray, np.ndarray], incumbent: tuple[np.ndarray, np.ndarray],
                        block: int) -> bool:
        """Whether the challenger beats the incumbent by more than two standard errors of their
        per-pair difference, by the model's fitness, on the ``block``-th set of
        POLISH_CONFIRMATION_PAIRS pairs after the choice's (each try of polishing its own)."""
        first = (self._polish_base() + self.params.polish_pairs + POLISH_CHOICE_PAIRS
                 + block * POLISH_CONFIRMATION_PAIRS)
        trials = self.condition.trials(self.seed, POLISH_CONFIRMATION_PAIRS, self.sim, first=first)
        result = self._evaluate(np.stack([challenger[0], incumbent[0]]), np.stack([challenger[1], incumbent[1]]),
                                trials, self.sim)
        fitness = result.measure("fitness")
        return _beats(fitness[0] - fitness[1])

    # ------------------------------------------------------------------------- accounting

    def mark(self) -> Spent:
        """What was spent so far: what :meth:`since` counts from."""
        return Spent(self.evaluations, self.trials, self.commands)

    def since(self, mark: Spent) -> Spent:
        """What was spent since ``mark``."""
        return Spent(self.evaluations - mark.evaluations, self.trials - mark.trials, self.commands - mark.commands)

    # ------------------------------------------------------------------------- scoring

    @property
    def training_sim(self) -> SimParams:
        """The model the evaluator runs for training: with the flatter reward everywhere the
        evaluator computes it; with a shaped tail it runs the model and :meth:`reward` reshapes."""
        scale = self.params.training_closeness_scale
        if scale is None or self._shaped:
            return self.sim
        return replace(self.sim, closeness_scale=scale)

    def sim_at(self, generation: int) -> SimParams:
        """The model the evaluator runs for generation ``generation``'s training scores."""
        return self.sim if self.unshaped(generation) else self.training_sim

    @property
    def shaping_ends(self) -> int | None:
        """The generation from which the search trains on the model's fitness (GAParams.shaping_generations):
        the first at or after it whose noise is fresh; None: shaping (if any) lasts the whole run."""
        p = self.params
        if p.shaping_generations == 0 or (not self._shaped and p.training_closeness_scale is None):
            return None
        if p.training_noise == "resample":
            return -(-p.shaping_generations // p.resample_interval) * p.resample_interval
        return p.shaping_generations

    def unshaped(self, generation: int) -> bool:
        """Whether generation ``generation`` trains on the model's fitness although shaping is set."""
        ends = self.shaping_ends
        return ends is not None and generation >= ends

    @property
    def _shaped(self) -> bool:
        """Whether :meth:`reward` reshapes the model's closeness (a tail) rather than taking the
        evaluator's fitness as it is."""
        p = self.params
        return p.training_tail_slope > 0 or (p.training_tail_weight > 0 and p.training_closeness_scale is not None)

    def _evaluate(self, commands: np.ndarray, pointers: np.ndarray, trials: Trials, sim: SimParams) -> Evaluation:
        """The one call of the evaluator, and the one place what it spends is counted."""
        result = evaluate(GenomeBatch.uniform(commands, pointers), trials, sim, self.threads)
        self.evaluations += len(commands)
        self.trials += len(commands) * len(trials)
        self.commands += result.executed_commands
        return result

    def reward(self, result: Evaluation, generation: int = 0) -> np.ndarray:
        """Each genome's training fitness in generation ``generation`` from its evaluation under
        :meth:`sim_at` that generation."""
        if not self._shaped or self.unshaped(generation):
            return result.fitness
        return self.trial_rewards(result, generation).mean(axis=1)

    def trial_rewards(self, result: Evaluation, generation: int = 0) -> np.ndarray:
        """(genomes, trials): the training fitness of every trial of ``result`` in generation ``generation``."""
        if not self._shaped or self.unshaped(generation):
            return result.measure("fitness")
        p = self.params
        distance = result.measure("final_distance")
        model = closeness(distance, self.sim.closeness_scale)
        shaped = model
        if p.training_tail_weight > 0 and p.training_closeness_scale is not None:
            shaped = np.maximum(model, p.training_tail_weight * closeness(distance, p.training_closeness_scale))
        if p.training_tail_slope > 0:
            join = p.training_tail_join
            line = closeness(join, self.sim.closeness_scale) - p.training_tail_slope * (distance - join)
            # Beyond the join the model's closeness is left out (the line may fall below zero):
            # there it is too flat for a step nearer to pay its energy.
            beyond = line if shaped is model else np.maximum(shaped, line)
            shaped = np.where(distance <= join, np.maximum(shaped, line), beyond)
        return trial_fitness(distance, result.measure("energy"), result.measure("hits"), self.sim, shaped)

    def training_fitness(self, commands: np.ndarray, pointers: np.ndarray, trials: Trials,
                         generation: int = 0) -> np.ndarray:
        return self.reward(self._evaluate(commands, pointers, trials, self.sim_at(generation)), generation)

    def model_fitness(self, commands: np.ndarray, pointers: np.ndarray, trials: Trials) -> np.ndarray:
        """The model's own fitness (docs/spec.md §5), as the retest judges: no shaping."""
        return self.model_evaluation(commands, pointers, trials).fitness

    def model_evaluation(self, commands: np.ndarray, pointers: np.ndarray, trials: Trials) -> Evaluation:
        """:meth:`model_fitness` with every measure of every trial."""
        return self._evaluate(commands, pointers, trials, self.sim)

    def population(self, commands: np.ndarray, pointers: np.ndarray, generation: int) -> Scored:
        """Every genome of a population scored on generation ``generation``'s trials."""
        result = self._evaluate(commands, pointers, self.training_trials(generation), self.sim_at(generation))
        return _scored(self.reward(result, generation), result.measures)

    def raced(self, commands: np.ndarray, pointers: np.ndarray, cutoff: float, generation: int = 0) -> Scored:
        """New behaviours scored by racing on generation ``generation``'s trials: all on the first
        ``race_pairs``, and on the next part (the rest, or with ``race_doubling`` as many again)
        only those whose mean so far plus two standard errors reaches ``cutoff``, the elite's worst
        fitness, and so on to the last part. A genome that goes all the way is scored on every
        training pair, as without racing; one that drops out keeps its mean on the pairs it met,
        which is enough for the tournaments it loses."""
        parts = self.race_trials(generation)
        count = len(commands)
        scored = Scored(np.empty(count), np.empty(count), np.empty(count, dtype=np.int64),
                        np.ones(count, dtype=np.int64))
        alive = go_on = np.arange(count)
        for k, part in enumerate(parts):
            result = self._evaluate(commands[alive], pointers[alive], part, self.sim_at(generation))
            # Only what the score and the cell are read from is carried from part to part.
            if k == 0:
                rewards, looks = self.trial_rewards(result, generation), cell_measures(result.measures)
            else:
                rewards = np.concatenate([rewards[go_on], self.trial_rewards(result, generation)], axis=1)
                looks = np.concatenate([looks[go_on], cell_measures(result.measures)], axis=1)
            mean = rewards.mean(axis=1)
            last = k == len(parts) - 1
            if not last:
                error = rewards.std(axis=1, ddof=1) / np.sqrt(rewards.shape[1])
                go_on = np.flatnonzero(mean + 2.0 * error >= cutoff)
            # A genome's score and cell are those of every pair it met: written once it stops.
            if last:
                done = np.arange(len(alive))
            else:
                stops = np.ones(len(alive), dtype=bool)
                stops[go_on] = False
                done = np.flatnonzero(stops)
            if done.size:
                for values, new in zip(scored, _scored_from(mean[done], looks[done]), strict=True):
                    values[alive[done]] = new
            if last or not go_on.size:
                break
            alive = alive[go_on]
        return scored

    def offspring(self, parents: GAState, offspring: Offspring, generation: int) -> Scored:
        """The next population scored, evaluating only what is new.

        On fresh noise everyone is evaluated. Otherwise a genome's score has not changed since
        the last generation: elites and unvaried copies keep their parent's, and so does a
        varied genome that runs the same commands as one of the last generation (a change in
        dead code) or as another new one: one genome per new behaviour is evaluated.
        """
        if self.fresh_noise(generation) or generation == self.shaping_ends:
            # Nothing scored before counts on new noise (or once the reward is the model's); but
            # within the generation every genome meets the same trials, so each behaviour is
            # still evaluated once.
            keys = self.keys_of(offspring.commands, offspring.pointers)
            self._keys = (generation, keys)
            if self.params.racing:
                scored = self._raced_afresh(offspring, keys, generation)
            else:
                scored = self._distinct(offspring.commands, offspring.pointers, keys, generation)
            remember = self.params.fitness_memory and generation != self.shaping_ends
            return self._remembered(parents, offspring, scored) if remember else scored
        last = Scored(parents.fitness, parents.reading_driven, parents.cells, _draws(parents))
        scored = last.rows(offspring.sources)
        old_keys = self._population_keys(parents)
        keys = [old_keys[i] for i in offspring.sources.tolist()]
        varied = np.flatnonzero(offspring.varied).tolist()
        new_keys = self.keys_of(offspring.commands[varied], offspring.pointers[varied])
        known = {key: i for i, key in enumerate(old_keys)}
        copies, originals, first, targets, slots = [], [], [], [], []
        fresh: dict[bytes, int] = {}  # new behaviour -> its place in `first`
        for i, key in zip(varied, new_keys, strict=True):
            keys[i] = key
            if key in known:
                copies.append(i)
                originals.append(known[key])
                continue
            if key not in fresh:
                fresh[key] = len(first)
                first.append(i)
            targets.append(i)
            slots.append(fresh[key])
        for values, before in zip(scored, last, strict=True):
            values[copies] = before[originals]
        if first:
            computed = (self.raced(offspring.commands[first], offspring.pointers[first], self._elite_cutoff(parents),
                                   generation)
                        if self.params.racing else
                        self.population(offspring.commands[first], offspring.pointers[first], generation))
            for values, new in zip(scored, computed, strict=True):
                values[targets] = new[slots]
        self._keys = (generation, keys)
        return scored

    def _raced_afresh(self, offspring: Offspring, keys: list[bytes], generation: int) -> Scored:
        """A generation on a fresh draw of noise, raced: the survivors (the genomes copied
        unvaried, the elite among them) are scored on the whole draw first, and the elite's worst
        fitness among them there is the cut the new behaviours are raced against, on the same draw.
        A new genome that behaves as a survivor takes its score."""
        commands, pointers = offspring.commands, offspring.pointers
        kept = np.flatnonzero(~offspring.varied)
        order: dict[bytes, int] = {}  # behaviour -> the first genome of it (survivors first)
        for i in [*kept.tolist(), *np.flatnonzero(offspring.varied).tolist()]:
            order.setdefault(keys[i], i)
        survivors = sorted({order[keys[i]] for i in kept.tolist()})
        newcomers = sorted(set(order.values()) - set(survivors))
        first = survivors + newcomers
        parts = []
        if survivors:
            parts.append(self.population(commands[survivors], pointers[survivors], generation))
            best = np.sort(parts[0].fitness)
            cutoff = float(best[-min(len(best), max(1, self.params.elite_count))])
        else:
            cutoff = -np.inf
        if newcomers:
            parts.append(self.raced(commands[newcomers], pointers[newcomers], cutoff, generation))
        computed = Scored(*(np.concatenate(column) for column in zip(*parts, strict=True)))
        slot = {keys[i]: k for k, i in enumerate(first)}
        return computed.rows(np.array([slot[key] for key in keys]))

    def confirms(self, challenger: tuple[np.ndarray, np.ndarray], incumbent: tuple[np.ndarray, np.ndarray],
                 generation: int) -> bool:
        """Whether the challenger (commands, pointers) beats the incumbent on the confirmation
        pairs by more than two standard errors of their per-pair difference, by the training
        reward of generation ``generation`` (both scored there, in one call)."""
        result = self._evaluate(np.stack([challenger[0], incumbent[0]]), np.stack([challenger[1], incumbent[1]]),
                                self.confirmation_trials(), self.sim_at(generation))
        rewards = self.trial_rewards(result, generation)
        return _beats(rewards[0] - rewards[1])

    def model_reward_from(self, state: GAState, generation: int) -> GAState:
        """``state`` as the search keeps it once it trains on the model's fitness, from generation
        ``generation`` (:attr:`shaping_ends`) on: the best so far rescored on the fixed training
        trials and the archive on the generation's draw, both by the model's fitness, and the
        champion cache, whose scores were shaped, emptied."""
        best = self.training_fitness(state.best_commands[None], state.best_pointers[None], self.fixed_trials(),
                                     generation)
        archive = state.archive
        return replace(state, best_fitness=float(best[0]),
                       archive_fitness=None if archive is None else self.archive_on_draw(archive, generation),
                       champion_commands=None, champion_pointers=None, champion_fitness=None,
                       rejected_commands=None, rejected_pointers=None)

    def archive_on_draw(self, archive: Archive, generation: int, offspring: Offspring | None = None,
                        scored: Scored | None = None) -> np.ndarray:
        """The archive's fitness with each member rescored on generation ``generation``'s whole
        draw (empty cells stay −inf): what a newcomer scored on that draw is compared with.

        Given the generation's ``offspring`` and their ``scored`` values, a member that behaves
        as a survivor (copied unvaried, so scored on the whole draw) takes its score: the number
        it would get, for no evaluation."""
        fitness = archive.fitness.copy()
        filled = archive.filled
        if not len(filled):
            return fitness
        known: dict[bytes, float] = {}
        if (offspring is not None and scored is not None and not self.params.fitness_memory
                and self._keys is not None and self._keys[0] == generation):
            keys = self._keys[1]
            for i in np.flatnonzero(~offspring.varied).tolist():
                known.setdefault(keys[i], float(scored.fitness[i]))
        member_keys = self.keys_of(archive.commands[filled], archive.pointers[filled])
        values = np.array([known.get(key, np.nan) for key in member_keys])
        missing = [k for k, key in enumerate(member_keys) if key not in known]
        if missing:
            rows = filled[missing]
            values[missing] = self.population(archive.commands[rows], archive.pointers[rows], generation).fitness
        fitness[filled] = values
        return fitness

    def _elite_cutoff(self, parents: GAState) -> float:
        """The worst fitness in the last generation's elite: what a new genome must reach to matter."""
        return float(np.sort(parents.fitness)[-max(1, self.params.elite_count)])

    @staticmethod
    def _remembered(parents: GAState, offspring: Offspring, scored: Scored) -> Scored:
        """With fitness memory: an unchanged survivor's fitness on fresh noise is the mean of every
        draw it has met, so a genome that one lucky draw carried into the elite is found out by the
        next ones, at no extra evaluation (its new score is needed anyway)."""
        kept = np.flatnonzero(~offspring.varied)
        source = offspring.sources[kept]
        before = _draws(parents)[source]
        scored.fitness[kept] = (parents.fitness[source] * before + scored.fitness[kept]) / (before + 1)
        scored.draws[kept] = before + 1
        return scored

    def _distinct(self, commands: np.ndarray, pointers: np.ndarray, keys: list[bytes], generation: int) -> Scored:
        """Every genome scored on generation ``generation``'s trials, one evaluation per behaviour."""
        slot_of: dict[bytes, int] = {}  # behaviour -> its row among the evaluated
        representatives, slots = [], []
        for i, key in enumerate(keys):
            if key not in slot_of:
                slot_of[key] = len(representatives)
                representatives.append(i)
            slots.append(slot_of[key])
        computed = self.population(commands[representatives], pointers[representatives], generation)
        return computed.rows(np.array(slots))

    def _population_keys(self, state: GAState) -> list[bytes]:
        if self._keys is None or self._keys[0] != state.generation:
            self._keys = (state.generation, self.keys_of(state.commands, state.pointers))
        return self._keys[1]

    def keys_of(self, commands: np.ndarray, pointers: np.ndarray) -> list[bytes]:
        """Keys equal exactly for genomes that run the same commands (language.behaviour_keys)."""
        return behaviour_keys(GenomeBatch.uniform(commands, pointers), self.sim.language)

    def champion(self, commands: np.ndarray, pointers: np.ndarray, fitness: np.ndarray,
                 known: GAState | None = None, generation: int = 0) -> Champion:
        """A generation's best individual, its training fitness, and the champion cache after it.

        Under fixed noise that is the best of ``fitness``. When the noise is resampled, the best
        of one generation's draw is partly luck (the winner's curse); so the CHAMPION_POOL best
        of the draw are scored on the run's fixed training trials (noise stream 0) and the best
        there is the champion: "training fitness" always means fitness on the fixed trials.
        With GAParams.champion_cache a pool member that behaves as one of ``known``'s cache takes
        its score from there (the evaluator is pure: the same number it would compute), so only
        new behaviours are scored.
        """
        if self.params.training_noise == "fixed":
            best = int(np.argmax(fitness))
            return Champion(best, float(fitness[best]), {})
        pool = np.argsort(-fitness, kind="stable")[:CHAMPION_POOL]
        if not self.params.champion_cache:
            fixed = self.training_fitness(commands[pool], pointers[pool], self.fixed_trials(), generation)
            best = int(np.argmax(fixed))
            return Champion(int(pool[best]), float(fixed[best]), {})
        cached = self._champion_cache(known)
        keys = self.keys_of(commands[pool], pointers[pool])
        new: dict[bytes, int] = {}  # behaviour not in the cache -> its first pool member
        for k, key in enumerate(keys):
            if key not in cached and key not in new:
                new[key] = k
        if new:
            rows = pool[list(new.values())]
            scores = self.training_fitness(commands[rows], pointers[rows], self.fixed_trials(), generation)
            for key, row, score in zip(new, rows.tolist(), scores.tolist(), strict=True):
                cached[key] = (commands[row], pointers[row], score)
        fixed = np.array([cached[key][2] for key in keys])
        best = int(np.argmax(fixed))
        # The pool's behaviours first, then the older ones, as many as are kept.
        in_pool = dict.fromkeys(keys)
        order = list(in_pool) + [key for key in cached if key not in in_pool]
        kept = [cached[key] for key in order[:CHAMPIONS_KEPT]]
        fields = {"champion_commands": np.stack([c for c, _, _ in kept]),
                  "champion_pointers": np.stack([p for _, p, _ in kept]),
                  "champion_fitness": np.array([f for _, _, f in kept], dtype=float)}
        return Champion(int(pool[best]), float(fixed[best]), fields)

    def _champion_cache(self, state: GAState | None) -> dict[bytes, tuple[np.ndarray, np.ndarray, float]]:
        """Behaviour -> (commands, pointers, fixed-trial fitness) of a state's champion cache, in order."""
        if state is None or state.champion_fitness is None:
            return {}
        keys = self.keys_of(state.champion_commands, state.champion_pointers)
        return {key: (c, p, f) for key, c, p, f in zip(keys, state.champion_commands, state.champion_pointers,
                                                       state.champion_fitness.tolist(), strict=True)}


class Champion(NamedTuple):
    """A generation's best individual and what the champion cache holds after it."""

    index: int  # in the population
    fitness: float  # training fitness (on the fixed trials)
    cache: dict  # the GAState fields of the champion cache (empty when none is kept)
