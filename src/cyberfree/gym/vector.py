"""N cells as one native Gymnasium vector environment (docs/rl.md): every step of every
lane in one compiled call of the generated kernel, not N Python environments.

Autoreset follows :class:`gymnasium.vector.AutoresetMode` (``NEXT_STEP`` by default, as
Gymnasium's own vector environments; ``SAME_STEP`` for Stable-Baselines3; ``DISABLED`` with
``reset(options={"reset_mask": mask})``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..scenario import Scenario
from ..sensors import Comparator, sample_states
from .world import CellWorld, GymInputError, cell_world, checked_starts, spaces_of

__all__ = ["CellVectorEnv"]


class CellVectorEnv(VectorEnv):
    """``num_envs`` cells of one world, stepped together (the spaces, rewards and noise of
    :class:`~cyberfree.gym.env.CellEnv`, batched).

    Lane j's e-th episode after a seeded reset draws noise as index
    ``first_index + j + e·num_envs``: the first episodes of a reset with
    ``seed=scenario.seeds.eval`` and ``num_envs = montecarlo.n_eval`` are exactly the
    starts and noise of :func:`~cyberfree.metrics.evaluate`.
    """

    def __init__(self, num_envs: int, scenario: Scenario | str = "paper",
                 sensors: str | Sequence[str | Comparator] | None = None,
                 actuators: str | Sequence[int | str] | None = None, memory_bits: int = 0,
                 observation: str = "regions", *,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 first_index: int = 0, world: CellWorld | None = None) -> None:
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or num_envs < 1:
            raise GymInputError(f"num_envs must be a count >= 1; got {num_envs!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise GymInputError(f"autoreset_mode must be one of "
                                f"{', '.join(m.value for m in AutoresetMode)}; "
                                f"got {autoreset_mode!r}") from None
        self.world = world if world is not None else cell_world(
            scenario, sensors, actuators, memory_bits=memory_bits, observation=observation)
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = spaces_of(self.world)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.first_index = int(first_index)
        n, d = self.num_envs, self.world.dim
        self._states = np.zeros((n, d))
        self._k = np.zeros(n, np.int64)
        self._nidx = np.zeros(n, np.int64)
        self._episodes = np.zeros(n, np.int64)
        self._codes = np.zeros(n, np.int64)
        self._done = np.zeros(n, np.bool_)
        self._ones = np.ones(n, np.bool_)
        self._started = False

    # -- lanes ----------------------------------------------------------------------------
    def _restart(self, lanes: np.ndarray, starts: np.ndarray | None = None) -> None:
        """New episodes on ``lanes`` (indices): starts drawn from ``np_random`` unless given,
        the next noise index of each lane, and the first reading."""
        m = len(lanes)
        if m == 0:
            return
        st = np.ascontiguousarray(sample_states(self.world.scenario, m, self.np_random)
                                  if starts is None else starts)
        self._nidx[lanes] = self.first_index + lanes + self._episodes[lanes] * self.num_envs
        self._episodes[lanes] += 1
        self._k[lanes] = 0
        self._states[lanes] = st
        self._codes[lanes] = self.world.read(st, self._nidx[lanes], self._k[lanes])
        self._done[lanes] = False

    def _obs(self) -> np.ndarray:
        return self.world.observe(self._states, self._codes)

    def _info(self) -> dict[str, Any]:
        return {"code": self._codes.copy(), "_code": self._ones, "step": self._k.copy(),
                "_step": self._ones}

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        """Every lane (or, with ``options["reset_mask"]``, the masked lanes) starts a new
        episode: starts from ``np_random`` (seeded by ``seed``) or ``options["start"]``
        (num_envs, d)."""
        if seed is not None and not isinstance(seed, int | np.integer):
            seed = int(list(seed)[0])  # one generator for the batch: its first seed
        super().reset(seed=seed)
        if seed is not None:
            self._episodes[:] = 0
        options = dict(options or {})
        lanes = np.arange(self.num_envs)
        if "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], np.bool_)
            if mask.shape != (self.num_envs,):
                raise GymInputError(f"options['reset_mask'] must be {self.num_envs} booleans")
            lanes = np.flatnonzero(mask)
        starts = None
        if "start" in options:
            starts = checked_starts(self.world, options["start"], len(lanes))
        self._restart(lanes, starts)
        self._started = True
        return self._obs(), {**self._info(), **self.world.info_map()}

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        acts = np.asarray(actions).reshape(-1)
        if acts.shape != (self.num_envs,) or acts.dtype.kind not in "iu" \
                or not (0 <= acts.min() and acts.max() < len(self.world.modes)):
            raise GymInputError(f"actions must be {self.num_envs} modes in "
                                f"0..{len(self.world.modes) - 1}")
        mode = self.metadata["autoreset_mode"]
        rewards = np.zeros(self.num_envs)
        if mode == AutoresetMode.NEXT_STEP and self._done.any():
            again = np.flatnonzero(self._done)
            run = np.flatnonzero(~self._done)
            self._restart(again)
            if len(run):
                st = np.ascontiguousarray(self._states[run])
                cost, codes = self.world.advance(st, self._nidx[run], self._k[run], acts[run])
                self._states[run] = st
                self._codes[run] = codes
                self._k[run] += 1
                rewards[run] = -cost
            truncated = np.zeros(self.num_envs, np.bool_)
            truncated[run] = self._k[run] >= self.world.steps
        else:
            if mode == AutoresetMode.DISABLED and self._done.any():
                raise RuntimeError("lanes are past their last step; reset them with "
                                   "reset(options={'reset_mask': mask})")
            cost, codes = self.world.advance(self._states, self._nidx, self._k, acts)
            self._codes[:] = codes
            self._k += 1
            rewards = -cost
            truncated = self._k >= self.world.steps
        self._done = truncated.copy()
        terminated = np.zeros(self.num_envs, np.bool_)
        if mode == AutoresetMode.SAME_STEP and truncated.any():
            lanes = np.flatnonzero(truncated)
            final_obs = self._obs()
            final_info = self._info()
            self._restart(lanes)
            info = {**self._info(), "final_obs": final_obs, "_final_obs": truncated,
                    "final_info": final_info, "_final_info": truncated}
            return self._obs(), rewards, terminated, truncated, info
        return self._obs(), rewards, terminated, truncated, self._info()

    @property
    def states(self) -> np.ndarray:
        """The lanes' current states (a copy, (num_envs, d))."""
        return self._states.copy()
