"""The noisy world of a scenario (docs/method.md §1.1): diffusion, sensor noise, broken actuators.

A scenario's optional ``[noise]`` table becomes a :class:`NoiseModel`; :func:`with_noise`
overrides it for one evaluation (the command-line options). A scenario without the table,
or with a table of zeros, is the noiseless world and runs the noiseless kernels unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .noise_model import NoiseModel
from .scenario import MAX_NOISE, Scenario, ScenarioError

__all__ = ["NoiseModel", "noise_of", "with_noise", "physical_actuators", "check_level",
           "parse_fail"]


def noise_of(scn: Scenario) -> NoiseModel:
    """The scenario's noise (quiet without a ``[noise]`` table)."""
    seed = scn.seeds.noise or 0
    if scn.noise is None:
        return NoiseModel(seed=seed)
    return NoiseModel(float(scn.noise.diffusion), float(scn.noise.sensor),
                      tuple(int(i) for i in scn.noise.fail), seed, float(scn.noise.rotation))


def check_level(value: float, option: str) -> float:
    """A noise level from the command line: finite, at least 0 (else ValueError naming it)."""
    value = float(value)
    if not math.isfinite(value) or value < 0 or value > MAX_NOISE:
        raise ValueError(f"{option} must be a finite number in [0, {MAX_NOISE:g}]; got {value}")
    return value


def parse_fail(text: str, scn: Scenario, option: str = "--fail") -> tuple[int, ...]:
    """``"3"`` or ``"1,4"`` → actuator ids, each an existing actuator, each once."""
    n_act = len(scn.cell_model.actuator_labels(scn))
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise ValueError(f"{option} must list actuator ids such as 3 or 1,4; got {text!r}")
    ids = []
    for p in parts:
        if not p.isdigit():
            raise ValueError(f"{option}: {p!r} is not an actuator id (1..{n_act})")
        i = int(p)
        if not 1 <= i <= n_act:
            raise ValueError(f"{option}: actuator {i} does not exist; actuators are "
                             f"1..{n_act}")
        ids.append(i)
    if len(set(ids)) != len(ids):
        raise ValueError(f"{option} must list each actuator once; got {text!r}")
    return tuple(ids)


def with_noise(scn: Scenario, *, diffusion: float | None = None, sensor: float | None = None,
               fail: Sequence[int] | None = None, seed: int | None = None,
               rotation: float | None = None) -> Scenario:
    """``scn`` with some noise values replaced (None keeps the scenario's); validated again.

    Replacing nothing returns ``scn`` itself, so its fingerprint and caches stay.
    """
    if diffusion is None and sensor is None and fail is None and seed is None \
            and rotation is None:
        return scn
    cur = noise_of(scn)
    table = {"diffusion": cur.diffusion if diffusion is None else float(diffusion),
             "sensor": cur.sensor if sensor is None else float(sensor),
             "fail": list(cur.fail if fail is None else (int(i) for i in fail)),
             "rotation": cur.rotation if rotation is None else float(rotation)}
    changes: dict = {"noise": table}
    if seed is not None:
        changes["seeds"] = {"noise": int(seed)}
    try:
        return scn.with_changes(**changes)
    except ScenarioError as err:
        raise ValueError(str(err)) from None


def physical_actuators(scn: Scenario, acts: np.ndarray, fail: Sequence[int]) -> np.ndarray:
    """``acts`` as the world applies them with actuators ``fail`` broken (the cell model's
    rule; for the paper's cell every row attracting to a broken source's position has
    weight 0). The policy and any MPC prediction keep ``acts``. Contiguous, for the kernels."""
    return np.ascontiguousarray(scn.cell_model.broken_rows(scn, acts, fail) if fail else acts)
