"""Sensing first (paper Sec. VII-VIII; docs/method.md §10): location search, sweeps, projection onto
actuator subsets, Fig. 12-14, ``cyberfree design sensing-first``. Small sizes throughout."""

from __future__ import annotations

import json

import numba
import numpy as np
import pytest
from click.testing import CliRunner

from cyberfree.cli import main
from cyberfree.policies import ContinuousRegionPolicy
from cyberfree.sensors import parse_sensors, region_map, sample_in_regions
from cyberfree.simulate import rollout
from cyberfree.stages.sensing_first import sensing_first
from cyberfree.synthesis.sensing_first import (
    ActuatorError,
    continuous_region_policy,
    parse_actuators,
    region_location_costs,
    search_location,
)

BOUNDS = np.array([[0.0, 4.0], [0.0, 6.0]])


@pytest.fixture(scope="module")
def small_scn(scn):
    return scn.with_changes(montecarlo={"n_eval": 120, "n_projection": 12})


@pytest.fixture(scope="module")
def low_case(scn):
    """Four regions (sensors 1/2, 1/5), a few starts each, at the goal: the policy to perturb."""
    sensors = parse_sensors("low", scn)
    rmap = region_map(scn, sensors)
    pos, idx = sample_in_regions(rmap, 6, seed=3)
    starts = np.zeros((len(pos), 4))
    starts[:, :2] = pos
    goal = tuple(scn.goal_state[:2])
    policy = ContinuousRegionPolicy(sensors, {int(c): goal for c in rmap.codes})
    return sensors, rmap, starts, idx, policy


@pytest.fixture(scope="module")
def result(small_scn):
    """The whole pipeline once on small sizes (shared by the projection and figure tests)."""
    return sensing_first(small_scn)


# -- the batched candidate evaluation ------------------------------------------------------

def test_candidate_costs_equal_the_shared_rollout_bit_for_bit(scn, low_case):
    sensors, rmap, starts, idx, policy = low_case
    code = int(rmap.codes[2])
    cand = np.array([[0.3, 5.1], [2.0, 2.0], [3.9, 0.2], [1.0, 5.0]])
    costs = region_location_costs(scn, policy, code, starts, cand, per_start=True)
    assert costs.shape == (len(cand), len(starts))
    for k, loc in enumerate(cand):
        moved = dict(policy.locations) | {code: tuple(loc)}
        ref = rollout(scn, ContinuousRegionPolicy(sensors, moved), starts)
        assert np.array_equal(costs[k], ref.cost)


def test_candidate_costs_do_not_depend_on_the_thread_count(scn, low_case):
    _, rmap, starts, _, policy = low_case
    cand = np.random.default_rng(0).uniform(0, 4, (37, 2))
    a = region_location_costs(scn, policy, int(rmap.codes[0]), starts, cand)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        b = region_location_costs(scn, policy, int(rmap.codes[0]), starts, cand)
    finally:
        numba.set_num_threads(threads)
    assert np.array_equal(a, b)


# -- the location search -------------------------------------------------------------------

def test_compass_neighbours_are_clipped_distinct_and_in_compass_order():
    from cyberfree.synthesis.sensing_first import _neighbours

    inside = _neighbours(np.array([2.0, 3.0]), 0.5, BOUNDS)
    np.testing.assert_array_equal(inside, [[1.5, 2.5], [1.5, 3.0], [1.5, 3.5], [2.0, 2.5],
                                           [2.0, 3.5], [2.5, 2.5], [2.5, 3.0], [2.5, 3.5]])
    # at the corner (0, 6) five points clip onto the corner itself or onto an edge point
    corner = _neighbours(np.array([0.0, 6.0]), 0.5, BOUNDS)
    np.testing.assert_array_equal(corner, [[0.0, 5.5], [0.5, 5.5], [0.5, 6.0]])
    assert _neighbours(np.array([0.0, 6.0]), 0.0, BOUNDS).shape == (0, 2)


def test_search_finds_a_planted_optimum():
    target = np.array([2.7183, 1.4142])

    def bowl(p):
        return np.sum((p - target) ** 2, axis=1)

    found = search_location(bowl, (0.5, 5.5), BOUNDS, lattice=None, step=0.5,
                            min_step=1e-3)
    assert np.hypot(*(np.array(found.best) - target)) < 2e-3


def test_lattice_escapes_a_local_minimum():
    """A broad shallow well near the start and a narrow deep one far away (the planted one)."""
    deep, shallow = np.array([3.3, 0.7]), np.array([1.0, 5.0])

    def wells(p):
        return (-np.exp(-np.sum((p - shallow) ** 2, 1) / 2.0)
                - 3 * np.exp(-np.sum((p - deep) ** 2, 1) / 0.08))

    local = search_location(wells, (1.2, 4.8), BOUNDS, step=0.25, min_step=1e-3)
    assert np.hypot(*(np.array(local.best) - shallow)) < 1e-2  # pattern search alone: stuck
    lattice = np.stack(np.meshgrid(np.arange(0, 4.01, 0.5), np.arange(0, 6.01, 0.5),
                                   indexing="ij"), -1).reshape(-1, 2)
    found = search_location(wells, (1.2, 4.8), BOUNDS, lattice=lattice, step=0.25,
                            min_step=1e-3)
    assert np.hypot(*(np.array(found.best) - deep)) < 1e-2
    assert found.cost < local.cost and found.start_cost == pytest.approx(local.start_cost)


def test_search_matches_exhaustive_search_on_rollouts(scn, low_case):
    """The planted optimum of a real region: a fine exhaustive grid of locations."""
    _, rmap, starts, idx, policy = low_case
    code = int(rmap.codes[1])
    own = starts[idx == 1]
    xs, ys = np.arange(0, 4.001, 0.05), np.arange(0, 6.001, 0.05)
    grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    brute = region_location_costs(scn, policy, code, own, grid)
    lattice = np.stack(np.meshgrid(np.arange(0, 4.01, 0.5), np.arange(0, 6.01, 0.5),
                                   indexing="ij"), -1).reshape(-1, 2)
    found = search_location(lambda p: region_location_costs(scn, policy, code, own, p),
                            scn.goal_state[:2], BOUNDS, lattice=lattice, step=0.25,
                            min_step=0.25 / 32)
    # within 1 % of the exhaustive optimum, and never worse than the goal or the lattice
    assert found.cost <= brute.min() * 1.01 + 1e-9
    assert found.cost <= found.start_cost


# -- sweeps --------------------------------------------------------------------------------

def test_sweeps_converge_deterministically_to_a_local_optimum(scn):
    sensors = parse_sensors("low", scn)
    kw = dict(n_per_region=8, seed=5, lattice=1.0, max_sweeps=10)
    a = continuous_region_policy(scn, sensors, **kw)
    b = continuous_region_policy(scn, sensors, **kw)
    assert a.converged and a.moves[-1] <= a.tol and a.sweeps == len(a.moves)
    assert dict(a.locations) == dict(b.locations) and a.history == b.history
    assert a.history[-1] < a.history[0]  # better than every region pointing at the goal
    assert len(a.locations) == a.n_regions == 4
    # no compass neighbour at the finest step lowers any region's own cost
    pos, idx = sample_in_regions(a.regions, 8, 5)
    starts = np.zeros((len(pos), 4))
    starts[:, :2] = pos
    step = 1.0 / 64
    for r, code in enumerate(a.regions.codes):
        here = np.array(a.locations[int(code)])
        nb = here + step * np.array([[-1, -1], [-1, 0], [-1, 1], [0, -1], [0, 1], [1, -1],
                                     [1, 0], [1, 1]])
        nb = np.clip(nb, BOUNDS[:, 0], BOUNDS[:, 1])
        c = region_location_costs(scn, a.policy, int(code), starts[idx == r],
                                  np.vstack([here, nb]))
        assert c[1:].min() >= c[0]
        assert c[0] == pytest.approx(a.region_costs[int(code)])


def test_scored_once_rolls_out_each_distinct_point_once():
    from cyberfree.synthesis.sensing_first import _scored_once

    seen = []

    def cost(points):
        seen.append(points.copy())
        return points[:, 0] * 10.0 + points[:, 1]

    remembered = _scored_once(cost)
    a = np.array([[0.5, 1.0], [0.25, 2.0], [0.5, 1.0]])
    assert remembered(a).tolist() == [6.0, 4.5, 6.0]
    b = np.array([[0.25, 2.0], [1.0, 1.0]])
    assert remembered(b).tolist() == [4.5, 11.0]
    assert [p.tolist() for p in seen] == [[[0.5, 1.0], [0.25, 2.0]], [[1.0, 1.0]]]
    assert remembered(a[:1]).tolist() == [6.0] and len(seen) == 2


def test_a_quiet_search_scores_each_point_once_with_the_same_outcome(scn, monkeypatch):
    """In a quiet world a candidate's cost is its own: points a compass search returns to
    are answered from memory, and the sweeps are those that roll every candidate out."""
    import cyberfree.synthesis.sensing_first as sf

    kw = dict(n_per_region=10, seed=5, lattice=1.0, max_sweeps=8)
    sensors = parse_sensors("medium", scn)
    rolled = []
    real = sf._location_rollouts

    def counted(scn_, pol, code, starts, points, *args):
        rolled.append(len(points))
        return real(scn_, pol, code, starts, points, *args)

    monkeypatch.setattr(sf, "_location_rollouts", counted)
    once = continuous_region_policy(scn, sensors, **kw)
    n_once = sum(rolled)
    monkeypatch.setattr(sf, "_scored_once", lambda cost: cost)
    rolled.clear()
    every = continuous_region_policy(scn, sensors, **kw)
    assert n_once < sum(rolled)
    assert once.to_dict() == every.to_dict()
    assert dict(once.region_costs) == dict(every.region_costs)


# -- actuator subsets ----------------------------------------------------------------------

@pytest.mark.parametrize("world", ["quiet", "noisy"])
def test_a_search_repeated_from_the_regions_it_read_is_skipped_exactly(scn, world,
                                                                       monkeypatch):
    """A region's search whose rollouts read no region moved since is not run again; the
    sweeps are those of running every search (each rollout made to read every region)."""
    import cyberfree.synthesis.sensing_first as sf

    if world == "noisy":  # noise small enough for the sweeps to settle: searches repeat
        scn = scn.with_changes(noise={"diffusion": 1e-8, "sensor": 1e-6})
    kw = dict(n_per_region=10, seed=5, lattice=1.0, max_sweeps=8)
    calls = []
    real = sf._location_rollouts

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(sf, "_location_rollouts", counted)
    sensors = parse_sensors("medium", scn)
    skipped = continuous_region_policy(scn, sensors, **kw)
    n_skipped = len(calls)

    def reads_all(*args, **kwargs):
        calls.append(1)
        res = real(*args, **kwargs)
        if res.visits is not None:
            res.visits[:] = -1
        return res

    monkeypatch.setattr(sf, "_location_rollouts", reads_all)
    calls.clear()
    every = continuous_region_policy(scn, sensors, **kw)
    assert every.sweeps == 3 and n_skipped < len(calls)
    assert skipped.to_dict() == every.to_dict()
    assert dict(skipped.region_costs) == dict(every.region_costs)


def test_parse_actuators(scn):
    assert parse_actuators("1,2,3;1,4", scn) == ((1, 2, 3), (1, 4))
    assert parse_actuators(" 4 , 1 ; 1,4 ;6", scn) == ((1, 4), (6,))
    assert parse_actuators([[1, 2], "3"], scn) == ((1, 2), (3,))


@pytest.mark.parametrize("spec, needle", [
    ("", "empty"), ("1,2;", "empty subset"), ("1-2", "malformed"), ("a", "malformed"),
    ("1,7", "unknown source 7"), ("0,1", "unknown source 0"), ("2,2", "twice"),
    ("1,,2", "malformed"),
])
def test_bad_actuators_raise_a_value_error(scn, spec, needle):
    with pytest.raises(ActuatorError, match=needle) as info:
        parse_actuators(spec, scn)
    assert isinstance(info.value, ValueError)


# -- projection and evaluation -------------------------------------------------------------

def test_projections_order_and_reference(result, small_scn):
    assert list(result.projections) == ["1,2,3,4,5,6", "1,2,3", "1,4"]
    full, two = result.projections["1,2,3,4,5,6"], result.projections["1,4"]
    assert two.projection.modes == (0, 1, 4) and set(two.table.values()) <= {0, 1, 4}
    # same stratified starts for every subset: a superset of modes is never worse per region
    # in Algorithm 2's own cost (time to goal against the continuous policy)
    assert np.all(full.projection.best_cost() <= two.projection.best_cost() + 1e-12)
    assert full.projection.table_costs[0] <= two.projection.table_costs[0] * 1.05
    # every design scored on the same seeded starts against the continuous-actuation MPC
    evs = [result.evaluation] + [p.evaluation for p in result.projections.values()]
    assert {(e.n, e.seed) for e in evs} == {(120, small_scn.seeds.eval)}
    assert all(e.kl_nats is not None and e.kl_nats >= 0 for e in evs)
    assert all(e.entropy.nodes == result.n_regions for e in evs)
    for p in result.projections.values():
        assert p.logic.truth.codes == tuple(int(c) for c in result.synthesis.regions.codes)
        assert p.bench_passed in (True, None) and (p.gates is None or p.gates > 0)


def test_to_dict_contract(result):
    doc = json.loads(json.dumps(result.to_dict()))
    assert doc["regions"] == result.n_regions == len(doc["continuous"]["locations"])
    assert {"locations", "mean_cost", "entropy_nats", "kl_nats",
            "mean_final_distance"} <= set(doc["continuous"])
    for rec in doc["projections"].values():
        assert {"table", "entropy_nats", "kl_nats", "mean_cost", "mean_final_distance",
                "gates"} <= set(rec)


# -- figures and CLI -----------------------------------------------------------------------

def test_figures_and_stage_metrics(result, small_scn, tmp_path):
    from cyberfree.stages.sensing_first import FIGURES, comparison, metrics_of, write_figures

    figs = write_figures(small_scn, result, tmp_path)
    assert set(figs) == set(FIGURES.values())
    for paths in figs.values():
        assert {p.suffix for p in paths} == {".png", ".svg"}
        assert all(p.stat().st_size > 5000 for p in paths)
    m = metrics_of(small_scn, result)
    assert m["trend"]["order"] == ["1,2,3,4,5,6", "1,2,3", "1,4"]
    assert all(p["closed_loop_recheck"]["equal"] for p in m["projections"].values())
    cmp = comparison(m, {"low": {"entropy_nats": 0.5, "kl_nats": 3.0, "regions": 4}})
    assert cmp["sensing_first_more_complex"] is True and "summary" in cmp


def _cli(*args):
    return CliRunner().invoke(main, ["design", "sensing-first", *map(str, args)])


def test_cli_end_to_end(small_scn, tmp_path):
    toml = tmp_path / "small.toml"
    toml.write_text(small_scn.with_changes(montecarlo={"n_projection": 6}).to_toml())
    out = tmp_path / "run"
    res = _cli("--actuators", "1,2,3;1,4", "--scenario", toml, "--out", out, "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert set(data["projections"]) == {"1,2,3", "1,4"} and data["regions"] == 28
    assert (out / "result.json").is_file()
    assert (out / "hardware" / "actuators-1-4" / "cell_logic.v").is_file()
    assert (out / "fig14_sensing_first_designs.png").is_file()
    text = _cli("--actuators", "1,4", "--scenario", toml)
    assert text.exit_code == 0 and "{1,4}" in text.output and "continuous" in text.output


@pytest.mark.parametrize("spec, needle", [("1,2;9", "unknown source 9"),
                                          ("1;;2", "empty subset"), ("x", "malformed")])
def test_cli_bad_actuators_exit_2_nothing_written(tmp_path, spec, needle):
    out = tmp_path / "never"
    res = _cli("--actuators", spec, "--out", out)
    assert res.exit_code == 2
    assert needle in res.output and res.output.count("\n") == 1
    assert not out.exists()
