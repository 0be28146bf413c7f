"""Slow, obvious twins of the compiled kernels (docs/method.md §1-3), for equality tests."""

from __future__ import annotations

import numpy as np


def accel(p, src, w, eps):
    if w == 0:
        return np.zeros(2)
    d = np.asarray(src, float) - p
    r = max(np.linalg.norm(d), eps)
    return np.sign(d) / r**2


def step(s, a, dt, vmax):
    v = np.clip(s[2:] + dt * a, -vmax, vmax)
    p = s[:2] + dt * v
    return np.concatenate([p, v])


def mode_source(scn, mode):
    return (np.zeros(2), 0) if mode == 0 else (scn.source_xy[mode - 1], 1)


def run_modes(scn, s0, mode_of_state, steps, terminal=True):
    """Roll out with ``mode_of_state(s) -> mode``; return states, modes, cost."""
    s = np.asarray(s0, float).copy()
    states, modes, J = [s.copy()], [], 0.0
    for _ in range(steps):
        m = mode_of_state(s)
        src, w = mode_source(scn, m)
        s = step(s, accel(s[:2], src, w, scn.dynamics.eps), scn.dt, scn.dynamics.vmax)
        e = s - scn.goal_state
        J += scn.dt * e @ scn.Q @ e
        states.append(s.copy())
        modes.append(m)
    if terminal:
        e = s - scn.goal_state
        J += e @ scn.P1 @ e
    return np.array(states), modes, J


def mpc_mode(scn, s):
    """The discrete MPC's choice at s: each mode held for T, Σ dt·ℓ + m (docs/method.md §2)."""
    best, best_m = np.inf, 0
    for m in range(scn.n_sources + 1):
        _, _, J = run_modes(scn, s, lambda _s, m=m: m, scn.horizon_steps)
        if J < best:
            best, best_m = J, m
    return best_m
