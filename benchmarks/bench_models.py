"""Cell models side by side (docs/models.md §2): the paper's cell, the Janus swimmer and the
crawling example cell of docs/models.md §5, all through the kernels the generator writes.

The workload is `cyberfree bench`'s raster one: uniform starts, the scenario's steps,
episode cost, under the 80 x 120 benchmark raster (its modes taken mod the cell's mode
count), in a quiet world and in a noisy one (the paper's cell with diffusion D = 0.01; the
Janus swimmer with its own translational and rotational diffusion). The calls alternate,
so a machine shared with other work slows them alike; each figure is the best of
``--repeats`` calls, in trajectory-steps per second, and its ratio to the paper cell's
quiet figure of the same run.

    python benchmarks/bench_models.py [--n 200000] [--repeats 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

import cyberfree.simulate as simulate
from cyberfree.bench import BENCH_DIFFUSION, benchmark_policy
from cyberfree.noise import with_noise
from cyberfree.scenario import load_scenario, paper_scenario
from cyberfree.simulate import initial_conditions

CRAWLER = Path(__file__).resolve().parents[1] / "examples" / "my_cell"


def workloads(n: int) -> dict[str, tuple]:
    """name -> (scenario, plan, starts)."""
    sys.path.insert(0, str(CRAWLER))  # the example package, not installed: my_cell:Crawler
    paper = paper_scenario()
    janus = load_scenario("janus")
    text = (CRAWLER / "crawler.toml").read_text(encoding="utf-8")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "crawler.toml"
        path.write_text(text.replace('kind = "crawler"', 'kind = "my_cell:Crawler"'))
        crawler = load_scenario(path)
    worlds = {"paper": paper, f"paper D={BENCH_DIFFUSION:g}":
              with_noise(paper, diffusion=BENCH_DIFFUSION),
              "janus quiet": with_noise(janus, diffusion=0.0, rotation=0.0),
              "janus, its noise": janus,
              "crawler quiet": with_noise(crawler, diffusion=0.0)}
    return {name: (scn, benchmark_policy(scn).plan(scn), initial_conditions(scn, n, 0))
            for name, scn in worlds.items()}


def run(n: int, repeats: int) -> dict:
    loads = workloads(n)
    for scn, plan, starts in loads.values():  # warm-up: compile or load
        simulate.rollout(scn, plan, starts[:64])
    best = dict.fromkeys(loads, np.inf)
    for _ in range(repeats):
        for name, (scn, plan, starts) in loads.items():
            t0 = time.perf_counter()
            simulate.rollout(scn, plan, starts)
            best[name] = min(best[name], time.perf_counter() - t0)
    rates = {name: n * loads[name][0].steps / best[name] for name in loads}
    return {"threads": numba.get_num_threads(), "trajectories": n, "repeats": repeats,
            "steps_per_s": rates,
            "of_paper": {name: rate / rates["paper"] for name, rate in rates.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res = run(args.n, args.repeats)
    if args.json:
        print(json.dumps(res, indent=2))
        return
    print(f"{res['trajectories']} trajectories, {res['threads']} threads, "
          f"best of {res['repeats']}")
    for name, rate in res["steps_per_s"].items():
        print(f"  {name:<20} {rate / 1e6:8.1f} M trajectory-steps/s  "
              f"({res['of_paper'][name]:.2f} of the paper cell's)")


if __name__ == "__main__":
    main()
