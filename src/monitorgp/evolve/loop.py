"""The generation loop.

    state = initial_state(...)            # random population, evaluated
    while not finished(state):
        state = next_generation(state)    # elites + selected, varied, evaluated offspring

Everything random flows from the run seed: the initial population from
``SeedSequence([seed, GA, 0])``, generation g's selection and variation from
``SeedSequence([seed, GA, g])``, the training pairs from the run seed's training stream. So a
state saved after any generation continues exactly as the uninterrupted run would, and the
evaluator (pure, thread-count independent) is the only place parallelism enters.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from ..language import Genome, GenomeBatch, behaviour_keys
from ..sim import DEFAULT_PARAMS, TRAIN_STREAM, Condition, SimParams, Trials, evaluate
from .archive import Archive, behaviour_cells
from .operators import crossover, initial_population, lexicase, mutate, tournament
from .params import CALIBRATED, GAParams
from .state import GAState, LogRow

_GA_DOMAIN = 3
#: Training noise of generation g in "resample" mode comes from noise stream RESAMPLE_BASE + g.
RESAMPLE_BASE = 1_000_000
#: In "resample" mode, how many of a generation's best are re-scored on the fixed training trials.
CHAMPION_POOL = 8

Evaluator = Callable[[GenomeBatch, Trials], np.ndarray]


class Scored(NamedTuple):
    """What the GA keeps of each evaluated genome, one row per genome."""

    fitness: np.ndarray  # training fitness
    reading_driven: np.ndarray  # share of trials moved by a reading (GAState.reading_driven)
    cells: np.ndarray  # behaviour cell (evolve.archive)
    cases: np.ndarray | None  # training reward per trial, for lexicase selection (None: not kept)

    def rows(self, index) -> Scored:
        return Scored(*(None if v is None else v[index] for v in self))


def generation_rng(seed: int, generation: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), _GA_DOMAIN, generation]))


@dataclass
class Problem:
    """What a run optimises: the condition, its training pairs, and how to evaluate."""

    condition: Condition
    seed: int
    params: GAParams = CALIBRATED
    sim: SimParams = DEFAULT_PARAMS
    threads: int | None = None
    _fixed: Trials | None = field(default=None, repr=False)
    _drawn: tuple[int, Trials] | None = field(default=None, repr=False)  # (draw, its trials), resampled noise
    # (generation, behaviour keys of its population): carried from one generation to the next,
    # so only the varied genomes' keys are computed; rebuilt from the state after a resume.
    _keys: tuple[int, list[bytes]] | None = field(default=None, repr=False)

    def population_keys(self, state: GAState) -> list[bytes]:
        if self._keys is None or self._keys[0] != state.generation:
            self._keys = (state.generation, behaviour_keys_of(state.commands, state.pointers, self.sim.language))
        return self._keys[1]

    def training_trials(self, generation: int) -> Trials:
        """The trials generation ``generation`` is scored on (built once per draw)."""
        if self.params.training_noise == "resample":
            draw = generation - generation % self.params.resample_interval
            if self._drawn is None or self._drawn[0] != draw:
                self._drawn = (draw, self.condition.trials(self.seed, self.params.training_pairs, self.sim,
                                                           TRAIN_STREAM, noise_stream=RESAMPLE_BASE + draw))
            return self._drawn[1]
        return self.fixed_trials()

    def fresh_noise(self, generation: int) -> bool:
        """Whether generation ``generation`` is scored on other noise than the one before it."""
        return self.params.training_noise == "resample" and generation % self.params.resample_interval == 0

    def fixed_trials(self) -> Trials:
        """The run's training pairs with its fixed noise (noise stream 0), built once."""
        if self._fixed is None:
            self._fixed = self.condition.trials(self.seed, self.params.training_pairs, self.sim)
        return self._fixed

    @property
    def training_sim(self) -> SimParams:
        """The model as training sees it (a shaped closeness scale, if the GA asks for one)."""
        return self.sim_of(shaped=True)

    def sim_of(self, shaped: bool) -> SimParams:
        """The model as training sees it while shaping lasts (``shaped``) or after it ended.
        With a shaped tail the evaluator runs the model itself and :meth:`score` reshapes."""
        scale = self.params.training_closeness_scale
        if scale is None or not shaped or self.params.training_tail_weight > 0:
            return self.sim
        return replace(self.sim, closeness_scale=scale)

    def score(self, batch: GenomeBatch, trials: Trials, shaped: bool):
        """(training fitness, evaluation) of each genome of ``batch`` on ``trials``."""
        fitness, _, result = self._scores(batch, trials, shaped)
        return fitness, result

    def _scores(self, batch: GenomeBatch, trials: Trials, shaped: bool):
        """(training fitness, training reward per trial, evaluation) of each genome."""
        result = evaluate(batch, trials, self.sim_of(shaped), self.threads)
        weight, scale = self.params.training_tail_weight, self.params.training_closeness_scale
        if not shaped or weight == 0 or scale is None:
            return result.fitness, result.measure("fitness"), result
        sim = self.sim
        distance = result.measure("final_distance")
        closeness = np.maximum(np.exp(-distance / sim.closeness_scale), weight * np.exp(-distance / scale))
        trial = (sim.base_reward + sim.closeness_reward * closeness - result.measure("energy")
                 - sim.hit_penalty * result.measure("hits"))
        return trial.mean(axis=1), trial, result

    def fitness(self, commands: np.ndarray, pointers: np.ndarray, generation: int, shaped: bool = True) -> Scored:
        """Each genome's training fitness and what else the GA keeps of it (:class:`Scored`)."""
        fitness, trial, result = self._scores(GenomeBatch.uniform(commands, pointers),
                                              self.training_trials(generation), shaped)
        return Scored(fitness, (result.measure("pr_distance") > 0).mean(axis=1), behaviour_cells(result.measures),
                      np.ascontiguousarray(trial) if self.params.selection == "lexicase" else None)

    def champion(self, commands: np.ndarray, pointers: np.ndarray, fitness: np.ndarray,
                 shaped: bool = True) -> tuple[int, float, int]:
        """(index, training fitness, evaluations) of the generation's best individual.

        Under fixed noise that is the best of ``fitness``. When the noise is resampled, the best
        of one generation's draw is partly luck (the winner's curse); so the CHAMPION_POOL best
        of the draw are scored on the run's fixed training trials (noise stream 0) and the best
        there is the champion: "training fitness" always means fitness on the fixed trials.
        """
        if self.params.training_noise == "fixed":
            best = int(np.argmax(fitness))
            return best, float(fitness[best]), 0
        pool = np.argsort(-fitness, kind="stable")[:CHAMPION_POOL]
        fixed, _ = self.score(GenomeBatch.uniform(commands[pool], pointers[pool]), self.fixed_trials(), shaped)
        best = int(np.argmax(fixed))
        return int(pool[best]), float(fixed[best]), len(pool)


def _row(state: GAState, params: GAParams, evaluated: int, seconds: float, stagnation_before: int) -> LogRow:
    mutation_rate, crossover_rate = params.rates(stagnation_before)
    return LogRow(
        generation=state.generation,
        best=float(state.fitness.max()),
        mean=float(state.fitness.mean()),
        median=float(np.median(state.fitness)),
        best_so_far=state.best_fitness,
        mutation_rate=mutation_rate,
        crossover_rate=crossover_rate,
        evaluations=evaluated,
        total_evaluations=state.evaluations,
        stagnation=state.stagnation,
        seconds=seconds,
    )


def initial_state(problem: Problem) -> tuple[GAState, LogRow]:
    started = time.perf_counter()
    p = problem.params
    rng = generation_rng(problem.seed, 0)
    commands, pointers = initial_population(rng, p.population, p.genome_length,
                                            problem.sim.language, p.command_distribution)
    scored = problem.fitness(commands, pointers, 0)
    fitness = scored.fitness
    best, best_fitness, extra = problem.champion(commands, pointers, fitness)
    state = GAState(
        generation=0, commands=commands, pointers=pointers, fitness=fitness,
        best_commands=commands[best].copy(), best_pointers=pointers[best].copy(),
        best_fitness=best_fitness, best_generation=0, stagnation=0,
        evaluations=len(fitness) + extra, reading_driven=scored.reading_driven, case_scores=scored.cases,
        **_archive_fields(p, None, commands, pointers, fitness, scored.cells),
    )
    return state, _row(state, p, len(fitness) + extra, time.perf_counter() - started, 0)


def _archive_fields(params: GAParams, archive: Archive | None, commands, pointers, fitness, cells) -> dict:
    """GAState fields of the behaviour cells and the archive, updated with a population (if given)."""
    if params.archive_share == 0:
        return {"cells": cells} if cells is not None else {}
    if archive is None:
        archive = Archive.empty(params.genome_length)
    if commands is not None:
        archive = archive.update(commands, pointers, fitness, cells)
    out = {"archive_commands": archive.commands, "archive_pointers": archive.pointers,
           "archive_fitness": archive.fitness}
    if cells is not None:
        out["cells"] = cells
    return out


def survivors(params: GAParams, fitness: np.ndarray, reading_driven: np.ndarray) -> np.ndarray:
    """Indices of the individuals of one island (or of the whole population, with one island)
    copied unchanged into the next generation.

    The elite (the best by fitness) and, if the GA keeps a reading niche, the best of the other
    genomes that move by a range reading on at least half the training trials.
    """
    order = np.argsort(-fitness, kind="stable")
    elites = order[: params.elite_count]
    if params.reading_niche_count == 0:
        return elites
    rest = order[params.elite_count :]
    niche = rest[reading_driven[rest] >= 0.5][: params.reading_niche_count]
    return np.concatenate([elites, niche])


def breed(problem: Problem, state: GAState,
          rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sources, offspring commands, offspring pointers, varied) of the next generation, island by island.

    The next population is, island after island, that island's survivors then its offspring:
    tournament (or lexicase) winners of the island (and, with an archive, copies of archive members drawn
    after them), crossed over among themselves and mutated. ``sources``
    gives, for each member of the next population, the index in ``state`` it was copied from
    (before variation); ``varied`` which offspring crossover or mutation changed.
    """
    p = problem.params
    mutation_rate, crossover_rate = p.rates(state.stagnation)
    size = p.island_size
    archive = state.archive
    sources, commands, pointers, varied = [], [], [], []
    for island in range(p.islands):
        offset = island * size
        fitness = state.fitness[offset : offset + size]
        kept = offset + survivors(p, fitness, state.reading_driven[offset : offset + size])
        offspring = size - len(kept)
        from_archive = int(round(p.archive_share * offspring)) if archive is not None else 0
        if p.selection == "lexicase":
            parents = offset + lexicase(rng, state.case_scores[offset : offset + size], offspring - from_archive)
        else:
            parents = offset + tournament(rng, fitness, offspring - from_archive, p.tournament_size)
        children = state.commands[parents].copy()
        children_pointers = state.pointers[parents].copy()
        if from_archive:
            # Offspring of archive members count as varied (source 0 is a placeholder), so they
            # are keyed and scored like any new genome.
            drawn = archive.draw(rng, from_archive)
            children = np.concatenate([children, archive.commands[drawn]])
            children_pointers = np.concatenate([children_pointers, archive.pointers[drawn]])
            parents = np.concatenate([parents, np.zeros(from_archive, dtype=parents.dtype)])
        changed = crossover(rng, children, crossover_rate)
        changed |= mutate(rng, children, children_pointers, mutation_rate, p.mutation_weights, problem.sim.language,
                          p.command_distribution)
        if from_archive:
            changed[offspring - from_archive :] = True
        sources += [kept, parents]
        commands += [state.commands[kept], children]
        pointers += [state.pointers[kept], children_pointers]
        varied += [np.zeros(len(kept), dtype=bool), changed]
    return np.concatenate(sources), np.concatenate(commands), np.concatenate(pointers), np.concatenate(varied)


def migrate(params: GAParams, generation: int, commands: np.ndarray, pointers: np.ndarray,
            values: list[np.ndarray], keys: list[bytes] | None) -> None:
    """In place, every ``migration_interval`` generations: the ``migrants`` best of each island
    replace the worst of the next (island k sends to k + 1, the last to the first), with their
    fitness and other per-individual values. Deterministic: no draw."""
    if params.islands == 1 or params.migrants == 0 or generation % params.migration_interval:
        return
    size, fitness = params.island_size, values[0]
    # Every island's emigrants are copied before any arrive, so the order of islands does not matter.
    moves = []
    for island in range(params.islands):
        offset, target = island * size, ((island + 1) % params.islands) * size
        best = offset + np.argsort(-fitness[offset : offset + size], kind="stable")[: params.migrants]
        worst = target + np.argsort(fitness[target : target + size], kind="stable")[: params.migrants]
        moves.append((worst, commands[best].copy(), pointers[best].copy(), [v[best].copy() for v in values],
                      None if keys is None else [keys[i] for i in best]))
    for worst, arriving_commands, arriving_pointers, arriving_values, arriving_keys in moves:
        commands[worst], pointers[worst] = arriving_commands, arriving_pointers
        for v, new in zip(values, arriving_values, strict=True):
            v[worst] = new
        if arriving_keys is not None:
            for i, key in zip(worst, arriving_keys, strict=True):
                keys[i] = key


def behaviour_keys_of(commands: np.ndarray, pointers: np.ndarray, language) -> list[bytes]:
    """Keys equal exactly for genomes that run the same commands (language.behaviour_keys)."""
    return behaviour_keys(GenomeBatch.uniform(commands, pointers), language)


def next_generation(problem: Problem, state: GAState) -> tuple[GAState, LogRow]:
    """Breed, evaluate and account one generation."""
    started = time.perf_counter()
    p = problem.params
    g = state.generation + 1
    rng = generation_rng(problem.seed, g)
    shaped = not state.shaping_ended
    source, all_commands, all_pointers, todo = breed(problem, state, rng)
    if not problem.fresh_noise(g):
        # Same training noise as the last generation: a genome's fitness has not changed, so
        # elites and unvaried copies keep their parent's value, and so does a varied genome that
        # runs the same commands as one of the last generation (a change in dead code) or as
        # another new one: only one genome per new behaviour is evaluated.
        last = Scored(state.fitness, state.reading_driven, state.cells, state.case_scores)
        scored = last.rows(source)
        evaluated = 0
        old_keys = problem.population_keys(state)
        keys = [old_keys[i] for i in source.tolist()]
        if todo.any():
            known = {key: i for i, key in enumerate(old_keys)}
            varied = np.flatnonzero(todo).tolist()
            copies, originals = [], []  # varied genomes that behave as one of the last generation
            first: list[int] = []  # one genome per new behaviour, in order of first appearance
            fresh: dict[bytes, int] = {}  # new behaviour -> its place in `first`
            targets, slots = [], []
            for i, key in zip(varied, behaviour_keys_of(all_commands[varied], all_pointers[varied], problem.sim.language),
                              strict=True):
                keys[i] = key
                index = known.get(key)
                if index is not None:
                    copies.append(i)
                    originals.append(index)
                    continue
                slot = fresh.get(key)
                if slot is None:
                    slot = fresh[key] = len(first)
                    first.append(i)
                targets.append(i)
                slots.append(slot)
            for values, before in zip(scored, last, strict=True):
                if values is not None:
                    values[copies] = before[originals]
            if first:
                new_scores = problem.fitness(all_commands[first], all_pointers[first], g, shaped)
                for values, computed in zip(scored, new_scores, strict=True):
                    if values is not None:
                        values[targets] = computed[slots]
                evaluated = len(first)
        problem._keys = (g, keys)
    else:
        scored, keys = problem.fitness(all_commands, all_pointers, g, shaped), None
        evaluated = len(scored.fitness)
    migrate(p, g, all_commands, all_pointers, [v for v in scored if v is not None], keys)
    fitness = scored.fitness

    best, best_fitness, extra = problem.champion(all_commands, all_pointers, fitness, shaped)
    evaluated += extra
    improved = best_fitness > state.best_fitness
    new = GAState(
        generation=g, commands=all_commands, pointers=all_pointers, fitness=fitness,
        best_commands=all_commands[best].copy() if improved else state.best_commands,
        best_pointers=all_pointers[best].copy() if improved else state.best_pointers,
        best_fitness=best_fitness if improved else state.best_fitness,
        best_generation=g if improved else state.best_generation,
        stagnation=0 if improved else state.stagnation + 1,
        evaluations=state.evaluations + evaluated, reading_driven=scored.reading_driven,
        shaping_ended=state.shaping_ended, case_scores=scored.cases,
        **_archive_fields(p, state.archive, all_commands, all_pointers, fitness, scored.cells),
    )
    if shaped and shaping_ends(p, new):
        new = end_shaping(problem, new)
        evaluated += new.evaluations - (state.evaluations + evaluated)
    return new, _row(new, p, evaluated, time.perf_counter() - started, state.stagnation)


def shaping_ends(params: GAParams, state: GAState) -> bool:
    """Whether the shaped training reward gives way to the model's after ``state``."""
    return (params.shaping_patience is not None and params.training_closeness_scale is not None
            and not state.shaping_ended and state.stagnation >= params.shaping_patience)


def end_shaping(problem: Problem, state: GAState) -> GAState:
    """The state re-scored by the model's own fitness, from which the search goes on under it.

    Shaping (a flatter closeness reward) helps evolution find its way towards the goal, but the
    best program under the shaped reward is not the model's best: it trades the last, most
    valuable closeness for energy. So once the shaped search has stalled, the population is
    scored by the model's fitness (one evaluation per distinct behaviour), the best so far is
    re-scored too and stays the best unless a member of the population now beats it, and
    stagnation starts again from 0.
    """
    keys = problem.population_keys(state)
    first: dict[bytes, int] = {}
    for i, key in enumerate(keys):
        first.setdefault(key, i)
    rows = np.array(list(first.values()))
    rescored_rows = problem.fitness(state.commands[rows], state.pointers[rows], state.generation, shaped=False)
    of_key = dict(zip(first, range(len(rows)), strict=True))
    rows_of_population = np.array([of_key[key] for key in keys])
    fitness = rescored_rows.fitness[rows_of_population]
    case_scores = None if rescored_rows.cases is None else rescored_rows.cases[rows_of_population]
    best, best_fitness, extra = problem.champion(state.commands, state.pointers, fitness, shaped=False)
    batch = GenomeBatch.uniform(state.best_commands[None], state.best_pointers[None])
    previous = float(evaluate(batch, problem.fixed_trials(), problem.sim, problem.threads).fitness[0])
    if best_fitness > previous:
        best_commands, best_pointers = state.commands[best].copy(), state.pointers[best].copy()
    else:
        best_commands, best_pointers, best_fitness = state.best_commands, state.best_pointers, previous
    archive, rescored = state.archive, 0
    if archive is not None:  # its members were chosen by the shaped reward: re-score them by the model's
        filled = archive.filled
        batch = GenomeBatch.uniform(archive.commands[filled], archive.pointers[filled])
        archive_fitness = archive.fitness.copy()
        archive_fitness[filled] = evaluate(batch, problem.fixed_trials(), problem.sim, problem.threads).fitness
        archive, rescored = Archive(archive.commands, archive.pointers, archive_fitness), len(filled)
    return replace(state, fitness=fitness, best_commands=best_commands, best_pointers=best_pointers,
                   best_fitness=best_fitness, best_generation=state.generation, stagnation=0, shaping_ended=True,
                   case_scores=case_scores,
                   evaluations=state.evaluations + len(rows) + extra + 1 + rescored,
                   **_archive_fields(problem.params, archive, None, None, None, None))


def stop_reason(params: GAParams, state: GAState) -> str | None:
    """Why the run ends after ``state``, or None if it goes on."""
    if state.stagnation >= params.stagnation_limit:
        return "stagnation"
    if state.generation >= params.max_generations:
        return "max_generations"
    return None


@dataclass(frozen=True)
class RunResult:
    state: GAState
    logbook: list[LogRow]  # rows produced by this call (after the checkpoint, if resumed)
    stop_reason: str | None  # None: paused after max_new_generations, not finished

    @property
    def finished(self) -> bool:
        return self.stop_reason is not None

    @property
    def best_genome(self) -> Genome:
        return self.state.best_genome

    @property
    def best_fitness(self) -> float:
        return self.state.best_fitness

    @property
    def generations(self) -> int:
        return self.state.generation


def evolve(
    condition: Condition,
    seed: int,
    params: GAParams = CALIBRATED,
    sim: SimParams = DEFAULT_PARAMS,
    checkpoint: GAState | None = None,
    on_generation: Callable[[GAState, LogRow], None] | None = None,
    threads: int | None = None,
    max_new_generations: int | None = None,
) -> RunResult:
    """Run the GA from scratch, or from ``checkpoint``, until a stopping rule fires.

    With ``max_new_generations`` it pauses after that many generations past the checkpoint
    (the initial population counts as one); the result's state continues the run later.
    Deterministic given its inputs: the same (condition, seed, params, sim) give the same
    states and logbook (wall times aside) whether run straight through or in pieces.
    """
    problem = Problem(condition, seed, params, sim, threads)
    logbook: list[LogRow] = []
    if checkpoint is None:
        state, row = initial_state(problem)
        logbook.append(row)
        if on_generation is not None:
            on_generation(state, row)
    else:
        state = checkpoint
    while (reason := stop_reason(params, state)) is None:
        if max_new_generations is not None and len(logbook) >= max_new_generations:
            break
        state, row = next_generation(problem, state)
        logbook.append(row)
        if on_generation is not None:
            on_generation(state, row)
    if reason is not None and params.final_selection_pairs > 0:
        state = final_selection(problem, state)
    return RunResult(state=state, logbook=logbook, stop_reason=reason)


def final_selection(problem: Problem, state: GAState) -> GAState:
    """The run's result: the best of its final elite on ``final_selection_pairs`` training pairs.

    Scores on the run's few training pairs flatter the programs that happen to fit them; among
    runs, the one picked by training fitness is then often the one that fits its pairs best, not
    the best program (a winner's curse). So at the end the elite and the best genome so far are
    scored on more pairs of the run's training stream (the training pairs first, then fresh ones;
    with ``final_selection_unseen``, fresh ones only), and the best there, with that score, is the
    run's result. The score is the model's fitness, not the shaped training reward
    (``training_closeness_scale``): shaping helps the search find a way to the goal, but the
    result is judged, as in the retest, by the fitness of SPEC §5.
    Deterministic and idempotent.
    """
    p = problem.params
    top = np.argsort(-state.fitness, kind="stable")[: max(1, p.elite_count * p.islands)]
    commands = np.concatenate([state.best_commands[None], state.commands[top]])
    pointers = np.concatenate([state.best_pointers[None], state.pointers[top]])
    if p.final_selection_unseen:
        trials = problem.condition.trials(problem.seed, p.final_selection_pairs, problem.sim, first=p.training_pairs)
    else:
        trials = problem.condition.trials(problem.seed, max(p.final_selection_pairs, p.training_pairs), problem.sim)
    scores = evaluate(GenomeBatch.uniform(commands, pointers), trials, problem.sim, problem.threads).fitness
    best = int(np.argmax(scores))
    return replace(state, best_commands=commands[best].copy(), best_pointers=pointers[best].copy(),
                   best_fitness=float(scores[best]), evaluations=state.evaluations + len(scores))
