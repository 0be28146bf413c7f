"""Cells as Gymnasium environments (docs/rl.md): one cell (:class:`CellEnv`, registered as
``cyberfree/Cell-v0`` when this module is imported), N cells in one compiled step
(:class:`CellVectorEnv`), and a Stable-Baselines3 ``VecEnv`` over the latter
(:func:`sb3_vec_env`, with the ``rl`` extra).
"""

from __future__ import annotations

import gymnasium

from .env import CellEnv
from .vector import CellVectorEnv
from .world import OBSERVATIONS, CellWorld, GymInputError, cell_world

__all__ = ["ENV_ID", "OBSERVATIONS", "CellEnv", "CellVectorEnv", "CellWorld", "GymInputError",
           "cell_world", "sb3_vec_env"]

#: the id :func:`gymnasium.make` knows the single cell by
ENV_ID = "cyberfree/Cell-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="cyberfree.gym.env:CellEnv",
                       vector_entry_point="cyberfree.gym.vector:CellVectorEnv")


def sb3_vec_env(env: CellVectorEnv):
    """``env`` as a Stable-Baselines3 ``VecEnv`` (:mod:`cyberfree.gym.sb3`; needs the
    ``rl`` extra)."""
    from .sb3 import Sb3VecEnv

    return Sb3VecEnv(env)
