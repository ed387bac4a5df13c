"""The genetic algorithm: operators, elitism, adaptive rates, stopping, determinism, learning."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from monitorgp.config import to_dict
from monitorgp.evolve import (
    CALIBRATED,
    PAPER_LITERAL,
    GAParams,
    GAState,
    Scorer,
    evolve,
    initial_state,
    next_generation,
)
from monitorgp.evolve.loop import breed, generation_rng
from monitorgp.evolve.operators import (
    MUTATION_KINDS,
    CommandDistribution,
    crossover,
    initial_population,
    mutate,
    random_commands,
    tournament,
)
from monitorgp.evolve.scoring import CHAMPION_POOL
from monitorgp.language import (
    DEFAULT_LANGUAGE,
    OPCODE_COUNT,
    Genome,
    GenomeBatch,
    Op,
    behaviour_keys,
    format_program,
    random_batch,
)
from monitorgp.sim import TEST_STREAM, Condition, evaluate

CONDITION = Condition(0.2, (2.0, 10.0))
SMALL = replace(PAPER_LITERAL, population=60, max_generations=25)


def is_canonical(commands, pointers, length):
    return (
        np.array_equal(DEFAULT_LANGUAGE.canonical_commands(commands), commands)
        and commands.shape[-2] == length
        and ((pointers >= 0) & (pointers <= length)).all()
    )


# ----------------------------------------------------------------------------- operators


def test_random_commands_are_canonical_and_respect_the_nop_share():
    rng = np.random.default_rng(0)
    from monitorgp.evolve.operators import CommandDistribution

    commands = random_commands(rng, (4000, 30), distribution=CommandDistribution(nop_share=0.5))
    assert np.array_equal(DEFAULT_LANGUAGE.canonical_commands(commands), commands)
    share = (commands[..., 0] == Op.NOP).mean()
    assert abs(share - 0.5) < 0.01
    others = np.bincount(commands[..., 0][commands[..., 0] != Op.NOP], minlength=OPCODE_COUNT)[1:]
    assert others.min() > 0.8 * others.mean()
    biased = random_commands(rng, (4000, 30), distribution=CommandDistribution(eva3_share=0.6))
    eva_ops = np.isin(biased[..., 0], [Op.MONITOR, Op.LOOP_EVA, Op.IF_STOP, Op.ENABLE, Op.DISABLE])
    assert abs((biased[..., 1][eva_ops] == 3).mean() - 0.6) < 0.02
    assert np.array_equal(DEFAULT_LANGUAGE.canonical_commands(biased), biased)


@pytest.mark.parametrize("rate", [0.0, 0.05, 1.0])
def test_mutation_keeps_genomes_legal_and_lengths_fixed(rate):
    rng = np.random.default_rng(1)
    commands, pointers = initial_population(rng, 200, 30, DEFAULT_LANGUAGE)
    before = commands.copy(), pointers.copy()
    weights = (1.0, 1.0, 1.0, 1.0)
    changed = mutate(rng, commands, pointers, rate, weights)
    assert is_canonical(commands, pointers, 30)
    differs = (commands != before[0]).any(axis=(1, 2)) | (pointers != before[1]).any(axis=1)
    assert not (differs & ~changed).any()  # only genomes reported as changed differ
    if rate == 0.0:
        assert not changed.any()
    if rate == 1.0:
        assert changed.all() and differs.mean() > 0.95


def test_each_mutation_kind_does_what_it_says():
    rng = np.random.default_rng(2)
    n = 3000
    base = np.tile(np.array([[Op.IF_STOP, 2, 50]]), (n, 1, 1))
    for kind, weights in [("operand", (0, 1, 0, 0)), ("pointer", (0, 0, 1, 0)), ("opcode", (0, 0, 0, 1))]:
        commands = base.copy()
        pointers = np.full((n, 3), 1, dtype=np.int64)
        mutate(rng, commands, pointers, 1.0, weights)
        if kind == "operand":
            da = np.abs(commands[:, 0, 1] - 2)
            db = np.abs(commands[:, 0, 2] - 50)
            assert ((da == 1) ^ (db == 1)).all()  # exactly one operand moved by one
            assert (commands[:, 0, 0] == Op.IF_STOP).all()
        elif kind == "pointer":
            assert np.array_equal(commands, base)
            moved = np.abs(pointers - 1).sum(axis=1)
            assert (moved == 1).all()  # one pointer moved by one (wrapping 0..L never needed here)
        else:
            assert set(commands[:, 0, 0]) == {Op.LOOP_EVA, Op.ENABLE}  # IF ± 1
    # LOOP k TIMES and LOOP EVA n TIMES are opcode neighbours: one step apart.
    commands = np.tile(np.array([[Op.LOOP_TIMES, 3, 0]]), (400, 1, 1))
    mutate(rng, commands, np.zeros((400, 3), dtype=np.int64), 1.0, (0, 0, 0, 1))
    assert {tuple(c) for c in commands[:, 0]} == {(Op.LOOP_EVA, 3, 0), (Op.SETCOURSEGOAL + 1, 3, 0)}


def test_operand_mutation_of_a_command_without_operands_replaces_it():
    rng = np.random.default_rng(3)
    commands = np.tile(np.array([[Op.MOVE, 0, 0]]), (500, 1, 1))
    mutate(rng, commands, np.zeros((500, 3), dtype=np.int64), 1.0, (0, 1, 0, 0))
    assert is_canonical(commands, np.zeros((500, 3), dtype=np.int64), 1)
    assert (commands[:, 0, 0] != Op.MOVE).mean() > 0.8


def marked(n, length):
    commands = np.zeros((n, length, 3), dtype=np.int64)
    commands[..., 0] = np.arange(n)[:, None]  # which individual the material came from
    commands[..., 1] = np.arange(length)[None, :]  # its position there
    return commands


def test_crossover_conserves_material_and_reports_changes():
    commands = marked(50, 30)
    changed = crossover(np.random.default_rng(4), commands, 0.3)
    assert changed.any()
    assert np.bincount(commands[..., 0].ravel(), minlength=50).sum() == 50 * 30
    assert not ((commands[..., 0] != np.arange(50)[:, None]).any(axis=1) & ~changed).any()


def test_one_crossover_swaps_two_equal_length_segments():
    for seed in range(200):
        commands = marked(40, 30)
        changed = crossover(np.random.default_rng(seed), commands, 0.025)
        if changed.sum() == 2:
            break
    else:
        pytest.fail("no single crossover in 200 seeds")
    i, j = np.flatnonzero(changed)
    in_i = np.flatnonzero(commands[i, :, 0] == j)
    in_j = np.flatnonzero(commands[j, :, 0] == i)
    assert len(in_i) == len(in_j) >= 1
    for block, source in ((in_i, commands[i]), (in_j, commands[j])):
        assert np.array_equal(block, np.arange(block[0], block[0] + len(block)))  # contiguous
        origin = source[block, 1]
        assert np.array_equal(origin, np.arange(origin[0], origin[0] + len(origin)))  # in order


def test_tournament_prefers_the_fitter_and_samples_with_replacement():
    rng = np.random.default_rng(5)
    fitness = np.arange(100, dtype=float)
    winners = tournament(rng, fitness, 20000, 2)
    # P(winner = i) = (2i + 1) / n² for tournaments of two with replacement.
    expected = (2 * np.arange(100) + 1) / 100**2
    observed = np.bincount(winners, minlength=100) / len(winners)
    assert np.abs(observed - expected).max() < 0.004
    assert observed[0] > 0  # the worst can win against itself


# ----------------------------------------------------------------------------- the loop


def test_elitism_keeps_the_best_and_best_never_falls():
    scorer = Scorer(CONDITION, 11, SMALL)
    state, _ = initial_state(scorer)
    for _ in range(15):
        best_before = state.best_fitness
        top = np.argsort(-state.fitness, kind="stable")[: SMALL.elite_count]
        new, row = next_generation(scorer, state)
        for i in top:  # every elite is copied unchanged, at the front
            j = list(top).index(i)
            assert np.array_equal(new.commands[j], state.commands[i])
            assert np.array_equal(new.pointers[j], state.pointers[i])
            assert new.fitness[j] == state.fitness[i]
        assert new.best_fitness >= best_before
        assert row.best >= best_before
        state = new


def test_cached_fitness_equals_a_fresh_evaluation():
    scorer = Scorer(CONDITION, 12, SMALL)
    state, _ = initial_state(scorer)
    for _ in range(10):
        state, row = next_generation(scorer, state)
        assert row.evaluations < SMALL.population  # elites and copies were not re-evaluated
    fresh = evaluate(GenomeBatch.uniform(state.commands, state.pointers), scorer.training_trials(0)).fitness
    assert np.array_equal(fresh, state.fitness)


def test_rates_grow_with_stagnation_and_are_capped():
    p = GAParams(mutation_rate=0.002, crossover_rate=0.1, rate_growth=50)
    assert p.rates(0) == (0.002, 0.1)
    assert p.rates(50) == pytest.approx((0.004, 0.2))
    assert p.rates(10**6) == pytest.approx((1 / 30, 0.5))
    assert GAParams(mutation_rate=0.1).rates(0)[0] == 0.1  # an initial rate above the cap stays


def test_rates_reset_on_improvement_in_the_logbook():
    result = evolve(CONDITION, 3, replace(SMALL, max_generations=60))
    rows = result.logbook
    for before, row in zip(rows, rows[1:], strict=False):
        assert (row.mutation_rate, row.crossover_rate) == pytest.approx(SMALL.rates(before.stagnation))
        if row.best_so_far > before.best_so_far:
            assert row.stagnation == 0
        else:
            assert row.stagnation == before.stagnation + 1
    assert any(r.stagnation > 0 for r in rows) and any(r.stagnation == 0 for r in rows[1:])


def test_stopping_rule_stagnation_and_generation_limit():
    result = evolve(CONDITION, 4, replace(SMALL, stagnation_limit=5, max_generations=500))
    assert result.stop_reason == "stagnation"
    last = result.logbook[-1]
    assert last.stagnation == 5
    assert result.generations == result.state.best_generation + 5
    result = evolve(CONDITION, 4, replace(SMALL, stagnation_limit=500, max_generations=7))
    assert result.stop_reason == "max_generations"
    assert result.generations == 7 and len(result.logbook) == 8  # generations 0..7


def test_same_seed_same_run_for_any_thread_count():
    a = evolve(CONDITION, 5, SMALL, threads=1)
    b = evolve(CONDITION, 5, SMALL, threads=2)
    assert a.best_genome == b.best_genome
    assert [r.deterministic() for r in a.logbook] == [r.deterministic() for r in b.logbook]
    assert np.array_equal(a.state.commands, b.state.commands)
    c = evolve(CONDITION, 6, SMALL)
    assert [r.deterministic() for r in a.logbook] != [r.deterministic() for r in c.logbook]


def test_a_run_in_pieces_equals_a_run_straight_through():
    whole = evolve(CONDITION, 7, SMALL)
    piece = evolve(CONDITION, 7, SMALL, max_new_generations=9)
    assert not piece.finished and piece.generations == 8
    rows = list(piece.logbook)
    state = piece.state
    while True:
        piece = evolve(CONDITION, 7, SMALL, checkpoint=state, max_new_generations=6)
        rows += piece.logbook
        state = piece.state
        if piece.finished:
            break
    assert [r.deterministic() for r in rows] == [r.deterministic() for r in whole.logbook]
    assert state.best_genome == whole.best_genome


def test_resampled_training_noise_changes_every_generation():
    params = replace(SMALL, training_noise="resample", max_generations=3)
    scorer = Scorer(CONDITION, 8, params)
    a, b = scorer.training_trials(1), scorer.training_trials(2)
    assert np.array_equal(a.pairs.start_distance, b.pairs.start_distance)  # same pairs
    assert not np.array_equal(a.normals, b.normals)  # fresh noise
    result = evolve(CONDITION, 8, params)
    from monitorgp.evolve.scoring import CHAMPION_POOL

    # Every generation meets fresh noise: nothing is cached from the last one, only the genomes of
    # a generation that run the same commands are evaluated once.
    assert result.logbook[0].evaluations == params.population + CHAMPION_POOL
    assert all(CHAMPION_POOL < r.evaluations < params.population + CHAMPION_POOL for r in result.logbook[1:])
    # "Training fitness" is on the fixed training trials, not on one generation's lucky draw.
    fixed = evaluate(result.best_genome, CONDITION.trials(8, params.training_pairs)).fitness[0]
    assert result.best_fitness == pytest.approx(fixed)


def test_noise_resampled_every_few_generations_keeps_the_cache_between_draws():
    params = replace(CALIBRATED, population=60, max_generations=14, training_pairs=15, training_noise="resample",
                     resample_interval=4, final_selection_pairs=0)
    scorer = Scorer(CONDITION, 8, params)
    assert scorer.training_trials(5) is scorer.training_trials(7)  # one draw, built once
    assert np.array_equal(scorer.training_trials(4).normals, scorer.training_trials(7).normals)
    assert not np.array_equal(scorer.training_trials(7).normals, scorer.training_trials(8).normals)
    every = replace(params, resample_interval=1)
    assert np.array_equal(scorer.training_trials(8).normals, Scorer(CONDITION, 8, every).training_trials(8).normals)
    distinct = {}  # generation -> behaviours in its population

    def count(state, row):
        distinct[row.generation] = len(set(behaviour_keys(GenomeBatch.uniform(state.commands, state.pointers),
                                                          scorer.sim.language)))

    result = evolve(CONDITION, 8, params, threads=1, on_generation=count)
    from monitorgp.evolve.scoring import CHAMPION_POOL

    for row in result.logbook[1:]:  # a fresh draw re-scores each behaviour once; between draws only new ones
        fresh = row.generation % 4 == 0
        assert (row.evaluations == distinct[row.generation] + CHAMPION_POOL) == fresh
    state = result.state  # generation 14: the draw of generation 12, cached fitness still exact
    fresh = Scorer(CONDITION, 8, params).population(state.commands, state.pointers, state.generation)
    assert np.array_equal(fresh.fitness, state.fitness)
    assert [r.deterministic() for r in evolve(CONDITION, 8, params, threads=2).logbook] == \
        [r.deterministic() for r in result.logbook]
    piece = evolve(CONDITION, 8, params, max_new_generations=7)  # stops between draws
    rest = evolve(CONDITION, 8, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()))
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in result.logbook]
    assert "resample_interval" not in to_dict(every)  # neutral: stored keys unchanged
    with pytest.raises(ValueError, match="resample_interval"):
        replace(params, resample_interval=0)


#: GAParams' mutation weights, in the order of MUTATION_KINDS.
MUTATION_WEIGHT_FIELDS = ("replace_weight", "operand_weight", "pointer_weight", "opcode_weight", "insert_weight",
                          "delete_weight", "duplicate_weight", "transpose_weight", "unroll_weight",
                          "block_duplicate_weight")


def test_invalid_parameters_are_refused():
    # every kind's weight is named here: a kind added without it fails
    assert len(MUTATION_WEIGHT_FIELDS) == len(MUTATION_KINDS)
    assert GAParams(**dict(zip(MUTATION_WEIGHT_FIELDS, range(1, 11), strict=True))).mutation_weights == tuple(range(1, 11))
    for bad in (dict(population=1), dict(mutation_rate=-0.1), dict(crossover_rate=1.5),
                dict(elite_fraction=1.0), dict(training_noise="sometimes"), dict(stagnation_limit=0),
                dict.fromkeys(MUTATION_WEIGHT_FIELDS, 0), dict(eva3_share=0.1), dict(training_closeness_scale=0.0),
                dict(reading_niche_fraction=0.9), dict(reading_niche_fraction=-0.1)):
        with pytest.raises(ValueError):
            GAParams(**bad)


def test_evolution_learns_to_beat_doing_nothing():
    """Population 200, 100 generations, w = 0.2, 2–10: the best of three seeds (chosen, as in
    the paper, by training fitness) beats doing nothing on 30 fresh test pairs by at least 50.

    In the small-obstacle model, where this small budget was set (a reading costs 10 there; in the
    default model, at 20, such a short run ends near the blind approach).
    """
    from monitorgp.sim import SMALL_OBSTACLE

    params = replace(PAPER_LITERAL, population=200, max_generations=100)
    results = [evolve(CONDITION, seed, params, SMALL_OBSTACLE) for seed in (1, 2, 3)]
    best = max(results, key=lambda r: r.best_fitness)
    test = CONDITION.trials(0, 30, SMALL_OBSTACLE, stream=TEST_STREAM)
    from monitorgp import strategies

    nothing = evaluate(strategies.load("nothing"), test, SMALL_OBSTACLE).fitness[0]
    evolved = evaluate(best.best_genome, test, SMALL_OBSTACLE).fitness[0]
    assert evolved >= nothing + 50, format_program(best.best_genome)


def test_insertion_and_deletion_shift_the_genome_and_its_pointers():
    from monitorgp.evolve.operators import delete_command, insert_command

    genome = np.array([[Op.MOVE, 0, 0], [Op.TURNLEFT, 0, 0], [Op.MONITOR, 3, 0], [Op.NOP, 0, 0], [Op.MOVE, 0, 0]])
    pointers = np.array([1, 3, 5])
    c, p = genome.copy(), pointers.copy()
    insert_command(c, p, 1, int(Op.SETCOURSEGOAL), 0, 0)
    assert [int(x) for x in c[:, 0]] == [Op.MOVE, Op.SETCOURSEGOAL, Op.TURNLEFT, Op.MONITOR, Op.NOP]
    assert list(p) == [1, 4, 5]  # a handler starting at 1 gains the new command; later ones follow; the end stays
    c, p = genome.copy(), pointers.copy()
    delete_command(c, p, 0)
    assert [int(x) for x in c[:, 0]] == [Op.TURNLEFT, Op.MONITOR, Op.NOP, Op.MOVE, Op.NOP]
    assert list(p) == [0, 2, 4]
    # Through mutate: genomes stay legal and keep their length.
    rng = np.random.default_rng(9)
    commands, pointers = initial_population(rng, 300, 30, DEFAULT_LANGUAGE)
    changed = mutate(rng, commands, pointers, 0.1, (0, 0, 0, 0, 1, 1))
    assert changed.mean() > 0.9 and is_canonical(commands, pointers, 30)


def test_duplication_copies_a_command_beside_itself_and_a_zero_weight_changes_no_draw():
    from monitorgp.evolve.operators import _TAKES_EVA, DUPLICATE, UNIFORM, _forced_eva3, _mutate_at

    genome = np.array([[Op.SETCOURSEGOAL, 0, 0], [Op.MOVE, 0, 0], [Op.MONITOR, 3, 0], [Op.NOP, 0, 0]])
    rng = np.random.default_rng(4)
    for position in range(4):  # one duplication at each position of a one-genome batch
        c, p = genome[None].copy(), np.array([[2, 4, 4]])
        _mutate_at(rng, c, p, np.array([[0, position]]), np.array([DUPLICATE]), DEFAULT_LANGUAGE.modulus_table(),
                   UNIFORM.nop_share, _forced_eva3(UNIFORM), _TAKES_EVA, False, False)
        expected = [*genome[: position + 1].tolist(), genome[position].tolist(), *genome[position + 1 :].tolist()][:4]
        assert c[0].tolist() == expected, position
        assert p[0].tolist() == [3 if position < 2 else 2, 4, 4]  # pointers after it follow
    # Repeated duplication of a MOVE grows a blind approach step by step, and genomes stay legal.
    commands, pointers = initial_population(rng, 300, 30, DEFAULT_LANGUAGE)
    changed = mutate(rng, commands, pointers, 0.1, (0, 0, 0, 0, 0, 0, 1))
    assert changed.mean() > 0.9 and is_canonical(commands, pointers, 30)
    # With duplicate_weight 0 the mutations are those of the six kinds before it: the same draws.
    a, b = initial_population(np.random.default_rng(5), 50, 30, DEFAULT_LANGUAGE)
    a2, b2 = a.copy(), b.copy()
    mutate(np.random.default_rng(6), a, b, 0.2, (1, 1, 1, 1, 1, 1))
    mutate(np.random.default_rng(6), a2, b2, 0.2, (1, 1, 1, 1, 1, 1, 0))
    assert np.array_equal(a, a2) and np.array_equal(b, b2)


def test_an_insertion_into_a_nop_keeps_the_code_after_it():
    from monitorgp.evolve.operators import insert_command

    genome = np.array([[Op.SETCOURSEGOAL, 0, 0], [Op.MOVE, 0, 0], [Op.NOP, 0, 0], [Op.MONITOR, 3, 0],
                       [Op.MOVE, 0, 0]])
    c, p = genome.copy(), np.array([2, 3, 5])
    insert_command(c, p, 1, int(Op.TURNLEFT), 0, 0, True)
    # the NOP at 2 took the shift: the reading and the last MOVE are kept where they were
    assert [int(x) for x in c[:, 0]] == [Op.SETCOURSEGOAL, Op.TURNLEFT, Op.MOVE, Op.MONITOR, Op.MOVE]
    assert list(p) == [3, 3, 5]  # the segment that began at the NOP begins after the main program's last command
    c, p = genome.copy(), np.array([2, 3, 5])
    insert_command(c, p, 2, int(Op.TURNLEFT), 0, 0, True)  # on a NOP: it is overwritten, nothing shifts
    assert [int(x) for x in c[:, 0]] == [Op.SETCOURSEGOAL, Op.MOVE, Op.TURNLEFT, Op.MONITOR, Op.MOVE]
    assert list(p) == [2, 3, 5]
    # no NOP at or after it: the last command falls off, as without the option
    for j in (3, 4):
        kept, dropped = genome.copy(), genome.copy()
        pk, pd = np.array([1, 4, 4]), np.array([1, 4, 4])
        insert_command(kept, pk, j, int(Op.TURNRIGHT), 0, 0, True)
        insert_command(dropped, pd, j, int(Op.TURNRIGHT), 0, 0, False)
        assert np.array_equal(kept, dropped) and np.array_equal(pk, pd)
    # through mutate, insertion and duplication keep genomes legal
    rng = np.random.default_rng(11)
    commands, pointers = initial_population(rng, 300, 30, DEFAULT_LANGUAGE)
    changed = mutate(rng, commands, pointers, 0.1, (0, 0, 0, 0, 1, 0, 1), insertion_room="nop")
    assert changed.mean() > 0.9 and is_canonical(commands, pointers, 30)


def test_pointer_mutation_reflects_at_the_ends_instead_of_wrapping():
    from monitorgp.evolve.operators import _TAKES_EVA, POINTER, UNIFORM, _forced_eva3, _mutate_at

    n, length = 2000, 6
    commands = np.tile(np.array([[Op.MOVE, 0, 0]]), (n, length, 1))
    where = np.stack([np.arange(n), np.zeros(n, dtype=np.int64)], axis=1)  # one pointer mutation per genome
    kinds = np.full(n, POINTER)

    def mutated(start, reflect):
        pointers = np.full((n, 3), start)
        _mutate_at(np.random.default_rng(13), commands.copy(), pointers, where, kinds,
                   DEFAULT_LANGUAGE.modulus_table(), UNIFORM.nop_share, _forced_eva3(UNIFORM), _TAKES_EVA, False,
                   reflect)
        return pointers

    for start, inside, other_end in ((length, length - 1, 0), (0, 1, length)):
        wrapped, reflected = mutated(start, False), mutated(start, True)
        assert set(np.unique(wrapped).tolist()) == {start, inside, other_end}
        assert set(np.unique(reflected).tolist()) == {start, inside}  # never the other end
        # the same draws: where the wrapped pointer stayed on its side, the reflected one agrees
        near = wrapped != other_end
        assert np.array_equal(wrapped[near], reflected[near])
        assert (reflected[~near] == inside).all()


def test_transposition_moves_a_block_within_its_segment():
    from monitorgp.evolve.operators import segment_of, transpose_commands

    a, b, c, d, e, f = ([Op.MOVE, 0, 0], [Op.TURNLEFT, 0, 0], [Op.TURNRIGHT, 0, 0], [Op.SETCOURSEGOAL, 0, 0],
                        [Op.MONITOR, 3, 0], [Op.NOP, 0, 0])
    genome = np.array([a, b, c, d, e, f])
    pointers = np.array([4, 4, 6])  # main 0..3, the EVA 1 handler 4..5
    assert segment_of(pointers, 6, 2) == (0, 4) and segment_of(pointers, 6, 4) == (4, 6)
    g = genome.copy()
    transpose_commands(g, pointers, 0, 2, 0.99)  # [a b] to the segment's last place
    assert g.tolist() == [c, d, a, b, e, f]
    g = genome.copy()
    transpose_commands(g, pointers, 2, 4, 0.0)  # [c d] (the segment ends first) to its first place
    assert g.tolist() == [c, d, a, b, e, f]
    g = genome.copy()
    transpose_commands(g, pointers, 1, 1, 0.5)  # [b] to place 2 of the places 0, 2, 3
    assert g.tolist() == [a, c, b, d, e, f]
    g = genome.copy()
    transpose_commands(g, pointers, 4, 2, 0.3)  # a block that is its whole segment stays
    assert g.tolist() == genome.tolist()
    assert pointers.tolist() == [4, 4, 6]
    # through mutate: every segment keeps its commands (in another order), pointers are untouched
    rng = np.random.default_rng(14)
    commands, pointers = initial_population(rng, 300, 30, DEFAULT_LANGUAGE)
    before, pointers_before = commands.copy(), pointers.copy()
    changed = mutate(rng, commands, pointers, 0.1, (0, 0, 0, 0, 0, 0, 0, 1))
    assert changed.mean() > 0.9 and is_canonical(commands, pointers, 30)
    assert np.array_equal(pointers, pointers_before)
    assert (commands != before).any(axis=(1, 2)).mean() > 0.5
    for i in range(300):
        cuts = sorted({0, 30, *pointers[i].tolist()})
        for lo, hi in zip(cuts, cuts[1:], strict=False):
            assert sorted(map(tuple, commands[i, lo:hi].tolist())) == sorted(map(tuple, before[i, lo:hi].tolist()))


def test_block_duplication_copies_a_block_before_itself_within_its_segment():
    from monitorgp.evolve.operators import DUPLICATE_BLOCK, duplicate_block

    a, b, c, d, e, n = ([Op.MOVE, 0, 0], [Op.TURNLEFT, 0, 0], [Op.TURNRIGHT, 0, 0], [Op.SETCOURSEGOAL, 0, 0],
                        [Op.MONITOR, 3, 0], [Op.NOP, 0, 0])
    genome = np.array([d, a, b, c, e, n, n, n])
    pointers = np.array([4, 8, 8])  # main 0..3, the EVA 1 handler 4..7
    g, p = genome.copy(), pointers.copy()
    duplicate_block(g, p, 1, 2, True)  # [a b] twice; the shift ends in the handler's first NOP
    assert g.tolist() == [d, a, b, a, b, c, e, n] and p.tolist() == [6, 8, 8]
    g, p = genome.copy(), pointers.copy()
    duplicate_block(g, p, 2, 4, True)  # cut at the end of the main program: [b c]
    assert g.tolist() == [d, a, b, c, b, c, e, n] and p.tolist() == [6, 8, 8]
    g, p = genome.copy(), pointers.copy()
    duplicate_block(g, p, 1, 3, False)  # without room from NOPs the last commands fall off
    assert g.tolist() == [d, a, b, c, a, b, c, e] and p.tolist() == [7, 8, 8]
    # the step it is for: three more blind MOVEs before a reduction, in one mutation
    ladder = np.array([d, a, a, [Op.LOOP_TIMES, 4, 0], e, [Op.LOOP_EVA, 3, 0], a, n, n, n, n])
    lp = np.array([11, 11, 11])
    duplicate_block(ladder, lp, 1, 1, True)  # 3 MOVEs
    duplicate_block(ladder, lp, 1, 3, True)  # 6
    assert [int(x) for x in ladder[:7, 0]] == [Op.SETCOURSEGOAL, *[Op.MOVE] * 6]
    assert [int(x) for x in ladder[7:, 0]] == [Op.LOOP_TIMES, Op.MONITOR, Op.LOOP_EVA, Op.MOVE]
    # through mutate, alone: genomes stay canonical, and nothing is lost but what room demands
    rng = np.random.default_rng(15)
    commands, pointers = initial_population(rng, 300, 30, DEFAULT_LANGUAGE)
    weights = tuple(1.0 if k == DUPLICATE_BLOCK else 0.0 for k in range(DUPLICATE_BLOCK + 1))
    before = commands.copy()
    changed = mutate(rng, commands, pointers, 0.05, weights, insertion_room="nop")
    assert changed.mean() > 0.5 and is_canonical(commands, pointers, 30)
    assert (commands != before).any(axis=(1, 2)).mean() > 0.5


def _same_but_steps(a, b):
    """Whether two programs' evaluations agree in everything but the steps taken."""
    from monitorgp.sim import kernel

    keep = [i for i in range(a.measures.shape[-1]) if i != kernel.M_STEPS]
    return np.array_equal(a.measures[..., keep], b.measures[..., keep])


def test_unrolling_writes_a_trailing_loop_out_and_rolling_writes_it_back():
    from monitorgp.evolve.operators import unroll_or_roll

    scg, move, left, nop = [Op.SETCOURSEGOAL, 0, 0], [Op.MOVE, 0, 0], [Op.TURNLEFT, 0, 0], [Op.NOP, 0, 0]
    monitor, stop = [Op.MONITOR, 3, 0], [Op.IF_STOP, 3, 20]
    # main: SETCOURSEGOAL, LOOP 3 TIMES / MOVE / TURNLEFT; the EVA 1 handler: NOP MONITOR NOP NOP NOP IF
    genome = np.array([scg, [Op.LOOP_TIMES, 2, 0], move, left, nop, monitor, nop, nop, nop, stop])
    pointers = np.array([4, 10, 10])
    c, p = genome.copy(), pointers.copy()
    assert unroll_or_roll(c, p, 1, 10)
    # the body's three copies; the three places from the handler's last NOPs; the handler follows
    assert c.tolist() == [scg, move, left, move, left, move, left, nop, monitor, stop]
    assert p.tolist() == [7, 10, 10]
    r, rp = c.copy(), p.copy()
    assert unroll_or_roll(r, rp, 1, 10)  # rolled back: the freed places are NOPs before the loop
    assert r.tolist() == [scg, nop, nop, nop, [Op.LOOP_TIMES, 2, 0], move, left, nop, monitor, stop]
    assert rp.tolist() == [7, 10, 10]
    # without room, or with a loop in the body, nothing changes
    crowded = genome.copy()
    crowded[4:9] = [monitor] * 5
    assert not unroll_or_roll(crowded, pointers.copy(), 1, 10)
    nested = genome.copy()
    nested[3] = [Op.LOOP_TIMES, 1, 0]
    assert not unroll_or_roll(nested, pointers.copy(), 1, 10)
    assert not unroll_or_roll(genome.copy(), pointers.copy(), 2, 10)  # MOVE TURNLEFT: no copies to roll
    # each form does what the other does: the same moves, turns, readings and stops
    trials = CONDITION.trials(3, 40)
    batch = GenomeBatch.uniform(np.stack([genome, c, r]), np.stack([pointers, p, rp]))
    runs = [evaluate(batch.slice(i, i + 1), trials) for i in range(3)]
    assert _same_but_steps(runs[0], runs[1]) and _same_but_steps(runs[0], runs[2])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), length=st.integers(2, 30), nop_share=st.floats(0.0, 0.8))
def test_unrolling_and_rolling_keep_what_a_program_does(seed, length, nop_share):
    from monitorgp.evolve.operators import unroll_or_roll
    from monitorgp.sim import kernel

    rng = np.random.default_rng(seed)
    commands, pointers = initial_population(rng, 12, length, DEFAULT_LANGUAGE, CommandDistribution(nop_share))
    # loops over straight code at the ends of segments, as evolution builds them
    commands[:, -3:] = [[Op.LOOP_TIMES, rng.integers(0, 10), 0], [Op.MOVE, 0, 0], [Op.MOVE, 0, 0]][-min(3, length):]
    trials = CONDITION.trials(seed % 1000, 6)
    for i in range(len(commands)):
        for j in range(length):
            c, p = commands[i].copy(), pointers[i].copy()
            if not unroll_or_roll(c, p, j, 10):
                assert np.array_equal(c, commands[i]) and np.array_equal(p, pointers[i])
                continue
            assert is_canonical(c, p, length)
            before = evaluate(GenomeBatch.uniform(commands[i][None], pointers[i][None]), trials)
            after = evaluate(GenomeBatch.uniform(c[None], p[None]), trials)
            within = (before.measures[..., kernel.M_END_REASON] != kernel.END_BUDGET) & (
                after.measures[..., kernel.M_END_REASON] != kernel.END_BUDGET)
            keep = [k for k in range(len(kernel.MEASURE_NAMES)) if k not in (kernel.M_STEPS, kernel.M_END_REASON)]
            assert np.array_equal(before.measures[within][:, keep], after.measures[within][:, keep]), (i, j)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), length=st.integers(1, 40), rate=st.floats(0.0, 1.0),
       room=st.sampled_from(["last", "nop"]), ends=st.sampled_from(["wrap", "reflect"]),
       weights=st.lists(st.floats(0.0, 2.0), min_size=10, max_size=10).filter(lambda w: sum(w) > 0))
def test_every_mutation_keeps_genomes_canonical_and_pointers_in_range(seed, length, rate, room, ends, weights):
    rng = np.random.default_rng(seed)
    commands, pointers = initial_population(rng, 20, length, DEFAULT_LANGUAGE)
    mutate(rng, commands, pointers, rate, tuple(weights), DEFAULT_LANGUAGE, insertion_room=room, pointer_ends=ends)
    assert is_canonical(commands, pointers, length)


def test_the_variation_levers_are_deterministic_across_threads_and_a_resume():
    params = replace(SMALL, max_generations=14, insert_weight=1.0, duplicate_weight=1.0, transpose_weight=1.0,
                     unroll_weight=1.0, block_duplicate_weight=1.0, insertion_room="nop", pointer_ends="reflect",
                     mutation_rate=0.05, training_strata=True)
    def rows(result):
        return [r.deterministic() for r in result.logbook]

    whole = evolve(CONDITION, 6, params, threads=1)
    assert rows(evolve(CONDITION, 6, params, threads=2)) == rows(whole)
    piece = evolve(CONDITION, 6, params, max_new_generations=5, threads=2)
    rest = evolve(CONDITION, 6, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=1)
    assert (rest.best_genome, rest.best_fitness) == (whole.best_genome, whole.best_fitness)
    assert rows(piece) + rows(rest) == rows(whole)
    # and they change the search: the same seed without them goes another way
    plain = evolve(CONDITION, 6, replace(params, transpose_weight=0.0, unroll_weight=0.0, block_duplicate_weight=0.0,
                                         insertion_room="last", pointer_ends="wrap", training_strata=False), threads=1)
    assert rows(plain) != rows(whole)
    without_blocks = evolve(CONDITION, 6, replace(params, block_duplicate_weight=0.0), threads=1)
    assert rows(without_blocks) != rows(whole)


def test_training_fitness_can_be_shaped_but_retests_use_the_model():
    from monitorgp.experiment import RunSpec, retest

    params = replace(SMALL, training_closeness_scale=3.0, max_generations=5)
    scorer = Scorer(CONDITION, 1, params)
    assert scorer.training_sim.closeness_scale == 3.0 and scorer.sim.closeness_scale == 1.0
    result = evolve(CONDITION, 1, params)
    shaped = evaluate(result.best_genome, scorer.training_trials(0), scorer.training_sim).fitness[0]
    assert result.best_fitness == pytest.approx(shaped)
    spec = RunSpec(CONDITION, 1, params)
    trials = retest(spec, result.best_genome)
    test = CONDITION.trials(0, params.test_pairs, stream=TEST_STREAM)
    assert np.mean([t["fitness"] for t in trials]) == pytest.approx(evaluate(result.best_genome, test).fitness[0])


def test_paper_literal_settings_are_spec_section_6():
    from monitorgp.evolve import PAPER_LITERAL as P

    assert (P.population, P.mutation_rate, P.crossover_rate, P.elite_fraction, P.tournament_size) == (800, 1 / 500, 0.1, 0.1, 2)
    assert (P.stagnation_limit, P.max_generations, P.training_pairs, P.training_noise) == (120, 1000, 15, "fixed")
    assert P.mutation_weights == (1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert (P.insertion_room, P.pointer_ends, P.final_selection_archive) == ("last", "wrap", False)
    assert (P.eva3_share, P.training_closeness_scale, P.max_mutation_rate, P.max_crossover_rate) == (0.25, None, 1 / 30, 0.5)
    assert P.reading_niche_fraction == 0


def test_the_stored_base_holds_every_added_setting_at_its_neutral_value():
    # Stored definitions leave out settings at their neutral value and are read on top of
    # STORED_BASE: a default changed later must not leak into it.
    from dataclasses import fields

    from monitorgp.evolve import STORED_BASE

    added = [f for f in fields(GAParams) if "neutral" in f.metadata]
    assert len(added) >= 5
    for f in added:
        assert getattr(STORED_BASE, f.name) == f.metadata["neutral"], f.name


@pytest.mark.parametrize("setting", ["resampled-raced", "confirmed"])
def test_the_resampled_raced_settings_are_deterministic_across_threads_and_a_resume(setting):
    from monitorgp.evolve import GA_SETTINGS

    # Small, but over three draws of noise (generations 0, 20 and 40) and the final choice.
    params = replace(GA_SETTINGS[setting], population=60, max_generations=45, final_selection_pairs=40,
                     report_pairs=200)

    def rows(result):
        return [r.deterministic() for r in result.logbook]

    whole = evolve(CONDITION, 5, params, threads=1)
    assert whole.generations == 45
    assert rows(evolve(CONDITION, 5, params, threads=2)) == rows(whole)
    piece = evolve(CONDITION, 5, params, max_new_generations=27, threads=2)
    rest = evolve(CONDITION, 5, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=1)
    assert rows(piece) + rows(rest) == rows(whole)
    assert (rest.best_genome, rest.best_fitness) == (whole.best_genome, whole.best_fitness)
    assert rest.state.trials == whole.state.trials


def test_calibrated_settings_are_deterministic_and_resumable():
    from monitorgp.evolve import CALIBRATED

    params = replace(CALIBRATED, population=50, max_generations=20, training_pairs=20)
    a = evolve(CONDITION, 3, params, threads=1)
    b = evolve(CONDITION, 3, params, threads=2)
    assert [r.deterministic() for r in a.logbook] == [r.deterministic() for r in b.logbook]
    piece = evolve(CONDITION, 3, params, max_new_generations=7)
    rest = evolve(CONDITION, 3, params, checkpoint=piece.state)
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in a.logbook]
    assert rest.best_genome == a.best_genome


def test_final_selection_picks_the_elite_member_best_on_more_training_pairs_by_the_model_fitness():
    from monitorgp.evolve import CALIBRATED

    params = replace(CALIBRATED, population=60, max_generations=15, training_pairs=15, final_selection_pairs=200,
                     final_selection_unseen=False)
    assert params.training_closeness_scale is not None  # training is shaped; the selection must not be
    plain = evolve(CONDITION, 4, replace(params, final_selection_pairs=0))
    chosen = evolve(CONDITION, 4, params)
    assert [r.deterministic() for r in chosen.logbook] == [r.deterministic() for r in plain.logbook]
    wide = CONDITION.trials(4, 200)
    scorer = Scorer(CONDITION, 4, params)
    top = np.argsort(-plain.state.fitness, kind="stable")[: params.elite_count]
    candidates = evaluate(GenomeBatch.uniform(plain.state.commands[top], plain.state.pointers[top]), wide,
                          scorer.sim).fitness
    assert chosen.best_fitness == pytest.approx(max(candidates.max(), evaluate(plain.best_genome, wide, scorer.sim).fitness[0]))
    assert chosen.best_fitness == pytest.approx(evaluate(chosen.best_genome, wide, scorer.sim).fitness[0])
    shaped = scorer.training_fitness(chosen.best_genome.commands[None], chosen.best_genome.pointers[None], wide)[0]
    assert shaped != pytest.approx(chosen.best_fitness)
    again = evolve(CONDITION, 4, params, checkpoint=chosen.state)  # finished: selecting again changes nothing
    assert again.best_genome == chosen.best_genome and again.best_fitness == chosen.best_fitness

def test_unseen_final_selection_scores_the_elite_only_on_pairs_the_search_never_saw():
    from monitorgp.evolve import CALIBRATED

    params = replace(CALIBRATED, population=60, max_generations=15, training_pairs=15, final_selection_pairs=100,
                     final_selection_unseen=True)
    plain = evolve(CONDITION, 4, replace(params, final_selection_pairs=0))
    chosen = evolve(CONDITION, 4, params)
    assert [r.deterministic() for r in chosen.logbook] == [r.deterministic() for r in plain.logbook]
    unseen = CONDITION.trials(4, 100, first=15)
    training = CONDITION.trials(4, 15)
    assert not np.any(np.isin(unseen.pairs.start_x, training.pairs.start_x))  # really other pairs
    sim = Scorer(CONDITION, 4, params).sim
    top = np.argsort(-plain.state.fitness, kind="stable")[: params.elite_count]
    candidates = evaluate(GenomeBatch.uniform(plain.state.commands[top], plain.state.pointers[top]), unseen, sim).fitness
    best = max(candidates.max(), evaluate(plain.best_genome, unseen, sim).fitness[0])
    assert chosen.best_fitness == pytest.approx(best)
    assert chosen.best_fitness == pytest.approx(evaluate(chosen.best_genome, unseen, sim).fitness[0])
    # the score differs from the one on the pairs that begin with the training pairs (the former default)
    mixed = evolve(CONDITION, 4, replace(params, final_selection_unseen=False))
    assert mixed.best_fitness != pytest.approx(chosen.best_fitness)
    again = evolve(CONDITION, 4, params, checkpoint=chosen.state)
    assert again.best_genome == chosen.best_genome and again.best_fitness == chosen.best_fitness



def test_final_selection_by_successive_halving_keeps_the_better_half_on_ever_more_unseen_pairs():
    from monitorgp.evolve import CALIBRATED

    params = replace(CALIBRATED, population=60, max_generations=15, training_pairs=15, final_selection_pairs=40,
                     final_selection_unseen=True, final_selection_rounds=3, report_pairs=50)
    plain = evolve(CONDITION, 4, replace(params, final_selection_pairs=0, report_pairs=0))
    chosen = evolve(CONDITION, 4, params)
    assert [r.deterministic() for r in chosen.logbook] == [r.deterministic() for r in plain.logbook]
    scorer = Scorer(CONDITION, 4, params)
    sim = scorer.sim
    # The candidates by hand: the best so far, then the elite; one per behaviour, the first.
    top = np.argsort(-plain.state.fitness, kind="stable")[: params.elite_count]
    genomes = [plain.best_genome] + [Genome(plain.state.commands[i], plain.state.pointers[i]) for i in top]
    distinct, seen = [], set()
    for genome in genomes:
        key = behaviour_keys(GenomeBatch.uniform(genome.commands[None], genome.pointers[None]), sim.language)[0]
        if key not in seen:
            seen.add(key)
            distinct.append(genome)
    assert 2 < len(distinct) < len(genomes)  # some clones, and enough candidates for three rounds
    # Rounds on 40, 80 and 160 further pairs after the training pairs, each on the better half.
    blocks = [CONDITION.trials(4, 40, first=15), CONDITION.trials(4, 80, first=55), CONDITION.trials(4, 160, first=135)]
    alive, totals, counts, spent = list(range(len(distinct))), np.zeros(len(distinct)), np.zeros(len(distinct)), 0
    for r, block in enumerate(blocks):
        if r:
            means = totals / np.maximum(counts, 1)
            alive = sorted(sorted(alive, key=lambda i: -means[i])[: (len(alive) + 1) // 2])
        for i in alive:
            totals[i] += evaluate(distinct[i], block, sim).fitness[0] * len(block)
            counts[i] += len(block)
            spent += len(block)
    winner = max(alive, key=lambda i: (totals[i] / counts[i], -i))
    assert chosen.best_genome == distinct[winner]
    # its score is its mean over the 280 pairs it met, one stretch of the training stream
    assert chosen.best_fitness == pytest.approx(evaluate(chosen.best_genome, CONDITION.trials(4, 280, first=15),
                                                         sim).fitness[0])
    assert chosen.state.trials == plain.state.trials + spent + 50  # every scoring counted, the report's too
    # the reported fitness's pairs come after every pair the selection could use
    report = scorer.report_trials()
    assert np.array_equal(report.pairs.start_x, CONDITION.trials(4, 15 + 280 + 50).pairs.start_x[295:])
    again = evolve(CONDITION, 4, params, checkpoint=GAState.from_bytes(chosen.state.to_bytes()))
    assert again.best_genome == chosen.best_genome and again.best_fitness == chosen.best_fitness
    assert again.state.trials == chosen.state.trials  # a finished run resumed does not choose again
    # any thread count, straight or in pieces: the same choice at the same cost
    piece = evolve(CONDITION, 4, params, max_new_generations=6, threads=2)
    rest = evolve(CONDITION, 4, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=1)
    assert (rest.best_genome, rest.best_fitness, rest.state.trials, rest.state.reported_fitness) == (
        chosen.best_genome, chosen.best_fitness, chosen.state.trials, chosen.state.reported_fitness)


def test_reading_niche_keeps_the_best_reading_driven_genomes_beside_the_elite():
    from monitorgp.evolve import CALIBRATED

    params = replace(CALIBRATED, population=200, max_generations=12, training_pairs=15, reading_niche_fraction=0.05,
                     training_noise="fixed")  # fixed: fitness is compared with the fixed trials
    scorer = Scorer(CONDITION, 0, params)  # a seed whose first population holds a reading-driven genome
    state, _ = initial_state(scorer)
    kept_niche = 0
    for _ in range(10):
        order = np.argsort(-state.fitness, kind="stable")
        elite = list(order[: params.elite_count])
        outside = [i for i in order[params.elite_count :] if state.reading_driven[i] >= 0.5]
        expected = elite + outside[: params.reading_niche_count]
        new, _ = next_generation(scorer, state)
        for j, i in enumerate(expected):  # copied unchanged, at the front
            assert np.array_equal(new.commands[j], state.commands[i]) and new.fitness[j] == state.fitness[i]
        kept_niche += len(expected) - len(elite)
        state = new
    assert kept_niche > 0  # the niche was not empty, so the test tested something
    fresh = evaluate(GenomeBatch.uniform(state.commands, state.pointers), scorer.fixed_trials(), scorer.training_sim)
    assert np.array_equal(state.reading_driven, (fresh.measure("pr_distance") > 0).mean(axis=1))  # cached = fresh
    whole = evolve(CONDITION, 0, params)
    piece = evolve(CONDITION, 0, params, max_new_generations=5)
    rest = evolve(CONDITION, 0, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()))
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in whole.logbook]
    assert rest.best_genome == whole.best_genome


def test_a_checkpoint_without_reading_driven_shares_reads_back_as_zeros():
    import json

    state, _ = initial_state(Scorer(CONDITION, 9, SMALL))
    data = state.to_bytes()
    size = int.from_bytes(data[:4], "little")
    header = json.loads(data[4 : 4 + size])
    assert np.array_equal(GAState.from_bytes(data).reading_driven, state.reading_driven)
    del header["arrays"]["reading_driven"]  # as written before the niche existed
    head = json.dumps(header).encode()
    old = GAState.from_bytes(len(head).to_bytes(4, "little") + head + data[4 + size :])
    assert np.array_equal(old.fitness, state.fitness) and not old.reading_driven.any()
    assert len(old.reading_driven) == len(old.fitness)


def test_sizes_that_would_not_fit_in_memory_are_refused():
    from monitorgp.evolve.params import MAX_GENOME_LENGTH, MAX_PAIRS

    for bad in (dict(population=10**6, training_pairs=60), dict(training_pairs=MAX_PAIRS + 1),
                dict(genome_length=MAX_GENOME_LENGTH + 1), dict(final_selection_pairs=MAX_PAIRS + 1)):
        with pytest.raises(ValueError, match="at most|in 1"):
            GAParams(**bad)


# ----------------------------------------------------------------------------- the behaviour cache


def test_a_change_in_dead_code_keeps_the_behaviour_key_and_a_live_one_does_not():
    from monitorgp.language import behaviour_keys, parse_program

    text = ("MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n  LOOP 4 TIMES\n  MOVE\n"
            "EVA 3 HANDLER:\n  TURNLEFT\n  MOVE\n")  # no ENABLE EVA 3: the handler is dead code
    base = parse_program(text)

    def variant(index, command):
        commands = base.commands.copy()
        commands[index] = command
        return Genome(commands, base.pointers)

    dead = variant(5, [int(Op.MOVE), 0, 0])  # TURNLEFT -> MOVE inside the dead handler
    unused = variant(4, [int(Op.MOVE), 7, 93])  # operands MOVE does not read
    beyond = variant(3, [int(Op.LOOP_TIMES), 13, 0])  # LOOP 4 TIMES as a = 3 + 10: the same count
    live = variant(4, [int(Op.TURNLEFT), 0, 0])  # the MOVE of the main program
    enabled = variant(0, [int(Op.ENABLE), 3, 0])  # now the handler can run: its code counts
    keys = behaviour_keys(GenomeBatch.from_genomes([base, dead, unused, beyond, live, enabled]))
    assert keys[0] == keys[1] == keys[2] == keys[3]
    assert len({keys[0], keys[4], keys[5]}) == 3
    trials = CONDITION.trials(3, 15)
    measures = evaluate(GenomeBatch.from_genomes([base, dead, unused, beyond]), trials).measures
    assert all(np.array_equal(measures[0], m) for m in measures[1:])


def test_genomes_with_equal_behaviour_keys_have_equal_measures():
    from monitorgp.language import behaviour_keys

    rng = np.random.default_rng(17)
    batch = random_batch(rng, 600, 30)
    commands, pointers = batch.commands.copy(), batch.pointers.copy()
    mutate(rng, commands, pointers, 0.05, GAParams().mutation_weights, DEFAULT_LANGUAGE,
           GAParams().command_distribution)
    both = GenomeBatch.uniform(np.concatenate([batch.commands, commands]), np.concatenate([batch.pointers, pointers]))
    keys = behaviour_keys(both)
    measures = evaluate(both, CONDITION.trials(4, 15)).measures
    groups: dict[bytes, int] = {}
    same = 0
    for i, key in enumerate(keys):
        if key in groups:
            same += 1
            assert np.array_equal(measures[i], measures[groups[key]])
        else:
            groups[key] = i
    assert same > 100  # many mutations land in dead code: the test has cases to check


def test_cached_fitness_is_the_fitness_a_fresh_evaluation_gives():
    params = replace(CALIBRATED, population=150, max_generations=25, final_selection_pairs=0)
    result = evolve(CONDITION, 21, params)
    state = result.state
    fresh = Scorer(CONDITION, 21, params).population(state.commands, state.pointers, state.generation)
    assert np.array_equal(state.fitness, fresh.fitness) and np.array_equal(state.reading_driven, fresh.reading_driven)
    assert np.array_equal(state.cells, fresh.cells)
    saved = [row.evaluations for row in result.logbook[1:]]
    assert sum(saved) < (params.population - params.elite_count) * 25  # something was saved


@pytest.mark.parametrize("distribution", [CommandDistribution(), CommandDistribution(nop_share=0.3, eva3_share=0.5)])
def test_one_random_command_draws_what_a_batch_of_one_draws(distribution):
    """Mutation draws commands one at a time: same values and same random stream as the batch form."""
    from monitorgp.evolve.operators import random_command

    one, batch = np.random.default_rng(8), np.random.default_rng(8)
    moduli = DEFAULT_LANGUAGE.modulus_table()
    for k in range(3000):
        assert random_command(one, moduli, distribution) == tuple(
            int(v) for v in random_commands(batch, (1,), DEFAULT_LANGUAGE, distribution)[0])
        if k % 5 == 0:
            assert one.random() == batch.random()


# ----------------------------------------------------------------------------- the behaviour archive

ARCHIVED = replace(CALIBRATED, training_noise="fixed", population=80, max_generations=15, training_pairs=15,
                   archive_share=0.25)


def test_behaviour_cells_classify_readings_moves_by_reading_and_stops():
    from monitorgp.evolve.archive import CELLS, behaviour_cells
    from monitorgp.language import parse_program

    trials = CONDITION.trials(0, 20)
    nothing = parse_program("MAIN:\n  NOP\n")
    blind = parse_program("MAIN:\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  MOVE\n")
    pr = parse_program("MAIN:\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  MONITOR EVA 3\n  IF EVA 3 <= 0.5 THEN STOP\n"
                       "  LOOP EVA 3 TIMES\n  LOOP 4 TIMES\n  MOVE\n")
    once = parse_program("MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n  LOOP 5 TIMES\n  MOVE\n")
    measures = evaluate(GenomeBatch.from_genomes([nothing, blind, pr, once]), trials).measures
    cells = behaviour_cells(measures)
    assert cells[0] == cells[1] == 0  # no reading, nothing moved by one, no STOP
    readings = measures[2, :, 4].mean()
    assert readings > 2.5
    stops = (measures[2, :, 12] == 1).mean() >= 0.5
    assert cells[2] % 2 == stops and cells[2] // 10 >= 3 and (cells[2] // 2) % 5 == 4  # all its moves follow readings
    assert cells[3] // 10 == 1 and cells[3] % 2 == 0 and (cells[3] // 2) % 5 == 4  # one reading, moved by it
    assert len(set(cells.tolist())) == 3 and cells.max() < CELLS


def test_archive_keeps_the_best_of_each_cell_and_draws_only_filled_cells():
    from monitorgp.evolve.archive import Archive

    archive = Archive.empty(2)
    commands = np.arange(5 * 2 * 3).reshape(5, 2, 3)
    pointers = np.arange(15).reshape(5, 3)
    fitness = np.array([3.0, 5.0, 5.0, 1.0, 2.0])
    cells = np.array([7, 7, 7, 9, 9])
    updated = archive.update(commands, pointers, fitness, cells)
    assert updated.filled.tolist() == [7, 9]
    assert np.array_equal(updated.commands[7], commands[1]) and updated.fitness[7] == 5.0  # first of the equal best
    assert np.array_equal(updated.pointers[9], pointers[4]) and updated.fitness[9] == 2.0
    assert np.isneginf(archive.fitness).all()  # the old archive is unchanged (a state is a value)
    same = updated.update(commands[[0]], pointers[[0]], np.array([5.0]), np.array([7]))
    assert same is updated  # an equal newcomer does not replace
    better = updated.update(commands[[3]], pointers[[3]], np.array([6.0]), np.array([9]))
    assert np.array_equal(better.commands[9], commands[3]) and better.fitness[9] == 6.0 and better.fitness[7] == 5.0
    drawn = better.draw(np.random.default_rng(0), 200)
    assert set(drawn.tolist()) == {7, 9}


def test_a_run_with_an_archive_keeps_it_exact_and_resumes():
    from monitorgp.evolve.archive import behaviour_cells

    whole = evolve(CONDITION, 4, ARCHIVED, threads=1)
    state = whole.state
    archive = state.archive
    assert len(archive.filled) >= 3
    filled = archive.filled
    scorer = Scorer(CONDITION, 4, ARCHIVED)
    fresh = evaluate(GenomeBatch.uniform(archive.commands[filled], archive.pointers[filled]), scorer.fixed_trials(),
                     scorer.training_sim)
    fitness = scorer.reward(fresh)
    assert np.array_equal(fitness, archive.fitness[filled])  # each member's fitness, and
    assert np.array_equal(behaviour_cells(fresh.measures), filled)  # each in its own cell
    population = evaluate(GenomeBatch.uniform(state.commands, state.pointers), scorer.fixed_trials(),
                          scorer.training_sim)
    fitness = scorer.reward(population)
    assert np.array_equal(fitness, state.fitness)
    assert np.array_equal(behaviour_cells(population.measures), state.cells)
    for cell in filled:  # no member of the last population beats its cell's archive member
        assert state.fitness[state.cells == cell].max(initial=-np.inf) <= archive.fitness[cell]
    two = evolve(CONDITION, 4, ARCHIVED, threads=2)
    assert [r.deterministic() for r in two.logbook] == [r.deterministic() for r in whole.logbook]
    piece = evolve(CONDITION, 4, ARCHIVED, max_new_generations=6)
    rest = evolve(CONDITION, 4, ARCHIVED, checkpoint=GAState.from_bytes(piece.state.to_bytes()))
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in whole.logbook]
    assert np.array_equal(rest.state.archive_fitness, archive.fitness)
    plain = evolve(CONDITION, 4, replace(ARCHIVED, archive_share=0.0))
    assert plain.state.archive is None
    assert [r.deterministic() for r in plain.logbook] != [r.deterministic() for r in whole.logbook]


def test_stratified_training_starts_cover_the_range_and_keep_everything_else():
    from scipy import stats

    from monitorgp.sim import stratified

    lo, hi = CONDITION.distance
    trials = CONDITION.trials(21, 120)
    spread = stratified(trials, CONDITION.distance, (15, 105), 21)
    for first, n in ((0, 15), (15, 105)):  # each group holds one start in each n-th of the range
        d = spread.pairs.start_distance[first:first + n]
        assert sorted(np.floor((d - lo) / (hi - lo) * n).astype(int).tolist()) == list(range(n))
        # and keeps the pair's place within its stratum: the i.i.d. draw, rescaled
        u = (trials.pairs.start_distance[first:first + n] - lo) / (hi - lo)
        assert np.allclose(((d - lo) / (hi - lo) * n) % 1.0, u, atol=1e-9)
    p, q = spread.pairs, trials.pairs
    for name in ("goal_x", "goal_y", "heading", "goal_direction"):
        assert np.array_equal(getattr(p, name), getattr(q, name))
    assert spread.normals is trials.normals
    # each start lies on its face's normal through the goal, at its distance (as drawn pairs do)
    assert np.allclose(np.hypot(p.start_x - p.goal_x, p.start_y - p.goal_y), p.start_distance)
    assert np.allclose(np.hypot(q.start_x - p.start_x, q.start_y - p.start_y),
                       np.abs(q.start_distance - p.start_distance))
    # over many seeds the starts are still uniform on the range
    pooled = np.concatenate([stratified(CONDITION.trials(s, 40), CONDITION.distance, (40,), s).pairs.start_distance
                             for s in range(50)])
    assert stats.kstest((pooled - lo) / (hi - lo), "uniform").pvalue > 1e-3
    # a raced run scores its race and the rest on the strata; every other set of pairs stays i.i.d.
    from monitorgp.evolve import RACED_DUP

    scorer = Scorer(CONDITION, 21, replace(RACED_DUP, training_strata=True))
    plain = Scorer(CONDITION, 21, RACED_DUP)
    assert np.array_equal(scorer.fixed_trials().pairs.start_distance, spread.pairs.start_distance)
    first, rest = scorer.race_trials()
    assert np.array_equal(first.pairs.start_x, spread.pairs.start_x[:15])
    assert np.array_equal(rest.pairs.start_x, spread.pairs.start_x[15:])
    assert np.array_equal(scorer.selection_trials().pairs.start_x, plain.selection_trials().pairs.start_x)
    assert np.array_equal(scorer.report_trials().pairs.start_x, plain.report_trials().pairs.start_x)
    with pytest.raises(ValueError):
        stratified(trials, CONDITION.distance, (100,), 21)


def test_the_final_selection_may_choose_among_the_archive_too():
    params = replace(ARCHIVED, final_selection_pairs=60)
    elite_only = evolve(CONDITION, 4, params, threads=1)
    with_archive = evolve(CONDITION, 4, replace(params, final_selection_archive=True), threads=2)
    # the search is the same; only the end chooses among more candidates, on the same pairs
    assert [r.deterministic() for r in with_archive.logbook] == [r.deterministic() for r in elite_only.logbook]
    archive = with_archive.state.archive
    assert len(archive.filled) >= 3
    assert with_archive.best_fitness >= elite_only.best_fitness
    scorer = Scorer(CONDITION, 4, params)
    members = scorer.model_fitness(archive.commands[archive.filled], archive.pointers[archive.filled],
                                   scorer.selection_trials())
    assert with_archive.best_fitness == max(elite_only.best_fitness, members.max())
    assert with_archive.state.trials == elite_only.state.trials + 60 * len(archive.filled)
    # resumed from before its end, it chooses the same
    piece = evolve(CONDITION, 4, replace(params, final_selection_archive=True), max_new_generations=6)
    rest = evolve(CONDITION, 4, replace(params, final_selection_archive=True),
                  checkpoint=GAState.from_bytes(piece.state.to_bytes()))
    assert (rest.best_genome, rest.best_fitness) == (with_archive.best_genome, with_archive.best_fitness)


def test_a_shaped_tail_keeps_the_models_reward_near_the_goal_and_a_flatter_one_far_from_it():
    params = replace(CALIBRATED, population=40, max_generations=5, training_pairs=15, training_tail_weight=0.5,
                     training_noise="fixed")
    result = evolve(CONDITION, 5, params)
    scorer = Scorer(CONDITION, 5, params)
    state = result.state
    model = evaluate(GenomeBatch.uniform(state.commands, state.pointers), scorer.fixed_trials(), scorer.sim)
    d = model.measure("final_distance")
    sim = scorer.sim
    closeness = np.maximum(np.exp(-d), 0.5 * np.exp(-d / 3.0))
    expected = (sim.base_reward + sim.closeness_reward * closeness - model.measure("energy")
                - sim.hit_penalty * model.measure("hits")).mean(axis=1)
    assert np.allclose(state.fitness, expected, rtol=0, atol=1e-9)
    # Near the goal the training reward is the model's; far from it, more.
    from monitorgp.language import parse_program

    pr = parse_program("MAIN:\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  MONITOR EVA 3\n  IF EVA 3 <= 0.3 THEN STOP\n"
                       "  LOOP EVA 3 TIMES\n  LOOP 5 TIMES\n  MOVE\n")
    trials = Condition(0.0, (2.0, 10.0)).trials(1, 20)
    batch = GenomeBatch.from_genomes([pr, parse_program("MAIN:\n  NOP\n")])
    result = evaluate(batch, trials, scorer.training_sim)
    shaped = scorer.reward(result)
    d = result.measure("final_distance")
    assert (d[0] < 1.0).all() and (d[1] > 2.0).all()
    assert shaped[0] == pytest.approx(result.fitness[0], abs=1e-9)  # the model's reward: PR ends within 1
    assert shaped[1] > result.fitness[1] + 1  # far away: the tail pays more
    assert np.array_equal(scorer.model_fitness(batch.commands, batch.pointers, trials), result.fitness)
    with pytest.raises(ValueError):
        replace(params, training_tail_weight=1.5)


def test_the_calibrated_search_finds_a_reading_strategy_better_than_any_blind_approach():
    """A learning test outside the paper's grid (w = 0, 3–7): with a small budget the calibrated GA
    must end with a program that reads on most test trials and beats the best blind approach
    tuned on the same training pairs. It fails if the search regresses to blind approaches."""
    from monitorgp.yardsticks.baselines import tune

    condition = Condition(0.0, (3.0, 7.0))
    params = replace(CALIBRATED, population=300, max_generations=120, training_pairs=30, final_selection_pairs=60)
    results = [evolve(condition, seed, params, threads=2) for seed in (1, 2)]
    best = max(results, key=lambda r: r.best_fitness)
    test = condition.trials(0, 30, stream=TEST_STREAM)
    train = condition.trials(1, 60)
    blind = tune("blind", train, test, distance=condition.distance)
    evolved = evaluate(best.best_genome, test)
    assert (evolved.measure("readings")[0] >= 1).mean() >= 0.8, format_program(best.best_genome)
    assert evolved.fitness[0] >= blind.test_fitness + 50, (format_program(best.best_genome), blind.test_fitness)


# ----------------------------------------------------------------------------- the scoring seam


def test_every_evaluation_of_a_run_goes_through_the_scorer_and_is_counted(monkeypatch):
    import monitorgp.evolve.scoring as scoring

    scored, simulated, executed = [], [], []
    real = scoring.evaluate

    def counting(batch, trials, sim, threads):
        scored.append(len(batch))
        simulated.append(len(batch) * len(trials))
        result = real(batch, trials, sim, threads)
        executed.append(int(result.measure("steps").sum()))
        return result

    monkeypatch.setattr(scoring, "evaluate", counting)
    # resampled noise (a champion pool on the fixed trials), an archive, a final selection and a
    # reported fitness
    params = replace(CALIBRATED, population=40, max_generations=12, training_pairs=10, training_noise="resample",
                     resample_interval=3, final_selection_pairs=20, final_selection_unseen=True, report_pairs=30)
    result = evolve(CONDITION, 6, params)
    final = params.elite_count + 1 + 1  # the final elite and the best so far; the result on the report pairs
    assert sum(scored) == result.state.evaluations == sum(r.evaluations for r in result.logbook) + final
    assert result.logbook[-1].total_evaluations == result.state.evaluations - final
    assert sum(simulated) == result.state.trials
    assert result.state.trials - sum(simulated[:-2]) == (params.elite_count + 1) * 20 + 30
    # the machine-free cost: every command every trial executed, by the model's count
    assert result.state.executed_commands == sum(executed) > result.state.trials
    # resumed in pieces, the counts are the same, field by field
    scored.clear()
    simulated.clear()
    executed.clear()
    piece = evolve(CONDITION, 6, params, max_new_generations=5)
    rest = evolve(CONDITION, 6, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()))
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in result.logbook]
    assert rest.state.evaluations == result.state.evaluations == sum(scored)
    assert rest.state.trials == result.state.trials == sum(simulated)
    assert rest.state.executed_commands == result.state.executed_commands == sum(executed)
    assert rest.state.reported_fitness == result.state.reported_fitness
    # a checkpoint from before the count resumes with the count unknown, not too small
    old = replace(piece.state, executed_commands=None)
    assert evolve(CONDITION, 6, params, checkpoint=GAState.from_bytes(old.to_bytes())).state.executed_commands is None


def test_the_reported_fitness_is_the_result_on_pairs_nothing_else_saw():
    params = replace(SMALL, max_generations=15, training_pairs=12, final_selection_pairs=25,
                     final_selection_unseen=True, report_pairs=40)
    result = evolve(CONDITION, 8, params)
    scorer = Scorer(CONDITION, 8, params)
    report = scorer.report_trials()
    # the report pairs follow the training and the selection pairs of the run's training stream
    stream = CONDITION.trials(8, 12 + 25 + 40)
    assert np.array_equal(report.pairs.start_x, stream.pairs.start_x[37:])
    assert not np.isin(report.pairs.start_x, scorer.fixed_trials().pairs.start_x).any()
    assert not np.isin(report.pairs.start_x, scorer.selection_trials().pairs.start_x).any()
    assert result.state.reported_fitness == evaluate(result.best_genome, report, scorer.sim).fitness[0]
    # by default (report_pairs 0) nothing is reported, and nothing else changes
    plain = evolve(CONDITION, 8, replace(params, report_pairs=0))
    assert plain.state.reported_fitness is None
    assert plain.best_genome == result.best_genome and plain.best_fitness == result.best_fitness
    assert plain.state.evaluations == result.state.evaluations - 1


def test_on_fresh_noise_each_behaviour_of_a_generation_is_evaluated_once_and_nothing_else_changes():
    params = replace(SMALL, max_generations=10, training_noise="resample", resample_interval=1)
    scorer = Scorer(CONDITION, 9, params)
    state, _ = initial_state(scorer)
    for _ in range(6):
        state, row = next_generation(scorer, state)
        fresh = evaluate(GenomeBatch.uniform(state.commands, state.pointers),
                         scorer.training_trials(state.generation)).fitness
        assert np.array_equal(fresh, state.fitness)  # as if every genome were evaluated
        distinct = len(set(behaviour_keys(GenomeBatch.uniform(state.commands, state.pointers),
                                          scorer.sim.language)))
        assert row.evaluations == distinct + CHAMPION_POOL < params.population + CHAMPION_POOL


def test_only_the_scorer_calls_the_evaluator():
    import ast
    from pathlib import Path

    import monitorgp.evolve

    callers = set()
    for path in Path(monitorgp.evolve.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            evaluators = {"evaluate", "mean_fitness", "outcomes", "trace"}
            if (isinstance(node, ast.ImportFrom) and (node.module or "").endswith("sim")
                    and evaluators & {a.name for a in node.names}):
                callers.add(path.name)
    assert callers == {"scoring.py"}


def test_with_fitness_memory_a_survivors_fitness_is_its_mean_over_every_draw_it_met():
    params = replace(CALIBRATED, population=60, max_generations=16, training_pairs=12, training_noise="resample",
                     resample_interval=1, fitness_memory=True, final_selection_pairs=0)
    result = evolve(CONDITION, 11, params)
    state = result.state
    scorer = Scorer(CONDITION, 11, params)
    oldest = int(np.argmax(state.draws))
    draws = int(state.draws[oldest])
    assert draws >= 3  # an elite survived several draws
    genome = (state.commands[oldest : oldest + 1], state.pointers[oldest : oldest + 1])
    scores = [scorer.training_fitness(*genome, scorer.training_trials(g))[0]
              for g in range(state.generation - draws + 1, state.generation + 1)]
    assert state.fitness[oldest] == pytest.approx(np.mean(scores), rel=1e-12)
    assert (state.draws == 1).any()  # new genomes are one draw's
    # Same seed, any thread count, straight or in pieces: the same run; without memory, another.
    piece = evolve(CONDITION, 11, params, max_new_generations=6, threads=2)
    rest = evolve(CONDITION, 11, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=1)
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in result.logbook]
    assert np.array_equal(rest.state.draws, state.draws)
    plain = evolve(CONDITION, 11, replace(params, fitness_memory=False))
    assert plain.state.draws is None
    assert [r.deterministic() for r in plain.logbook] != [r.deterministic() for r in result.logbook]


def _race_the_first_offspring(scorer: Scorer):
    """The first offspring of a run, raced against its initial elite: (commands, pointers, cutoff,
    the raced scores, what racing spent)."""
    from monitorgp.evolve.loop import breed

    state, _ = initial_state(scorer)
    offspring = breed(scorer.params, scorer.sim.language, state, np.random.default_rng(3))
    commands, pointers = offspring.commands, offspring.pointers
    cutoff = float(np.sort(state.fitness)[-scorer.params.elite_count])
    mark = scorer.mark()
    raced = scorer.raced(commands, pointers, cutoff)
    return commands, pointers, cutoff, raced, scorer.since(mark)


def test_racing_scores_a_clear_loser_on_the_first_pairs_only_and_the_rest_on_every_pair():
    params = replace(CALIBRATED, population=60, max_generations=12, training_pairs=24, race_pairs=8,
                     final_selection_pairs=0)
    scorer = Scorer(CONDITION, 11, params)
    head, tail = scorer.race_trials()
    fixed = scorer.fixed_trials()
    assert np.array_equal(np.concatenate([head.normals, tail.normals]), fixed.normals)
    assert np.array_equal(np.concatenate([head.pairs.start_x, tail.pairs.start_x]), fixed.pairs.start_x)
    commands, pointers, cutoff, raced, (evaluated, simulated, _) = _race_the_first_offspring(scorer)
    whole = scorer.training_fitness(commands, pointers, fixed)
    first = scorer.training_fitness(commands, pointers, head)
    went_on = np.isclose(raced.fitness, whole, rtol=0, atol=1e-9)
    stopped = ~went_on
    assert stopped.any() and went_on.any()
    assert np.array_equal(raced.fitness[stopped], first[stopped])  # a loser keeps its mean on the first pairs
    assert (first[stopped] < cutoff).all()  # ... and it was below the elite
    assert evaluated == len(commands) + went_on.sum()
    assert simulated == len(commands) * len(head) + went_on.sum() * len(tail) < len(commands) * len(fixed)
    # Same seed, any thread count, straight or in pieces: the same run; without racing, another
    # run at a higher cost.
    result = evolve(CONDITION, 11, params)
    piece = evolve(CONDITION, 11, params, max_new_generations=5, threads=2)
    rest = evolve(CONDITION, 11, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=1)
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in result.logbook]
    assert rest.state.trials == result.state.trials
    plain = evolve(CONDITION, 11, replace(params, race_pairs=0))
    assert plain.state.trials > result.state.trials
    with pytest.raises(ValueError, match="race_pairs"):
        replace(params, race_pairs=1)
    # On all the training pairs, or under resampled noise, racing does nothing.
    assert not replace(params, race_pairs=24).racing and not replace(params, training_noise="resample").racing
    assert evolve(CONDITION, 11, replace(params, race_pairs=24)).state.trials == plain.state.trials
    assert replace(params, training_noise="resample", race_resampled=True).racing


def test_racing_under_resampled_noise_cuts_at_the_survivors_score_on_each_draw():
    params = replace(CALIBRATED, population=60, max_generations=12, training_pairs=24, race_pairs=8,
                     training_noise="resample", resample_interval=3, race_resampled=True, archive_share=0.0)
    scorer = Scorer(CONDITION, 11, params)
    # the race's parts are the current draw's pairs and readings
    for generation in (0, 4):
        whole = scorer.training_trials(generation)
        head, tail = scorer.race_trials(generation)
        assert np.array_equal(head.normals, whole.normals[:8]) and np.array_equal(tail.pairs.start_x,
                                                                                  whole.pairs.start_x[8:])
    assert not np.array_equal(scorer.race_trials(0)[0].normals, scorer.race_trials(4)[0].normals)
    # on a fresh draw the survivors are scored on every pair, a clear loser only on the first
    state = evolve(CONDITION, 11, params, max_new_generations=3).state  # generations 0-2: the next is fresh
    from monitorgp.evolve.loop import breed

    offspring = breed(params, scorer.sim.language, state, np.random.default_rng(0))
    scored = scorer.offspring(state, offspring, 3)
    kept = np.flatnonzero(~offspring.varied)
    trials = scorer.training_trials(3)
    full = scorer.training_fitness(offspring.commands[kept], offspring.pointers[kept], trials)
    assert np.allclose(scored.fitness[kept], full)
    cutoff = np.sort(full)[-params.elite_count]
    head = scorer.trial_rewards(scorer._evaluate(offspring.commands, offspring.pointers, scorer.race_trials(3)[0],
                                                 scorer.training_sim))
    reach = head.mean(axis=1) + 2.0 * head.std(axis=1, ddof=1) / np.sqrt(head.shape[1])
    whole = scorer.training_fitness(offspring.commands, offspring.pointers, trials)
    stopped = ~np.isclose(scored.fitness, whole)
    assert not stopped[kept].any() and stopped.any()
    assert np.allclose(scored.fitness[stopped], head.mean(axis=1)[stopped])  # a loser keeps its first pairs' mean
    assert (reach[stopped] < cutoff).all()  # and could not reach the survivors' elite on this draw
    # deterministic across threads and a resume; cheaper than without racing
    result = evolve(CONDITION, 11, params, threads=1)
    piece = evolve(CONDITION, 11, params, max_new_generations=5, threads=2)
    rest = evolve(CONDITION, 11, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=1)
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in result.logbook]
    assert (rest.best_genome, rest.state.trials) == (result.best_genome, result.state.trials)
    plain = evolve(CONDITION, 11, replace(params, race_resampled=False))
    assert plain.state.trials > result.state.trials


def test_race_parts_double_from_the_first_pairs_to_all_of_them():
    params = replace(CALIBRATED, training_pairs=120, race_pairs=15)
    assert params.race_parts == (15, 105)
    assert replace(params, race_doubling=True).race_parts == (15, 15, 30, 60)
    assert replace(params, race_doubling=True, training_pairs=100).race_parts == (15, 15, 30, 40)
    assert replace(params, race_doubling=True, training_pairs=31).race_parts == (15, 15, 1)
    assert replace(params, race_pairs=0, race_doubling=True).race_parts == (120,)  # no racing: one part
    for pairs in range(17, 300, 7):
        parts = replace(params, race_doubling=True, training_pairs=pairs).race_parts
        assert sum(parts) == pairs and min(parts) >= 1 and parts[0] == 15


def test_a_doubling_race_stops_a_genome_where_it_falls_short_and_scores_the_rest_on_every_pair():
    params = replace(CALIBRATED, population=60, max_generations=12, training_pairs=40, race_pairs=5,
                     race_doubling=True, final_selection_pairs=0, training_strata=True)
    scorer = Scorer(CONDITION, 11, params)
    parts = scorer.race_trials()
    assert [len(t) for t in parts] == [5, 5, 10, 20]
    fixed = scorer.fixed_trials()
    assert np.array_equal(np.concatenate([t.normals for t in parts]), fixed.normals)
    # with strata, each part covers the range: one start in each n-th of it
    lo, hi = CONDITION.distance
    for t in parts:
        cells = np.floor((t.pairs.start_distance - lo) / (hi - lo) * len(t)).astype(int)
        assert sorted(cells.tolist()) == list(range(len(t)))
    commands, pointers, cutoff, raced, (_, simulated, _) = _race_the_first_offspring(scorer)
    rewards = np.concatenate([scorer.trial_rewards(scorer._evaluate(commands, pointers, t, scorer.training_sim))
                              for t in parts], axis=1)
    bounds = np.cumsum([len(t) for t in parts])
    # what each genome should have met: the race replayed from the whole table of rewards
    expected, met = np.empty(len(commands)), np.empty(len(commands), dtype=int)
    for i, row in enumerate(rewards):
        for k, n in enumerate(bounds):
            mean = row[:n].mean()
            if k == len(bounds) - 1 or mean + 2.0 * row[:n].std(ddof=1) / np.sqrt(n) < cutoff:
                expected[i], met[i] = mean, n
                break
    assert np.allclose(raced.fitness, expected, rtol=0, atol=1e-9)
    assert simulated == met.sum()
    assert len(set(met.tolist())) >= 3  # genomes stopped at different parts, and some went all the way
    assert (met == len(fixed)).any() and (met == len(parts[0])).any()
    # deterministic across threads and a resume; cheaper than one race to all the pairs
    result = evolve(CONDITION, 11, params, threads=1)
    piece = evolve(CONDITION, 11, params, max_new_generations=5, threads=2)
    rest = evolve(CONDITION, 11, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=1)
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in result.logbook]
    assert (rest.best_genome, rest.state.trials) == (result.best_genome, result.state.trials)
    once = evolve(CONDITION, 11, replace(params, race_doubling=False))
    assert once.state.trials > result.state.trials


def test_the_champion_cache_gives_the_same_run_for_fewer_trials_and_resumes_exactly():
    params = replace(CALIBRATED, population=60, max_generations=16, training_pairs=24, race_pairs=8,
                     training_noise="resample", resample_interval=4, race_resampled=True)
    cached = replace(params, champion_cache=True)
    plain = evolve(CONDITION, 12, params, threads=1)
    result = evolve(CONDITION, 12, cached, threads=2)
    # the same search, the same champions, the same final choice: only what scoring spent differs
    assert [r.best_so_far for r in result.logbook] == [r.best_so_far for r in plain.logbook]
    assert [r.best for r in result.logbook] == [r.best for r in plain.logbook]
    assert (result.best_genome, result.best_fitness) == (plain.best_genome, plain.best_fitness)
    assert np.array_equal(result.state.fitness, plain.state.fitness)
    saved = result.state.trials
    assert saved < plain.state.trials
    # each generation's pool scored on the fixed trials without the cache; with it, fewer
    generations = len(plain.logbook)
    assert plain.state.trials - saved <= generations * CHAMPION_POOL * params.training_pairs
    # the cache holds behaviours with their true fixed-trial fitness, the last pool first
    state = result.state
    scorer = Scorer(CONDITION, 12, cached)
    truth = scorer.training_fitness(state.champion_commands, state.champion_pointers, scorer.fixed_trials())
    assert np.array_equal(truth, state.champion_fitness)
    assert len(set(scorer.keys_of(state.champion_commands, state.champion_pointers))) == len(state.champion_fitness)
    # a kill and a resume (through the checkpoint's bytes) count the same trials as the whole run
    piece = evolve(CONDITION, 12, cached, max_new_generations=7, threads=1)
    rest = evolve(CONDITION, 12, cached, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=2)
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in result.logbook]
    assert (rest.best_genome, rest.state.trials) == (result.best_genome, result.state.trials)
    assert np.array_equal(rest.state.champion_fitness, state.champion_fitness)
    # fixed noise keeps no cache
    assert evolve(CONDITION, 12, replace(cached, training_noise="fixed", max_generations=2)).state.champion_fitness is None


def test_a_rescored_archive_holds_each_members_score_on_the_latest_draw_and_resumes_exactly():
    params = replace(CALIBRATED, population=60, max_generations=12, training_pairs=24, race_pairs=8,
                     training_noise="resample", resample_interval=4, race_resampled=True, archive_share=0.5)
    rescored = replace(params, archive_rescore=True)
    plain = evolve(CONDITION, 13, params, threads=1)
    result = evolve(CONDITION, 13, rescored, threads=2)
    assert not np.array_equal(result.state.archive_fitness, plain.state.archive_fitness)
    # rescoring spends a draw's trials on each filled cell at every fresh draw (generations 4, 8, 12)
    assert result.state.trials != plain.state.trials
    # generation 8 is a fresh draw: right after it, a member that no newcomer displaced holds its
    # score on that draw (a newcomer that displaced one holds its own, also on that draw)
    before = evolve(CONDITION, 13, rescored, max_new_generations=8, threads=1).state
    assert before.generation == 7
    scorer = Scorer(CONDITION, 13, rescored)
    after, _ = next_generation(scorer, before)
    archive = after.archive
    filled = archive.filled
    on_draw = scorer.training_fitness(archive.commands[filled], archive.pointers[filled], scorer.training_trials(8))
    kept = [k for k, cell in enumerate(filled.tolist())
            if np.array_equal(archive.commands[cell], before.archive.commands[cell])
            and np.array_equal(archive.pointers[cell], before.archive.pointers[cell])]
    assert kept and all(archive.fitness[filled[k]] == on_draw[k] for k in kept)
    # ... and differs from the score it entered with: the noise is another draw
    assert any(archive.fitness[filled[k]] != before.archive.fitness[filled[k]] for k in kept)
    # a member that behaves as a survivor (scored on the whole draw) takes its score, unevaluated
    fresh = Scorer(CONDITION, 13, rescored)
    offspring = breed(rescored, fresh.sim.language, before, generation_rng(13, 8))
    scored = fresh.offspring(before, offspring, 8)
    mark = fresh.mark()
    reused = fresh.archive_on_draw(before.archive, 8, offspring, scored)
    spent = fresh.since(mark)
    assert np.array_equal(reused, fresh.archive_on_draw(before.archive, 8))
    assert 0 < spent.evaluations < len(before.archive.filled)
    # fixed noise never rescores: the same run as without the option
    fixed = replace(params, training_noise="fixed", max_generations=6)
    assert (evolve(CONDITION, 13, replace(fixed, archive_rescore=True)).state.to_bytes()
            == evolve(CONDITION, 13, fixed).state.to_bytes())
    # a kill and a resume through the checkpoint's bytes give the whole run, on any thread count
    piece = evolve(CONDITION, 13, rescored, max_new_generations=6, threads=1)
    rest = evolve(CONDITION, 13, rescored, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=2)
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in result.logbook]
    assert np.array_equal(rest.state.archive_fitness, result.state.archive_fitness)
    assert (rest.best_genome, rest.state.trials) == (result.best_genome, result.state.trials)


def test_shaping_ends_at_its_generation_and_the_search_goes_on_by_the_models_fitness():
    params = replace(CALIBRATED, population=40, max_generations=10, training_pairs=15, training_noise="fixed",
                     shaping_generations=6)
    assert params.training_tail_weight > 0 and Scorer(CONDITION, 5, params).shaping_ends == 6
    pieces = []
    whole = evolve(CONDITION, 5, params, threads=2, on_generation=lambda state, row: pieces.append(state))
    scorer = Scorer(CONDITION, 5, params)
    trials = scorer.fixed_trials()

    def both(state):
        result = evaluate(GenomeBatch.uniform(state.commands, state.pointers), trials, scorer.sim)
        return scorer.reward(result, 0), result.fitness

    shaped, model = both(pieces[5])
    assert np.allclose(pieces[5].fitness, shaped, rtol=0, atol=1e-9) and (shaped > model + 1e-6).any()
    for state in pieces[6:]:
        assert np.allclose(state.fitness, both(state)[1], rtol=0, atol=1e-9)  # the model's fitness
        best = scorer.model_fitness(state.best_commands[None], state.best_pointers[None], trials)[0]
        assert state.best_fitness == pytest.approx(best, abs=1e-9)
    # the archive too: every member, kept or a newcomer, holds its model's fitness from then on
    for state in (pieces[6], pieces[-1]):
        archive = state.archive
        filled = archive.filled
        assert np.allclose(archive.fitness[filled], scorer.model_fitness(archive.commands[filled],
                                                                         archive.pointers[filled], trials),
                           rtol=0, atol=1e-9)
    # resumed across the end of shaping, through the checkpoint's bytes, on another thread count
    piece = evolve(CONDITION, 5, params, max_new_generations=5, threads=1)
    rest = evolve(CONDITION, 5, params, checkpoint=GAState.from_bytes(piece.state.to_bytes()), threads=1)
    assert [r.deterministic() for r in piece.logbook + rest.logbook] == [r.deterministic() for r in whole.logbook]
    assert rest.state.to_bytes() == whole.state.to_bytes()
    # with resampled noise it ends at the first fresh draw at or after it; without shaping it is moot
    assert Scorer(CONDITION, 5, replace(params, training_noise="resample", resample_interval=4)).shaping_ends == 8
    plain = replace(params, training_tail_weight=0.0, training_closeness_scale=None)
    assert Scorer(CONDITION, 5, plain).shaping_ends is None
    assert (evolve(CONDITION, 5, replace(plain, max_generations=8)).state.to_bytes()
            == evolve(CONDITION, 5, replace(plain, max_generations=8, shaping_generations=0)).state.to_bytes())


# ----------------------------------------------------------------------------- confirmation of a new best


def test_a_confirmation_needs_two_standard_errors_on_pairs_no_other_scoring_uses():
    from monitorgp.evolve import RESAMPLED_RACED, Scorer
    from monitorgp.language import parse_program

    params = replace(RESAMPLED_RACED, confirmation_pairs=400)
    scorer = Scorer(Condition(0.2, (2.0, 10.0)), 3, params)
    trials = scorer.confirmation_trials()
    first = params.training_pairs + params.selection_span + params.report_pairs
    drawn = Condition(0.2, (2.0, 10.0)).trials(3, 400, first=first)
    assert np.array_equal(trials.pairs.start_x, drawn.pairs.start_x) and trials.complete
    assert trials.source.first == first  # after the report's pairs, which follow the selection's

    def genome(moves):  # SETCOURSEGOAL and that many MOVEs, NOPs after them: 30 commands
        g = parse_program("MAIN:\n" + ("  SETCOURSEGOAL\n" + "  MOVE\n" * moves if moves else "")
                          + "  NOP\n" * (30 - (moves + 1 if moves else 0)))
        return g.commands, g.pointers

    approach = genome(20)
    nothing = genome(0)
    before = scorer.trials
    assert scorer.confirms(approach, nothing, 0)  # far better: confirmed
    assert scorer.trials == before + 2 * 400  # both scored on every confirmation pair, counted
    assert not scorer.confirms(nothing, approach, 0)  # worse
    assert not scorer.confirms(approach, approach, 0)  # no better than itself
    one_more = genome(21)
    assert not scorer.confirms(one_more, approach, 0)  # a step nearer: within the noise of 400 pairs


def test_confirmation_is_deterministic_across_threads_and_a_resume_and_shortens_a_run():
    from monitorgp.evolve import RESAMPLED_RACED

    base = replace(RESAMPLED_RACED, population=60, max_generations=120, stagnation_limit=30,
                   final_selection_pairs=40, report_pairs=200)
    params = replace(base, confirmation_pairs=300)

    def rows(result):
        return [r.deterministic() for r in result.logbook]

    whole = evolve(CONDITION, 9, params, threads=1)
    assert rows(evolve(CONDITION, 9, params, threads=2)) == rows(whole)
    pieces, state, rejected = [], None, 0
    while True:  # killed every 7 generations, resumed from the checkpoint's bytes
        piece = evolve(CONDITION, 9, params, checkpoint=state, max_new_generations=7, threads=2)
        pieces += rows(piece)
        rejected += piece.state.rejected_commands is not None
        state = GAState.from_bytes(piece.state.to_bytes())
        if piece.stop_reason is not None:
            break
    assert pieces == rows(whole) and state.best_fitness == whole.best_fitness
    assert rejected > 0  # some challenger failed and was remembered across a checkpoint
    unconfirmed = evolve(CONDITION, 9, base, threads=1)

    def records(result):
        return sum(row.stagnation == 0 for row in result.logbook[1:])

    assert records(whole) < records(unconfirmed)  # records the training pairs' noise made do not count
