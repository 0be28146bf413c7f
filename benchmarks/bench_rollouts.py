"""Rollout throughput: the compiled kernel beside NumPy-batched and pure-Python loops.

The workload is the foundation's: uniform starts at rest, 250 steps on the paper scenario,
episode cost accumulated, under the 80 x 120 benchmark raster. The baselines run fewer
trajectories (they are slow); every figure is trajectory-steps per second.
Also prints the 1000-rollout discrete-MPC time, the goal-mode projection and sweep-scoring
throughputs (see benchmarks/README.md) and the kernel's peak memory.
"""

from __future__ import annotations

import resource
import sys
import time

import numpy as np

from cyberfree.bench import benchmark_policy, run_bench
from cyberfree.policies import raster_index
from cyberfree.scenario import paper_scenario
from cyberfree.simulate import initial_conditions


def numpy_batched(scn, policy, starts) -> np.ndarray:
    """All trajectories advance together as NumPy arrays, one Python step per time step."""
    acts = np.vstack([[0.0, 0.0], scn.source_xy])
    w = np.r_[0.0, np.ones(scn.n_sources)]
    s = starts.copy()
    J = np.zeros(len(s))
    dt, vmax, eps2 = scn.dt, scn.dynamics.vmax, scn.dynamics.eps**2
    for _ in range(scn.steps):
        i, j = raster_index(s[:, :2], policy.bounds, policy.shape)
        m = policy.modes[i, j]
        d = acts[m] - s[:, :2]
        inv = w[m] / np.maximum((d**2).sum(1), eps2)
        s[:, 2:] = np.clip(s[:, 2:] + dt * np.sign(d) * inv[:, None], -vmax, vmax)
        s[:, :2] += dt * s[:, 2:]
        e = s - scn.goal_state
        J += dt * np.einsum("ni,ij,nj->n", e, scn.Q, e)
    e = s - scn.goal_state
    return J + np.einsum("ni,ij,nj->n", e, scn.P1, e)


def per_trajectory_python(scn, policy, starts) -> np.ndarray:
    """One trajectory at a time, one Python step at a time."""
    out = np.empty(len(starts))
    acts = np.vstack([[0.0, 0.0], scn.source_xy])
    for n, s0 in enumerate(starts):
        x, y, vx, vy = s0
        J = 0.0
        for _ in range(scn.steps):
            i, j = raster_index(np.array([x, y]), policy.bounds, policy.shape)
            m = int(policy.modes[i, j])
            if m:
                dx, dy = acts[m, 0] - x, acts[m, 1] - y
                inv = 1.0 / max(dx * dx + dy * dy, scn.dynamics.eps**2)
                vx = min(max(vx + scn.dt * np.sign(dx) * inv, -0.4), 0.4)
                vy = min(max(vy + scn.dt * np.sign(dy) * inv, -0.4), 0.4)
            x += scn.dt * vx
            y += scn.dt * vy
            e = np.array([x, y, vx, vy]) - scn.goal_state
            J += scn.dt * e @ scn.Q @ e
        e = np.array([x, y, vx, vy]) - scn.goal_state
        out[n] = J + e @ scn.P1 @ e
    return out


def main(n: int = 1_000_000) -> None:
    scn = paper_scenario()
    policy = benchmark_policy(scn)
    res = run_bench(n=n)
    rate = res.rollout_steps_per_s
    starts = initial_conditions(scn, 20_000, 0)
    t0 = time.perf_counter()
    numpy_batched(scn, policy, starts)
    np_rate = len(starts) * scn.steps / (time.perf_counter() - t0)
    few = starts[:40]
    t0 = time.perf_counter()
    per_trajectory_python(scn, policy, few)
    py_rate = len(few) * scn.steps / (time.perf_counter() - t0)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"compiled kernel   : {rate / 1e6:8.1f} M trajectory-steps/s "
          f"({n} trajectories, {res.threads} threads, best {res.best_seconds:.3f} s)")
    print(f"NumPy batched     : {np_rate / 1e6:8.2f} M trajectory-steps/s  "
          f"(kernel is {rate / np_rate:.0f}x faster)")
    print(f"per-trajectory Py : {py_rate / 1e6:8.4f} M trajectory-steps/s  "
          f"(kernel is {rate / py_rate:.0f}x faster)")
    print(f"discrete MPC      : 1000 rollouts x {scn.steps} steps in {res.mpc_1000_seconds:.3f} s")
    print(f"projection (Alg 2): {res.projection_steps_per_s / 1e6:8.1f} M trajectory-steps/s "
          f"({res.projection_trajectories} goal-mode rollouts)")
    print(f"sweep scoring     : {res.scoring_steps_per_s / 1e6:8.1f} M trajectory-steps/s "
          f"({res.scoring_designs} region tables x 1000 starts)")
    print(f"peak memory       : {peak:.0f} MiB (whole process)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000)
