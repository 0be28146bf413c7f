"""Optimised Mealy tables (docs/method.md §17.1): the batch scorer with memory against the
rollout and evaluate, b = 0 as today, the lifted memoryless optimum as a start, determinism
and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import cyberfree as cf
from cyberfree import paper_scenario
from cyberfree.cli import main
from cyberfree.explore.score import _table_runs
from cyberfree.explore.tables import optimise_design
from cyberfree.metrics import evaluate
from cyberfree.noise import with_noise
from cyberfree.policies import MemoryPolicy
from cyberfree.scenario import load_scenario
from cyberfree.sensors import sensed_regions
from cyberfree.synthesis.memory_tables import lift, mealy_table, memory_choices
from cyberfree.synthesis.optimise import table_objective

TINY = {"montecarlo": {"n_eval": 64, "n_projection": 16, "n_optimise": 32}}


@pytest.fixture(scope="module")
def tiny():
    return paper_scenario().with_changes(**TINY)


def _random_vectors(codes, modes, bits, count, seed):
    rng = np.random.default_rng(seed)
    ch = memory_choices([modes] * len(codes), bits)
    return [np.array([c[rng.integers(len(c))] for c in ch], dtype=np.int64)
            for _ in range(count)]


@pytest.mark.parametrize("cell, world, sensors, bits", [
    ("paper", {}, "1/2,1/5", 1),
    ("paper", {"diffusion": 0.01, "sensor": 0.2}, "1/2,1/3,1/5", 2),
    ("janus", {}, "1/2,1/3,1/5", 1),
    ("janus", {"sensor": 0.2}, "1/2,1/5", 1),
])
def test_batch_scorer_is_the_rollout_and_evaluate(cell, world, sensors, bits):
    """Per Mealy table, cost, final states and KL histogram equal cf.rollout's of the same
    MemoryPolicy, and h equals metrics.evaluate's (nodes (region, memory)), bit for bit."""
    base = paper_scenario() if cell == "paper" else load_scenario("janus")
    scn = with_noise(base, **world) if world else base
    comps = cf.parse_sensors(sensors, scn)
    codes = np.asarray(sensed_regions(scn, comps).codes, dtype=np.int64)
    modes = list(range(scn.n_modes))
    vectors = _random_vectors(codes, modes, bits, 3, seed=len(codes) + bits)
    vectors.append(lift(vectors[0][:len(codes)] >> bits, bits))  # memory that stays 0
    n, seed = 40, 7
    starts = cf.initial_conditions(scn, n, seed)
    gx, gy = scn.montecarlo.kl_grid
    (x0, x1), (y0, y1) = scn.bounds
    hbox = np.array([x0, y0, gx / (x1 - x0), gy / (y1 - y0)])
    runs = _table_runs(scn, tuple(comps), codes, vectors, starts, hbox, bits)
    for vec, (h, cost, final, hist) in zip(vectors, runs, strict=True):
        policy = MemoryPolicy(comps, mealy_table(codes, vec, bits), bits)
        res = cf.rollout(scn, policy, starts, histogram=(gx, gy))
        np.testing.assert_array_equal(cost, res.cost)
        np.testing.assert_array_equal(final, res.final)
        np.testing.assert_array_equal(hist, res.histogram)
        ev = evaluate(scn, policy, reference=None, n=n, seed=seed)
        assert h == ev.entropy_nats
        assert ev.mean_cost == float(cost.mean())
