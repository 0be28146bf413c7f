"""Memory as a design axis: the cost of ``cyberfree explore --memory-bits 0,1 --search nsga2``.

    python benchmarks/bench_memory.py [--budget 5000] [--workers 2] [--scenario paper|FILE]
        [--actuators LIST] [--n-optimise N] [--restarts N] [--exact-limit N] [--out DIR]

Runs the command as a whole process in a fresh store directory (or ``--out``), times it, and
reads the store back: designs and tasks per bit count, the front's members per bit count,
and seconds per stored design. ``--n-optimise``, ``--restarts`` and ``--exact-limit`` are
passed to the command (a cheaper table optimisation: fewer optimisation starts, fewer random
restarts, local search above a smaller table count). Prints the record and writes
benchmarks/memory_axis.json.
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

HERE = Path(__file__).resolve().parent
CLI = str(Path(sys.executable).parent / "cyberfree")


def _read(store: Path) -> dict:
    with sqlite3.connect(store / "designs.sqlite") as conn:
        by_bits = dict(conn.execute("SELECT memory_bits, COUNT(*) FROM designs GROUP BY 1"))
        front = dict(conn.execute("SELECT memory_bits, COUNT(*) FROM designs WHERE on_front = 1"
                                  " GROUP BY 1"))
        tasks = int(conn.execute("SELECT COUNT(*) FROM sets").fetchone()[0])
    return {"designs_by_bits": {str(k): v for k, v in by_bits.items()},
            "front_by_bits": {str(k): v for k, v in front.items()}, "tasks": tasks}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=5000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--actuators", default=None)
    ap.add_argument("--n-optimise", type=int, default=None)
    ap.add_argument("--restarts", type=int, default=None)
    ap.add_argument("--exact-limit", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "store"
        cmd = [CLI, "explore", "--out", str(out), "--scenario", args.scenario,
               "--memory-bits", "0,1", "--search", "nsga2", "--budget", str(args.budget),
               "--workers", str(args.workers), "--json"]
        if args.actuators:
            cmd += ["--actuators", args.actuators]
        for flag, value in (("--n-optimise", args.n_optimise), ("--restarts", args.restarts),
                            ("--exact-limit", args.exact_limit)):
            if value is not None:
                cmd += [flag, str(value)]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        if done.returncode:
            sys.exit(done.stderr.strip().splitlines()[-1] if done.stderr.strip() else "failed")
        summary = json.loads(done.stdout)
        record = {"command": " ".join(cmd[1:]), "seconds": round(seconds, 1),
                  "designs": summary["designs"], "hypervolume": summary["hypervolume"],
                  "generations": summary["search"]["generations"], **_read(out),
                  "seconds_per_design": round(seconds / max(1, summary["designs"]), 3)}
    print(json.dumps(record, indent=2))
    (HERE / "memory_axis.json").write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
