"""Policies with memory (docs/method.md §4): a Mealy table over (code, memory state), run by
the generated kernels of every cell model."""

from __future__ import annotations

import numpy as np
import pytest
from naive import run_modes

import cyberfree as cf
from cyberfree.noise import with_noise
from cyberfree.policies import MemoryPolicy
from cyberfree.scenario import load_scenario
from cyberfree.sensors import region_codes


def _as_memory(policy: cf.RegionPolicy, bits: int) -> MemoryPolicy:
    """The region table with memory that is never used: every state keeps 0."""
    m = 1 << bits
    table = {(c, s): (mode, 0) for c, mode in policy.table.items() for s in range(m)}
    return MemoryPolicy(policy.sensors, table, bits)


@pytest.mark.parametrize("world", [{}, {"diffusion": 0.01, "sensor": 0.2}, {"fail": [3]}])
@pytest.mark.parametrize("bits", [0, 1])
def test_memory_that_stays_zero_is_the_region_table(scn, world, bits):
    """A design whose memory never leaves 0 drives every trajectory as its region table
    does, to the last bit, in quiet and noisy worlds (the hand-tuned region kernel against
    the generated memory kernel)."""
    w = with_noise(scn, **world) if world else scn
    sensors = cf.parse_sensors("medium", scn)
    policy = cf.RegionPolicy(sensors, {c: c % scn.n_modes for c in range(1 << len(sensors))})
    starts = cf.initial_conditions(scn, 150, 4)
    a = cf.rollout(w, policy, starts, histogram=(40, 60))
    b = cf.rollout(w, _as_memory(policy, bits), starts, histogram=(40, 60))
    for name in ("cost", "final", "steps_taken", "histogram"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert np.ptp(a.cost) > 0


def test_janus_memory_that_stays_zero_is_the_region_table():
    scn = load_scenario("janus")
    sensors = cf.parse_sensors("1/2,1/3,1/5", scn)
    policy = cf.RegionPolicy(sensors, {c: c % scn.n_modes for c in range(8)})
    starts = cf.initial_conditions(scn, 100, 2)
    a = cf.rollout(scn, policy, starts)
    b = cf.rollout(scn, _as_memory(policy, 1), starts)
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.final, b.final)


def test_one_bit_switch_matches_a_plain_simulation(scn):
    """"Head for source 1 until the code first equals c*, then for source 4 for ever"
    (memory 0 → 1 when the code is c*), against a step-by-step Python simulation."""
    sensors = cf.parse_sensors("1/2,1/5", scn)
    c_star = 0
    table = {}
    for c in range(1 << len(sensors)):
        table[(c, 0)] = (4, 1) if c == c_star else (1, 0)
        table[(c, 1)] = (4, 1)
    policy = MemoryPolicy(sensors, table, 1)
    starts = cf.initial_conditions(scn, 40, 11)
    steps = 120
    res = cf.rollout(scn, policy, starts, steps=steps, record=True)
    switched = 0
    for i, s0 in enumerate(starts):
        mem = [0]
        seen = []

        def mode_of(s, mem=mem, seen=seen):
            seen.append(mem[0])
            code = int(region_codes(s[None, :2], scn, sensors)[0])
            if mem[0] == 0 and code == c_star:
                mem[0] = 1
            return 4 if mem[0] else 1

        states, modes, J = run_modes(scn, s0, mode_of, steps)
        np.testing.assert_allclose(res.states[i], states, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(res.actuators[i], modes)
        np.testing.assert_array_equal(res.memory[i], seen)
        np.testing.assert_allclose(res.cost[i], J, rtol=1e-9)
        switched += mem[0]
    assert 0 < switched < len(starts)  # some cells switch within the episode, some do not


@pytest.mark.parametrize("bits, table, rule", [
    (3, {}, "memory_bits must be an integer in 0..2"),
    (True, {}, "memory_bits must be an integer in 0..2"),
    (1, {(0, 2): (1, 0)}, "memory states must be in 0..1"),
    (1, {(0, 0): (1, 5)}, "memory states must be in 0..1"),
])
def test_bad_memory_is_refused(scn, bits, table, rule):
    with pytest.raises(ValueError, match=rule):
        MemoryPolicy(cf.parse_sensors("low", scn), table, bits)


def test_fsm_nodes_are_region_memory_pairs(scn):
    """h of a design whose memory stays 0 is the region table's h; a used bit splits the
    regions into (region, memory) nodes, twice as many, and the entropy counts them."""
    sensors = cf.parse_sensors("1/2,1/5", scn)
    region = cf.RegionPolicy(sensors, {c: 1 + c % 4 for c in range(4)})
    a = cf.evaluate(scn, region, reference=None, n=60, seed=3)
    b = cf.evaluate(scn, _as_memory(region, 0), reference=None, n=60, seed=3)
    assert a.entropy == b.entropy
    unused = cf.evaluate(scn, _as_memory(region, 1), reference=None, n=60, seed=3).entropy
    assert unused.nats == a.entropy.nats and unused.nodes == 2 * a.entropy.nodes
    table = {(c, m): ((1, 1) if m == 0 and c != 0 else (4, 1)) for c in range(4)
             for m in range(2)}
    switch = MemoryPolicy(sensors, table, 1)
    ev = cf.evaluate(scn, switch, reference=None, n=60, seed=3)
    assert ev.entropy.nodes == 2 * a.entropy.nodes
    assert ev.entropy.visited_nodes > a.entropy.visited_nodes and ev.entropy.nats > 0
