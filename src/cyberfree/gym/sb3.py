"""The vector environment as a Stable-Baselines3 ``VecEnv`` (docs/rl.md; the ``rl`` extra).

Stable-Baselines3 steps its own ``VecEnv`` interface, which resets a finished lane in the
same step and hands its last observation back in ``infos[i]["terminal_observation"]``: the
adapter runs :class:`~cyberfree.gym.vector.CellVectorEnv` in ``SAME_STEP`` autoreset and
translates. Truncation at tf/dt is reported as ``TimeLimit.truncated`` (bootstrapped).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv

from .vector import CellVectorEnv

__all__ = ["Sb3VecEnv"]


class Sb3VecEnv(VecEnv):
    """A :class:`CellVectorEnv` (its world and lane count, stepped in ``SAME_STEP`` mode)
    behind Stable-Baselines3's ``VecEnv`` interface."""

    def __init__(self, env: CellVectorEnv) -> None:
        if env.metadata["autoreset_mode"] != AutoresetMode.SAME_STEP:
            env = CellVectorEnv(env.num_envs, world=env.world,
                                autoreset_mode=AutoresetMode.SAME_STEP,
                                first_index=env.first_index)
        self.venv = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self):
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, np.int64).reshape(-1)

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _lanes(self, indices) -> Sequence[int]:
        return self._get_indices(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._lanes(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs)
                for _ in self._lanes(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._lanes(indices)]
