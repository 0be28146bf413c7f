"""The Janus swimmer (docs/models.md §3) against exact results: the mean-square displacement
of the active Brownian particle, its noiseless line and circle, and its determinism."""

import math

import numba
import numpy as np
import pytest

import cyberfree as cf
from cyberfree.noise import with_noise
from cyberfree.simulate import rollout, rollout_with

N = 40_000  # trajectories per mean-square displacement (2 % is 4 standard errors)
BATCH = 10_000  # recorded per call (first_index keeps the numbers of one call)
TIMES = (0.5, 1.0, 2.0, 5.0, 10.0)  # seconds


@pytest.fixture(scope="module")
def janus():
    return cf.load_scenario("janus")


def msd_exact(t, v0, omega, d_r, d_t):
    """Mean-square displacement of the 2-D active Brownian particle at time t (continuous):
    ``4 D_t t + 2 v0² Re[(a t − 1 + e^{−a t}) / a²]`` with ``a = D_r − iω``, from the
    heading correlation ``⟨e(s)·e(s + τ)⟩ = e^{−D_r τ} cos ωτ``."""
    a = complex(d_r, -omega)
    return 4 * d_t * t + 2 * v0**2 * ((a * t - 1 + np.exp(-a * t)) / a**2).real


def msd_euler(k, dt, v0, omega, d_r, d_t):
    """The same for the Euler-Maruyama chain after k steps: its heading is exact at every
    step, so ``v0² dt² Σ_{i,j<k} Re ρ^{|i−j|}`` with ``ρ = e^{(iω − D_r) dt}``."""
    rho = np.exp(complex(-d_r, omega) * dt)
    m = np.arange(1, k)
    return 4 * d_t * k * dt + v0**2 * dt**2 * (k + 2 * np.sum((k - m) * rho**m).real)


def test_the_two_forms_agree_and_the_step_error_is_small():
    """The closed form is the straight-running one at ω = 0 and the stated circling one
    otherwise, and dt = 0.02 moves it by less than 0.05 % (the tests allow 2 %)."""
    v0, d_r, d_t = 0.4, 0.2, 0.001
    for t in TIMES:
        straight = 4 * d_t * t + 2 * v0**2 / d_r**2 * (d_r * t - 1 + math.exp(-d_r * t))
        assert msd_exact(t, v0, 0.0, d_r, d_t) == pytest.approx(straight, rel=1e-12)
        w = math.pi / 2
        s = d_r**2 + w**2
        circling = 4 * d_t * t + 2 * v0**2 / s**2 * (
            s * d_r * t + w**2 - d_r**2
            + math.exp(-d_r * t) * ((d_r**2 - w**2) * math.cos(w * t)
                                    - 2 * d_r * w * math.sin(w * t)))
        assert msd_exact(t, v0, w, d_r, d_t) == pytest.approx(circling, rel=1e-12)
        for omega in (0.0, w, 3.0):
            k = round(t / 0.02)
            assert msd_euler(k, 0.02, v0, omega, d_r, d_t) == pytest.approx(
                msd_exact(t, v0, omega, d_r, d_t), rel=5e-4)


def _displacements(scn, mode, steps):
    """Squared displacement from the start at each of ``steps``, (len(steps), N)."""
    starts = cf.initial_conditions(scn, N, 11)
    out = np.empty((len(steps), N))
    for i0 in range(0, N, BATCH):
        res = rollout_with(scn, cf.FixedMode(mode), starts[i0:i0 + BATCH], steps=max(steps),
                           record=True, first_index=i0)
        dxy = res.positions[:, steps] - res.positions[:, :1]
        out[:, i0:i0 + BATCH] = (dxy**2).sum(axis=-1).T
    return out


SETTINGS = {
    # the built-in scenario: D_t = 0.001 (its term is tiny), D_r = 0.2, v0 = 0.4, ω0 = π/2
    "defaults": {},
    # translational diffusion visible against the swimming, faster rotation and turning
    "strong noise": {"model": {"v0": 0.3, "omega0": 3.0},
                     "noise": {"diffusion": 0.05, "rotation": 1.0}},
}


@pytest.mark.parametrize("setting", SETTINGS)
@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_mean_square_displacement_is_the_active_brownian_particle_s(janus, setting, mode):
    """σ0 diffuses (4 D_t t), run is the straight active Brownian particle, left and right
    circle at ±ω0: within 2 % of the closed form, and within the sampling error of the
    Euler-Maruyama chain's exact value."""
    scn = janus.with_changes(dynamics={"tf": max(TIMES)}, **SETTINGS[setting])
    cell = scn.cell_model
    noise = scn.noise
    steps = [round(t / scn.dt) for t in TIMES]
    r2 = _displacements(scn, mode, steps)
    v0 = cell.params.v0 if mode else 0.0
    omega = (0.0, 0.0, cell.params.omega0, -cell.params.omega0)[mode]
    for t, k, row in zip(TIMES, steps, r2, strict=True):
        sim = row.mean()
        exact = msd_exact(t, v0, omega, noise.rotation, noise.diffusion)
        euler = msd_euler(k, scn.dt, v0, omega, noise.rotation, noise.diffusion)
        assert sim == pytest.approx(exact, rel=0.02), (t, sim, exact)
        assert abs(sim - euler) < 4.5 * row.std() / math.sqrt(N), (t, sim, euler)
        if noise.diffusion > 0.01:  # the 4 D_t t term is visible: leaving it out fails
            assert sim != pytest.approx(exact - 4 * noise.diffusion * t, rel=0.1)


@pytest.fixture(scope="module")
def quiet(janus):
    return with_noise(janus, diffusion=0.0, rotation=0.0)


def test_noiseless_run_is_a_straight_line_of_length_v0_t(quiet):
    starts = cf.initial_conditions(quiet, 50, 3)
    res = rollout(quiet, cf.FixedMode(1), starts, record=True)
    v0 = quiet.cell_model.params.v0
    k = np.arange(quiet.steps + 1)
    theta = starts[:, 2:3]
    np.testing.assert_array_equal(res.states[:, :, 2], np.broadcast_to(theta, (50, k.size)))
    expect_x = starts[:, :1] + k * quiet.dt * v0 * np.cos(theta)
    expect_y = starts[:, 1:2] + k * quiet.dt * v0 * np.sin(theta)
    np.testing.assert_allclose(res.states[:, :, 0], expect_x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.states[:, :, 1], expect_y, rtol=0, atol=1e-12)
    length = np.hypot(*(res.final[:, :2] - starts[:, :2]).T)
    np.testing.assert_allclose(length, v0 * quiet.dynamics.tf, rtol=1e-12)
    # σ0 does not move at all
    still = rollout(quiet, cf.FixedMode(0), starts)
    np.testing.assert_array_equal(still.final, starts)


@pytest.mark.parametrize("mode, turn", [(2, 1.0), (3, -1.0)])
def test_noiseless_turn_is_a_circle_of_radius_v0_over_omega0(quiet, mode, turn):
    """Left turns counter-clockwise, right clockwise, on a circle of radius v0/ω0 (the
    Euler chain's vertices lie on the circle through them, of radius
    ``v0 dt / (2 sin(ω0 dt/2))``, 4e-5 larger)."""
    starts = cf.initial_conditions(quiet, 40, 4)
    res = rollout(quiet, cf.FixedMode(mode), starts, record=True)
    v0, w = quiet.cell_model.params.v0, quiet.cell_model.params.omega0
    dt = quiet.dt
    phi = w * dt
    radius = v0 * dt / (2 * math.sin(phi / 2))
    assert radius == pytest.approx(v0 / w, rel=1e-4)
    theta0 = starts[:, 2]
    k = np.arange(quiet.steps + 1)
    np.testing.assert_allclose(res.states[:, :, 2], theta0[:, None] + turn * k * phi,
                               rtol=0, atol=1e-12)
    # the centre: a quarter turn towards the turning side from the first chord's midpoint
    side = theta0 + turn * math.pi / 2
    cx = (starts[:, 0] + 0.5 * v0 * dt * np.cos(theta0)
          + radius * math.cos(phi / 2) * np.cos(side))
    cy = (starts[:, 1] + 0.5 * v0 * dt * np.sin(theta0)
          + radius * math.cos(phi / 2) * np.sin(side))
    dist = np.hypot(res.states[:, :, 0] - cx[:, None], res.states[:, :, 1] - cy[:, None])
    np.testing.assert_allclose(dist, radius, rtol=1e-9)
    # the swimmer has gone round: tf = 5 s is more than one period 2π/ω0 = 4 s
    assert quiet.dynamics.tf * w > 2 * math.pi


def _noisy_design(scn):
    """A region design, so noise reaches the policy's choices too."""
    sensors = cf.parse_sensors("high", scn)
    return cf.RegionPolicy(sensors, {c: 1 + c % 3 for c in range(1 << len(sensors))})


def test_same_seed_same_numbers_another_seed_others(janus):
    starts = cf.initial_conditions(janus, 500, 6)
    pol = _noisy_design(janus)
    a = rollout(janus, pol, starts, record=True)
    b = rollout(janus, pol, starts, record=True)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.actuators, b.actuators)
    np.testing.assert_array_equal(a.cost, b.cost)
    c = rollout(with_noise(janus, seed=1), pol, starts)
    assert not np.array_equal(a.final, c.final)
    assert np.all(a.final != c.final)  # every trajectory meets other noise


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
def test_one_and_two_threads_give_the_same_numbers(janus):
    starts = cf.initial_conditions(janus, 3000, 8)  # 47 blocks over 64 chunks
    pol = _noisy_design(janus)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = rollout(janus, pol, starts, histogram=(40, 60))
        numba.set_num_threads(2)
        two = rollout(janus, pol, starts, histogram=(40, 60))
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(one.cost, two.cost)
    np.testing.assert_array_equal(one.final, two.final)
    np.testing.assert_array_equal(one.histogram, two.histogram)
