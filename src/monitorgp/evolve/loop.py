"""The generation loop.

    state = initial_state(scorer)                  # a random population, scored
    while not stop_reason(params, state):
        state = next_generation(scorer, state)     # breed, score, select, account

Every genome is scored by the run's :class:`~monitorgp.evolve.scoring.Scorer`, the one seam to the
evaluator. Everything random flows from the run seed: the initial population from
``SeedSequence([seed, GA, 0])``, generation g's selection and variation from
``SeedSequence([seed, GA, g])``, the training pairs from the run seed's training stream. So a
state saved after any generation continues exactly as the uninterrupted run would, and the
evaluator (pure, thread-count independent) is the only place parallelism enters.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..language import Genome, Language
from ..sim import DEFAULT_PARAMS, Condition, SimParams
from .archive import Archive
from .operators import crossover, initial_population, mutate, tournament
from .params import DEFAULT_GA, GAParams
from .polish import polish_result
from .scoring import Champion, Offspring, Scored, Scorer, Spent
from .state import GAState, LogRow

_GA_DOMAIN = 3


def generation_rng(seed: int, generation: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), _GA_DOMAIN, generation]))


def initial_state(scorer: Scorer) -> tuple[GAState, LogRow]:
    """Generation 0: a random population, scored."""
    started, mark = time.perf_counter(), scorer.mark()
    p = scorer.params
    commands, pointers = initial_population(generation_rng(scorer.seed, 0), p.population, p.genome_length,
                                            scorer.sim.language, p.command_distribution)
    scored = scorer.population(commands, pointers, 0)
    champion = scorer.champion(commands, pointers, scored.fitness)
    best, best_fitness = champion.index, champion.fitness
    spent = scorer.since(mark)
    state = GAState(
        generation=0, commands=commands, pointers=pointers, fitness=scored.fitness,
        reading_driven=scored.reading_driven, cells=scored.cells,
        best_commands=commands[best].copy(), best_pointers=pointers[best].copy(),
        best_fitness=best_fitness, best_generation=0, stagnation=0, evaluations=spent.evaluations,
        trials=spent.trials, executed_commands=spent.commands,
        **_archive_fields(p, None, commands, pointers, scored), **_memory(p, scored), **champion.cache,
    )
    return state, _row(state, p, spent.evaluations, time.perf_counter() - started, 0)


def next_generation(scorer: Scorer, state: GAState) -> tuple[GAState, LogRow]:
    """Breed, score, select and account one generation."""
    started, mark = time.perf_counter(), scorer.mark()
    g = state.generation + 1
    offspring = breed(scorer.params, scorer.sim.language, state, generation_rng(scorer.seed, g))
    scored = scorer.offspring(state, offspring, g)
    if g == scorer.shaping_ends:
        state = scorer.model_reward_from(state, g)
    elif scorer.params.archive_rescore and state.archive is not None and scorer.fresh_noise(g):
        state = replace(state, archive_fitness=scorer.archive_on_draw(state.archive, g, offspring, scored))
    champion = scorer.champion(offspring.commands, offspring.pointers, scored.fitness, state, g)
    accepted = True
    if scorer.params.confirmation_pairs and champion.fitness > state.best_fitness:
        accepted, state = _confirmation(scorer, state, offspring, champion, g)
    spent = scorer.since(mark)
    new = successor(scorer.params, state, offspring, scored, champion, spent, accepted)
    return new, _row(new, scorer.params, spent.evaluations, time.perf_counter() - started, state.stagnation)


def _confirmation(scorer: Scorer, state: GAState, offspring: Offspring, champion: Champion,
                  generation: int) -> tuple[bool, GAState]:
    """Whether a champion above the best so far is confirmed (GAParams.confirmation_pairs), and
    the state with the failed challenger it remembers: one that failed before fails again
    without being scored."""
    challenger = (offspring.commands[champion.index], offspring.pointers[champion.index])
    if state.rejected_commands is not None:
        keys = scorer.keys_of(np.stack([challenger[0], state.rejected_commands]),
                              np.stack([challenger[1], state.rejected_pointers]))
        if keys[0] == keys[1]:
            return False, state
    if scorer.confirms(challenger, (state.best_commands, state.best_pointers), generation):
        return True, replace(state, rejected_commands=None, rejected_pointers=None)
    return False, replace(state, rejected_commands=challenger[0].copy(), rejected_pointers=challenger[1].copy())


def successor(params: GAParams, state: GAState, offspring: Offspring, scored: Scored, champion: Champion,
              spent: Spent, accepted: bool = True) -> GAState:
    """The state after ``state``: the scored offspring, the best so far (replaced only by a strictly
    better champion, and one ``accepted`` by its confirmation), the stagnation count, what scoring
    ``spent``, the archive and the champion cache brought up to date."""
    best, best_fitness = champion.index, champion.fitness
    improved = best_fitness > state.best_fitness and accepted
    commands, pointers = offspring.commands, offspring.pointers
    return GAState(
        generation=state.generation + 1, commands=commands, pointers=pointers, fitness=scored.fitness,
        reading_driven=scored.reading_driven, cells=scored.cells,
        best_commands=commands[best].copy() if improved else state.best_commands,
        best_pointers=pointers[best].copy() if improved else state.best_pointers,
        best_fitness=best_fitness if improved else state.best_fitness,
        best_generation=state.generation + 1 if improved else state.best_generation,
        stagnation=0 if improved else state.stagnation + 1,
        evaluations=state.evaluations + spent.evaluations, trials=state.trials + spent.trials,
        executed_commands=_more(state.executed_commands, spent),
        rejected_commands=state.rejected_commands, rejected_pointers=state.rejected_pointers,
        **_archive_fields(params, state.archive, commands, pointers, scored), **_memory(params, scored),
        **champion.cache,
    )


def _more(executed: int | None, spent: Spent) -> int | None:
    """The executed commands after ``spent`` (unknown stays unknown)."""
    return None if executed is None else executed + spent.commands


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


def _archive_fields(params: GAParams, archive: Archive | None, commands, pointers, scored: Scored) -> dict:
    """GAState fields of the archive, updated with a scored population (none without an archive)."""
    if params.archive_share == 0:
        return {}
    archive = (archive or Archive.empty(params.genome_length)).update(commands, pointers, scored.fitness,
                                                                      scored.cells)
    return {"archive_commands": archive.commands, "archive_pointers": archive.pointers,
            "archive_fitness": archive.fitness}


def _memory(params: GAParams, scored: Scored) -> dict:
    """The GAState field of fitness memory (none without it)."""
    return {"draws": scored.draws} if params.fitness_memory else {}


def survivors(params: GAParams, fitness: np.ndarray, reading_driven: np.ndarray) -> np.ndarray:
    """Indices of the individuals copied unchanged into the next generation.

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


def breed(params: GAParams, language: Language, state: GAState, rng: np.random.Generator) -> Offspring:
    """The next population before scoring: the survivors, then offspring of tournament winners
    (and, with an archive, of archive members drawn after them), crossed over among themselves
    and mutated."""
    mutation_rate, crossover_rate = params.rates(state.stagnation)
    kept = survivors(params, state.fitness, state.reading_driven)
    offspring = params.population - len(kept)
    archive = state.archive
    from_archive = int(round(params.archive_share * offspring)) if archive is not None else 0
    parents = tournament(rng, state.fitness, offspring - from_archive, params.tournament_size)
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
    changed |= mutate(rng, children, children_pointers, mutation_rate, params.mutation_weights, language,
                      params.command_distribution, params.insertion_room, params.pointer_ends)
    if from_archive:
        changed[offspring - from_archive :] = True
    return Offspring(np.concatenate([kept, parents]), np.concatenate([state.commands[kept], children]),
                     np.concatenate([state.pointers[kept], children_pointers]),
                     np.concatenate([np.zeros(len(kept), dtype=bool), changed]))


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
    params: GAParams = DEFAULT_GA,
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
    scorer = Scorer(condition, seed, params, sim, threads)
    logbook: list[LogRow] = []
    if checkpoint is None:
        state, row = initial_state(scorer)
        logbook.append(row)
        if on_generation is not None:
            on_generation(state, row)
    else:
        state = checkpoint
    while (reason := stop_reason(params, state)) is None:
        if max_new_generations is not None and len(logbook) >= max_new_generations:
            break
        state, row = next_generation(scorer, state)
        logbook.append(row)
        if on_generation is not None:
            on_generation(state, row)
    if reason is not None and params.final_selection_pairs > 0:
        state = final_selection(scorer, state)
    if reason is not None and params.polish_pairs > 0 and params.polish_steps > 0:
        state = polished(scorer, state)
    if reason is not None and params.report_pairs > 0:
        state = reported(scorer, state)
    return RunResult(state=state, logbook=logbook, stop_reason=reason)


def polished(scorer: Scorer, state: GAState) -> GAState:
    """The run's result after polishing (evolve.polish): its constants tuned on pairs the search,
    the final selection and the report never saw (with ``polish_candidates`` above 1, the best of
    that many candidates polished). A changed result's best fitness is its score on the pairs
    polishing last scored it on (an unchanged one keeps its own); the reported fitness, measured after, is
    the polished genome's. Deterministic; a state already polished is returned as it is."""
    if state.polished:
        return state
    mark = scorer.mark()
    commands, pointers, changed, score = polish_result(scorer, *final_candidates(scorer.params, state))
    spent = scorer.since(mark)
    return replace(state, best_commands=commands, best_pointers=pointers, polished=True,
                   best_fitness=score if changed else state.best_fitness,
                   evaluations=state.evaluations + spent.evaluations, trials=state.trials + spent.trials,
                   executed_commands=_more(state.executed_commands, spent))


def reported(scorer: Scorer, state: GAState) -> GAState:
    """The run's result with its reported fitness: the model's fitness on ``report_pairs`` pairs
    that neither the search nor the final selection saw.

    The result was chosen as the best of many on the pairs it was scored on, so its score there
    flatters it (the winner's curse); a fresh score does not, and a cell that picks its best run by
    it cannot be won by a lucky fit. Deterministic; a state already reported is returned as it
    is, so a finished run resumed spends (and counts) nothing more.
    """
    if state.reported_fitness is not None:
        return state
    mark = scorer.mark()
    score = scorer.model_fitness(state.best_commands[None], state.best_pointers[None], scorer.report_trials())
    spent = scorer.since(mark)
    return replace(state, reported_fitness=float(score[0]), evaluations=state.evaluations + spent.evaluations,
                   trials=state.trials + spent.trials, executed_commands=_more(state.executed_commands, spent))


def final_selection(scorer: Scorer, state: GAState) -> GAState:
    """The run's result: the best of its final elite on ``final_selection_pairs`` training pairs.

    Scores on the run's few training pairs flatter the programs that happen to fit them; among
    runs, the one picked by training fitness is then often the one that fits its pairs best, not
    the best program (a winner's curse). So at the end the elite and the best genome so far are
    scored on more pairs of the run's training stream (the training pairs first, then fresh ones;
    with ``final_selection_unseen``, fresh ones only), and the best there, with that score, is the
    run's result (with ``final_selection_archive``, the archive's members are candidates too). The
    score is the model's fitness, not the shaped training reward
    (``training_closeness_scale``): shaping helps the search find a way to the goal, but the
    result is judged, as in the retest, by the fitness of docs/spec.md §5. With ``final_selection_rounds``
    above 1 the choice is made by successive halving (:func:`successive_halving`).
    Deterministic; a state already selected is returned as it is.
    """
    if state.selected:
        return state
    mark = scorer.mark()
    commands, pointers = final_candidates(scorer.params, state)
    if scorer.params.final_selection_rounds == 1:
        scores = scorer.model_fitness(commands, pointers, scorer.selection_trials())
        best = int(np.argmax(scores))
        score = float(scores[best])
    else:
        best, score = successive_halving(scorer, commands, pointers)
    spent = scorer.since(mark)
    return replace(state, best_commands=commands[best].copy(), best_pointers=pointers[best].copy(),
                   best_fitness=score, evaluations=state.evaluations + spent.evaluations,
                   trials=state.trials + spent.trials, executed_commands=_more(state.executed_commands, spent),
                   selected=True)


def final_candidates(params: GAParams, state: GAState) -> tuple[np.ndarray, np.ndarray]:
    """(commands, pointers) of the candidates for the run's result, the best so far first: it,
    the final elite and, with ``final_selection_archive``, the archive's members."""
    top = np.argsort(-state.fitness, kind="stable")[: max(1, params.elite_count)]
    commands = np.concatenate([state.best_commands[None], state.commands[top]])
    pointers = np.concatenate([state.best_pointers[None], state.pointers[top]])
    archive = state.archive
    if params.final_selection_archive and archive is not None:
        # The archive's members are the best of behaviours the elite no longer holds (another
        # reading count, another share moved by readings): on fresh pairs one of them may beat
        # an elite of near-clones that all fit the same training noise.
        filled = archive.filled
        commands = np.concatenate([commands, archive.commands[filled]])
        pointers = np.concatenate([pointers, archive.pointers[filled]])
    return commands, pointers


def successive_halving(scorer: Scorer, commands: np.ndarray, pointers: np.ndarray) -> tuple[int, float]:
    """(index, mean model fitness over every pair it met) of the final selection's choice among
    the candidates, by ``final_selection_rounds`` rounds of successive halving.

    The elite's members are often a few points apart, closer than the standard error of a few
    hundred pairs: one round picks among them partly by luck. Here each round scores the
    candidates still in on twice as many further pairs as the round before
    (Scorer.selection_trials) and keeps the better half by their mean over all their pairs; the
    last round's best is the choice. Genomes that behave alike are one candidate (the first of
    them), so a clone does not take a place in the next round. Ties keep the earlier candidate.
    """
    first_of: dict[bytes, int] = {}
    for i, key in enumerate(scorer.keys_of(commands, pointers)):
        first_of.setdefault(key, i)
    alive = np.array(sorted(first_of.values()))
    totals = np.zeros(len(commands))
    counts = np.zeros(len(commands))
    for round_ in range(scorer.params.final_selection_rounds):
        if round_ > 0:
            if len(alive) == 1:
                break
            means = totals[alive] / counts[alive]
            alive = np.sort(alive[np.argsort(-means, kind="stable")[: (len(alive) + 1) // 2]])
        trials = scorer.selection_trials(round_)
        totals[alive] += scorer.model_fitness(commands[alive], pointers[alive], trials) * len(trials)
        counts[alive] += len(trials)
    best = int(alive[int(np.argmax(totals[alive] / counts[alive]))])
    return best, float(totals[best] / counts[best])
