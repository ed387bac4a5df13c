"""Polishing: the run's result tuned by hill climbing over its constants, after the search.

A run typically ends with the cell's winning *shape* — a blind approach walked in a handler, then
proportional reduction — but not with its constants: the approach's length, the reduction's
gain, the number of readings. Each is one small change away (a loop count ±1, a MOVE more or
less), yet the search rarely takes it: a mutation hits a given operand of a 30-command genome in
about one offspring of a hundred, and its gain of a point or two is below the noise of the
training pairs, which the incumbent has fitted. Polishing tries every such change of the result
at once, on pairs the search never saw:

    for each step (at most GAParams.polish_steps):
        every neighbour (one change away) scored on the polishing pairs, with the incumbent
        the best few neighbours above the incumbent, in order: the first that beats it on fresh
        pairs of that step by two standard errors of their per-pair difference is the new incumbent
        none does: stop

All candidates of a step meet the same pairs (common random numbers), so a small true difference
is seen through the pairs' noise; the step's fresh pairs undo the choice's optimism (the best of
a hundred neighbours on the same pairs is flattered). Deterministic: the pairs are fixed
positions of the run's training stream, after every other use of it (evolve.scoring).
"""

from __future__ import annotations

import numpy as np

from ..language import Language, Op
from .archive import behaviour_cells
from .operators import delete_command, insert_command

#: Fresh pairs on which a step's challenger must beat the incumbent.
POLISH_CONFIRMATION_PAIRS = 1000
#: Pairs on which the best of several polished candidates is chosen (GAParams.polish_candidates).
POLISH_CHOICE_PAIRS = 2000
#: How many of a step's best neighbours above the incumbent are tried on the fresh pairs, in order.
POLISH_TRIES = 3
#: Steps of an IF's threshold besides ±1 (thresholds are 0.1 apart, so ±1 is a change of 0.1).
THRESHOLD_JUMP = 10


def neighbours(commands: np.ndarray, pointers: np.ndarray, language: Language,
               into_nop: bool) -> tuple[np.ndarray, np.ndarray]:
    """Every genome one change away from (commands, pointers): an operand raised or lowered by one
    within its range (an IF's threshold also by THRESHOLD_JUMP), a command deleted, a command
    duplicated, a MOVE inserted at any place (insertions make room as the run's mutation does,
    ``into_nop``), a handler pointer moved by one within 0..L. Duplicates and no-ops are left in:
    the caller keys them by behaviour."""
    length = commands.shape[0]
    moduli = language.modulus_table()
    out_commands, out_pointers = [], []

    def add(c: np.ndarray, p: np.ndarray) -> None:
        out_commands.append(c)
        out_pointers.append(p)

    for j in range(length):
        op = int(commands[j, 0])
        for k in (1, 2):
            modulus = int(moduli[op, k - 1])
            if modulus <= 1:
                continue
            steps = (1, -1, THRESHOLD_JUMP, -THRESHOLD_JUMP) if (op == Op.IF_STOP and k == 2) else (1, -1)
            for step in steps:
                value = int(commands[j, k]) + step
                if 0 <= value < modulus:
                    c = commands.copy()
                    c[j, k] = value
                    add(c, pointers.copy())
        if op != Op.NOP:
            c, p = commands.copy(), pointers.copy()
            delete_command(c, p, j)
            add(c, p)
            c, p = commands.copy(), pointers.copy()
            insert_command(c, p, j, commands[j, 0], commands[j, 1], commands[j, 2], into_nop)
            add(c, p)
        c, p = commands.copy(), pointers.copy()
        insert_command(c, p, j, int(Op.MOVE), 0, 0, into_nop)
        add(c, p)
    for k in range(pointers.shape[0]):
        for step in (1, -1):
            value = int(pointers[k]) + step
            if 0 <= value <= length:
                p = pointers.copy()
                p[k] = value
                add(commands.copy(), p)
    return np.stack(out_commands), np.stack(out_pointers)


def polish(scorer, commands: np.ndarray, pointers: np.ndarray,
           first_block: int = 0) -> tuple[np.ndarray, np.ndarray, int, float | None]:
    """(commands, pointers, steps taken, score): the genome after polishing by ``scorer``'s run
    (GAParams.polish_pairs, polish_steps) — the genome itself where no neighbour is confirmed —
    and its model fitness on the polishing pairs (None: no neighbour was scored). Its tries are
    confirmed on the blocks of fresh pairs from ``first_block`` on (Scorer.polish_confirms), at
    most polish_steps · POLISH_TRIES of them."""
    p = scorer.params
    language = scorer.sim.language
    trials = scorer.polish_trials()
    incumbent_key = scorer.keys_of(commands[None], pointers[None])[0]
    taken, score = 0, None
    for step in range(p.polish_steps):
        candidates, candidate_pointers = neighbours(commands, pointers, language, p.insertion_room == "nop")
        keys = scorer.keys_of(candidates, candidate_pointers)
        first: dict[bytes, int] = {}
        for i, key in enumerate(keys):
            if key != incumbent_key:
                first.setdefault(key, i)
        rows = np.array(sorted(first.values()), dtype=np.int64)
        if not len(rows):
            break
        scored = scorer.model_fitness(np.concatenate([commands[None], candidates[rows]]),
                                      np.concatenate([pointers[None], candidate_pointers[rows]]), trials)
        score = float(scored[0])
        above = np.flatnonzero(scored[1:] > scored[0])
        order = above[np.argsort(-scored[1:][above], kind="stable")][:POLISH_TRIES]
        confirmed = None
        for rank, i in enumerate(order.tolist()):
            challenger = (candidates[rows[i]], candidate_pointers[rows[i]])
            if scorer.polish_confirms(challenger, (commands, pointers), first_block + step * POLISH_TRIES + rank):
                confirmed = i
                break
        if confirmed is None:
            break
        commands, pointers = candidates[rows[confirmed]].copy(), candidate_pointers[rows[confirmed]].copy()
        incumbent_key = keys[rows[confirmed]]
        score = float(scored[1 + confirmed])
        taken += 1
    return commands, pointers, taken, score


def _best_of_other_cells(scorer, commands: np.ndarray, pointers: np.ndarray, distinct: np.ndarray,
                         count: int) -> np.ndarray:
    """Up to ``count`` of the candidates ``distinct[1:]`` (``distinct[0]`` is the result): the
    best on the polishing pairs of each behaviour cell the result and the others chosen do not
    hold, best cell first, then the best of the rest.

    The elite is mostly the result's near-clones, which polishing takes to the same top; a member
    of another cell — another number of readings, another share moved by them — is another shape,
    whose constants the search may never have tuned."""
    result = scorer.model_evaluation(commands[distinct], pointers[distinct], scorer.polish_trials())
    cells = behaviour_cells(result.measures)
    order = 1 + np.argsort(-result.fitness[1:], kind="stable")  # positions in distinct, best first
    taken_cells = {int(cells[0])}
    first_pick, rest = [], []
    for position in order.tolist():
        if int(cells[position]) in taken_cells:
            rest.append(position)
        else:
            taken_cells.add(int(cells[position]))
            first_pick.append(position)
    return distinct[np.array((first_pick + rest)[:count], dtype=np.int64)]


def polish_result(scorer, commands: np.ndarray, pointers: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, float]:
    """(commands, pointers, changed, score): the run's result after polishing, from candidates
    (commands, pointers) whose first is the result so far (evolve.loop.final_candidates).

    With ``polish_candidates`` = 1 the result alone is polished. With k > 1 the candidates'
    distinct behaviours are scored on the polishing pairs, the result and the k − 1 best others
    (with ``polish_by_cell``, the best of other behaviour cells first) are polished, and the best
    of them on POLISH_CHOICE_PAIRS further pairs is the result (the result so far on a tie): the
    winning shape may be a member of the archive whose constants the search never tuned.
    ``changed``: whether the result differs from the one before; ``score``: the chosen genome's
    score on the pairs it was last scored on (nan when unchanged).
    """
    p = scorer.params
    per_candidate = p.polish_steps * POLISH_TRIES
    if p.polish_candidates == 1:
        polished_commands, polished_pointers, taken, score = polish(scorer, commands[0], pointers[0])
        return polished_commands, polished_pointers, taken > 0, np.nan if score is None else score
    first: dict[bytes, int] = {}
    for i, key in enumerate(scorer.keys_of(commands, pointers)):
        first.setdefault(key, i)
    distinct = np.array(sorted(first.values()), dtype=np.int64)
    others = distinct[1:]
    if p.polish_by_cell and len(others) > 0:
        others = _best_of_other_cells(scorer, commands, pointers, distinct, p.polish_candidates - 1)
    elif len(others) > p.polish_candidates - 1:
        scored = scorer.model_fitness(commands[others], pointers[others], scorer.polish_trials())
        others = others[np.argsort(-scored, kind="stable")[: p.polish_candidates - 1]]
    chosen = np.concatenate([[0], others])
    polished = [polish(scorer, commands[i], pointers[i], k * per_candidate) for k, i in enumerate(chosen.tolist())]
    final_commands = np.stack([c for c, _, _, _ in polished])
    final_pointers = np.stack([q for _, q, _, _ in polished])
    choice = scorer.model_fitness(final_commands, final_pointers, scorer.polish_choice_trials())
    best = int(np.argmax(choice))  # the first on a tie: the result so far
    changed = best != 0 or polished[0][2] > 0
    return final_commands[best], final_pointers[best], changed, float(choice[best])
