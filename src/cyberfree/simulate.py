"""Batched rollouts of any policy (docs/method.md §1), and seeded initial conditions.

:func:`rollout` validates, lowers the policy to its :class:`~cyberfree.policies.Plan`,
calls the compiled kernel once for the whole batch, and wraps what was asked for: costs and
final states always; an occupancy histogram or full trajectories only on request, so a
million trajectories never allocate a million trajectories' worth of states.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from . import kernels as K
from .memory import check_memory, rollout_bytes
from .models.base import ModelError
from .models.point import PointCell
from .noise import noise_of, physical_actuators
from .policies import Plan, Policy, mode_actuators
from .scenario import Scenario
from .sensors import Comparator, sample_states, sensor_pairs

__all__ = ["rollout_with", "RolloutResult", "rollout", "initial_conditions", "kernel_args"]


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

    @property
    def positions(self) -> np.ndarray:
        if self.states is None:
            raise ValueError("trajectories were not recorded; pass record=True")
        return self.states[..., :2]

    def final_distance(self, scn: Scenario) -> np.ndarray:
        return np.hypot(*(self.final[:, :2] - scn.goal_state[:2]).T)


def kernel_args(scn: Scenario, plan: Plan, *, steps: int | None = None,
                goal_delta: float | None = None, penalty: float = 100.0, n_hold: int = 0,
                terminal_adjoint: bool = False) -> dict[str, np.ndarray]:
    """The scenario-level kernel parameters (``ipar``, ``fpar``, goal, weights, sources)."""
    ipar = np.zeros(K.N_IPAR, np.int64)
    ipar[K.I_STEPS] = scn.steps if steps is None else steps
    ipar[K.I_H] = scn.horizon_steps
    ipar[K.I_BASE] = plan.base
    ipar[K.I_OVERRIDE] = int(plan.override)
    ipar[K.I_NHOLD] = n_hold
    ipar[K.I_GOALMODE] = int(goal_delta is not None)
    ipar[K.I_NOMINAL] = plan.nominal
    ipar[K.I_TERMINAL_ADJ] = int(terminal_adjoint)
    fpar = np.zeros(K.N_FPAR)
    fpar[K.F_DT] = scn.dt
    fpar[K.F_EPS] = scn.dynamics.eps
    fpar[K.F_VMAX] = scn.dynamics.vmax
    fpar[K.F_DELTA] = 0.0 if goal_delta is None else goal_delta
    fpar[K.F_PENALTY] = penalty
    return {"ipar": ipar, "fpar": fpar, "goal": scn.goal_state, "Q": scn.Q, "P1": scn.P1,
            "src": np.ascontiguousarray(scn.source_xy)}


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
        locations, index = np.unique(targets.astype(np.float64), axis=0, return_inverse=True)
        extra = np.column_stack([locations, np.ones(len(locations))])
    else:
        raise ValueError("inside targets must be modes (n,) or locations (n, 2)")
    oinside = np.column_stack([codes, index.reshape(-1) + len(plan.acts)]).astype(np.int64)
    plan = replace(plan, acts=np.concatenate([plan.acts, extra]),
                   osens=sensor_pairs(sensors), override=True)
    return plan, oinside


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


_POLICY_KINDS = {K.BASE_RASTER: "raster", K.BASE_REGION: "region", K.BASE_MPC: "mpc",
                 K.BASE_MEMORY: "memory"}


def _model_rollout(scn, plan, starts, args, oinside, acts, hold_arr, hbox, hist, traj,
                   traj_act, first_index, noise_index, codes=None, mems=None):
    """The rollout of a cell model other than the paper's, through its generated kernels:
    one compiled loop per policy kind and world (docs/models.md §2)."""
    from .models.generate import kernels_for

    cell = scn.cell_model
    if plan.base not in _POLICY_KINDS:
        raise ModelError(f"the SAC-style MPC (rule 'mig') is the point cell's; use the "
                         f"exhaustive MPC with the {cell.kind} cell")
    noise = noise_of(scn)
    par, npar, stride = model_noise(scn)
    nidx = noise_indices(len(starts), first_index, noise_index)
    prows = cell.broken_rows(scn, acts, noise.fail) if noise.fail else acts
    gk = kernels_for(type(cell), cell.dim, acts.shape[1], scn.n_sources, len(par))
    noisy = npar[0] > 0.0 or npar[1] != 0.0
    fn = getattr(gk, f"rollout_{_POLICY_KINDS[plan.base]}_{'noisy' if noisy else 'quiet'}")
    ipar, fpar = args["ipar"], args["fpar"]
    return fn(
        starts, nidx, np.uint64(noise.seed), float(npar[0]), bool(npar[1]), stride,
        int(ipar[K.I_STEPS]), bool(ipar[K.I_GOALMODE]), float(fpar[K.F_DELTA]) ** 2,
        float(fpar[K.F_PENALTY]), int(ipar[K.I_NHOLD]), int(ipar[K.I_H]), float(fpar[K.F_DT]),
        float(fpar[K.F_EPS]) ** 2, par, plan.raster, plan.rbox, plan.sens, plan.table,
        args["src"], plan.osens, oinside, acts, np.ascontiguousarray(prows),
        plan.cands, hold_arr, args["goal"], args["Q"], args["P1"], hbox, hist, traj, traj_act,
        np.zeros((0, 1), np.int64) if codes is None else codes, plan.mnext, plan.n_memory,
        np.zeros((0, 1), np.int64) if mems is None else mems)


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
    args = kernel_args(scn, plan, steps=nsteps, goal_delta=goal_delta, penalty=penalty,
                       n_hold=n_hold)
    if hold is None:
        hold_arr = np.full(n, -1, np.int32)
    else:
        hold_arr = np.ascontiguousarray(hold, dtype=np.int32)
        if hold_arr.shape != (n,):
            raise ValueError(f"hold must have one entry per start ({n}); got {hold_arr.shape}")
    if histogram is not None:
        gx, gy = histogram
        hist = np.zeros((K.N_CHUNKS, gx, gy), np.int64)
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
    noise = noise_of(scn)
    acts = np.ascontiguousarray(plan.acts)
    memory = plan.base == K.BASE_MEMORY
    mems = np.zeros((n, nsteps) if memory and record else (0, 1), np.int64)
    if memory or not isinstance(scn.cell_model, PointCell):  # the generated kernels
        cost, final, taken = _model_rollout(scn, plan, starts, args, oinside, acts, hold_arr,
                                            hbox, hist, traj, traj_act, first_index,
                                            noise_index, mems=mems)
    elif noise.quiet:
        cost, final, taken = K.rollout(
            starts, args["ipar"], args["fpar"], plan.raster, plan.rbox, plan.sens, plan.table,
            args["src"], plan.osens, oinside, acts,
            plan.cands,
            hold_arr, args["goal"], args["Q"], args["P1"], hbox, hist, traj, traj_act)
    else:
        from .noise_kernels import rollout_noisy

        npar = np.array([noise.step_sigma(scn.dt), noise.sensor])
        nidx = noise_indices(n, first_index, noise_index)
        cost, final, taken = rollout_noisy(
            starts, nidx, np.uint64(noise.seed), npar, args["ipar"],
            args["fpar"], plan.raster, plan.rbox, plan.sens, plan.table, args["src"],
            plan.osens, oinside, acts, physical_actuators(scn, acts, noise.fail), plan.cands,
            hold_arr, args["goal"], args["Q"], args["P1"], hbox, hist, traj, traj_act)
    return RolloutResult(
        cost=cost, final=final, steps_taken=taken,
        histogram=hist.sum(axis=0) if histogram is not None else None,
        states=traj if record else None, actuators=traj_act if record else None,
        memory=mems if memory and record else None)
