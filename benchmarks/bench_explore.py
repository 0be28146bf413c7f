"""The full design-space sweep of a scenario, timed: local clusters of 1 and 2 workers, and a
scheduler with workers started here (a cluster in miniature).

    python benchmarks/bench_explore.py                   # the paper: 64,449 designs
    python benchmarks/bench_explore.py --workers 2 --no-cluster
    python benchmarks/bench_explore.py --sensors 1/2,1/3,1/4,1/5,1/6   # a smaller space
    python benchmarks/bench_explore.py --workers 2 --no-cluster \
        --explore-args "--tables optimised --n-optimise 50 --restarts 0 --exact-limit 1024"

Each run starts from an empty store (kernels warm in the on-disk cache: one short sweep
runs first) and is checked against the first: every run must give the same store.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = str(Path(sys.executable).parent / "cyberfree")


def sweep(out: Path, extra: list[str]) -> dict:
    t0 = time.perf_counter()
    res = subprocess.run([CLI, "explore", "--out", str(out), "--json", *extra],
                         capture_output=True, text=True, check=True)
    data = json.loads(res.stdout)
    data["wall_seconds"] = time.perf_counter() - t0
    with sqlite3.connect(out / "designs.sqlite") as conn:
        data["rows"] = conn.execute(
            "SELECT id, entropy_nats, kl_nats, mean_cost, mean_cost_se, mean_final_distance "
            "FROM designs ORDER BY id").fetchall()
        data["hardware_built"] = conn.execute(
            "SELECT COUNT(DISTINCT hardware) FROM designs WHERE hardware IS NOT NULL"
        ).fetchone()[0]
    return data


def cluster(n_workers: int, directory: Path) -> tuple[list[subprocess.Popen], Path]:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    sched = directory / "scheduler.json"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--port", "0", "--no-dashboard", "--scheduler-file", str(sched)],
                              env=env, stderr=subprocess.DEVNULL)]
    while not sched.exists():
        time.sleep(0.2)
    procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker",
                                   "--scheduler-file", str(sched), "--nthreads", "1",
                                   "--nworkers", str(n_workers), "--no-dashboard"],
                                  env=env, stderr=subprocess.DEVNULL))
    return procs, sched


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2", help="local worker counts to time")
    ap.add_argument("--no-cluster", action="store_true", help="skip the scheduler run")
    ap.add_argument("--sensors", default=None)
    ap.add_argument("--actuators", default=None)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--explore-args", default="",
                    help="more options for every timed explore, e.g. optimised tables' "
                         "\"--tables optimised --n-optimise 50\"")
    args = ap.parse_args()
    base = ["--scenario", args.scenario, *shlex.split(args.explore_args)]
    for flag in ("sensors", "actuators"):
        if getattr(args, flag):
            base += [f"--{flag}", getattr(args, flag)]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        sweep(root / "warm", ["--scenario", args.scenario, "--sensors", "1/2",
                              "--actuators", "1", "--workers", "1"])
        runs = {}
        for w in [int(v) for v in args.workers.split(",") if v]:
            runs[f"local, {w} worker{'s' if w > 1 else ''}"] = sweep(root / f"w{w}",
                                                                    [*base, "--workers", str(w)])
        if not args.no_cluster:
            procs, sched = cluster(2, root)
            try:
                runs["scheduler + 2 workers"] = sweep(root / "cluster",
                                                      [*base, "--scheduler", str(sched)])
            finally:
                for p in reversed(procs):
                    p.terminate()
                    p.wait(timeout=30)
        first = next(iter(runs.values()))
        print(f"{'run':<24} {'designs':>8} {'seconds':>8} {'designs/s':>10} {'front':>6} "
              f"{'groups':>6} {'hardware':>8} {'hypervolume':>11} same")
        for name, r in runs.items():
            n_front = sum(len(g["designs"]) for g in r["front"])
            print(f"{name:<24} {r['designs']:>8} {r['seconds']:>8.1f} "
                  f"{r['designs'] / r['seconds']:>10.0f} {n_front:>6} {len(r['front']):>6} "
                  f"{r['hardware_built']:>8} {r['hypervolume']:>11.5f} "
                  f"{'yes' if r['rows'] == first['rows'] else 'NO'}")


if __name__ == "__main__":
    main()
