"""Batched rollouts of any policy (docs/method.md §1), and seeded initial conditions.

:func:`rollout` validates, lowers the policy to its :class:`~cyberfree.policies.Plan`,
calls the compiled kernel once for the whole batch, and wraps what was asked for: costs and
final states always; an occupancy histogram or full trajectories only on request, so a
million trajectories never allocate a million trajectories' worth of states.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from types import ModuleType

import numpy as np

from . import lanes
from .memory import check_memory, rollout_bytes
from .models.base import ModelError
from .noise import noise_of, physical_actuators
from .policies import Plan, Policy, mode_actuators
from .scenario import Scenario
from .sensors import Comparator, sample_states, sensor_pairs

__all__ = ["rollout_with", "RolloutResult", "rollout", "initial_conditions", "model_kernels",
           "rollout_compiled", "loop_cached", "visit_bits",
           "MAX_VISIT_CODES"]


def initial_conditions(scn: Scenario, n: int, seed: int) -> np.ndarray:
    """``n`` starts uniform in the workspace, the other coordinates from the cell model (at
    rest for the paper's cell), from ``seed`` (docs/method.md §5.3)."""
    if n <= 0:
        raise ValueError(f"n must be a positive count; got {n}")
    check_memory(rollout_bytes(n, 0, record=False, dim=scn.cell_model.dim), f"{n} starts",
                 "the number of trajectories (--n, montecarlo.n_*)")
    return sample_states(scn, n, np.random.default_rng(seed))


@dataclass(frozen=True, eq=False)
class RolloutResult:
    """What a batch of rollouts recorded. Arrays are per trajectory, in start order."""

    cost: np.ndarray
    final: np.ndarray
    steps_taken: np.ndarray
    histogram: np.ndarray | None = None  # (gx, gy) counts of visited positions
    states: np.ndarray | None = None  # (n, steps+1, d)
    actuators: np.ndarray | None = None  # (n, steps) actuator index applied at each step
    memory: np.ndarray | None = None  # (n, steps) memory state read at each step (memory plans)
    visits: np.ndarray | None = None  # (n,) bit j set: read region code visit_codes[j] while live

    @property
    def positions(self) -> np.ndarray:
        if self.states is None:
            raise ValueError("trajectories were not recorded; pass record=True")
        return self.states[..., :2]

    def final_distance(self, scn: Scenario) -> np.ndarray:
        return np.hypot(*(self.final[:, :2] - scn.goal_state[:2]).T)


def _with_inside(scn: Scenario, plan: Plan, n: int, sensors: Sequence[Comparator],
                 codes: np.ndarray, targets: np.ndarray) -> tuple[Plan, np.ndarray]:
    """The plan with the per-trajectory targets appended as actuators, and the kernel's
    (code, actuator) rows."""
    codes = np.asarray(codes, dtype=np.int64)
    targets = np.asarray(targets)
    if codes.shape != (n,) or len(targets) != n:
        raise ValueError(f"inside codes and targets need one entry per start ({n})")
    if targets.ndim == 1:  # discrete modes
        modes = targets.astype(np.int64)
        if modes.min(initial=0) < 0 or modes.max(initial=0) >= scn.n_modes:
            raise ValueError(f"inside modes must be in 0..{scn.n_modes - 1}")
        extra, index = mode_actuators(scn), modes
    elif targets.shape == (n, 2):  # source locations: one actuator per distinct location
        locations, index = _unique_rows(targets.astype(np.float64))
        extra = np.column_stack([locations, np.ones(len(locations))])
    else:
        raise ValueError("inside targets must be modes (n,) or locations (n, 2)")
    oinside = np.column_stack([codes, index.reshape(-1) + len(plan.acts)]).astype(np.int64)
    plan = replace(plan, acts=np.concatenate([plan.acts, extra]),
                   osens=sensor_pairs(sensors))
    return plan, oinside


def _unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, axis=0, return_inverse=True)`` of an (n, 2) float array: the distinct
    rows in lexicographic order and each row's index among them, by one ``lexsort`` (numpy's
    row-wise unique sorts the rows as opaque records, about 14x slower, and the sensing-first
    search calls this once per batch of candidate locations)."""
    order = np.lexsort((a[:, 1], a[:, 0]))
    rows = a[order]
    new = np.ones(len(rows), dtype=bool)
    new[1:] = np.any(rows[1:] != rows[:-1], axis=1)
    index = np.empty(len(a), dtype=np.int64)
    index[order] = np.cumsum(new) - 1
    return rows[new], index


def noise_indices(n: int, first_index: int, noise_index: np.ndarray | None) -> np.ndarray:
    """The index each of n trajectories draws its noise as (docs/method.md §1.1)."""
    nidx = (np.arange(n, dtype=np.int64) + int(first_index) if noise_index is None
            else np.ascontiguousarray(noise_index, dtype=np.int64))
    if nidx.shape != (n,) or (n and nidx.min() < 0):
        raise ValueError(f"noise_index must hold one index >= 0 per start ({n})")
    return nidx


def model_noise(scn: Scenario) -> tuple[np.ndarray, np.ndarray, int]:
    """A model's step parameters, its noise vector (receptor log-noise s, 1.0 when its
    draws are on) and its pair stride (docs/models.md §2)."""
    from .models.generate import pair_stride

    cell = scn.cell_model
    noise = noise_of(scn)
    par = np.ascontiguousarray(cell.step_parameters(scn, noise), dtype=np.float64)
    draws = noise.diffusion > 0.0 or noise.rotation > 0.0
    npar = np.array([noise.sensor, float(draws)])
    return par, npar, pair_stride(cell.n_noise)


def model_kernels(scn: Scenario, k: int) -> ModuleType:
    """The compiled kernels of the scenario's cell model for mode rows of width ``k``
    (docs/models.md §2)."""
    from .models.generate import kernels_for

    cell = scn.cell_model
    npar = len(cell.step_parameters(scn, noise_of(scn)))
    return kernels_for(type(cell), cell.dim, k, scn.n_sources, npar)


def _rollout_kernel(scn: Scenario, plan: Plan, npar: np.ndarray):
    """The generated entry that rolls ``plan`` out in the scenario's world, whose noise
    parameters are ``npar`` (:func:`model_noise`; its compiled loop is ``.loop``); None:
    the cell has none of that kind."""
    noisy = npar[0] > 0.0 or npar[1] != 0.0
    return getattr(model_kernels(scn, np.asarray(plan.acts).shape[1]),
                   f"rollout_{plan.kind}_{'noisy' if noisy else 'quiet'}", None)


def loop_cached(loop) -> bool:
    """Whether numba's on-disk cache holds the compiled loop ``loop`` (a dispatcher of a
    generated module: its index file exists), so a call loads it instead of compiling it.
    True where it cannot tell (a cache numba lays out otherwise). It lives here, not in
    the generator, whose text names every generated module."""
    try:
        return os.path.exists(loop._cache._cache_file._index_path)
    except AttributeError:
        return True


#: most region codes one rollout's ``visits`` (an int64 of bits) records
MAX_VISIT_CODES = 63


def _visit_bits(plan: Plan, n: int, visit_codes: np.ndarray | None
                ) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's code → bit table and the (n,) visits it fills (both empty: none)."""
    if visit_codes is None:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    codes = np.asarray(visit_codes, dtype=np.int64).reshape(-1)
    if plan.kind != "region":
        raise ValueError(f"visit_codes needs a region policy; got a {plan.kind} plan")
    if len(codes) > MAX_VISIT_CODES or np.any((codes < 0) | (codes >= len(plan.table))):
        raise ValueError(f"visit_codes must be at most {MAX_VISIT_CODES} codes in "
                         f"0..{len(plan.table) - 1}")
    vbits = np.zeros(len(plan.table), np.int64)
    vbits[codes] = visit_bits(len(codes))
    return vbits, np.zeros(n, np.int64)


def visit_bits(k: int) -> np.ndarray:
    """``1 << j`` for j < k (int64): the bit of a rollout's ``visits`` that stands for
    ``visit_codes[j]`` (:func:`rollout_with`)."""
    return np.left_shift(np.int64(1), np.arange(k, dtype=np.int64))


def rollout_compiled(scn: Scenario, policy: Policy) -> bool:
    """Whether the loop :func:`rollout` runs for ``policy`` in the scenario's world is in
    the on-disk kernel cache already (:func:`loop_cached`), so a call loads it instead of
    compiling it."""
    kernel = _rollout_kernel(scn, policy.plan(scn), model_noise(scn)[1])
    return kernel is None or loop_cached(kernel.loop)


def rollout(
    scn: Scenario,
    policy: Policy | Plan,
    starts: np.ndarray,
    *,
    steps: int | None = None,
    record: bool = False,
    histogram: tuple[int, int] | None = None,
) -> RolloutResult:
    """Simulate ``policy`` from every row of ``starts`` (n, d) in one compiled call.

    The scenario's noise (docs/method.md §1.1) applies; a quiet one runs the noiseless kernel;
    trajectory i draws its noise as start i.

    Parameters
    ----------
    steps : episode length in steps (default tf/dt).
    record : keep full trajectories and applied actuators.
    histogram : (gx, gy) to count visited positions on a grid over D (docs/method.md §5.2).
    """
    return rollout_with(scn, policy, starts, steps=steps, record=record, histogram=histogram)


def rollout_with(
    scn: Scenario,
    policy: Policy | Plan,
    starts: np.ndarray,
    *,
    steps: int | None = None,
    record: bool = False,
    histogram: tuple[int, int] | None = None,
    hold: np.ndarray | None = None,
    n_hold: int = 0,
    goal_delta: float | None = None,
    penalty: float = 100.0,
    inside: tuple[Sequence[Comparator], np.ndarray, np.ndarray] | None = None,
    first_index: int = 0,
    noise_index: np.ndarray | None = None,
    visit_codes: np.ndarray | None = None,
) -> RolloutResult:
    """:func:`rollout` with the options the algorithms use inside: holds, per-trajectory
    overrides, goal mode and noise indices.

    Parameters
    ----------
    steps, record, histogram : as for :func:`rollout`.
    hold, n_hold : per-trajectory actuator forced for the first ``n_hold`` steps (-1: none).
    goal_delta : goal mode of Algorithm 2 (docs/method.md §8.1): stop within δ of the goal; cost is
        time to goal, or ``steps·dt + penalty·distance`` when not reached.
    inside : ``(sensors, codes, targets)``, one code and target per trajectory: trajectory i
        is driven by ``targets[i]`` while its region code under ``sensors`` is ``codes[i]``,
        by the policy elsewhere. A target is a discrete mode (integer array (n,): the inner
        loop of Algorithm 2, batched) or a source location (array (n, 2): candidate
        locations of a region in sensing first, docs/method.md §10.1).
    first_index : the global index of ``starts[0]`` in the noisy world (trajectory i draws
        its noise as ``first_index + i``), so a batch split gives the numbers of one call.
    noise_index : the index each trajectory draws its noise as, (n,) (overrides
        ``first_index``): rows that repeat a start with another held mode may share its noise.
    visit_codes : up to 63 region codes of a region policy: ``visits`` bit j of a trajectory
        is set when it read code ``visit_codes[j]`` at a step before it finished, so a
        trajectory that read none of the codes a change touches is unchanged by it.
    """
    plan = policy if isinstance(policy, Plan) else policy.plan(scn)
    d = scn.cell_model.dim
    starts = np.ascontiguousarray(np.asarray(starts, dtype=np.float64).reshape(-1, d))
    n = len(starts)
    oinside = np.zeros((0, 2), np.int64)
    if inside is not None:
        plan, oinside = _with_inside(scn, plan, n, *inside)
    nsteps = scn.steps if steps is None else int(steps)
    check_memory(rollout_bytes(n, nsteps, record=record, histogram=histogram, dim=d),
                 f"{n} rollouts x {nsteps} steps{' recording trajectories' if record else ''}",
                 "the number of trajectories (--n, montecarlo.n_*) or the steps (--steps, "
                 "dynamics.tf / dynamics.dt)" + (" or montecarlo.kl_grid" if histogram else ""))
    if hold is None:
        hold_arr = np.full(n, -1, np.int32)
    else:
        hold_arr = np.ascontiguousarray(hold, dtype=np.int32)
        if hold_arr.shape != (n,):
            raise ValueError(f"hold must have one entry per start ({n}); got {hold_arr.shape}")
    if histogram is not None:
        gx, gy = histogram
        hist = np.zeros((lanes.N_CHUNKS, gx, gy), np.int64)
        (x0, x1), (y0, y1) = scn.bounds
        hbox = np.array([x0, y0, gx / (x1 - x0), gy / (y1 - y0)])
    else:
        hist = np.zeros((0, 1, 1), np.int64)
        hbox = np.zeros(4)
    if record:
        traj = np.empty((n, nsteps + 1, d))
        traj_act = np.empty((n, nsteps), np.int32)
    else:
        traj = np.empty((0, 1, d))
        traj_act = np.empty((0, 1), np.int32)
    memory = plan.kind == "memory"
    mems = np.zeros((n, nsteps) if memory and record else (0, 1), np.int64)
    vbits, visits = _visit_bits(plan, n, visit_codes)
    noise = noise_of(scn)
    par, npar, stride = model_noise(scn)
    acts = np.ascontiguousarray(plan.acts)
    kernel = _rollout_kernel(scn, plan, npar)
    if kernel is None:
        raise ModelError(f"the SAC-style MPC (rule 'mig') needs the cell's insertion "
                         f"gradient; the {scn.cell_model.kind} cell has no adjoint or jacobian")
    cost, final, taken = kernel(
        starts, noise_indices(n, first_index, noise_index), np.uint64(noise.seed),
        float(npar[0]), bool(npar[1]), stride, nsteps, goal_delta is not None,
        0.0 if goal_delta is None else float(goal_delta) ** 2, float(penalty), int(n_hold),
        scn.horizon_steps, scn.dt, scn.dynamics.eps ** 2, par, plan.raster, plan.rbox,
        plan.sens, plan.table, np.ascontiguousarray(scn.source_xy), plan.osens, oinside, acts,
        physical_actuators(scn, acts, noise.fail), plan.cands, hold_arr, scn.goal_state,
        scn.Q, scn.P1, hbox, hist, traj, traj_act, plan.mnext, plan.n_memory, mems,
        plan.nominal, vbits, visits)
    return RolloutResult(
        cost=cost, final=final, steps_taken=taken,
        histogram=hist.sum(axis=0) if histogram is not None else None,
        states=traj if record else None, actuators=traj_act if record else None,
        memory=mems if memory and record else None,
        visits=visits if visit_codes is not None else None)
