"""Train PPO (Stable-Baselines3) on the paper's cell with the low sensors, on the vector
environment through its Stable-Baselines3 adapter; then score the greedy table it learned.

Needs the ``rl`` extra: ``pip install -e '.[rl]'`` (PyTorch). Usage:
``python examples/rl_ppo.py [--steps 20000] [--lanes 64] [--seed 0]``.
"""

from __future__ import annotations

import argparse

import numpy as np
from stable_baselines3 import PPO

import cyberfree as cf
from cyberfree.gym import CellVectorEnv, sb3_vec_env
from cyberfree.metrics import evaluate
from cyberfree.policies import RegionPolicy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20_000, help="environment steps in all")
    parser.add_argument("--lanes", type=int, default=64, help="cells stepped together")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    scn = cf.paper_scenario()
    venv = CellVectorEnv(args.lanes, scn, "low")
    env = sb3_vec_env(venv)
    env.seed(args.seed)
    model = PPO("MlpPolicy", env, n_steps=250, batch_size=args.lanes * 50, gamma=0.95,
                seed=args.seed, verbose=0, device="cpu")
    model.learn(total_timesteps=args.steps)

    world = venv.world  # the greedy mode of every region: a table, built like any design
    regions = np.arange(world.n_regions)
    actions, _ = model.predict(regions, deterministic=True)
    table = {int(c): int(world.modes[a]) for c, a in zip(world.region_codes, actions,
                                                         strict=True)}
    ev = evaluate(scn, RegionPolicy(world.sensors, table), n=200, reference="mpc")
    print(f"PPO, {args.steps} steps: table {table}")
    print(f"J = {ev.mean_cost:.1f}, KL = {ev.kl_nats:.3f} nats, h = {ev.entropy_nats:.3f} nats "
          f"(200 evaluation starts)")


if __name__ == "__main__":
    main()
