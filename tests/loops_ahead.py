"""The paper cell's compiled loops, each compiled once per test run and split between the
test processes before their tests start.

Most test files roll the paper's cell out, so without this every test process compiles the
same loops in its first tests, at the same time as the others (a cold run compiled ten of
them twice). Here each loop is a job behind a lock file in the kept kernel folder: a process
takes the jobs in its own rotation, compiles a loop that is not in the cache yet, and skips
one that is; the other process, reaching that job, waits for its lock and finds it compiled.
"""

from __future__ import annotations

import fcntl
from collections.abc import Callable
from pathlib import Path

import numpy as np

import cyberfree as cf
from cyberfree.bench import (
    BENCH_DIFFUSION,
    BENCH_SENSOR,
    benchmark_policy,
    benchmark_region_policy,
)
from cyberfree.noise import with_noise
from cyberfree.policies import MemoryPolicy
from cyberfree.simulate import loop_cached, model_kernels


def _worlds() -> dict[str, cf.Scenario]:
    scn = cf.paper_scenario()
    return {"quiet": scn, "noisy": with_noise(scn, diffusion=BENCH_DIFFUSION,
                                              sensor=BENCH_SENSOR)}


def _memory(scn: cf.Scenario) -> MemoryPolicy:
    region = benchmark_region_policy(scn)
    return MemoryPolicy(region.sensors, {(c, s): (m, 0) for c, m in region.table.items()
                                         for s in range(2)}, 1)


def _rollout(policy_of: Callable[[cf.Scenario], cf.Policy]) -> Callable[[cf.Scenario], None]:
    def run(world: cf.Scenario) -> None:
        cf.rollout(world, policy_of(world), cf.initial_conditions(world, 2, 0), steps=2)
    return run


def _score(world: cf.Scenario) -> None:
    from cyberfree.explore.score import SweepInputs, score_vectors
    from cyberfree.explore.space import design_space
    from cyberfree.metrics import ideal_reference
    from cyberfree.sensors import parse_sensors, region_map

    small = world.with_changes(montecarlo={"n_eval": 4})
    sensors = parse_sensors("low", small)
    codes = np.asarray(region_map(small, sensors).codes, dtype=np.int64)
    inputs = SweepInputs(small, design_space(small), benchmark_policy(small),
                         ideal_reference(small, "mpc"), 4, small.seeds.eval)
    list(score_vectors(inputs, sensors, codes, [np.arange(len(codes)) % small.n_modes]))


def _mig(world: cf.Scenario) -> None:
    from cyberfree.controllers import mode_insertion_gradient

    states = cf.initial_conditions(world, 2, 0)
    mode_insertion_gradient(world, states)
    mode_insertion_gradient(world, states, benchmark_policy(world), terminal=True)


#: (loop, world, call that compiles it): the loops many test files meet first
JOBS: list[tuple[str, str, Callable[[cf.Scenario], None]]] = [
    ("_block_rollout_mig_quiet", "quiet", _rollout(lambda w: cf.MPC(rule="mig"))),
    ("_block_rollout_raster_quiet", "quiet", _rollout(benchmark_policy)),
    ("_block_rollout_mpc_noisy", "noisy", _rollout(lambda w: cf.MPC())),
    ("_block_rollout_region_noisy", "noisy", _rollout(benchmark_region_policy)),
    ("_block_rollout_raster_noisy", "noisy", _rollout(benchmark_policy)),
    ("_block_rollout_region_quiet", "quiet", _rollout(benchmark_region_policy)),
    ("_block_rollout_mpc_quiet", "quiet", _rollout(lambda w: cf.MPC())),
    ("_score_block_noisy", "noisy", _score),
    ("_score_block_quiet", "quiet", _score),
    ("_block_rollout_memory_noisy", "noisy", _rollout(_memory)),
    ("_block_rollout_memory_quiet", "quiet", _rollout(_memory)),
    ("_block_rollout_mig_noisy", "noisy", _rollout(lambda w: cf.MPC(rule="mig"))),
    ("_mig_batch_adjoint", "quiet", _mig),
]


def _compiled(world: cf.Scenario, loop: str) -> bool:
    """Whether numba's cache holds ``loop`` of the paper cell's module (True where it
    cannot tell: the tests then compile it as they would anyway)."""
    k = world.cell_model.mode_rows(world).shape[1]
    return loop_cached(getattr(model_kernels(world, k), loop))  # a loop renamed fails here


def compile_shared_loops(kernels: Path, worker: int, workers: int) -> None:
    """Compile every job's loop that the cache lacks, starting at this process's share of
    the jobs (``worker`` of ``workers``), each behind its lock in ``kernels``."""
    worlds = _worlds()
    locks = kernels / ".locks"
    locks.mkdir(exist_ok=True)
    start = len(JOBS) * worker // workers
    for loop, world, run in JOBS[start:] + JOBS[:start]:
        with open(locks / f"{loop}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            if not _compiled(worlds[world], loop):
                run(worlds[world])
