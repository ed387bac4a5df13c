"""The model's numbers: world, costs and fitness. Defaults are those of docs/model.md."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import added_later
from ..language import DEFAULT_LANGUAGE, Language

#: The largest magnitude of any of the model's numbers (lengths, costs, rewards): far beyond any
#: model studied (the largest, the sensor's range, is 50), and short of where positions lose the
#: precision of a step.
MAX_MAGNITUDE = 1e6
_FLOAT_FIELDS = ("step_length", "obstacle_size", "sensor_range", "goal_radius", "move_cost", "turn_cost",
                 "setcourse_cost", "monitor_cost", "base_reward", "closeness_reward", "closeness_scale",
                 "hit_penalty", "goal_spread")


@dataclass(frozen=True)
class SimParams:
    """Every constant of the simulator, with the model's default values."""

    step_length: float = 0.1  # distance of one MOVE
    obstacle_size: float = 10.0  # side of the square obstacle, centred on the origin (chosen: docs/model.md)
    sensor_range: float = 50.0  # reading when nothing is ahead within range
    goal_radius: float = 0.05  # EVA 0 is 1 when touching the obstacle this close to the goal
    step_budget: int = 1000  # executed commands per trial (a LOOP header counts once per entry)
    loop_eva_cap: int = 100  # LOOP EVA n TIMES repeats at most this often
    move_cost: float = 0.5
    turn_cost: float = 0.5  # TURNLEFT / TURNRIGHT
    setcourse_cost: float = 0.5  # SETCOURSEGOAL
    monitor_cost: float = 20.0  # MONITOR on any EVA (chosen: docs/model.md; docs/spec.md's first value 10)
    base_reward: float = 1000.0  # fitness = base + closeness·exp(−d/scale) − energy − hits·penalty
    closeness_reward: float = 500.0
    closeness_scale: float = 1.0
    hit_penalty: float = 1000.0
    language: Language = DEFAULT_LANGUAGE
    # The goal's place on its face: uniform within ±goal_spread × half the face's length of its
    # middle (0: always the middle). Drawn per pair; where the obstacle's edges are, relative to
    # the goal, is then unknown to the robot, so seeing the face 45° aside is no exact range cue.
    goal_spread: float = field(default=0.5, metadata=added_later(0.0))

    def __post_init__(self) -> None:
        for name in _FLOAT_FIELDS:  # nan, inf or 1e308 would make every later figure meaningless
            value = getattr(self, name)
            if not (isinstance(value, int | float) and abs(value) <= MAX_MAGNITUDE):
                raise ValueError(f"{name} must be a finite number of magnitude at most {MAX_MAGNITUDE:g}, got {value!r}")
        for name in ("step_length", "obstacle_size", "sensor_range", "closeness_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        for name in ("goal_radius", "move_cost", "turn_cost", "setcourse_cost", "monitor_cost"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)!r}")
        if not 0.0 <= self.goal_spread < 1.0:
            raise ValueError(f"goal_spread must be in [0, 1) (1 would put the goal on a corner), got {self.goal_spread!r}")
        if self.step_budget < 1:
            raise ValueError(f"step_budget must be at least 1, got {self.step_budget!r}")
        if self.loop_eva_cap < 0:
            raise ValueError(f"loop_eva_cap must be non-negative, got {self.loop_eva_cap!r}")

    def kernel_vector(self, noise: float) -> np.ndarray:
        """The float vector the compiled kernel reads (indices in :mod:`monitorgp.sim.kernel`)."""
        return np.array(
            [
                self.step_length,
                self.obstacle_size / 2.0,
                self.sensor_range,
                self.goal_radius,
                float(noise),
                self.move_cost,
                self.turn_cost,
                self.setcourse_cost,
                self.monitor_cost,
                self.base_reward,
                self.closeness_reward,
                self.closeness_scale,
                self.hit_penalty,
                float(self.step_budget),
                float(self.loop_eva_cap),
            ],
            dtype=np.float64,
        )


DEFAULT_PARAMS = SimParams()

#: The model chosen by the optimum (docs/model.md, `monitorgp model-select`): a 10 × 10 obstacle,
#: the goal anywhere within 2.5 of its face's middle, a reading costing 20. The default; named, so
#: that studies made with it can be asked for by name should the default change again.
SELECTED = SimParams(obstacle_size=10.0, goal_spread=0.5, monitor_cost=20.0)

#: The model of the first reconstruction (docs/spec.md §2 as first written): a 1 × 1 obstacle with the goal
#: in the middle of its face. Kept by name so that studies made with it can be rerun and resumed.
SMALL_OBSTACLE = SimParams(obstacle_size=1.0, goal_spread=0.0, monitor_cost=10.0)

#: Named models (``--model``, ``model = "..."`` in experiment files); "default" is SimParams().
MODELS: dict[str, SimParams] = {"default": DEFAULT_PARAMS, "selected": SELECTED, "small-obstacle": SMALL_OBSTACLE}

#: Stored simulator parameters are read on top of this: a field a store lacks was added after it
#: was written, and this model holds the value that behaves as before (docs/model.md).
STORED_BASE = SMALL_OBSTACLE


def model(name: str) -> SimParams:
    """The named model; ValueError naming the known ones otherwise."""
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r} (known: {', '.join(MODELS)})") from None
