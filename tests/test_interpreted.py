"""The compiled kernel and the same code run by the Python interpreter agree exactly."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from monitorgp import strategies
from monitorgp.language import GenomeBatch, random_batch
from monitorgp.sim import evaluate, make_trials, trace

SCRIPT = """
import sys, numpy as np
from monitorgp import strategies
from monitorgp.language import GenomeBatch, random_batch
from monitorgp.sim import evaluate, make_trials, trace
import numba
assert numba.config.DISABLE_JIT
batch = random_batch(np.random.default_rng(5), 60, 30)
trials = make_trials(4, 5, (1, 12), 1.0)
np.save(sys.argv[1], evaluate(batch, trials).measures)
named = GenomeBatch.from_genomes([strategies.load(n) for n in strategies.names()])
np.save(sys.argv[2], evaluate(named, trials).measures)
events = trace(strategies.load("pr"), trials)[0].events
np.save(sys.argv[3], np.array([[e["x"], e["y"], e.get("value", np.nan)] for e in events]))
# more readings than a trial's first errors hold (the interpreter checks every index)
from monitorgp.language import parse_program
often = parse_program("MAIN:;SETCOURSEGOAL;LOOP 10 TIMES;LOOP 10 TIMES;MONITOR EVA 3;MOVE".replace(";", chr(10)))
np.save(sys.argv[4], np.stack([evaluate(often, make_trials(4, 5, (7, 12), w)).measures for w in (0.0, 1.0)]))
"""


def test_interpreted_and_compiled_kernels_agree(tmp_path):
    paths = [str(tmp_path / f"{name}.npy") for name in ("random", "named", "trace", "often")]
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    subprocess.run([sys.executable, "-c", SCRIPT, *paths], env=env, check=True, timeout=600)
    batch = random_batch(np.random.default_rng(5), 60, 30)
    trials = make_trials(4, 5, (1, 12), 1.0)
    compiled = evaluate(batch, trials).measures
    interpreted = np.load(paths[0])
    assert compiled.shape == interpreted.shape
    assert np.allclose(compiled, interpreted, rtol=1e-12, atol=1e-12)
    named = GenomeBatch.from_genomes([strategies.load(n) for n in strategies.names()])
    assert np.allclose(evaluate(named, trials).measures, np.load(paths[1]), rtol=1e-12, atol=1e-12)
    events = trace(strategies.load("pr"), trials)[0].events
    ours = np.array([[e["x"], e["y"], e.get("value", np.nan)] for e in events])
    assert np.allclose(ours, np.load(paths[2]), rtol=1e-12, atol=1e-12, equal_nan=True)
    from monitorgp.language import parse_program

    # walking to the obstacle reading at every step: from 7 or more, over 64 readings are taken
    often = parse_program("MAIN:\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  MONITOR EVA 3\n  MOVE\n")
    both = np.stack([evaluate(often, make_trials(4, 5, (7, 12), w)).measures for w in (0.0, 1.0)])
    assert (both[..., 4] == 100).all()
    assert np.allclose(both, np.load(paths[3]), rtol=1e-12, atol=1e-12)
