"""Polishing: the run's result tuned by hill climbing over its constants after the search."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from monitorgp.evolve import CONFIRMED, GAState, Scorer, evolve
from monitorgp.evolve.archive import behaviour_cells
from monitorgp.evolve.polish import (
    POLISH_CHOICE_PAIRS,
    POLISH_CONFIRMATION_PAIRS,
    _best_of_other_cells,
    neighbours,
    polish,
    polish_result,
)
from monitorgp.language import DEFAULT_LANGUAGE, Genome, format_program, parse_program, random_batch
from monitorgp.sim import TEST_STREAM, Condition, evaluate

CONDITION = Condition(0.2, (2.0, 10.0))


def genome(text: str, length: int = 30) -> Genome:
    lines = [line for line in text.strip().splitlines()]
    body = "\n".join("  " + line for line in lines)
    return parse_program("MAIN:\n" + body + "\n" + "  NOP\n" * (length - len(lines)))


def blind(moves: int) -> Genome:
    return genome("SETCOURSEGOAL\n" + "MOVE\n" * moves)


def test_every_neighbour_is_one_change_away_and_legal():
    g = genome("SETCOURSEGOAL\nLOOP 5 TIMES\nMONITOR EVA 3\nIF EVA 3 <= 2.0 THEN STOP\nMOVE", length=8)
    commands, pointers = neighbours(g.commands, g.pointers, DEFAULT_LANGUAGE, into_nop=True)
    texts = {format_program(Genome(c, p)) for c, p in zip(commands, pointers, strict=True)}
    assert np.array_equal(DEFAULT_LANGUAGE.canonical_commands(commands), commands)
    assert ((pointers >= 0) & (pointers <= 8)).all()
    loops = {t for t in texts if "LOOP 4 TIMES" in t or "LOOP 6 TIMES" in t}
    assert len(loops) == 2  # the loop count one lower and one higher
    for threshold in ("1.9", "2.1", "1.0", "3.0"):  # ±0.1 and ±1.0
        assert any(f"IF EVA 3 <= {threshold} THEN STOP" in t for t in texts)
    assert any(t.count("MOVE") == 2 and "LOOP 5 TIMES\n  MOVE\n  MONITOR" in t for t in texts)  # a MOVE inserted
    assert any("SETCOURSEGOAL\n  SETCOURSEGOAL" in t for t in texts)  # a command duplicated
    assert any("MONITOR" not in t for t in texts)  # a command deleted
    assert any("HANDLER" in t for t in texts)  # a pointer moved: a handler begins
    # each neighbour changes one command, or shifts the genome by one place, or moves one pointer
    for c, p in zip(commands, pointers, strict=True):
        same = (c == g.commands).all(axis=1)
        shifted = (c[1:] == g.commands[:-1]).all(axis=1) | (c[:-1] == g.commands[1:]).all(axis=1)
        assert same.sum() >= 7 or shifted.sum() >= 3 or (same.all() and (p != g.pointers).sum() == 1)


@given(seed=st.integers(0, 2**32 - 1), length=st.integers(1, 30), into_nop=st.booleans())
@settings(max_examples=60, deadline=None)
def test_neighbours_of_any_genome_are_canonical_with_pointers_in_range(seed, length, into_nop):
    batch = random_batch(np.random.default_rng(seed), 1, length)
    commands, pointers = neighbours(batch.commands[0], batch.pointers[0], DEFAULT_LANGUAGE, into_nop)
    assert commands.shape[1:] == (length, 3) and len(commands) == len(pointers) >= 1
    assert np.array_equal(DEFAULT_LANGUAGE.canonical_commands(commands), commands)
    assert ((pointers >= 0) & (pointers <= length)).all()


def test_polishing_lengthens_a_short_blind_approach_and_the_gain_holds_on_fresh_pairs():
    params = replace(CONFIRMED, polish_pairs=400, polish_steps=6)
    scorer = Scorer(CONDITION, 5, params)
    start = blind(4)
    commands, pointers, taken, score = polish(scorer, start.commands, start.pointers)
    polished = Genome(commands, pointers)
    assert taken >= 3 and format_program(polished).count("MOVE") > 4
    fresh = CONDITION.trials(99, 2000, stream=TEST_STREAM)
    before, after = evaluate(start, fresh).measure("fitness")[0], evaluate(polished, fresh).measure("fitness")[0]
    difference = after - before
    assert difference.mean() > 3 * difference.std(ddof=1) / np.sqrt(len(difference))
    again = polish(Scorer(CONDITION, 5, params), start.commands, start.pointers)
    assert np.array_equal(again[0], commands) and again[2] == taken and again[3] == score  # deterministic
    # each step taken scored the challenger and the result on 1000 confirmation pairs, counted
    assert scorer.trials >= taken * 2 * POLISH_CONFIRMATION_PAIRS


def test_polishing_stops_where_no_neighbour_is_confirmed():
    params = replace(CONFIRMED, polish_pairs=300, polish_steps=50)
    scorer = Scorer(CONDITION, 6, params)
    start = blind(4)
    _, _, taken, _ = polish(scorer, start.commands, start.pointers)
    assert 0 < taken < 50  # it climbs, then stops on its own, not at the step limit


def test_of_several_candidates_the_best_polished_one_is_the_result():
    params = replace(CONFIRMED, polish_pairs=300, polish_steps=2, polish_candidates=3)
    scorer = Scorer(CONDITION, 7, params)
    candidates = [blind(1), blind(1), genome("SETCOURSEGOAL\nLOOP 5 TIMES\nMONITOR EVA 3\nLOOP EVA 3 TIMES\nMOVE"),
                  blind(2)]
    commands = np.stack([g.commands for g in candidates])
    pointers = np.stack([g.pointers for g in candidates])
    chosen, chosen_pointers, changed, score = polish_result(scorer, commands, pointers)
    choice = CONDITION.trials(7, POLISH_CHOICE_PAIRS, first=scorer._polish_base() + params.polish_pairs)
    assert changed and score == evaluate(Genome(chosen, chosen_pointers), choice).fitness[0]
    # better on the choosing pairs than every candidate as it came, and than the first one polished
    assert score > evaluate(candidates, choice).fitness.max()
    first = polish(Scorer(CONDITION, 7, params), commands[0], pointers[0])
    assert score >= evaluate(Genome(first[0], first[1]), choice).fitness[0]
    assert not np.array_equal(chosen, first[0])  # here another candidate's shape wins


def test_by_cell_the_other_candidates_are_other_shapes_before_near_clones():
    params = replace(CONFIRMED, polish_pairs=300, polish_steps=2, polish_candidates=3, polish_by_cell=True)
    scorer = Scorer(CONDITION, 7, params)
    reading = genome("SETCOURSEGOAL\nLOOP 5 TIMES\nMONITOR EVA 3\nLOOP EVA 3 TIMES\nMOVE")
    candidates = [blind(6), blind(5), blind(7), blind(4), reading, blind(1)]
    commands = np.stack([g.commands for g in candidates])
    pointers = np.stack([g.pointers for g in candidates])
    looks = evaluate(candidates, scorer.polish_trials())
    cells, score = behaviour_cells(looks.measures), looks.fitness
    assert len(set(cells[[0, 1, 2, 3, 5]].tolist())) == 1 and cells[4] != cells[0]  # blind ones share a cell
    clones_by_score = sorted([1, 2, 3, 5], key=lambda i: -score[i])
    assert score[clones_by_score[1]] > score[4]  # two blind clones would be chosen by score alone
    distinct = np.arange(len(candidates))
    chosen = _best_of_other_cells(scorer, commands, pointers, distinct, 2).tolist()
    assert chosen == [4, clones_by_score[0]]  # the other cell first, then the best of the rest
    assert _best_of_other_cells(scorer, commands, pointers, distinct, 5).tolist() == [4] + clones_by_score
    _, _, changed, _ = polish_result(scorer, commands, pointers)
    assert changed


@pytest.mark.parametrize("by_cell", [False, True])
def test_a_polished_run_is_deterministic_across_threads_and_a_resume_and_polishes_once(by_cell):
    base = replace(CONFIRMED, population=60, max_generations=40, stagnation_limit=15, final_selection_pairs=40,
                   report_pairs=200, confirmation_pairs=200)
    params = replace(base, polish_pairs=200, polish_steps=4, polish_candidates=2, polish_by_cell=by_cell)
    whole = evolve(CONDITION, 3, params, threads=1)
    assert whole.state.polished and whole.stop_reason is not None
    two = evolve(CONDITION, 3, params, threads=2)
    assert np.array_equal(two.state.best_commands, whole.state.best_commands)
    assert two.state.reported_fitness == whole.state.reported_fitness and two.state.trials == whole.state.trials
    state = None
    while True:  # killed every 9 generations, resumed from the checkpoint's bytes
        piece = evolve(CONDITION, 3, params, checkpoint=state, max_new_generations=9, threads=2)
        state = GAState.from_bytes(piece.state.to_bytes())
        if piece.stop_reason is not None:
            break
    assert np.array_equal(state.best_commands, whole.state.best_commands) and state.polished
    assert state.trials == whole.state.trials and state.best_fitness == whole.state.best_fitness
    again = evolve(CONDITION, 3, params, checkpoint=state)  # a finished run resumed: nothing more spent
    assert again.state.trials == state.trials and again.state.reported_fitness == state.reported_fitness
    unpolished = evolve(CONDITION, 3, base, threads=1)
    # the search is the same run: only what follows it differs
    assert [r.deterministic() for r in unpolished.logbook] == [r.deterministic() for r in whole.logbook]
    assert whole.state.trials > unpolished.state.trials
