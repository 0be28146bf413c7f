"""Ideal controllers (docs/method.md §2) and the mode insertion gradient (paper Eq. 8-9) of
any cell model (docs/models.md §4)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from .models.base import ModelError
from .policies import FixedMode, Plan, Policy, mode_actuators
from .scenario import Scenario

__all__ = ["MPC", "ContinuousMPC", "mode_insertion_gradient", "lattice_actuators"]


@dataclass(frozen=True)
class MPC(Policy):
    """Discrete-mode MPC with unlimited sensing (paper Sec. IV-V; docs/method.md §2).

    At every step each mode is held for the prediction horizon T and scored by
    ``Σ dt·ℓ + m``; the best is applied for one step. ``rule="mig"`` is the SAC-style
    variant: apply the mode with the most negative insertion gradient against σ0
    (σ0 itself when no gradient is negative).
    """

    rule: Literal["exhaustive", "mig"] = "exhaustive"

    def plan(self, scn: Scenario) -> Plan:
        if self.rule == "mig" and scn.cell_model.adjoint is None:
            raise ModelError(f"MPC rule 'mig' (SAC-style) needs the exact insertion gradient "
                             f"of a cell with an adjoint (the point cell's); use the "
                             f"exhaustive MPC() with the {scn.cell_model.kind} cell")
        acts = mode_actuators(scn)
        kind = "mpc" if self.rule == "exhaustive" else "mig"
        return Plan(kind=kind, acts=acts, cands=np.arange(len(acts), dtype=np.int32), nominal=0)


def lattice_actuators(scn: Scenario, spacing: float | None = None) -> np.ndarray:
    """σ0, the library sources, then a lattice of source locations over D (docs/method.md §2)."""
    h = scn.mpc.lattice_spacing if spacing is None else spacing
    (x0, x1), (y0, y1) = scn.bounds
    xs = np.arange(x0, x1 + 1e-9, h)
    ys = np.arange(y0, y1 + 1e-9, h)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    lattice = np.column_stack([gx.ravel(), gy.ravel(), np.ones(gx.size)])
    return np.concatenate([mode_actuators(scn), lattice])


@dataclass(frozen=True)
class ContinuousMPC(Policy):
    """MPC with unlimited actuation (paper Sec. VII; docs/method.md §2): a source anywhere.

    Candidates are a lattice of locations (``spacing``, default the scenario's) plus the
    library sources and σ0.
    """

    spacing: float | None = None

    def plan(self, scn: Scenario) -> Plan:
        if not scn.cell_model.continuous_actuation:
            raise ModelError(f"ContinuousMPC: continuous actuation (a source anywhere) is the "
                             f"point cell's; the {scn.cell_model.kind} cell acts through its "
                             "modes (use MPC())")
        acts = lattice_actuators(scn, self.spacing)
        return Plan(kind="mpc", acts=acts, cands=np.arange(len(acts), dtype=np.int32))


MigMethod = Literal["auto", "adjoint", "jacobian", "cost"]


def mode_insertion_gradient(
    scn: Scenario,
    states: np.ndarray,
    nominal: Policy | None = None,
    *,
    modes: np.ndarray | None = None,
    terminal: bool = False,
    method: MigMethod = "auto",
) -> np.ndarray:
    """``d_i(s)`` for every state and mode: the cost change rate of inserting mode i at s.

    The nominal (default σ0) is predicted without noise over the horizon T from each state
    (paper Eq. 8-9; docs/method.md §3, docs/models.md §4). ``d_i < 0`` means inserting mode
    i lowers the cost. ``terminal=True`` uses ``ρ(T) = ∂m/∂x`` instead of the paper's
    ``ρ(T) = 0``. ``method``:

    - ``"adjoint"``: the exact discrete adjoint of the model's step (its ``adjoint`` and
      ``insertion``; the point cell's: ``d_i = ρ(0)ᵀ(f_i − f_σ)``);
    - ``"jacobian"``: the adjoint through the model's ``jacobian``,
      ``d_i = λᵀ(f(s, i) − f(s, σ))/dt`` with ``λ = ∂J/∂s₁``;
    - ``"cost"``: finite differences of the simulated cost,
      ``d_i = (J(i for the first step, then σ) − J(σ))/dt`` (any model; O(dt) from the
      derivative);
    - ``"auto"``: ``"adjoint"`` where the model has one (the point cell), else
      ``"jacobian"`` where it has a Jacobian, else ``"cost"``.

    Returns shape (n, len(modes)).
    """
    from .simulate import model_kernels, model_noise

    cell = scn.cell_model
    states = np.ascontiguousarray(np.asarray(states, dtype=np.float64).reshape(-1, cell.dim))
    plan = (nominal if nominal is not None else FixedMode(0)).plan(scn)
    if plan.kind not in ("raster", "region"):
        raise ValueError("the nominal of a mode insertion gradient must be a lookup policy")
    mode_ids = np.arange(scn.n_modes) if modes is None else np.asarray(modes)
    if mode_ids.size and (mode_ids.min() < 0 or mode_ids.max() >= scn.n_modes):
        raise ValueError(f"modes must be in 0..{scn.n_modes - 1}")
    method = _mig_method(cell, method)
    # the inserted modes are the discrete mode rows, appended after the plan's own
    acts = np.ascontiguousarray(np.concatenate([plan.acts, mode_actuators(scn)]))
    inserted = (mode_ids + len(plan.acts)).astype(np.int32)
    if method == "cost":
        return _mig_from_cost(scn, replace(plan, acts=acts), states, inserted, terminal)
    par = model_noise(scn)[0]  # predictions are noiseless: the noise is never added
    batch = getattr(model_kernels(scn, acts.shape[1]), f"mig_batch_{method}")
    return batch(states, scn.horizon_steps, scn.dt, scn.dynamics.eps ** 2, terminal,
                 plan.kind == "region", par, plan.raster, plan.rbox, plan.sens, plan.table,
                 np.ascontiguousarray(scn.source_xy), acts, inserted, scn.goal_state, scn.Q,
                 scn.P1, -1)


def _mig_method(cell, method: str) -> str:
    """The method ``method`` resolves to for ``cell``; ValueError naming the rule."""
    if method not in ("auto", "adjoint", "jacobian", "cost"):
        raise ValueError(f"method must be 'auto', 'adjoint', 'jacobian' or 'cost'; "
                         f"got {method!r}")
    exact = cell.adjoint is not None
    if method == "auto":
        return "adjoint" if exact else ("jacobian" if cell.jacobian is not None else "cost")
    if method == "adjoint" and not exact:
        raise ModelError(f"method 'adjoint' needs the cell's exact adjoint (the point "
                         f"cell's); the {cell.kind} cell takes 'jacobian' or 'cost'")
    if method == "jacobian" and cell.jacobian is None:
        raise ModelError(f"method 'jacobian' needs a model jacobian; the {cell.kind} cell "
                         "has none (use 'cost')")
    return method


def _mig_from_cost(scn: Scenario, plan: Plan, states: np.ndarray, inserted: np.ndarray,
                   terminal: bool) -> np.ndarray:
    """``(J(mode held for the first step, then the nominal) − J(nominal))/dt`` over the
    horizon, every (state, mode) and the nominal itself in one noiseless batched rollout;
    the terminal cost counts only with ``terminal`` (ρ(T) = 0 otherwise)."""
    from .noise import noise_of, with_noise
    from .simulate import rollout_with

    quiet = scn if noise_of(scn).quiet else with_noise(scn, diffusion=0.0, sensor=0.0,
                                                      rotation=0.0, fail=[])
    n, m = len(states), len(inserted)
    H = scn.horizon_steps
    hold = np.concatenate([[-1], inserted]).astype(np.int32)  # -1: the nominal throughout
    res = rollout_with(quiet, plan, np.repeat(states, m + 1, axis=0), steps=H,
                       hold=np.tile(hold, n), n_hold=1)
    cost = res.cost
    if not terminal:
        e = res.final - scn.goal_state
        cost = cost - np.einsum("ni,ij,nj->n", e, scn.P1, e)
    cost = cost.reshape(n, m + 1)
    return (cost[:, 1:] - cost[:, :1]) / scn.dt
