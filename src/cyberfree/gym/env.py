"""One cell as a Gymnasium environment (docs/rl.md): ``cyberfree/Cell-v0``.

It steps through the same generated kernel as :class:`~cyberfree.gym.vector.CellVectorEnv`
(one lane), so an episode's return is −J of the rollout from the same start and noise
index, to the order of summation.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ..scenario import Scenario
from ..sensors import Comparator, sample_states
from .world import CellWorld, GymInputError, cell_world, checked_starts, spaces_of

__all__ = ["CellEnv"]


class CellEnv(gym.Env):
    """A cell of ``scenario`` built with ``sensors`` and ``actuators`` (docs/rl.md).

    Observation: the region the built cell senses (``Discrete(R + 1)``; the index → code map
    is ``info["region_codes"]`` at reset, index R any code outside the design's regions),
    its comparator bits (``observation="bits"``, ``MultiBinary(k)``), or without sensors
    the full state (``Box``, an ideal-controller baseline). Action: the design's modes
    (``Discrete``; action 0 is σ0). Reward: minus the stage cost dt·(s′ − g)ᵀQ(s′ − g),
    and minus the terminal cost on the last step; truncated after tf/dt steps, never
    terminated. Noise: episode e after a seeded reset draws as noise index
    ``noise_index + e`` (``options["noise_index"]`` sets it), the index
    :func:`~cyberfree.metrics.evaluate` gives start e.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, scenario: Scenario | str = "paper",
                 sensors: str | Sequence[str | Comparator] | None = None,
                 actuators: str | Sequence[int | str] | None = None, memory_bits: int = 0,
                 observation: str = "regions", noise_index: int = 0,
                 world: CellWorld | None = None) -> None:
        self.world = world if world is not None else cell_world(
            scenario, sensors, actuators, memory_bits=memory_bits, observation=observation)
        self.observation_space, self.action_space = spaces_of(self.world)
        if isinstance(noise_index, bool) or int(noise_index) != noise_index or noise_index < 0:
            raise GymInputError(f"noise_index must be an index >= 0; got {noise_index!r}")
        self.noise_index = int(noise_index)
        self._state = np.zeros((1, self.world.dim))
        self._k = np.zeros(1, np.int64)
        self._nidx = np.zeros(1, np.int64)
        self._episodes = 0
        self._live = False

    def _obs(self, codes: np.ndarray):
        obs = self.world.observe(self._state, codes)[0]
        return int(obs) if self.world.observation == "regions" else obs.copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._episodes = 0
        options = dict(options or {})
        if "start" in options:
            self._state = checked_starts(self.world, options["start"], 1)
        else:
            self._state = np.ascontiguousarray(
                sample_states(self.world.scenario, 1, self.np_random))
        index = options.get("noise_index", self.noise_index + self._episodes)
        if isinstance(index, bool) or int(index) != index or index < 0:
            raise GymInputError(f"options['noise_index'] must be an index >= 0; got {index!r}")
        self._episodes += 1
        self._nidx[0] = int(index)
        self._k[0] = 0
        self._live = True
        codes = self.world.read(self._state, self._nidx, self._k)
        info = {"code": int(codes[0]), "step": 0, "noise_index": int(index),
                **self.world.info_map()}
        return self._obs(codes), info

    def step(self, action):
        if not self._live:
            raise RuntimeError("the episode is over (truncated at tf/dt steps); call reset()")
        if not self.action_space.contains(action):
            raise GymInputError(f"action must be in 0..{self.action_space.n - 1}; "
                                f"got {action!r}")
        cost, codes = self.world.advance(self._state, self._nidx, self._k,
                                         np.array([int(action)], np.int64))
        self._k[0] += 1
        truncated = bool(self._k[0] >= self.world.steps)
        self._live = not truncated
        info = {"code": int(codes[0]), "step": int(self._k[0])}
        return self._obs(codes), -float(cost[0]), False, truncated, info

    @property
    def state(self) -> np.ndarray:
        """The cell's current state (a copy)."""
        return self._state[0].copy()
