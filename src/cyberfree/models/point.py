"""The paper's cell (paper Sec. III; docs/method.md §1): a point mass pulled by chemical sources.

State (x, y, vx, vy); mode 0 is σ0 and mode n attracts to source n, a row ``(x, y, w)``:
acceleration ``w · (sign(x_s − x), sign(y_s − y)) / max(r, ε)²``, semi-implicit Euler with the
speed clipped to vmax. Its arithmetic is that of :mod:`cyberfree.kernels`, which keeps
hand-tuned lockstep loops for this cell (the paper's numbers, bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from ..kernels import _fsign, _lane_step
from ..noise_model import NoiseModel
from .base import CellModel, ScenarioView

__all__ = ["PointCell"]

P_DT, P_VMAX, P_EPS, P_SIGMA = range(4)


@njit(cache=True, inline="always")
def point_step(s, row, par):
    """One semi-implicit Euler step towards the actuator row (x_s, y_s, w)."""
    x, y, vx, vy = s
    return _lane_step(x, y, vx, vy, row[0], row[1], row[2], par[P_DT], par[P_VMAX],
                      par[P_EPS] ** 2)


@njit(cache=True, inline="always")
def point_noise(s, par, z):
    """The diffusion σ·(ξx, ξy) added to the position after the step."""
    return par[P_SIGMA] * z[0], par[P_SIGMA] * z[1], 0.0, 0.0


@njit(cache=True, inline="always")
def point_jacobian(s, row, par):
    """∂step/∂s: the sign terms have zero derivative, 1/r² and the integrator do not; a
    clipped speed has zero derivative (the exact adjoint of :mod:`cyberfree.kernels`)."""
    dt = par[P_DT]
    vmax = par[P_VMAX]
    eps2 = par[P_EPS] ** 2
    _, _, vx, vy = _lane_step(s[0], s[1], s[2], s[3], row[0], row[1], row[2], dt, vmax, eps2)
    dx = row[0] - s[0]
    dy = row[1] - s[1]
    r2 = dx * dx + dy * dy
    c = 2.0 * row[2] / (r2 * r2) if r2 > eps2 else 0.0
    gx = 1.0 if abs(vx) < vmax else 0.0
    gy = 1.0 if abs(vy) < vmax else 0.0
    sx = _fsign(dx)
    sy = _fsign(dy)
    # rows of vx', vy' (∂a/∂p = w·sign·2·d/r⁴ with d = source − position)
    v0 = (gx * dt * c * sx * dx, gx * dt * c * sx * dy, gx, 0.0)
    v1 = (gy * dt * c * sy * dx, gy * dt * c * sy * dy, 0.0, gy)
    p0 = (dt * v0[0] + 1.0, dt * v0[1], dt * v0[2], dt * v0[3])
    p1 = (dt * v1[0], dt * v1[1] + 1.0, dt * v1[2], dt * v1[3])
    return p0, p1, v0, v1


class PointCell(CellModel):
    """The paper's synthetic cell: ``[model] kind = "point"``, the default; its speed limit
    and ε are ``dynamics.vmax`` and ``dynamics.eps``."""

    kind = "point"
    state_names = ("x", "y", "vx", "vy")
    actuator_names = ()  # one per source, named in actuator_labels
    n_noise = 2
    step = point_step
    noise = point_noise
    jacobian = point_jacobian
    continuous_actuation = True
    exact_insertion_gradient = True
    modes_are_sources = True
    paper_designs = True

    def actuator_labels(self, scn: ScenarioView) -> tuple[str, ...]:
        return tuple(f"source {i}" for i in range(1, scn.n_sources + 1))

    def mode_rows(self, scn: ScenarioView) -> np.ndarray:
        acts = np.zeros((scn.n_sources + 1, 3))
        acts[1:, :2] = scn.source_xy
        acts[1:, 2] = 1.0
        return acts

    def mode_names(self, scn: ScenarioView) -> tuple[str, ...]:
        return ("σ0",) + tuple(f"σ{i}" for i in range(1, scn.n_sources + 1))

    def step_parameters(self, scn: ScenarioView, noise: NoiseModel) -> np.ndarray:
        return np.array([scn.dt, scn.dynamics.vmax, scn.dynamics.eps,
                         math.sqrt(2.0 * noise.diffusion * scn.dt)])

    def sample_moving(self, scn: ScenarioView, rng: np.random.Generator, n: int
                      ) -> np.ndarray:
        """Velocities uniform in [−vmax, vmax]² (Fig. 4; the starts are at rest)."""
        vmax = scn.dynamics.vmax
        return rng.uniform(-vmax, vmax, (n, 2))

    def broken_rows(self, scn: ScenarioView, rows: np.ndarray, fail: Sequence[int]) -> np.ndarray:
        """Every row attracting to a broken source's position has weight 0 (no force)."""
        out = np.array(rows, dtype=np.float64, copy=True)
        xy = scn.source_xy
        for i in fail:
            at = (out[:, 0] == xy[i - 1, 0]) & (out[:, 1] == xy[i - 1, 1]) & (out[:, 2] != 0.0)
            out[at, 2] = 0.0
        return np.ascontiguousarray(out)

    def default_weights(self) -> np.ndarray:
        return np.array([10.0, 10.0, 0.001, 0.001])
