"""What a memory bit buys: the best design with 0, 1 and 2 bits on named sensor sets.

    python benchmarks/bench_memory_value.py [--dir DIR] [--reuse] [--case CELL:DESIGN]
        [--bits LIST]

For the paper's low, medium and high designs on the paper cell and the low design on the
Janus swimmer, with its receptor cap and heading-blind (examples/scenarios/janus_blind.toml),
runs
``cyberfree design optimise --sensors S --memory-bits B --out DIR/... --json`` (table
objective cost, seed 0) and tabulates h, KL and J on the evaluation and fresh starts,
gates + flip-flops and the command's wall time. The memoryless row's fresh scores are the
ones a memory design records of the memoryless optimum it started from. ``--reuse`` reads
the outputs already in DIR (same commands) instead of running them again. ``--case`` (like
``paper:high``) and ``--bits`` (like ``2``) run only those; their rows replace the same rows
of the existing record and the others are kept.

Writes benchmarks/memory_value.json and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BLIND = HERE.parent / "examples" / "scenarios" / "janus_blind.toml"
#: (label, scenario, sensors, bit counts)
CASES = [("paper", "paper", "low", (0, 1, 2)), ("paper", "paper", "medium", (0, 1, 2)),
         ("paper", "paper", "high", (0, 1, 2)), ("janus", "janus", "low", (0, 1, 2)),
         ("janus-blind", str(BLIND), "low", (0, 1, 2))]


def _stem(label: str, sensors: str, bits: int) -> str:
    return f"{label.replace('-', '_')}_{sensors}_{bits}"


def run(directory: Path, label: str, scenario: str, sensors: str, bits: int) -> None:
    stem = _stem(label, sensors, bits)
    t0 = time.perf_counter()
    with open(directory / f"{stem}.json", "w") as out:
        subprocess.run([sys.executable, "-m", "cyberfree.cli", "design", "optimise",
                        "--scenario", scenario, "--sensors", sensors, "--memory-bits",
                        str(bits), "--out", str(directory / stem), "--json"],
                       stdout=out, check=True)
    (directory / f"t_{stem}.txt").write_text(f"{time.perf_counter() - t0:.2f} s\n")


def collect(directory: Path, cases=CASES) -> list[dict]:
    rows = []
    for label, _, sensors, bit_counts in cases:
        docs = {}
        for b in bit_counts:
            p = directory / f"{_stem(label, sensors, b)}.json"
            if p.exists() and p.stat().st_size:
                docs[b] = json.loads(p.read_text())
        for b, d in sorted(docs.items()):
            if b == 0:
                memory = next((docs[k] for k in (1, 2) if k in docs), None)
                fresh = memory["memoryless"]["fresh"] if memory else {}
                flip_flops = 0
            else:
                fresh, flip_flops = d["fresh"], d["flip_flops"]
            seconds = float((directory / f"t_{_stem(label, sensors, b)}.txt")
                            .read_text().split()[0])
            rows.append({"cell": label, "design": sensors, "memory_bits": b,
                         "regions": d["regions"], "h": d["entropy_nats"], "kl": d["kl_nats"],
                         "cost": d["mean_cost"], "fresh_kl": fresh.get("kl_nats"),
                         "fresh_cost": fresh.get("mean_cost"), "gates": d["gates"],
                         "flip_flops": flip_flops, "seconds": seconds})
    return rows


def _f(v: float | None, digits: int) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", type=Path, default=Path("memory-value"))
    ap.add_argument("--reuse", action="store_true")
    ap.add_argument("--case", default=None, metavar="CELL:DESIGN")
    ap.add_argument("--bits", default=None, metavar="LIST")
    args = ap.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    bits = None if args.bits is None else {int(b) for b in args.bits.split(",")}
    cases = [(label, scn, sensors, tuple(b for b in counts if bits is None or b in bits))
             for label, scn, sensors, counts in CASES
             if args.case is None or f"{label}:{sensors}" == args.case]
    if not cases:
        sys.exit(f"--case {args.case}: not one of "
                 f"{', '.join(f'{c[0]}:{c[2]}' for c in CASES)}")
    if not args.reuse:
        for label, scenario, sensors, bit_counts in cases:
            for b in bit_counts:
                run(args.dir, label, scenario, sensors, b)
    record = HERE / "memory_value.json"
    fresh = {(r["cell"], r["design"], r["memory_bits"]): r for r in collect(args.dir, cases)}
    kept = json.loads(record.read_text()) if record.exists() and fresh and \
        (args.case or bits) else []
    merged = {(r["cell"], r["design"], r["memory_bits"]): r for r in kept} | fresh
    order = [(c[0], c[2], b) for c in CASES for b in c[3]]
    rows = [merged[k] for k in order if k in merged]
    record.write_text(json.dumps(rows, indent=2) + "\n")
    print("| cell | design | bits | h | KL | J | fresh KL | fresh J | gates + FF | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['cell']} | {r['design']} | {r['memory_bits']} | {_f(r['h'], 3)} | "
              f"{_f(r['kl'], 3)} | {_f(r['cost'], 2)} | {_f(r['fresh_kl'], 3)} | "
              f"{_f(r['fresh_cost'], 2)} | {r['gates']} + {r['flip_flops']} | "
              f"{r['seconds']:.0f} |")


if __name__ == "__main__":
    main()
