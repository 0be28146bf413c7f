"""Ideal controllers (docs/method.md §2) and the mode insertion gradient (paper Eq. 8-9)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from . import kernels as K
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
        acts = mode_actuators(scn)
        base = K.BASE_MPC if self.rule == "exhaustive" else K.BASE_MPC_MIG
        return Plan(base=base, acts=acts, cands=np.arange(len(acts), dtype=np.int32), nominal=0)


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
        acts = lattice_actuators(scn, self.spacing)
        return Plan(base=K.BASE_MPC, acts=acts, cands=np.arange(len(acts), dtype=np.int32))


def mode_insertion_gradient(
    scn: Scenario,
    states: np.ndarray,
    nominal: Policy | None = None,
    *,
    modes: np.ndarray | None = None,
    terminal: bool = False,
) -> np.ndarray:
    """``d_i(s)`` for every state and mode: the cost change rate of inserting mode i at s.

    The nominal (default σ0) is simulated over the horizon T from each state; the exact
    discrete adjoint of the integrator gives ``ρ(0)``, and ``d_i = ρ(0)ᵀ(f_i − f_σ)``
    (paper Eq. 8-9; docs/method.md §3). ``d_i < 0`` means inserting mode i lowers the cost.
    ``terminal=True`` uses
    ``ρ(T) = ∂m/∂x`` instead of the paper's ``ρ(T) = 0``. Returns shape (n, len(modes)).
    """
    from .simulate import kernel_args

    states = np.ascontiguousarray(np.asarray(states, dtype=np.float64).reshape(-1, 4))
    plan = (nominal if nominal is not None else FixedMode(0)).plan(scn)
    if plan.base > K.BASE_REGION:
        raise ValueError("the nominal of a mode insertion gradient must be a lookup policy")
    mode_ids = np.arange(scn.n_sources + 1) if modes is None else np.asarray(modes)
    # the inserted modes are the discrete mode actuators, appended after the plan's own
    acts = np.concatenate([plan.acts, mode_actuators(scn)])
    args = kernel_args(scn, plan, terminal_adjoint=terminal)
    return K.mig_batch(states, args["ipar"], args["fpar"], plan.raster, plan.rbox, plan.sens,
                       plan.table, args["src"], plan.osens, acts,
                       (mode_ids + len(plan.acts)).astype(np.int32), args["goal"], args["Q"],
                       args["P1"], -1)
