"""One fitness rule: the kernel's compiled one and its Python twin agree, and every user of the
rule — the GA's shaped reward, the clairvoyant bound, the Bayes policy — is that rule."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from monitorgp.evolve import CALIBRATED, Scorer
from monitorgp.language import GenomeBatch, parse_program, random_batch
from monitorgp.sim import (
    DEFAULT_PARAMS,
    MODELS,
    Condition,
    closeness,
    evaluate,
    fixed_trials,
    make_trials,
    place_pairs,
    trial_fitness,
)
from monitorgp.yardsticks.clairvoyant import clairvoyant_bound, clairvoyant_on_line

ODD = replace(DEFAULT_PARAMS, base_reward=700.0, closeness_reward=321.0, closeness_scale=1.7, hit_penalty=444.0,
              move_cost=0.3)


@pytest.mark.parametrize("sim", [*MODELS.values(), ODD], ids=[*MODELS, "odd"])
def test_the_python_rule_agrees_with_the_kernel_on_every_trial(sim):
    trials = make_trials(5, 40, (0.5, 14.0), 0.4, sim)
    result = evaluate(random_batch(np.random.default_rng(2), 300, 30), trials, sim, threads=1)
    python = trial_fitness(result.measure("final_distance"), result.measure("energy"), result.measure("hits"), sim)
    assert np.allclose(python, result.measure("fitness"), rtol=0, atol=1e-9)
    assert (result.measure("hits") > 0).any()  # the penalty term was exercised
    # the same for numbers: math.exp there, as in the kernel
    t = result.measures[7, 3]
    assert trial_fitness(float(t[1]), float(t[6]), float(t[2]), sim) == pytest.approx(float(t[0]), abs=1e-9)


def test_the_gas_training_reward_is_the_rule_with_a_shaped_closeness():
    condition = Condition(0.2, (2.0, 10.0))
    batch = random_batch(np.random.default_rng(3), 200, 30)
    # the flatter reward everywhere: the kernel computes it under the training scale
    flat = Scorer(condition, 1, replace(CALIBRATED, training_tail_weight=0.0, training_pairs=20))
    trials = flat.fixed_trials()
    result = evaluate(batch, trials, DEFAULT_PARAMS)
    d, e, h = (result.measure(m) for m in ("final_distance", "energy", "hits"))
    expected = trial_fitness(d, e, h, DEFAULT_PARAMS, closeness(d, 3.0)).mean(axis=1)
    assert np.allclose(flat.training_fitness(batch.commands, batch.pointers, trials), expected, rtol=0, atol=1e-9)
    # the shaped tail: the model's closeness near the goal, the flatter one (× 0.5) far from it
    tail = Scorer(condition, 1, replace(CALIBRATED, training_pairs=20))
    shaped = trial_fitness(d, e, h, DEFAULT_PARAMS, np.maximum(closeness(d, 1.0), 0.5 * closeness(d, 3.0)))
    assert np.array_equal(tail.training_fitness(batch.commands, batch.pointers, trials), shaped.mean(axis=1))
    # and the model's own fitness, the retest's, is the kernel's
    assert np.array_equal(tail.model_fitness(batch.commands, batch.pointers, trials), result.fitness)


def test_a_straight_tail_is_the_models_closeness_within_the_join_and_a_line_beyond_it():
    condition = Condition(0.2, (2.0, 10.0))
    batch = random_batch(np.random.default_rng(4), 200, 30)
    params = replace(CALIBRATED, training_tail_weight=0.0, training_tail_slope=0.04, training_tail_join=3.0,
                     training_pairs=20)
    scorer = Scorer(condition, 1, params)
    trials = scorer.fixed_trials()
    assert scorer.training_sim == DEFAULT_PARAMS  # the evaluator runs the model; the reward reshapes
    result = evaluate(batch, trials, DEFAULT_PARAMS)
    d, e, h = (result.measure(m) for m in ("final_distance", "energy", "hits"))
    near = d <= 3.0
    assert near.any() and (~near).any() and (d > 3.0 + math.exp(-3.0) / 0.04).any()  # beyond where the line is 0
    line = math.exp(-3.0) - 0.04 * (d - 3.0)
    shaped = np.where(near, np.exp(-d), line)
    rewards = scorer.trial_rewards(result)
    assert np.allclose(rewards, trial_fitness(d, e, h, DEFAULT_PARAMS, shaped), rtol=0, atol=1e-9)
    # within the join the model's own fitness; far away below the model's (a negative closeness)
    assert np.allclose(rewards[near], result.measure("fitness")[near], rtol=0, atol=1e-9)
    far = d > 3.0 + math.exp(-3.0) / 0.04
    assert (rewards[far] < result.measure("fitness")[far]).all()
    # every 0.1 nearer beyond the join pays 0.04 · 500 · 0.1 = 2 points, more than a MOVE's 0.5
    assert np.allclose(np.diff(trial_fitness(np.array([9.0, 8.9, 8.8]), 0.0, 0, DEFAULT_PARAMS,
                                             math.exp(-3.0) - 0.04 * (np.array([9.0, 8.9, 8.8]) - 3.0))), 2.0)
    assert np.array_equal(scorer.training_fitness(batch.commands, batch.pointers, trials), rewards.mean(axis=1))
    # with the exponential tail as well, the higher of the two counts
    both = Scorer(condition, 1, replace(params, training_tail_weight=0.5))
    tail = 0.5 * np.exp(-d / 3.0)
    expected = np.maximum(np.maximum(np.exp(-d), tail), line)
    assert np.allclose(both.trial_rewards(result), trial_fitness(d, e, h, DEFAULT_PARAMS, expected), rtol=0, atol=1e-9)
    # the model's fitness, the retest's, is untouched
    assert np.array_equal(scorer.model_fitness(batch.commands, batch.pointers, trials), result.fitness)
    for bad in ({"training_tail_slope": -0.1}, {"training_tail_slope": 1.5}, {"training_tail_join": 0.0}):
        with pytest.raises(ValueError):
            replace(params, **bad)


@pytest.mark.parametrize("sim", [DEFAULT_PARAMS, ODD], ids=["default", "odd"])
def test_the_clairvoyant_bounds_are_the_rule_at_the_best_number_of_moves(sim):
    for distance in (0.35, 1.0, 2.71, 6.0, 13.3):
        steps = int(math.ceil(distance / sim.step_length))
        exact = max(trial_fitness(max(distance - n * sim.step_length, 0.0), n * sim.move_cost, 0, sim)
                    for n in range(steps + 1))
        assert clairvoyant_bound(distance, sim) == exact
        # a robot on the line to the goal, facing it, that makes the best number of MOVEs
        on_line = clairvoyant_on_line(distance, True, sim)
        trials = fixed_trials(place_pairs([distance], [0], None, sim), params=sim)  # facing the goal
        best = -math.inf
        for n in range(1, steps):
            if distance - n * sim.step_length <= 1e-9:
                break
            program = parse_program("MAIN:\n" + "".join("  MOVE\n" for _ in range(n))) if n < 29 else None
            value = trial_fitness(distance - n * sim.step_length, n * sim.move_cost, 0, sim)
            if program is not None:
                simulated = evaluate(GenomeBatch.from_genomes([program]), trials, sim).fitness[0]
                assert simulated == pytest.approx(value, abs=1e-9)
            best = max(best, value)
        assert on_line == max(best, trial_fitness(distance, 0.0, 0, sim))


def test_the_bayes_policy_moves_as_the_rule_says_once_the_distance_is_known():
    from monitorgp.yardsticks.bayes import Model, _best_known_moves

    for sim in (DEFAULT_PARAMS, ODD):
        model = Model.of(0.5, sim)
        for distance in (0.4, 1.3, 2.0, 5.5, 9.9):
            n_max = int(distance / sim.step_length) + 1
            values = {n: trial_fitness(distance - n * sim.step_length, n * sim.move_cost, 0, sim)
                      for n in range(n_max + 1) if n == 0 or distance - n * sim.step_length > 1e-9}
            chosen = _best_known_moves(distance, model)
            assert values[chosen] == pytest.approx(max(values.values()), abs=1e-9)
