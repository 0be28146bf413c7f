"""The paper's cell (paper Sec. III; docs/method.md §1): a point mass pulled by chemical sources.

State (x, y, vx, vy); mode 0 is σ0 and mode n attracts to source n, a row ``(x, y, w)``:
acceleration ``w · (sign(x_s − x), sign(y_s − y)) / max(r, ε)²``, semi-implicit Euler with the
speed clipped to vmax. It runs through the generated kernels like every cell
(docs/models.md §2); its ``adjoint`` and ``insertion`` give the exact discrete adjoint of
this integrator (docs/method.md §3), so its insertion gradients are the paper's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from ..noise_model import NoiseModel
from .base import CellModel, ScenarioView

__all__ = ["PointCell"]

P_DT, P_VMAX, P_EPS, P_SIGMA = range(4)


@njit(cache=True, error_model="numpy")
def _fsign(v):
    """The sign of v as a float (-1.0, 0.0 or 1.0) from two compare-and-masks: no integer
    round trip, so a lane loop stays vectorised."""
    return (1.0 if v > 0.0 else 0.0) - (1.0 if v < 0.0 else 0.0)


@njit(cache=True, error_model="numpy")
def _accel(x, y, row, eps2):
    """Acceleration ``w · (sign(x_s − x), sign(y_s − y)) / max(r, ε)²`` towards row
    (x_s, y_s, w); σ0 (w = 0) gives ±0, no branch."""
    dx = row[0] - x
    dy = row[1] - y
    inv = row[2] / max(dx * dx + dy * dy, eps2)
    return inv * _fsign(dx), inv * _fsign(dy)


@njit(cache=True, error_model="numpy")
def point_step(s, row, par):
    """One semi-implicit Euler step towards the actuator row (x_s, y_s, w):
    ``v ← clip(v + dt·a)``, ``p ← p + dt·v``."""
    x, y, vx, vy = s
    dt = par[P_DT]
    vmax = par[P_VMAX]
    ax, ay = _accel(x, y, row, par[P_EPS] ** 2)
    vx = min(max(vx + dt * ax, -vmax), vmax)
    vy = min(max(vy + dt * ay, -vmax), vmax)
    return x + dt * vx, y + dt * vy, vx, vy


@njit(cache=True, error_model="numpy")
def _velocity_adjoint(s1, par, lam):
    """∂J/∂u of the pre-clip velocity u = v + dt·a, from λ = ∂J/∂s₁ (zero where s₁'s speed
    is clipped)."""
    dt = par[P_DT]
    vmax = par[P_VMAX]
    gu0 = lam[2] + dt * lam[0] if abs(s1[2]) < vmax else 0.0
    gu1 = lam[3] + dt * lam[1] if abs(s1[3]) < vmax else 0.0
    return gu0, gu1


@njit(cache=True, error_model="numpy")
def point_adjoint(s, s1, row, par, lam):
    """λᵀ ∂s₁/∂s through the step from s to s₁ under row: the sign terms have zero
    derivative, 1/r² does not (∂(w/r²)/∂p = 2w·d/r⁴ with d = source − position)."""
    dt = par[P_DT]
    eps2 = par[P_EPS] ** 2
    gu0, gu1 = _velocity_adjoint(s1, par, lam)
    dx = row[0] - s[0]
    dy = row[1] - s[1]
    r2 = dx * dx + dy * dy
    dpx = 0.0
    dpy = 0.0
    if r2 > eps2 and row[2] != 0.0:
        c = 2.0 * row[2] / (r2 * r2)
        g = _fsign(dx) * gu0 + _fsign(dy) * gu1
        dpx = c * dx * g
        dpy = c * dy * g
    return lam[0] + dt * dpx, lam[1] + dt * dpy, gu0, gu1


@njit(cache=True, error_model="numpy")
def point_insertion(s, s1, row, nominal, par, lam):
    """d = ρᵀ(f_row − f_nominal) at s (paper Eq. 8): the accelerations' difference against
    the adjoint of the pre-clip velocity (s₁ the nominal's next state, λ = ∂J/∂s₁)."""
    eps2 = par[P_EPS] ** 2
    gu0, gu1 = _velocity_adjoint(s1, par, lam)
    bx, by = _accel(s[0], s[1], nominal, eps2)
    mx, my = _accel(s[0], s[1], row, eps2)
    return gu0 * (mx - bx) + gu1 * (my - by)


@njit(cache=True, error_model="numpy")
def point_noise(s, par, z):
    """The diffusion σ·(ξx, ξy) added to the position after the step."""
    return par[P_SIGMA] * z[0], par[P_SIGMA] * z[1], 0.0, 0.0


@njit(cache=True, error_model="numpy")
def point_jacobian(s, row, par):
    """∂step/∂s: the sign terms have zero derivative, 1/r² and the integrator do not; a
    clipped speed has zero derivative (the matrix :func:`point_adjoint` multiplies by)."""
    dt = par[P_DT]
    vmax = par[P_VMAX]
    eps2 = par[P_EPS] ** 2
    _, _, vx, vy = point_step(s, row, par)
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
    adjoint = point_adjoint
    insertion = point_insertion
    continuous_actuation = True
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
