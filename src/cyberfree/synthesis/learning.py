"""A learned baseline: a design's table by tabular Q-learning on the vector environment
(docs/rl.md; docs/method.md §16).

The cell observes its region (:class:`~cyberfree.gym.CellVectorEnv`, ``regions``); the
learner keeps Q(region, action), acts ε-greedily with draws from its own seeded generator,
and updates every lane's transition of a step at once (batched TD(0), γ < 1 over the
fixed horizon). The table is Q's greedy action per region of D (ties to the lowest mode);
the observation of a code outside the regions is learned but, as in every design, built by
the minimised logic (a don't-care).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..gym import CellVectorEnv, cell_world
from ..policies import RegionPolicy
from ..scenario import Scenario
from ..sensors import Comparator
from .projection import RegionTable

__all__ = ["LearningResult", "learn_table"]

#: lanes stepped together while learning (one episode each per batch)
LEARN_LANES = 100


@dataclass(frozen=True, eq=False)
class LearningResult(RegionTable):
    """What Q-learning found: the table (region code → mode over D), Q and its visits
    (one row per region, the last for codes outside them), and how it was learned."""

    sensors: tuple[Comparator, ...]
    modes: tuple[int, ...]
    codes: np.ndarray
    table: Mapping[int, int]
    q: np.ndarray = field(repr=False)
    visits: np.ndarray = field(repr=False)
    episodes: int
    lanes: int
    seed: int
    gamma: float
    epsilon_end: float
    steps: int
    mean_return_last: float

    @property
    def rollouts(self) -> int:
        """Episodes simulated to learn the table (each tf/dt steps)."""
        return self.episodes

    @property
    def policy(self) -> RegionPolicy:
        return RegionPolicy(self.sensors, dict(self.table))

    def to_dict(self) -> dict:
        """JSON-ready record (``learning.json``)."""
        return {"method": "tabular Q-learning", "sensors": list(self.sensor_names),
                "modes": list(self.modes), "regions": self.n_regions,
                "table": {str(int(c)): int(self.table[int(c)]) for c in self.codes},
                "episodes": self.episodes, "rollouts": self.rollouts, "lanes": self.lanes,
                "steps": self.steps, "seed": self.seed, "gamma": self.gamma,
                "epsilon_end": self.epsilon_end,
                "mean_return_last_batch": self.mean_return_last,
                "q": [[float(v) for v in row] for row in self.q],
                "visits": [[int(v) for v in row] for row in self.visits]}


def learn_table(scn: Scenario, sensors: str | Sequence[str | Comparator],
                actuators: str | Sequence[int | str] | None = None, *, memory_bits: int = 0,
                episodes: int = 2000, seed: int = 0, gamma: float = 0.95,
                epsilon_end: float = 0.05, alpha_min: float = 0.02,
                lanes: int = LEARN_LANES) -> LearningResult:
    """Learn a table of ``sensors`` × the modes of ``actuators`` from ``episodes`` episodes.

    Starts come from the vector environment's generator seeded with ``seed`` and the
    ε-greedy draws from ``numpy.random.default_rng(seed)``; the noise is the scenario's
    (lane j's e-th episode draws as noise index j + e·lanes). ε falls linearly from 1 to
    ``epsilon_end`` over the first 80 % of the episodes; the step size of a (region,
    action) is max(its share of the visits so far, ``alpha_min``).
    """
    for name, value, low in (("episodes", episodes, 1), ("lanes", lanes, 1)):
        if isinstance(value, bool) or int(value) != value or value < low:
            raise ValueError(f"{name} must be a count >= {low}; got {value!r}")
    if not 0.0 < gamma <= 1.0:
        raise ValueError(f"gamma must be in (0, 1]; got {gamma}")
    if not 0.0 <= epsilon_end <= 1.0:
        raise ValueError(f"epsilon_end must be in [0, 1]; got {epsilon_end}")
    world = cell_world(scn, sensors, actuators, memory_bits=memory_bits)
    n_lanes = int(min(lanes, episodes))
    env = CellVectorEnv(n_lanes, world=world)
    n_obs, n_act = world.n_regions + 1, len(world.modes)
    q = np.zeros((n_obs, n_act))
    visits = np.zeros((n_obs, n_act), np.int64)
    rng = np.random.default_rng(seed)
    done = 0
    last = 0.0
    while done < episodes:
        active = np.arange(n_lanes) < episodes - done  # the last batch may use fewer lanes
        eps = max(epsilon_end, 1.0 - (1.0 - epsilon_end) * done / (0.8 * episodes))
        obs, _ = env.reset(seed=int(seed) if done == 0 else None)
        ret = np.zeros(n_lanes)
        for k in range(world.steps):
            greedy = q[obs].argmax(axis=1)
            wild = rng.random(n_lanes) < eps
            acts = np.where(wild, rng.integers(0, n_act, n_lanes), greedy)
            nxt, reward, _, trunc, _ = env.step(acts)
            ret += reward
            future = 0.0 if k == world.steps - 1 else gamma * q[nxt].max(axis=1)
            flat = (obs * n_act + acts)[active]
            err = (reward + future - q[obs, acts])[active]
            cnt = np.bincount(flat, minlength=n_obs * n_act)
            tot = np.bincount(flat, weights=err, minlength=n_obs * n_act)
            visits += cnt.reshape(n_obs, n_act)
            seen = cnt > 0
            rate = np.zeros(n_obs * n_act)
            rate[seen] = np.maximum(cnt[seen] / visits.ravel()[seen], alpha_min)
            q += (rate * np.where(seen, tot / np.maximum(cnt, 1), 0.0)).reshape(n_obs, n_act)
            obs = nxt
        done += int(active.sum())
        last = float(ret[active].mean())
    best = q[: world.n_regions].argmax(axis=1)
    table = {int(c): int(world.modes[b]) for c, b in zip(world.region_codes, best, strict=True)}
    return LearningResult(sensors=world.sensors, modes=world.modes,
                          codes=world.region_codes.copy(), table=table, q=q, visits=visits,
                          episodes=int(episodes), lanes=n_lanes, seed=int(seed),
                          gamma=float(gamma), epsilon_end=float(epsilon_end),
                          steps=world.steps, mean_return_last=last)
