"""How good is a searched front? NSGA-II against the exhaustive front of the paper's cell.

    python benchmarks/bench_search.py --exhaustive explore-results/   # after `make explore`

Runs `cyberfree explore --search nsga2` with a budget of 10 % of the designs for each
search seed, each in a fresh directory, and measures the hypervolume of what it stored as a
fraction of the exhaustive front's, every objective normalised to the exhaustive front's
ideal (0) and nadir (1) points, reference point 1.1. Beside it, random sensor sets (20
seeded orders, scores read from the exhaustive store) at the same numbers of designs.
Prints the table and writes benchmarks/search_quality.png and .json.
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CLI = str(Path(sys.executable).parent / "cyberfree")
COLS = ("entropy_nats", "kl_nats", "mean_cost")


def load(directory: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    with sqlite3.connect(directory / "designs.sqlite") as conn:
        rows = np.array(conn.execute(f"SELECT id, {', '.join(COLS)} FROM designs ORDER BY id")
                        .fetchall())
        run = {k: json.loads(v) for k, v in conn.execute("SELECT key, value FROM run")}
    return rows[:, 0].astype(np.int64), rows[:, 1:], run


class Truth:
    """The exhaustive front's normalisation and hypervolume."""

    def __init__(self, values: np.ndarray):
        import moocore

        front = values[moocore.is_nondominated(values, keep_weakly=True)]
        self.ideal, self.nadir = front.min(axis=0), front.max(axis=0)
        self.hv = self.hypervolume(front)

    def hypervolume(self, values: np.ndarray) -> float:
        import moocore

        pts = (values - self.ideal) / (self.nadir - self.ideal)
        pts = pts[np.all(pts < 1.1, axis=1)]
        return float(moocore.hypervolume(pts, ref=np.full(3, 1.1))) if len(pts) else 0.0

    def fraction(self, values: np.ndarray) -> float:
        return self.hypervolume(values) / self.hv


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--exhaustive", type=Path, required=True,
                    help="store of the exhaustive sweep (make explore)")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--fraction", type=float, default=0.10, help="budget / designs")
    ap.add_argument("--workers", default="2")
    args = ap.parse_args()
    ids, values, run = load(args.exhaustive)
    truth = Truth(values)
    per_set = 2 ** len(run["library_actuators"]) - 1
    budget = int(round(args.fraction * len(ids)))
    by_set: dict[int, np.ndarray] = {}
    for k, i in enumerate(ids):
        by_set.setdefault(int(i) >> len(run["library_actuators"]), []).append(k)
    results = {"designs": int(len(ids)), "budget": budget, "exhaustive_hypervolume": truth.hv,
               "search": {}, "random": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in [int(s) for s in args.seeds.split(",")]:
            out = Path(tmp) / f"s{seed}"
            t0 = time.perf_counter()
            subprocess.run([CLI, "explore", "--out", str(out), "--search", "nsga2", "--budget",
                            str(budget), "--search-seed", str(seed), "--workers", args.workers,
                            "--json"], check=True, capture_output=True)
            seconds = time.perf_counter() - t0
            s_ids, s_values, s_run = load(out)
            pos = {int(i): k for k, i in enumerate(s_ids)}
            curve, sets = [], []
            for gen in s_run["hypervolume_history"]:
                sets.extend(gen["sensor_sets"])
                rows = [pos[int(i)] for m in sets for i in ids[by_set[m]]]
                curve.append((gen["designs"], truth.fraction(s_values[rows])))
            results["search"][seed] = {"fraction": truth.fraction(s_values), "curve": curve,
                                       "seconds": seconds, "designs": int(len(s_ids))}
    rng = np.random.default_rng(0)
    masks = np.array(sorted(by_set))
    checkpoints = sorted({d for r in results["search"].values() for d, _ in r["curve"]})
    runs = []
    for _ in range(20):
        order = rng.permutation(masks)
        runs.append([truth.fraction(values[np.concatenate([by_set[int(m)] for m in
                                                           order[:max(1, d // per_set)]])])
                     for d in checkpoints])
    runs = np.array(runs)
    results["random"] = {"designs": checkpoints, "mean": runs.mean(axis=0).tolist(),
                         "min": runs.min(axis=0).tolist(), "max": runs.max(axis=0).tolist()}
    print(f"exhaustive front: {len(ids)} designs; budget {budget} designs "
          f"({args.fraction:.0%}), hypervolume fraction of the exhaustive front:")
    for seed, r in results["search"].items():
        print(f"  nsga2 seed {seed}: {r['fraction']:.4f}  ({r['designs']} designs, "
              f"{r['seconds']:.1f} s)")
    mean = np.mean([r["fraction"] for r in results["search"].values()])
    print(f"  nsga2 mean:   {mean:.4f}")
    print(f"  random sets:  {results['random']['mean'][-1]:.4f} (mean of 20 at "
          f"{checkpoints[-1]} designs)")
    print("designs   " + "  ".join(f"{d:>6}" for d in checkpoints))
    for seed, r in results["search"].items():
        print(f"seed {seed}    " + "  ".join(f"{f:6.3f}" for _, f in r["curve"]))
    print("random    " + "  ".join(f"{f:6.3f}" for f in results["random"]["mean"]))
    results["search_mean"] = float(mean)
    (HERE / "search_quality.json").write_text(json.dumps(results, indent=1) + "\n")
    figure(results, HERE / "search_quality.png")


def figure(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4))
    r = results["random"]
    ax.fill_between(r["designs"], r["min"], r["max"], color="0.85", label="random sets (range)")
    ax.plot(r["designs"], r["mean"], color="0.4", label="random sets (mean of 20)")
    for seed, s in results["search"].items():
        d, f = zip(*s["curve"], strict=True)
        ax.plot(d, f, marker="o", ms=3, label=f"NSGA-II, seed {seed}")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xlabel("designs evaluated")
    ax.set_ylabel("hypervolume / exhaustive front's")
    ax.set_title(f"Searching {results['designs']} designs with a budget of {results['budget']}",
                 fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    fig.savefig(path, dpi=130, bbox_inches="tight")


if __name__ == "__main__":
    main()
