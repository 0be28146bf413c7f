"""The noisy world: its generator, its exact moments, and that a quiet world is untouched."""

import numba
import numpy as np
import pytest
from scipy import stats

import cyberfree as cf
from cyberfree.lanes import normals
from cyberfree.noise import noise_of, with_noise
from cyberfree.scenario import ScenarioError
from cyberfree.simulate import rollout_with


def _pairs(seed, n, step=0, pair=0, first=0):
    return np.array([normals(seed, first + i, step, pair) for i in range(n)])


def test_generator_is_standard_normal_and_independent():
    z = np.concatenate([_pairs(7, 20000, step=s, pair=p) for s, p in ((0, 0), (3, 1), (11, 5))])
    flat = z.ravel()
    assert abs(flat.mean()) < 4 / np.sqrt(flat.size)
    assert abs(flat.var() - 1.0) < 4 * np.sqrt(2 / flat.size)
    assert stats.kstest(flat, "norm").pvalue > 1e-3
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 4 / np.sqrt(len(z))
    # neighbouring counters (steps, trajectories) are not correlated either
    a, b = _pairs(7, 20000, step=4), _pairs(7, 20000, step=5)
    assert abs(np.corrcoef(a[:, 0], b[:, 0])[0, 1]) < 4 / np.sqrt(len(a))
    c = _pairs(7, 20000, first=1)
    assert abs(np.corrcoef(a[:-1, 0], c[:-1, 0])[0, 1]) < 4 / np.sqrt(len(a))


def test_generator_is_a_pure_function_of_its_counter():
    assert normals(3, 10, 2, 1) == normals(3, 10, 2, 1)
    assert normals(3, 10, 2, 1) != normals(4, 10, 2, 1)
    assert normals(3, 10, 2, 1) != normals(3, 11, 2, 1)
    assert normals(3, 10, 2, 1) != normals(3, 10, 3, 1)
    assert normals(3, 10, 2, 1) != normals(3, 10, 2, 2)


def test_log_polynomial_is_accurate():
    from numba import njit

    from cyberfree.lanes import fast_log

    f = njit(lambda v: fast_log(v))
    for v in (1e-300, 1e-12, 0.3, 0.999999, 1.0, 1.5, 2.0, 7.3, 1e12, 1e300):
        assert f(v) == pytest.approx(np.log(v), rel=1e-7, abs=3e-8)


def _noisy(scn, **kw):
    return with_noise(scn, **kw)


def test_quiet_world_keeps_fingerprint_and_numbers(scn, tmp_path):
    assert noise_of(scn).quiet
    zero = tmp_path / "zero.toml"
    zero.write_text('base = "paper"\n[noise]\ndiffusion = 0.0\nsensor = 0.0\nfail = []\n')
    z = cf.load_scenario(zero)
    assert noise_of(z).quiet
    starts = cf.initial_conditions(scn, 300, 0)
    pol = cf.RegionPolicy(cf.parse_sensors("low", scn), {0: 1, 1: 3, 2: 4, 3: 2})
    a = cf.rollout(scn, pol, starts)
    b = cf.rollout(z, pol, starts)
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.final, b.final)


def test_null_policy_expected_cost_under_diffusion_has_its_closed_form(scn):
    """σ0 from rest never moves the velocity, so the position is a random walk:
    E[J] − J(noiseless) = 2·D·dt·((qx + qy)·dt·N(N+1)/2 + (px + py)·N)."""
    D = 0.01
    noisy = _noisy(scn, diffusion=D, seed=5)
    starts = cf.initial_conditions(scn, 20000, 1)
    quiet = cf.rollout(scn, cf.FixedMode(0), starts)
    res = cf.rollout(noisy, cf.FixedMode(0), starts)
    N, dt = scn.steps, scn.dt
    Q, P1 = np.diag(scn.Q), np.diag(scn.P1)
    want = 2 * D * dt * ((Q[0] + Q[1]) * dt * N * (N + 1) / 2 + (P1[0] + P1[1]) * N)
    extra = res.cost - quiet.cost
    se = extra.std(ddof=1) / np.sqrt(len(extra))
    assert abs(extra.mean() - want) < 4 * se
    assert np.all(res.final[:, 2:] == 0.0)


def test_spread_under_diffusion_alone_is_2_D_t(scn):
    D = 0.02
    noisy = _noisy(scn, diffusion=D, seed=1)
    starts = np.tile(np.array([[2.0, 3.0, 0.0, 0.0]]), (20000, 1))
    res = cf.rollout(noisy, cf.FixedMode(0), starts)
    d = res.final[:, :2] - starts[:, :2]
    var = 2 * D * scn.steps * scn.dt
    n = len(d)
    np.testing.assert_allclose(d.mean(axis=0), 0.0, atol=4 * np.sqrt(var / n))
    np.testing.assert_allclose(d.var(axis=0), var, rtol=4 * np.sqrt(2 / n))
    assert stats.kstest(d[:, 0] / np.sqrt(var), "norm").pvalue > 1e-3


def test_sensor_noise_flips_a_comparator_with_its_exact_probability(scn):
    """One step from rest: the cell moves iff its one comparator read 1, which happens with
    probability Φ((log d²_j − log d²_i) / (s·√2))."""
    s = 0.4
    noisy = _noisy(scn, sensor=s, seed=2)
    sens = cf.parse_sensors("1/2", scn)
    pol = cf.RegionPolicy(sens, {1: 3})  # code 1: attract to source 3; code 0: σ0
    p = np.array([1.8, 4.2])  # nearer source 1 than 2, by a little
    starts = np.tile(np.array([[*p, 0.0, 0.0]]), (40000, 1))
    res = cf.rollout(noisy, pol, starts, steps=1)
    moved = np.mean(res.final[:, 3] != 0.0)
    xy = scn.source_xy
    d2 = ((p - xy[:2]) ** 2).sum(axis=1)
    want = stats.norm.cdf((np.log(d2[1]) - np.log(d2[0])) / (s * np.sqrt(2)))
    assert abs(moved - want) < 4 * np.sqrt(want * (1 - want) / len(starts))


@pytest.fixture(scope="module")
def very_noisy(scn):
    return _noisy(scn, diffusion=0.005, sensor=0.3, fail=[4], seed=9)


def _design(scn):
    return cf.RegionPolicy(cf.parse_sensors("medium", scn),
                           {c: 1 + (c % 6) for c in range(32)})


def test_fast_block_equals_recorded_path_bitwise(very_noisy):
    for pol in (_design(very_noisy), cf.RasterPolicy(np.arange(35).reshape(5, 7) % 7,
                                                     very_noisy.bounds)):
        starts = cf.initial_conditions(very_noisy, 131, 8)
        fast = cf.rollout(very_noisy, pol, starts)
        slow = cf.rollout(very_noisy, pol, starts, record=True)
        np.testing.assert_array_equal(fast.cost, slow.cost)
        np.testing.assert_array_equal(fast.final, slow.final)
        np.testing.assert_array_equal(slow.states[:, -1], slow.final)


def test_same_numbers_for_any_thread_count_and_batch_split(very_noisy):
    pol = _design(very_noisy)
    starts = cf.initial_conditions(very_noisy, 300, 4)
    whole = cf.rollout(very_noisy, pol, starts)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = cf.rollout(very_noisy, pol, starts)
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(whole.cost, one.cost)
    for cut in (1, 64, 77, 200):
        a = cf.rollout(very_noisy, pol, starts[:cut])
        b = rollout_with(very_noisy, pol, starts[cut:], first_index=cut)
        np.testing.assert_array_equal(np.concatenate([a.cost, b.cost]), whole.cost)
        np.testing.assert_array_equal(np.concatenate([a.final, b.final]), whole.final)
    again = cf.rollout(very_noisy, pol, starts)
    np.testing.assert_array_equal(again.cost, whole.cost)
    other = cf.rollout(with_noise(very_noisy, seed=10), pol, starts)
    assert not np.array_equal(other.cost, whole.cost)


def test_mpc_ignores_sensor_noise_and_broken_actuators_are_unknown(scn):
    starts = cf.initial_conditions(scn, 40, 3)
    base = cf.rollout(scn, cf.MPC(), starts)
    sensed = cf.rollout(_noisy(scn, sensor=1.0), cf.MPC(), starts)
    np.testing.assert_array_equal(base.cost, sensed.cost)  # reads the state
    every = _noisy(scn, fail=list(range(1, scn.n_sources + 1)))
    dead = cf.rollout(every, cf.MPC(), starts, record=True)
    still = cf.rollout(scn, cf.FixedMode(0), starts)
    np.testing.assert_array_equal(dead.cost, still.cost)  # nothing moves the cell
    assert np.any(dead.actuators > 0)  # yet the controller keeps choosing actuators


def test_failing_an_unused_actuator_changes_nothing(scn):
    pol = cf.RegionPolicy(cf.parse_sensors("low", scn), {0: 1, 1: 3, 2: 3, 3: 1})
    starts = cf.initial_conditions(scn, 100, 0)
    a = cf.rollout(scn, pol, starts)
    b = cf.rollout(_noisy(scn, fail=[2, 5]), pol, starts)
    np.testing.assert_array_equal(a.cost, b.cost)
    c = cf.rollout(_noisy(scn, fail=[3]), pol, starts)
    assert not np.array_equal(a.cost, c.cost)


@pytest.mark.parametrize("table, message", [
    ("diffusion = -1.0", "noise.diffusion"),
    ("sensor = inf", "noise.sensor"),
    ("fail = [7]", "actuator 7 does not exist"),
    ("fail = [2, 2]", "each actuator once"),
    ("fail = [0]", "noise.fail"),
    ("drift = 1.0", "unknown key 'noise.drift'"),
])
def test_bad_noise_tables_are_refused(tmp_path, table, message):
    path = tmp_path / "bad.toml"
    path.write_text(f'base = "paper"\n[noise]\n{table}\n')
    with pytest.raises(ScenarioError, match=message):
        cf.load_scenario(path)


def test_noise_table_round_trips_and_changes_the_fingerprint(scn, tmp_path):
    noisy = _noisy(scn, diffusion=0.01, fail=[3], seed=4)
    path = tmp_path / "n.toml"
    path.write_text(noisy.to_toml())
    back = cf.load_scenario(path)
    assert back.fingerprint == noisy.fingerprint != scn.fingerprint
    assert noise_of(back).fail == (3,) and noise_of(back).seed == 4
