"""The compiled rollouts against hand-computed steps, analytic cases and the naive twin."""

import numba
import numpy as np
import pytest
from naive import mpc_mode, run_modes

import cyberfree as cf
from cyberfree.simulate import rollout_with


def test_one_step_by_hand(scn):
    s0 = np.array([2.0, 2.0, 0.1, -0.1])
    res = cf.rollout(scn, cf.FixedMode(4), s0, steps=1, record=True)
    # source 4 at (3, 3): d = (1, 1), r² = 2, a = (1, 1)/2
    v = np.array([0.1, -0.1]) + 0.02 * np.array([0.5, 0.5])
    p = np.array([2.0, 2.0]) + 0.02 * v
    np.testing.assert_allclose(res.states[0, 1], [*p, *v], rtol=0, atol=1e-15)
    e = np.array([*p, *v]) - scn.goal_state
    np.testing.assert_allclose(res.cost[0], 0.02 * e @ scn.Q @ e + e @ scn.P1 @ e, rtol=1e-13)


def test_at_rest_on_goal_costs_zero(scn):
    res = cf.rollout(scn, cf.FixedMode(0), scn.goal_state)
    assert res.cost[0] == 0.0
    np.testing.assert_array_equal(res.final[0], scn.goal_state)


def test_rest_under_null_never_moves(scn):
    starts = cf.initial_conditions(scn, 50, seed=3)
    res = cf.rollout(scn, cf.FixedMode(0), starts, record=True)
    assert np.all(res.states == starts[:, None, :])


def test_velocity_bound_and_finite_on_a_source(scn):
    starts = np.zeros((7, 4))
    starts[:, :2] = np.vstack([scn.source_xy, [[1.0, 5.0 + 1e-12]]])
    for mode in range(scn.n_sources + 1):
        res = cf.rollout(scn, cf.FixedMode(mode), starts, record=True)
        assert np.all(np.isfinite(res.states)) and np.all(np.isfinite(res.cost))
        assert np.abs(res.states[..., 2:]).max() <= scn.dynamics.vmax


def test_matches_naive_twin_for_raster_and_mpc(scn):
    rng = np.random.default_rng(0)
    raster = cf.RasterPolicy(rng.integers(0, 7, (8, 12)), scn.bounds)
    starts = cf.initial_conditions(scn, 5, seed=1)
    starts[:, 2:] = rng.uniform(-0.4, 0.4, (5, 2))
    fast = cf.rollout(scn, raster, starts, steps=60, record=True)
    fast_mpc = cf.rollout(scn, cf.MPC(), starts, steps=40, record=True)
    for i, s0 in enumerate(starts):
        states, modes, J = run_modes(
            scn, s0, lambda s: int(raster.actuators(scn, s[:2])), 60)
        np.testing.assert_allclose(fast.states[i], states, atol=1e-12)
        assert fast.actuators[i].tolist() == modes
        np.testing.assert_allclose(fast.cost[i], J, rtol=1e-12)
        states, modes, J = run_modes(scn, s0, lambda s: mpc_mode(scn, s), 40)
        assert fast_mpc.actuators[i].tolist() == modes
        np.testing.assert_allclose(fast_mpc.cost[i], J, rtol=1e-12)


def test_summary_and_recorded_paths_agree(scn):
    """The fast lookup path (nothing recorded) equals the general path."""
    starts = cf.initial_conditions(scn, 37, seed=2)
    pol = cf.RasterPolicy(np.arange(24).reshape(4, 6) % 7, scn.bounds)
    a = cf.rollout(scn, pol, starts)
    b = cf.rollout(scn, pol, starts, record=True, histogram=(40, 60))
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.final, b.final)
    assert b.histogram.sum() == 37 * (scn.steps + 1)


@pytest.mark.parametrize("policy", [cf.MPC(), cf.RasterPolicy(np.arange(6).reshape(2, 3),
                                                              np.array([[0, 4], [0, 6]]))])
def test_same_result_for_one_and_two_threads(scn, policy):
    starts = cf.initial_conditions(scn, 300, seed=5)
    numba.set_num_threads(1)
    try:
        one = cf.rollout(scn, policy, starts, histogram=(40, 60))
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    two = cf.rollout(scn, policy, starts, histogram=(40, 60))
    np.testing.assert_array_equal(one.cost, two.cost)
    np.testing.assert_array_equal(one.histogram, two.histogram)


def test_goal_mode_time_to_goal(scn):
    start = scn.goal_state + np.array([0.05, 0.0, 0.0, 0.0])
    res = rollout_with(scn, cf.FixedMode(0), start, goal_delta=0.1, steps=1000)
    assert res.cost[0] == 0.0 and res.steps_taken[0] == 0
    far = np.array([0.2, 0.2, 0.0, 0.0])
    res = rollout_with(scn, cf.FixedMode(0), far, goal_delta=0.1, steps=1000)
    d = np.hypot(*(far[:2] - scn.goal_state[:2]))
    np.testing.assert_allclose(res.cost[0], 1000 * scn.dt + 100 * d)


def test_initial_conditions_are_seeded_and_inside(scn):
    a = cf.initial_conditions(scn, 100, 7)
    assert np.array_equal(a, cf.initial_conditions(scn, 100, 7))
    assert not np.array_equal(a, cf.initial_conditions(scn, 100, 8))
    (x0, x1), (y0, y1) = scn.bounds
    assert np.all((a[:, 0] >= x0) & (a[:, 0] <= x1) & (a[:, 1] >= y0) & (a[:, 1] <= y1))
    assert np.all(a[:, 2:] == 0)


def test_goal_mode_fast_path_equals_general_path(scn):
    """Goal mode without records takes a specialised loop; it must match the general one."""
    sens = cf.parse_sensors("medium", scn)
    starts = cf.initial_conditions(scn, 150, seed=9)
    codes = cf.region_codes(starts[:, :2], scn, sens)
    modes = np.arange(150) % 7
    pol = cf.RasterPolicy(np.arange(24).reshape(4, 6) % 7, scn.bounds)
    kw = dict(goal_delta=0.1, steps=1000, inside=(sens, codes, modes))
    fast = rollout_with(scn, pol, starts, **kw)
    general = rollout_with(scn, pol, starts, record=True, **kw)
    np.testing.assert_array_equal(fast.cost, general.cost)
    np.testing.assert_array_equal(fast.steps_taken, general.steps_taken)
    np.testing.assert_array_equal(fast.final, general.final)


@pytest.mark.parametrize("override_sensors", ["same", "other"])
def test_region_policy_block_path_equals_general_path(scn, override_sensors):
    """Region lookups a block at a time (shared source distances) match lane-by-lane ones."""
    sens = cf.parse_sensors("high", scn)
    other = cf.parse_sensors("low", scn) if override_sensors == "other" else sens
    rng = np.random.default_rng(4)
    table = {c: int(rng.integers(0, 7)) for c in range(1 << len(sens))}
    pol = cf.RegionPolicy(sens, table)
    starts = cf.initial_conditions(scn, 130, seed=11)
    codes = cf.region_codes(starts[:, :2], scn, other)
    targets = rng.uniform(0, 4, (130, 2))
    kw = dict(inside=(other, codes, targets))
    fast = rollout_with(scn, pol, starts, **kw)
    general = rollout_with(scn, pol, starts, record=True, **kw)
    np.testing.assert_array_equal(fast.cost, general.cost)
    np.testing.assert_array_equal(fast.final, general.final)


@pytest.mark.parametrize("seed", range(5))
def test_inside_locations_are_numpy_s_unique_rows(seed):
    """The distinct per-trajectory locations and each one's index, as np.unique gives them:
    repeated candidates, shared x or y, and one row only."""
    from cyberfree.simulate import _unique_rows

    rng = np.random.default_rng(seed)
    pool = np.round(rng.uniform(0, 4, (7, 2)), 1)
    pool[1, 0] = pool[0, 0]  # the same x, another y
    for rows in (pool[rng.integers(0, 7, 300)], np.repeat(pool, 50, axis=0), pool[:1]):
        want, want_index = np.unique(rows, axis=0, return_inverse=True)
        got, index = _unique_rows(rows)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(index, want_index.reshape(-1))
