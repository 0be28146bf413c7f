"""The Gymnasium environments (docs/rl.md): steps per second of the native vector
environment (:class:`cyberfree.gym.CellVectorEnv`, every lane in one compiled call) against
Gymnasium's ``SyncVectorEnv`` over the single environment (:class:`cyberfree.gym.CellEnv`,
one Python object per cell), at N = 1, 1,000 and 100,000 lanes.

The workload: the paper's cell and the Janus swimmer with the low sensors (region
observations), actions drawn uniformly beforehand from a seeded generator, episodes of the
scenario's 250 steps with next-step autoreset. A figure is lane-steps per second (N times
the vector steps per second), the best of ``--repeats`` timed runs after one untimed run
that compiles; each run lasts at least ``--seconds`` (and at least one step).

    python benchmarks/bench_gym.py [--lanes 1,1000,100000] [--seconds 1] [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numba
import numpy as np
from gymnasium.vector import SyncVectorEnv

from cyberfree.gym import CellEnv, CellVectorEnv, cell_world


def _rate(env, n: int, seconds: float, rng: np.random.Generator) -> float:
    """Lane-steps per second of ``env`` (n lanes) over at least ``seconds``."""
    acts = rng.integers(0, env.single_action_space.n, (64, n))
    env.reset(seed=0)
    steps, t0 = 0, time.perf_counter()
    while True:
        env.step(acts[steps % 64])
        steps += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return n * steps / elapsed


def measure(kind: str, lanes: list[int], seconds: float, repeats: int) -> list[dict]:
    world = cell_world(kind, "low")
    rows = []
    for n in lanes:
        native = CellVectorEnv(n, world=world)
        sync = SyncVectorEnv([lambda: CellEnv(world=world) for _ in range(n)])
        row = {"cell": kind, "lanes": n}
        for name, env in (("native", native), ("sync", sync)):
            rng = np.random.default_rng(1)
            _rate(env, n, 0.0, rng)  # compiles, warms
            row[name] = max(_rate(env, n, seconds, rng) for _ in range(repeats))
        row["speed_up"] = row["native"] / row["sync"]
        rows.append(row)
        print(f"{kind:>6} N={n:>7}: native {row['native'] / 1e6:9.3f} M lane-steps/s, "
              f"SyncVectorEnv {row['sync'] / 1e6:9.4f} M, x{row['speed_up']:.0f}", flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", default="1,1000,100000")
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    lanes = [int(v) for v in args.lanes.split(",")]
    rows = []
    for kind in ("paper", "janus"):
        rows += measure(kind, lanes, args.seconds, args.repeats)
    if args.json:
        print(json.dumps({"threads": numba.get_num_threads(), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
