"""The model's numbers: world, costs and fitness. Defaults are those of docs/model.md."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..language import DEFAULT_LANGUAGE, Language


@dataclass(frozen=True)
class SimParams:
    """Every constant of the simulator, with the model's default values."""

    step_length: float = 0.1  # distance of one MOVE
    obstacle_size: float = 1.0  # side of the square obstacle, centred on the origin
    sensor_range: float = 50.0  # reading when nothing is ahead within range
    goal_radius: float = 0.05  # EVA 0 is 1 when touching the obstacle this close to the goal
    step_budget: int = 1000  # executed commands per trial (a LOOP header counts once per entry)
    loop_eva_cap: int = 100  # LOOP EVA n TIMES repeats at most this often
    move_cost: float = 0.5
    turn_cost: float = 0.5  # TURNLEFT / TURNRIGHT
    setcourse_cost: float = 0.5  # SETCOURSEGOAL
    monitor_cost: float = 10.0  # MONITOR on any EVA
    base_reward: float = 1000.0  # fitness = base + closeness·exp(−d/scale) − energy − hits·penalty
    closeness_reward: float = 500.0
    closeness_scale: float = 1.0
    hit_penalty: float = 1000.0
    language: Language = DEFAULT_LANGUAGE

    def __post_init__(self) -> None:
        for name in ("step_length", "obstacle_size", "sensor_range", "closeness_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        for name in ("goal_radius", "move_cost", "turn_cost", "setcourse_cost", "monitor_cost"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)!r}")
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
