"""A steerable Janus swimmer (docs/models.md §3): an active Brownian particle that switches
propulsion and torque.

State (x, y, θ). Actuators: propulsion (speed v0 along the heading θ) and torque (turn rate
±ω0). Modes: σ0 (off), 1 run, 2 run turning left, 3 run turning right; a row is
``(u, w)`` with u ∈ {0, 1} the propulsion and w ∈ {−1, 0, 1} the torque. Thermal noise: the
translational diffusion D_t (``noise.diffusion``) and the rotational diffusion D_r
(``noise.rotation``), by Euler-Maruyama:
``x ← x + dt·v0·u·cos θ + √(2 D_t dt)·ξx``, ``y`` alike with sin θ,
``θ ← θ + dt·ω0·w + √(2 D_r dt)·ξθ``. Cost on position only.

Its receptors sit on the cap, the front half: source u reads its concentration times
``1 + κ cos φ_u``, φ_u the angle between the heading and the direction to the source, so a
comparator (i, j) tells which source is stronger *ahead*. A heading-blind cell (κ = 0, the
paper's comparators) cannot steer: its displacement is uncorrelated with the goal's
direction, and no design of it beats σ0 (docs/models.md §3).
"""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from numba import njit
from pydantic import Field

from ..noise_model import NoiseModel
from ..vmath import sincos, sqrt
from .base import CellModel, ModelParams, ScenarioView

__all__ = ["JanusSwimmer", "JanusParams"]

J_DT, J_V0, J_OMEGA0, J_SIGMA_T, J_SIGMA_R, J_CAP = range(6)


@njit(cache=True, error_model="numpy")
def janus_step(s, row, par):
    """Euler step of the active Brownian particle under mode row (u, w), noiseless."""
    x, y, th = s
    dt = par[J_DT]
    speed = dt * par[J_V0] * row[0]
    sn, cs = sincos(th)
    return x + speed * cs, y + speed * sn, th + dt * par[J_OMEGA0] * row[1]


@njit(cache=True, error_model="numpy")
def janus_noise(s, par, z):
    """Euler-Maruyama's thermal kicks: √(2 D_t dt)·(ξx, ξy) and √(2 D_r dt)·ξθ."""
    return par[J_SIGMA_T] * z[0], par[J_SIGMA_T] * z[1], par[J_SIGMA_R] * z[2]


@njit(cache=True, error_model="numpy")
def janus_jacobian(s, row, par):
    """∂step/∂s at zero noise: the heading turns the displacement."""
    speed = par[J_DT] * par[J_V0] * row[0]
    sn, cs = sincos(s[2])
    return (1.0, 0.0, -speed * sn), (0.0, 1.0, speed * cs), (0.0, 0.0, 1.0)


@njit(cache=True, error_model="numpy")
def janus_reading(s, sx, sy, par, eps2):
    """The cap's reading of the source at (sx, sy): concentration 1/max(r², ε²) weighted by
    ``1 + κ·cos φ`` (φ between the heading and the source), as ``max(r², ε²)/(1 + κ cos φ)``
    (lower reads stronger)."""
    sn, cs = sincos(s[2])
    dx = sx - s[0]
    dy = sy - s[1]
    r2 = dx * dx + dy * dy
    # at the source itself (r = 0) the numerator is 0: cos φ = 0, without a branch
    cos_phi = (dx * cs + dy * sn) / sqrt(max(r2, 1e-300))
    return max(r2, eps2) / (1.0 + par[J_CAP] * cos_phi)


Speed = Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)]


class JanusParams(ModelParams):
    """v0: propulsion speed (the paper cell's vmax); omega0: turn rate of the torque (rad/s);
    anisotropy: κ of the receptor cap, which reads a source's concentration times
    ``1 + κ cos φ`` (0: receptors all round, the paper's position-only comparators)."""

    v0: Speed = 0.4
    omega0: Speed = math.pi / 2
    anisotropy: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.9


class JanusSwimmer(CellModel):
    """``[model] kind = "janus"``: the self-propelled, steerable swimmer."""

    kind = "janus"
    state_names = ("x", "y", "theta")
    actuator_names = ("propulsion", "torque")
    n_noise = 3
    Params = JanusParams
    step = janus_step
    noise = janus_noise
    jacobian = janus_jacobian
    reading = janus_reading
    noise_keys = ("diffusion", "rotation")

    def mode_rows(self, scn: ScenarioView) -> np.ndarray:
        return np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, -1.0]])

    def mode_names(self, scn: ScenarioView) -> tuple[str, ...]:
        return ("σ0", "run", "left", "right")

    def mode_uses(self, scn: ScenarioView) -> list[frozenset[int]]:
        return [frozenset(), frozenset({1}), frozenset({1, 2}), frozenset({1, 2})]

    def step_parameters(self, scn: ScenarioView, noise: NoiseModel) -> np.ndarray:
        p = self.params
        return np.array([scn.dt, p.v0, p.omega0, math.sqrt(2.0 * noise.diffusion * scn.dt),
                         math.sqrt(2.0 * noise.rotation * scn.dt), p.anisotropy])

    def senses_position_only(self) -> bool:
        return self.params.anisotropy == 0.0

    def sample_rest(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Headings uniform on [0, 2π)."""
        return rng.uniform(0.0, 2.0 * math.pi, (n, 1))

    def default_weights(self) -> np.ndarray:
        return np.array([10.0, 10.0, 0.0])
