"""The specialised raster loop gives the numbers of the plain kernel, to the last bit.

The benchmark workload's costs and final states are pinned by a hash computed with the
kernel as it was before the loop was specialised (cell table, float sign, diagonal Q).
"""

import hashlib

import numpy as np
import pytest
from naive import run_modes

import cyberfree as cf
from cyberfree.bench import benchmark_policy

#: sha256 of cost.tobytes() + final.tobytes() of the 1000-trajectory benchmark workload
BENCH_1000 = "28a47741891982f9"


def _digest(res) -> str:
    return hashlib.sha256(res.cost.tobytes() + res.final.tobytes()).hexdigest()[:16]


def test_bench_workload_pinned(scn):
    res = cf.rollout(scn, benchmark_policy(scn), cf.initial_conditions(scn, 1000, 0))
    assert _digest(res) == BENCH_1000


def test_raster_fast_path_matches_naive_twin(scn):
    pol = benchmark_policy(scn)
    starts = cf.initial_conditions(scn, 6, seed=3)
    starts[:, 2:] = np.random.default_rng(3).uniform(-0.4, 0.4, (6, 2))
    fast = cf.rollout(scn, pol, starts, steps=80)  # nothing recorded: the raster loop
    for i, s0 in enumerate(starts):
        states, _, J = run_modes(scn, s0, lambda s: int(pol.actuators(scn, s[:2])), 80)
        np.testing.assert_allclose(fast.final[i], states[-1], atol=1e-12)
        np.testing.assert_allclose(fast.cost[i], J, rtol=1e-12)


@pytest.mark.parametrize("Q, goal_v", [
    ([10.0, 10.0, 0.001, 0.001], 0.0),  # diagonal, goal at rest: the specialised loop
    ([10.0, 10.0, 0.001, 0.001], 0.05),  # a moving goal: the general quadratic form
    ([[10.0, 1.0, 0.0, 0.0], [1.0, 10.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0],
      [0.0, 0.0, 0.0, 0.5]], 0.0),  # full Q: the general quadratic form
])
def test_raster_fast_path_equals_general_path_bitwise(scn, Q, goal_v):
    goal = [*scn.goal_state[:2].tolist(), goal_v, -goal_v]
    s = scn.with_changes(cost={"Q": Q}, goal={"state": goal})
    pol = cf.RasterPolicy(np.arange(35).reshape(5, 7) % 7, s.bounds)
    starts = cf.initial_conditions(s, 131, seed=8)  # two full blocks and a partial one
    starts[:, 2:] = np.random.default_rng(8).uniform(-0.4, 0.4, (131, 2))
    fast = cf.rollout(s, pol, starts)
    general = cf.rollout(s, pol, starts, record=True)
    np.testing.assert_array_equal(fast.cost, general.cost)
    np.testing.assert_array_equal(fast.final, general.final)
    np.testing.assert_array_equal(fast.steps_taken, general.steps_taken)
