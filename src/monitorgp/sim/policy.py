"""The policy hook: drive the simulator with a Python policy instead of an agent program.

A policy sees exactly what a program could: the goal's direction (EVA 2) at the start, and after
each action the contact and reached flags (EVA 1, EVA 0) and, after a ``MONITOR``, the reading
(EVA 3). It never sees its position. Actions use the kernel's own helpers — the same motion,
contact, sensor noise stream (the k-th reading of trial i uses ``normals[i, k]``), energy costs,
step budget and fitness — so a policy and a program on the same trials are scored identically.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from . import kernel
from .evaluator import END_REASONS, TrialTrace, _measure_dict
from .params import DEFAULT_PARAMS, SimParams
from .world import Trials

MOVE, TURNLEFT, TURNRIGHT, SETCOURSEGOAL, MONITOR, STOP = "MOVE", "TURNLEFT", "TURNRIGHT", "SETCOURSEGOAL", "MONITOR", "STOP"
ACTIONS = (MOVE, TURNLEFT, TURNRIGHT, SETCOURSEGOAL, MONITOR, STOP)


@dataclass(frozen=True)
class Observation:
    goal_direction: int  # EVA 2
    contact: bool  # EVA 1
    reached: bool  # EVA 0
    reading: float | None  # EVA 3 after the last MONITOR (None before the first)


class Policy(Protocol):
    def start(self, goal_direction: int) -> None:
        """A new trial begins."""

    def act(self, observation: Observation) -> str:
        """The next action, one of ACTIONS."""


def run_policy(policy: Policy, trials: Trials, params: SimParams = DEFAULT_PARAMS,
               record: bool = True) -> list[TrialTrace]:
    """Run ``policy`` on every trial; results in the same form as :func:`~monitorgp.sim.trace`."""
    kp = params.kernel_vector(trials.noise)
    half = params.obstacle_size / 2
    pairs = trials.pairs
    out = []
    for t in range(len(trials)):
        x, y = float(pairs.start_x[t]), float(pairs.start_y[t])
        heading = int(pairs.heading[t])
        goal = (float(pairs.goal_x[t]), float(pairs.goal_y[t]))
        goal_direction = int(pairs.goal_direction[t])
        energy = monitor_energy = travelled = 0.0
        hits = readings = steps = moves = 0
        contact = reached = False
        reading: float | None = None
        end = kernel.END_OF_PROGRAM
        events = []
        policy.start(goal_direction)
        while True:
            action = policy.act(Observation(goal_direction, contact, reached, reading))
            if action == STOP:
                end = kernel.END_STOP
                break
            if steps >= params.step_budget:
                end = kernel.END_BUDGET
                break
            steps += 1
            value = None
            if action == MOVE:
                x, y, moved = kernel.move_point(x, y, heading, params.step_length, half)
                energy += params.move_cost
                moves += 1
                travelled += moved
                touching = bool(kernel.touching(x, y, half))
                hits += touching and not contact
                contact = touching
                reached = contact and bool(kernel.near_goal(x, y, goal[0], goal[1], params.goal_radius))
            elif action in (TURNLEFT, TURNRIGHT):
                heading = (heading + (1 if action == TURNLEFT else 7)) % 8
                energy += params.turn_cost
            elif action == SETCOURSEGOAL:
                heading = goal_direction
                energy += params.setcourse_cost
            elif action == MONITOR:
                if readings >= trials.normals.shape[1]:
                    trials.widened()  # this reading's error is not drawn yet
                reading = float(kernel.range_reading(x, y, heading, half, params.sensor_range, trials.noise,
                                                     trials.normals[t, readings]))
                readings += 1
                energy += params.monitor_cost
                monitor_energy += params.monitor_cost
                value = reading
            else:
                raise ValueError(f"unknown action {action!r} (expected one of {', '.join(ACTIONS)})")
            if record:
                event = {"step": steps, "segment": "policy", "pc": -1, "op": action, "command": action,
                         "x": x, "y": y, "heading": heading, "energy": energy, "hits": hits}
                if value is not None:
                    event |= {"eva": 3, "value": value}
                events.append(event)
        final = float(np.hypot(x - goal[0], y - goal[1]))
        row = np.zeros(len(kernel.MEASURE_NAMES))
        row[[kernel.M_FINAL_DISTANCE, kernel.M_HITS, kernel.M_MONITORS, kernel.M_READINGS, kernel.M_MONITOR_COST,
             kernel.M_ENERGY, kernel.M_STEPS, kernel.M_MOVES, kernel.M_DISTANCE, kernel.M_END_REASON]] = [
            final, hits, readings, readings, monitor_energy, energy, steps, moves, travelled, end]
        row[kernel.M_FITNESS] = kernel.trial_fitness(final, energy, hits, kp)
        out.append(TrialTrace(
            trial=t, start=(float(pairs.start_x[t]), float(pairs.start_y[t])), goal=goal,
            start_heading=int(pairs.heading[t]), goal_direction=goal_direction,
            start_distance=float(pairs.start_distance[t]), measures=_measure_dict(row), events=events,
        ))
    return out


__all__ = ["ACTIONS", "END_REASONS", "MONITOR", "MOVE", "SETCOURSEGOAL", "STOP", "TURNLEFT", "TURNRIGHT",
           "Observation", "Policy", "run_policy"]
