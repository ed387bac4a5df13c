"""The model's fitness rule (docs/spec.md §5) in Python, beside the compiled kernel's.

    fitness = base_reward + closeness_reward · exp(−final distance / closeness_scale)
              − energy − hit_penalty · hits

The kernel computes it per trial in compiled code (:func:`monitorgp.sim.kernel.trial_fitness`);
everything else that needs the rule — the GA's shaped training reward, the clairvoyant bound,
the Bayes policy's choices — uses these functions, so the rule is written twice only: here and
where it is compiled (tests/test_simulator.py checks that they agree).

Both take numbers or numpy arrays. For a number, ``exp`` is ``math.exp``, as in the kernel; for an
array it is ``np.exp``: the two may differ in the last bit, which is why a caller keeps to one.
"""

from __future__ import annotations

import math

import numpy as np

from .params import SimParams


def closeness(distance, scale: float):
    """exp(−distance / scale): 1 at the goal, falling with the distance."""
    if isinstance(distance, np.ndarray):
        return np.exp(-distance / scale)
    return math.exp(-distance / scale)


def trial_fitness(final_distance, energy, hits, sim: SimParams, closeness_value=None):
    """The fitness of a trial that ends at ``final_distance`` having spent ``energy`` and hit the
    obstacle ``hits`` times. ``closeness_value`` replaces exp(−d/scale) where a GA shapes it."""
    if closeness_value is None:
        closeness_value = closeness(final_distance, sim.closeness_scale)
    return sim.base_reward + sim.closeness_reward * closeness_value - energy - sim.hit_penalty * hits
