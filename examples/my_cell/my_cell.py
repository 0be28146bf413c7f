"""A crawling cell (docs/models.md §5): it crawls at constant speed straight toward the
source its switched-on actuator points at, never past it, and diffuses."""

import math

import numpy as np
from numba import njit
from pydantic import Field

from cyberfree.models import CellModel, ModelParams
from cyberfree.vmath import sqrt


@njit(cache=True, error_model="numpy")
def crawl_step(s, row, par):
    """par = (dt, speed, σ, x1, y1, x2, y2, ...); row j = 1: crawl toward source j (one
    actuator on at a time), at most onto it."""
    (x, y), k = s, par[0] * par[1]
    tx = ty = on = 0.0
    for j in range(len(row)):  # the switched-on source's position, by sums, not branches
        tx, ty, on = tx + row[j] * par[3 + 2 * j], ty + row[j] * par[4 + 2 * j], on + row[j]
    dx, dy = tx - x, ty - y
    r = sqrt(dx * dx + dy * dy)
    f = min(k, r) / r if on != 0.0 and r > 0.0 else 0.0  # a select: the loop vectorises
    return x + f * dx, y + f * dy


@njit(cache=True, error_model="numpy")
def crawl_noise(s, par, z):
    """Diffusion: σ·(ξx, ξy)."""
    return par[2] * z[0], par[2] * z[1]


@njit(cache=True, error_model="numpy")
def crawl_jacobian(s, row, par):
    """∂step/∂s: a step of length k = dt·speed along d/r has ∂/∂s = −(k/r)·I + (k/r³)·d dᵀ;
    a step that lands on the source has ∂/∂s = −I."""
    k, tx, ty, on = par[0] * par[1], 0.0, 0.0, 0.0
    for j in range(len(row)):
        tx, ty, on = tx + row[j] * par[3 + 2 * j], ty + row[j] * par[4 + 2 * j], on + row[j]
    dx, dy = tx - s[0], ty - s[1]
    r = sqrt(dx * dx + dy * dy)
    if on == 0.0 or r == 0.0:
        return (1.0, 0.0), (0.0, 1.0)
    a, b = (k / r, k / r**3) if r > k else (1.0, 0.0)
    return (1.0 + b * dx * dx - a, b * dx * dy), (b * dx * dy, 1.0 + b * dy * dy - a)


class CrawlParams(ModelParams):
    """speed: how fast the cell crawls (workspace units per second)."""

    speed: float = Field(0.4, gt=0, le=100, allow_inf_nan=False)


class Crawler(CellModel):
    """State (x, y); actuator i makes the cell crawl toward source i (mode i)."""

    kind = "crawler"
    state_names = ("x", "y")
    actuator_names = ()  # one per source: see actuator_labels
    n_noise = 2
    Params = CrawlParams
    step = crawl_step
    noise = crawl_noise
    jacobian = crawl_jacobian

    def actuator_labels(self, scn):
        return tuple(f"source {i}" for i in range(1, scn.n_sources + 1))

    def mode_rows(self, scn):
        return np.eye(scn.n_sources + 1, scn.n_sources, k=-1)  # row 0: σ0, nothing on

    def mode_names(self, scn):
        return ("σ0",) + tuple(f"σ{i}" for i in range(1, scn.n_sources + 1))

    def step_parameters(self, scn, noise):
        sigma = math.sqrt(2.0 * noise.diffusion * scn.dt)
        return np.concatenate([[scn.dt, self.params.speed, sigma], scn.source_xy.ravel()])
