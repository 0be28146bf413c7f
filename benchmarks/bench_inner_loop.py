"""What a sweep's cheaper table-optimisation inner loop costs in results.

    python benchmarks/bench_inner_loop.py                       # the three loops below
    python benchmarks/bench_inner_loop.py --loops 50:0:1024,200:3:1024 --per-size 1

Optimises the tables of a seeded sample of sensor sets (``--per-size`` of each size from
``--sizes``; every actuator subset of each) with each inner loop ``starts:restarts:exact
limit``, through ``explore.score.score_chunk`` (the sweep's own function, in this process),
and compares every design's evaluation-start J with the last loop's. Writes
benchmarks/inner_loop_<scenario>.json (docs: benchmarks/README.md, § The whole paper space
with optimised tables).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from cyberfree import load_scenario
from cyberfree.explore.score import SweepInputs, score_chunk
from cyberfree.explore.space import design_space
from cyberfree.metrics import ideal_reference
from cyberfree.stages.sensors import default_reference

HERE = Path(__file__).resolve().parent


def sample_sets(space, sizes: list[int], per_size: int, seed: int) -> list[int]:
    """``per_size`` sensor masks of each size, drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    by_size: dict[int, list[int]] = {}
    for m in space.sensor_masks():
        by_size.setdefault(bin(m).count("1"), []).append(m)
    return [int(m) for k in sizes if k in by_size
            for m in rng.choice(by_size[k], min(per_size, len(by_size[k])), replace=False)]


def run_loop(base: SweepInputs, masks: list[int], n_opt: int, restarts: int, limit: int
             ) -> dict:
    """Every design of the sampled sets with one inner loop: id → (J, KL, optimisation J)."""
    scn = base.scenario
    inputs = replace(base, tables="optimised", restarts=restarts, exact_limit=limit,
                     n_optimise=n_opt,
                     optimise_ideal=ideal_reference(scn, "mpc", n=n_opt,
                                                    seed=scn.seeds.optimise_seed))
    t0 = time.perf_counter()
    rows = {}
    for m in masks:
        for r in score_chunk(inputs, [base.space.task_key(m)]):
            rows[r[0]] = {"sensors": r[3], "J": r[8], "kl": r[7], "optimise_J": r[13]}
    return {"n_optimise": n_opt, "restarts": restarts, "exact_limit": limit,
            "seconds": time.perf_counter() - t0, "rows": rows}


def against(run: dict, ref: dict) -> dict:
    """The run's evaluation-start J relative to the reference loop's, design by design."""
    ids = sorted(ref["rows"])
    j = np.array([run["rows"][i]["J"] for i in ids])
    jr = np.array([ref["rows"][i]["J"] for i in ids])
    rel = j / jr - 1
    sizes = np.array([ref["rows"][i]["sensors"] for i in ids])
    return {"mean_J": float(j.mean()), "relative_mean": float(rel.mean()),
            "relative_median": float(np.median(rel)), "relative_min": float(rel.min()),
            "relative_max": float(rel.max()), "same_J": int((j == jr).sum()),
            "by_sensors": {int(k): float(rel[sizes == k].mean()) for k in np.unique(sizes)}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--loops", default="50:0:1024,50:3:1024,200:3:1024",
                    help="inner loops starts:restarts:exact-limit; the last is the reference")
    ap.add_argument("--sizes", default="3,4,5,6,7,8,9")
    ap.add_argument("--per-size", type=int, default=2)
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    scn = load_scenario(args.scenario)
    space = design_space(scn)
    base = SweepInputs(scn, space, default_reference(scn), ideal_reference(scn, "mpc"),
                       scn.montecarlo.n_eval, scn.seeds.eval)
    masks = sample_sets(space, [int(k) for k in args.sizes.split(",")], args.per_size,
                        args.seed)
    loops = [tuple(int(v) for v in spec.split(":")) for spec in args.loops.split(",")]
    runs = [run_loop(base, masks, *loop) for loop in loops]
    ref = runs[-1]
    print(f"{len(masks)} sensor sets, {len(ref['rows'])} designs; reference: "
          f"{loops[-1][0]} starts, {loops[-1][1]} restarts, exact <= {loops[-1][2]}")
    print(f"{'starts':>6} {'restarts':>8} {'exact':>6} {'seconds':>8} {'mean J':>8} "
          f"{'vs ref: mean':>12} {'median':>7} {'min':>7} {'max':>7} {'same J':>6}")
    for run in runs:
        a = against(run, ref)
        run["against_reference"] = a
        print(f"{run['n_optimise']:>6} {run['restarts']:>8} {run['exact_limit']:>6} "
              f"{run['seconds']:>8.0f} {a['mean_J']:>8.2f} {a['relative_mean']:>+12.2%} "
              f"{a['relative_median']:>+7.2%} {a['relative_min']:>+7.2%} "
              f"{a['relative_max']:>+7.2%} {a['same_J']:>6}")
    out = HERE / f"inner_loop_{scn.name}.json"
    summary = [{k: v for k, v in run.items() if k != "rows"} for run in runs]
    out.write_text(json.dumps({"scenario": scn.name, "sample": masks, "designs": len(ref["rows"]),
                               "loops": summary}, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
