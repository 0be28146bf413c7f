"""Throughput benchmark of the rollout kernel (the foundation's speed contract)."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numba
import numpy as np

from .controllers import MPC
from .policies import RasterPolicy
from .scenario import Scenario, paper_scenario
from .simulate import initial_conditions, rollout

__all__ = ["BenchResult", "bench_raster", "benchmark_policy", "run_bench"]


def benchmark_policy(scn: Scenario, shape: tuple[int, int] = (80, 120)) -> RasterPolicy:
    """The benchmark raster: cell (i, j) holds mode ``((i·ny + j)·7919) mod 7``."""
    nx, ny = shape
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    return RasterPolicy(((i * ny + j) * 7919) % 7, scn.bounds)


@dataclass(frozen=True)
class BenchResult:
    rollout_steps_per_s: float
    threads: int
    trajectories: int
    steps: int
    best_seconds: float
    mpc_1000_seconds: float

    def to_dict(self) -> dict:
        return asdict(self)


def _best_of(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_raster(scn: Scenario, n: int, repeats: int = 3, seed: int = 0) -> float:
    """Seconds of the best kernel call for ``n`` trajectories under the benchmark raster."""
    policy = benchmark_policy(scn)
    starts = initial_conditions(scn, n, seed)
    plan = policy.plan(scn)
    rollout(scn, plan, starts[: min(n, 64)])  # warm-up: compile or load from cache
    return _best_of(lambda: rollout(scn, plan, starts), repeats)


def run_bench(n: int = 1_000_000, repeats: int = 3, scn: Scenario | None = None) -> BenchResult:
    """Throughput (trajectory-steps/s) and the 1000-rollout discrete-MPC time."""
    scn = scn or paper_scenario()
    best = bench_raster(scn, n, repeats)
    starts = initial_conditions(scn, 1000, 0)
    rollout(scn, MPC(), starts[:16])
    mpc = _best_of(lambda: rollout(scn, MPC(), starts), repeats)
    return BenchResult(rollout_steps_per_s=n * scn.steps / best, threads=numba.get_num_threads(),
                       trajectories=n, steps=scn.steps, best_seconds=best, mpc_1000_seconds=mpc)
