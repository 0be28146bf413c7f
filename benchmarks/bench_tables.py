"""Optimised tables against projected ones, and the local search against the exact optimum.

    python benchmarks/bench_tables.py [--scenario paper|janus|FILE] [--quality N]
    python benchmarks/bench_tables.py --scenario janus --skip quality \
        --designs "1/2,1/3;1/2,1/3,1/5,3/6"

1. Quality: on the first N two-sensor designs of the cell (every actuator) and on
   three-sensor designs with two actuators, where every table can be enumerated, the
   seeded local search against the exact optimum, for the cost and the KL objective.
2. Optimisation starts: the paper's low design optimised for cost on 25 … 400 starts,
   each optimum scored on the evaluation starts (what fewer starts cost).
3. Named designs (the paper's low / medium / high, or the scenario's own for another
   cell): projected and optimised tables (cost, and cost + λ·KL), h, KL and J on the
   evaluation and fresh starts, gates.

Prints the tables and writes benchmarks/tables_<scenario>.json.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np

from cyberfree import load_scenario
from cyberfree.explore.score import SweepInputs, table_scorer
from cyberfree.explore.space import design_space
from cyberfree.explore.sweep import FRESH_SEED_OFFSET
from cyberfree.explore.tables import optimise_design
from cyberfree.metrics import ideal_reference
from cyberfree.sensors import parse_sensors, sensed_regions
from cyberfree.simulate import initial_conditions
from cyberfree.stages.sensors import default_reference, project_design
from cyberfree.synthesis.optimise import (
    TableMemo,
    exact_optimum,
    local_search,
    table_count,
    table_objective,
)

HERE = Path(__file__).resolve().parent


def scorers(scn, sensors, actuators, n_opt=None):
    space = design_space(scn, sensors=[c.name for c in sensors], actuators=actuators)
    modes = space.modes_of((1 << len(space.actuators)) - 1)
    codes = np.asarray(sensed_regions(scn, sensors).codes, dtype=np.int64)
    inputs = SweepInputs(scn, space, default_reference(scn), ideal_reference(scn, "mpc"),
                         scn.montecarlo.n_eval, scn.seeds.eval)
    n = scn.montecarlo.optimise_starts if n_opt is None else n_opt
    starts = initial_conditions(scn, n, scn.seeds.optimise_seed)
    opt = table_scorer(inputs, sensors, codes, starts,
                       ideal_reference(scn, "mpc", n=n, seed=scn.seeds.optimise_seed))
    ev = table_scorer(inputs, sensors, codes, inputs.starts, inputs.ideal)
    fresh_seed = scn.seeds.eval + FRESH_SEED_OFFSET
    fresh = table_scorer(inputs, sensors, codes,
                         initial_conditions(scn, scn.montecarlo.n_eval, fresh_seed),
                         ideal_reference(scn, "mpc", seed=fresh_seed))
    return codes, modes, opt, ev, fresh


def projected_vector(scn, spec, modes, codes):
    d = project_design(scn, spec, modes=modes, eval_reference="mpc")
    return np.array([d.table[int(c)] for c in codes], dtype=np.int64), d


def quality(scn, n_designs: int) -> list[dict]:
    lib = design_space(scn).sensors
    cases = [(pair, None) for pair in itertools.combinations(lib, 2)][:n_designs]
    cases += [(trio, "1,4") for trio in itertools.combinations(lib, 3)][:max(1, n_designs // 3)]
    rows = []
    for sensors, acts in cases:
        codes, modes, opt, _, _ = scorers(scn, sensors, acts)
        choices = [modes] * len(codes)
        if table_count(choices) > 100_000:
            continue
        start, _ = projected_vector(scn, [c.name for c in sensors], modes, codes)
        memo = TableMemo(opt)
        for kind in ("cost", "kl"):
            obj = table_objective(kind)
            t0 = time.perf_counter()
            ex = exact_optimum(memo, choices, start, obj)
            t1 = time.perf_counter()
            ls = local_search(opt, choices, start, obj, seed=0)
            t2 = time.perf_counter()
            proj = obj.value(*(lambda s: (s.cost, s.kl))(memo(start[None])))[0]
            rows.append({"sensors": ",".join(c.name for c in sensors), "actuators": acts or "all",
                         "regions": len(codes), "tables": table_count(choices),
                         "objective": kind, "exact": ex.value, "local_search": ls.value,
                         "projected": float(proj), "gap": ls.value - ex.value,
                         "local_tables": ls.tables_scored, "exact_s": t1 - t0,
                         "local_s": t2 - t1})
    return rows


def starts_effect(scn) -> list[dict]:
    low = parse_sensors("low", scn)
    rows = []
    for n in (25, 50, 100, 200, 400):
        codes, modes, opt, ev, fresh = scorers(scn, low, None, n_opt=n)
        start, _ = projected_vector(scn, "low", modes, codes)
        t0 = time.perf_counter()
        res = exact_optimum(opt, [modes] * len(codes), start, table_objective("cost"))
        s = ev(res.vector[None])
        rows.append({"n_optimise": n, "table": res.vector.tolist(), "optimise_cost": res.cost,
                     "eval_cost": float(s.cost[0]), "eval_kl": float(s.kl[0]),
                     "seconds": time.perf_counter() - t0})
    return rows


def named(scn, names, weight: float) -> list[dict]:
    rows = []
    for name in names:
        sensors = parse_sensors(name, scn)
        codes, modes, _, ev, fresh = scorers(scn, sensors, None)
        start, proj = projected_vector(scn, name, modes, codes)
        variants = [("projected", start, proj.gates, None)]
        for obj in (table_objective("cost"), table_objective("cost+kl", weight)):
            t0 = time.perf_counter()
            d = optimise_design(scn, name, objective=obj, seed=0)
            vec = np.array([d.design.table[int(c)] for c in codes], dtype=np.int64)
            variants.append((f"optimised ({obj.label})", vec, d.design.gates,
                             {**d.design.optimisation, "seconds": time.perf_counter() - t0,
                              "front_tables": len(d.tables["front"]),
                              "front_method": d.tables["front_method"]}))
        for label, vec, gates, how in variants:
            e, f = ev(vec[None]), fresh(vec[None])
            rows.append({"design": name, "regions": len(codes), "table": label,
                         "h": float(e.entropy[0]), "kl": float(e.kl[0]),
                         "cost": float(e.cost[0]), "fresh_kl": float(f.kl[0]),
                         "fresh_cost": float(f.cost[0]), "gates": gates,
                         "optimisation": how})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--quality", type=int, default=12, help="two-sensor designs to check")
    ap.add_argument("--designs", default=None,
                    help="designs separated by ';' (default low;medium;high)")
    ap.add_argument("--weight", type=float, default=50.0)
    ap.add_argument("--skip", default="", help="comma list of parts to skip: quality,starts")
    args = ap.parse_args()
    scn = load_scenario(args.scenario)
    skip = set(args.skip.split(","))
    out: dict = {"scenario": scn.name, "n_eval": scn.montecarlo.n_eval,
                 "n_optimise": scn.montecarlo.optimise_starts, "weight": args.weight}
    if "quality" not in skip:
        out["quality"] = q = quality(scn, args.quality)
        for kind in ("cost", "kl"):
            r = [x for x in q if x["objective"] == kind]
            worst = max(r, key=lambda x: x["gap"])
            print(f"quality {kind}: {sum(x['gap'] <= 1e-12 for x in r)}/{len(r)} exact; worst "
                  f"gap {worst['gap']:.4g} ({worst['sensors']}); mean tables "
                  f"{np.mean([x['local_tables'] for x in r]):.0f} of "
                  f"{np.mean([x['tables'] for x in r]):.0f}")
    if "starts" not in skip and args.scenario == "paper":
        out["starts"] = s = starts_effect(scn)
        for x in s:
            print(f"n_optimise {x['n_optimise']:>4}: eval J {x['eval_cost']:.2f}, KL "
                  f"{x['eval_kl']:.3f}, {x['seconds']:.1f} s, table {x['table']}")
    names = args.designs.split(";") if args.designs else ["low", "medium", "high"]
    out["named"] = rows = named(scn, names, args.weight)
    for x in rows:
        print(f"{x['design']:>7} {x['table']:<26} h {x['h']:.3f} KL {x['kl']:.3f} J "
              f"{x['cost']:.2f} | fresh KL {x['fresh_kl']:.3f} J {x['fresh_cost']:.2f} | "
              f"gates {x['gates']}")
    path = HERE / f"tables_{scn.name}.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
