"""Learned against projected tables (docs/rl.md): for the paper's low / medium / high sensor
sets, the table tabular Q-learning finds on the vector environment and Algorithm 2's
one-pass projection of Algorithm 1's policy, each scored by :func:`cyberfree.metrics.evaluate`
(J, KL to the discrete MPC, h) on the evaluation starts (``seeds.eval``) and on fresh
starts, with the rollouts each needed.

    python benchmarks/bench_learn.py [--episodes 6000] [--seed 1] [--fresh-seed 2027] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

from cyberfree.metrics import evaluate
from cyberfree.scenario import paper_scenario
from cyberfree.stages.sensors import default_reference
from cyberfree.synthesis.learning import learn_table
from cyberfree.synthesis.projection import project


def scores(scn, policy, seed: int) -> dict:
    ev = evaluate(scn, policy, reference="mpc", seed=seed)
    return {"J": ev.mean_cost, "KL": ev.kl_nats, "h": ev.entropy_nats}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=6000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--fresh-seed", type=int, default=2027)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    scn = paper_scenario()
    reference = default_reference(scn)
    rows = []
    for name in ("low", "medium", "high"):
        t0 = time.perf_counter()
        proj = project(scn, reference, name)
        t1 = time.perf_counter()
        learned = learn_table(scn, name, episodes=args.episodes, seed=args.seed)
        t2 = time.perf_counter()
        n_starts = int(proj.counts.sum())
        for method, policy, rollouts, seconds, extra in (
                ("projected", proj.policy, n_starts * len(proj.modes) + n_starts, t1 - t0,
                 "goal-mode rollouts of Alg. 2 (up to 1000 steps) and one closed-loop pass, "
                 "plus Algorithm 1 for its reference"),
                ("learned", learned.policy, learned.rollouts, t2 - t1,
                 f"episodes of {learned.steps} steps")):
            row = {"sensors": name, "method": method, "regions": proj.n_regions,
                   "table": {str(c): m for c, m in policy.table.items()},
                   "eval": scores(scn, policy, scn.seeds.eval),
                   "fresh": scores(scn, policy, args.fresh_seed),
                   "rollouts": rollouts, "rollouts_are": extra, "seconds": seconds}
            rows.append(row)
            e, f = row["eval"], row["fresh"]
            print(f"{name:>6} {method:>9}: eval J {e['J']:6.1f} KL {e['KL']:.3f} h {e['h']:.3f}"
                  f" | fresh J {f['J']:6.1f} KL {f['KL']:.3f} h {f['h']:.3f} | {rollouts} "
                  f"rollouts, {seconds:.1f} s", flush=True)
    if args.json:
        print(json.dumps({"episodes": args.episodes, "seed": args.seed,
                          "fresh_seed": args.fresh_seed, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
