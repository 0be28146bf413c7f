"""Mode insertion gradient (paper Eq. 8-9): sign and magnitude against finite differences."""

import numpy as np
import pytest
from naive import accel, mode_source, step

import cyberfree as cf


def horizon_cost(scn, s0, first_accel, nominal_mode, terminal):
    """Σ dt·ℓ over the horizon (+ m if terminal), first step with a given acceleration."""
    s = np.asarray(s0, float)
    J = 0.0
    for k in range(scn.horizon_steps):
        if k == 0:
            a = first_accel
        else:
            src, w = mode_source(scn, nominal_mode(s))
            a = accel(s[:2], src, w, scn.dynamics.eps)
        s = step(s, a, scn.dt, scn.dynamics.vmax)
        e = s - scn.goal_state
        J += scn.dt * e @ scn.Q @ e
    if terminal:
        e = s - scn.goal_state
        J += e @ scn.P1 @ e
    return J


@pytest.mark.parametrize("terminal", [False, True])
def test_mig_matches_finite_differences(scn, terminal):
    rng = np.random.default_rng(0)
    raster = cf.RasterPolicy(rng.integers(0, 7, (4, 6)), scn.bounds)
    states = np.column_stack([rng.uniform(0.3, 3.7, 6), rng.uniform(0.3, 5.7, 6),
                              rng.uniform(-0.2, 0.2, 6), rng.uniform(-0.2, 0.2, 6)])
    d = cf.mode_insertion_gradient(scn, states, nominal=raster, terminal=terminal)
    lam = 1e-6
    for s0, di in zip(states, d, strict=True):
        def nominal(s):
            return int(raster.actuators(scn, s[:2]))
        src, w = mode_source(scn, nominal(s0))
        a_nom = accel(s0[:2], src, w, scn.dynamics.eps)
        J0 = horizon_cost(scn, s0, a_nom, nominal, terminal)
        for mode in range(scn.n_sources + 1):
            src, w = mode_source(scn, mode)
            da = accel(s0[:2], src, w, scn.dynamics.eps) - a_nom
            # inserting mode i for a duration λ changes the first velocity by λ·Δa
            J1 = horizon_cost(scn, s0, a_nom + (lam / scn.dt) * da, nominal, terminal)
            fd = (J1 - J0) / lam
            assert di[mode] == pytest.approx(fd, rel=1e-4, abs=1e-7)


def test_mig_of_the_nominal_mode_is_zero_and_signs_are_sensible(scn):
    # far below the goal at rest, the null nominal: attraction upward helps
    s = np.array([[scn.goal_state[0], 0.5, 0.0, 0.0]])
    d = cf.mode_insertion_gradient(scn, s)[0]
    assert d[0] == 0.0
    assert np.all(d[1:] < 0)  # every source lies above: any upward pull lowers the cost
    assert d[5] < d[1] and d[6] < d[2]  # the near sources (y = 1) pull harder than far ones
