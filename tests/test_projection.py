"""Algorithm 2: projection onto regions, and the hardware it becomes (docs/method.md §8, §9)."""

from __future__ import annotations

import numpy as np
import pytest

from cyberfree.controllers import MPC
from cyberfree.metrics import evaluate
from cyberfree.policies import FixedMode, RasterPolicy, RegionPolicy
from cyberfree.scenario import paper_scenario
from cyberfree.sensors import parse_sensors, region_codes, region_map
from cyberfree.simulate import rollout
from cyberfree.synthesis.projection import (
    ProjectionResult,
    candidate_modes,
    project,
    stratified_starts,
)


@pytest.fixture(scope="module")
def reference(scn):
    """A stand-in for Algorithm 1's raster: the discrete MPC's choice at rest in each cell."""
    null = RasterPolicy.null(scn)
    centres = null.cell_centres().reshape(-1, 2)
    starts = np.zeros((len(centres), 4))
    starts[:, :2] = centres
    res = rollout(scn, MPC(), starts, steps=1, record=True)
    return RasterPolicy(res.actuators[:, 0].reshape(null.shape), scn.bounds)


@pytest.fixture(scope="module")
def two_sources():
    """Two sources, goal on source 1, one comparator 1/2 splitting D at x = 2."""
    return paper_scenario().with_changes(
        workspace={"x": [0.0, 4.0], "y": [0.0, 2.0]},
        sources={"positions": [[1.0, 1.0], [3.0, 1.0]]},
        goal={"state": [1.0, 1.0, 0.0, 0.0]},
    )


def test_candidate_modes_always_hold_sigma0(scn):
    assert candidate_modes(scn, None) == tuple(range(scn.n_sources + 1))
    assert candidate_modes(scn, (3, 1, 3)) == (0, 1, 3)
    with pytest.raises(ValueError, match="modes"):
        candidate_modes(scn, (7,))


def test_obvious_region_gets_its_mode(two_sources):
    scn = two_sources
    # A bad reference (attraction to source 2 everywhere) must not matter on source 1's side:
    # only σ1 there reaches the goal, and it never leaves the region doing so.
    res = project(scn, FixedMode(2), "1/2", n_per_region=20)
    assert res.n_regions == 2 and list(res.codes) == [0, 1]
    assert res.table[1] == 1
    assert np.argmin(res.cost[1]) == 1 and res.cost[1, 1] < scn.dynamics.tf * 4
    # With σ1 outside, σ1 is best on both sides.
    both = project(scn, FixedMode(1), "1/2", n_per_region=20)
    assert dict(both.table) == {0: 1, 1: 1}
    # A restricted mode set is honoured, and σ0 joins it.
    sub = project(scn, FixedMode(2), "1/2", modes=(2,), n_per_region=20)
    assert sub.modes == (0, 2) and set(sub.table.values()) <= {0, 2}
    assert sub.cost.shape == (2, 2)


def test_ties_go_to_the_lowest_mode_and_unseen_regions_to_sigma0(scn, reference):
    # Starts on the goal reach it at step 0 under every mode: all costs 0, a 7-way tie.
    starts = np.tile(scn.goal_state, (5, 1))
    res = project(scn, reference, "low", starts=starts)
    goal_code = int(region_codes(scn.goal_state[:2], scn, res.sensors))
    k = int(np.searchsorted(res.codes, goal_code))
    assert np.all(res.cost[k] == 0.0) and res.table[goal_code] == 0
    others = [j for j in range(res.n_regions) if j != k]
    assert np.all(np.isnan(res.cost[others])) and np.all(res.counts[others] == 0)
    assert all(res.table[int(res.codes[j])] == 0 for j in others)


def test_projection_is_deterministic(scn, reference):
    a = project(scn, reference, "low", n_per_region=15)
    b = project(scn, reference, "low", n_per_region=15)
    assert isinstance(a, ProjectionResult)
    assert np.array_equal(a.cost, b.cost) and dict(a.table) == dict(b.table)
    assert a.cost.shape == (4, scn.n_sources + 1) and np.all(a.counts == 15)
    c = project(scn, reference, "low", n_per_region=15, seed=scn.seeds.projection + 1)
    assert not np.array_equal(a.cost, c.cost)  # the seed is used


def test_projection_does_not_depend_on_order(scn, reference):
    sensors = parse_sensors("medium", scn)
    starts = stratified_starts(scn, sensors, 12, seed=5)
    base = project(scn, reference, sensors, starts=starts)
    perm = np.random.default_rng(0).permutation(len(starts))
    shuffled = project(scn, reference, sensors, starts=starts[perm])
    assert np.array_equal(base.cost, shuffled.cost)  # bit for bit, not just the argmin
    assert dict(base.table) == dict(shuffled.table)
    # Reversing the sensors renumbers every region (bit order) but not its choice.
    rev = project(scn, reference, sensors[::-1], starts=starts[perm])
    rmap = region_map(scn, sensors)
    rev_codes = region_codes(rmap.centroids, scn, sensors[::-1])
    for code, rcode in zip(rmap.codes, rev_codes, strict=True):
        assert base.table[int(code)] == rev.table[int(rcode)]
        k, j = int(np.searchsorted(base.codes, code)), int(np.searchsorted(rev.codes, rcode))
        assert np.array_equal(base.cost[k], rev.cost[j])


def test_stratified_starts_lie_in_their_regions(scn):
    sensors = parse_sensors("high", scn)
    rmap = region_map(scn, sensors)
    starts = stratified_starts(scn, sensors, 7, seed=1)
    assert starts.shape == (7 * rmap.n_regions, 4) and np.all(starts[:, 2:] == 0)
    codes = region_codes(starts[:, :2], scn, sensors)
    assert np.array_equal(codes, np.repeat(rmap.codes, 7))


def test_iterated_projection_keeps_the_one_pass_table(scn, reference):
    one = project(scn, reference, "low", n_per_region=15)
    it = project(scn, reference, "low", n_per_region=15, iterate=True, max_rounds=4)
    assert dict(it.one_pass) == dict(one.table)
    assert 1 <= it.rounds <= 4 and len(it.history) == it.rounds == len(it.round_costs)
    if it.converged:
        assert dict(it.history[-1]) == dict(it.history[-2])
    # the result is the visited table of least closed-loop time-to-goal cost
    assert len(it.table_costs) == it.rounds
    assert dict(it.table) == dict(it.history[it.chosen_round - 1])
    assert it.table_costs[it.chosen_round - 1] == min(it.table_costs)
    assert one.chosen_round == 1 and one.rounds == 1 and not one.converged
    # round k + 1 scored round k's table as a design: check one against a direct rollout
    from cyberfree.simulate import rollout_with as run

    direct = run(scn, RegionPolicy(one.sensors, dict(one.table)),
                 stratified_starts(scn, one.sensors, 15, scn.seeds.projection),
                 steps=1000, goal_delta=0.1)
    assert one.table_costs[0] == pytest.approx(direct.cost.mean(), rel=1e-12)
    if it.rounds > 1:
        assert it.table_costs[0] == pytest.approx(one.table_costs[0], rel=1e-12)
    d = it.to_dict()
    assert d["rounds"] == it.rounds and set(d["table"]) == {str(int(c)) for c in it.codes}


@pytest.mark.parametrize("world", ["quiet", "noisy"])
def test_an_iterated_round_is_a_full_pass_against_the_last_table(scn, reference, world):
    """Later rounds rerun only the rollouts that read a region whose entry changed; each
    round's costs are still those of a whole pass against the previous table."""
    from cyberfree.synthesis.projection import projection_costs

    if world == "noisy":
        scn = scn.with_changes(noise={"diffusion": 0.01, "sensor": 0.05})
    it = project(scn, reference, "medium", n_per_region=12, iterate=True, max_rounds=5)
    assert it.rounds >= 3  # two rounds against region tables: the second reruns a part
    starts = stratified_starts(scn, it.sensors, 12, scn.seeds.projection)
    for k in range(1, it.rounds):
        full, _ = projection_costs(scn, RegionPolicy(it.sensors, dict(it.history[k - 1])),
                                   it.sensors, it.modes, starts, it.codes)
        np.testing.assert_array_equal(np.asarray(it.round_costs[k]), full)


def test_visits_are_the_region_codes_a_rollout_reads(scn):
    from cyberfree.simulate import rollout_with

    sens = parse_sensors("medium", scn)
    codes = np.asarray(region_map(scn, sens).codes, dtype=np.int64)
    table = {int(c): int(i % 7) for i, c in enumerate(codes)}
    starts = np.zeros((70, 4))
    starts[:, :2] = np.random.default_rng(5).uniform(scn.bounds[:, 0], scn.bounds[:, 1], (70, 2))
    pol = RegionPolicy(sens, table)
    res = rollout_with(scn, pol, starts, steps=300, goal_delta=0.1, record=True,
                       visit_codes=codes)
    read = region_codes(res.positions, scn, sens)
    for i in range(len(starts)):
        seen = set(read[i, :res.steps_taken[i]].tolist())  # the states before the goal's
        bits = {int(c) for j, c in enumerate(codes) if res.visits[i] >> j & 1}
        assert bits == seen & set(codes.tolist())
    with pytest.raises(ValueError, match="visit_codes needs a region policy"):
        rollout_with(scn, FixedMode(1), starts, steps=5, visit_codes=codes)


def test_fewer_sensors_show_in_the_numbers(scn, reference):
    """Low (2 sensors) against high (10): fewer regions, lower h, worse cost and distance."""
    evs = {}
    for name in ("low", "high"):
        res = project(scn, reference, name, n_per_region=20)
        assert isinstance(res.policy, RegionPolicy)
        evs[name] = evaluate(scn, res.policy, name=name, reference=None, n=200)
        evs[name + "_regions"] = res.n_regions
    assert evs["low_regions"] == 4 and evs["high_regions"] == 28
    assert evs["low"].entropy_nats < evs["high"].entropy_nats
    assert evs["low"].mean_cost > evs["high"].mean_cost
    assert evs["low"].mean_final_distance > evs["high"].mean_final_distance


def test_bad_inputs_are_rejected(scn, reference):
    from cyberfree.sensors import SensorError

    with pytest.raises(SensorError):
        project(scn, reference, "1/9")
    with pytest.raises(SensorError):
        project(scn, reference, "")
    with pytest.raises(ValueError, match="n_per_region"):
        project(scn, reference, "low", n_per_region=0)
    with pytest.raises(ValueError, match="starts"):
        project(scn, reference, "low", starts=np.zeros((3, 3)))


# -- the hardware a design becomes (docs/method.md §9) --------------------------------------

def _logic_of(scn, res):
    from cyberfree.hardware import design_from_policy

    codes = res.codes
    return design_from_policy(list(res.sensor_names), codes,
                              {int(c): int(res.table[int(c)]) for c in codes},
                              range(1, scn.n_sources + 1))


@pytest.fixture(scope="module")
def high_projection(scn, reference):
    return project(scn, reference, "high", n_per_region=10)


def test_minimised_logic_equals_the_table(scn, reference, high_projection, tmp_path):
    import shutil

    from cyberfree.hardware import evaluate_logic, run_testbench

    for res in (project(scn, reference, "low", n_per_region=10), high_projection):
        logic = _logic_of(scn, res)
        want = np.array([res.table[int(c)] for c in res.codes])
        assert np.array_equal(evaluate_logic(logic, res.codes), want)
        if shutil.which("iverilog"):
            assert run_testbench(logic, tmp_path)


def test_closed_loop_recheck_scores_what_is_built(scn, high_projection):
    """Modes from the minimised logic (every one of the 2^10 codes), not the table, give
    bit-identical rollouts; a wrong circuit is caught."""
    from cyberfree.hardware import design_from_policy
    from cyberfree.stages.sensors import closed_loop_recheck, logic_policy

    res = high_projection
    ev = evaluate(scn, res.policy, reference=None, n=200)
    logic = _logic_of(scn, res)
    lp = logic_policy(res.sensors, logic)
    assert len(lp.table) > res.n_regions  # don't-care codes are filled in by the logic too
    check = closed_loop_recheck(scn, res.sensors, logic, ev, res.codes)
    assert check["equal"] and check["max_cost_difference"] == 0.0
    assert check["dont_care_steps"] == 0
    # A circuit built from a different table must not pass.
    wrong = {int(c): (int(res.table[int(c)]) % scn.n_sources) + 1 for c in res.codes}
    bad = design_from_policy(list(res.sensor_names), res.codes, wrong,
                             range(1, scn.n_sources + 1))
    assert not closed_loop_recheck(scn, res.sensors, bad, ev, res.codes)["equal"]
