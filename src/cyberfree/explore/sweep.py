"""The exhaustive sweep: every design of a space scored into a store, then its front.

:func:`explore` is ``cyberfree explore``: validate everything, open (or resume) the store,
score the chunks not yet stored on the engine, rank the front, re-score its members on a
fresh seed, build their hardware, and write ``front.json``, ``explorer.html`` and the
front figure (docs/explore.md).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..interrupt import Interrupted, interrupts_noted
from ..metrics import evaluate, ideal_evaluation, ideal_reference
from ..policies import FixedMode, RasterPolicy
from ..scenario import Scenario
from ..sensors import NAMED_DESIGNS, SensorError, parse_sensors
from ..synthesis.optimise import EXACT_LIMIT, RESTARTS, TableObjective
from .build import build_chunk
from .engine import EngineLost, LazyEngine, run_tasks, worker_timeout
from .front import PARTS, Front, front_columns, locate, pareto_front, parse_objectives
from .score import MEMORY_EXACT_LIMIT, TABLE_MODES, SweepInputs, rescore_chunk, score_chunk
from .space import DesignSpace, design_space
from .store import STORE_FILE, Store, StoreError, store_rows

__all__ = ["ExploreResult", "explore", "front_of_store", "CHUNK_SENSOR_SETS", "FRESH_SEED_OFFSET"]

#: sensor sets per unit of work: big enough to hide the engine's overhead, small enough to
#: spread over workers and to lose little to a kill
CHUNK_SENSOR_SETS = 8
#: the front's re-scoring uses evaluation seed + this offset (fresh starts)
FRESH_SEED_OFFSET = 1
#: front tables per hardware task
_BUILD_CHUNK = 8

#: ``progress(phase, done, total[, note])``
Progress = Callable[..., None]
#: without --search, larger spaces are refused (they take hours; search them instead)
MAX_EXHAUSTIVE = 200_000
#: most sensor sets of an exhaustive sweep: each costs one Algorithm 2 projection (the
#: paper's cell has 1023; a cell whose 15 comparators all read differently has 32,767)
MAX_EXHAUSTIVE_SETS = 4096


@dataclass(frozen=True, eq=False)
class ExploreResult:
    """What a sweep left in its directory, and the ``explore --json`` contract."""

    out: Path
    space: DesignSpace = field(repr=False)
    designs: int
    evaluated: int
    front: Front = field(repr=False)
    groups: list[dict] = field(repr=False)
    named: dict = field(repr=False)
    baselines: dict = field(repr=False)
    seconds: float
    files: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)  # e.g. the search's hypervolume history

    @property
    def hypervolume(self) -> float:
        return self.front.hypervolume

    def summary(self) -> dict:
        return {"designs": self.designs, "evaluated": self.evaluated, "front": self.groups,
                "hypervolume": self.hypervolume, "seconds": self.seconds, **self.extra}


def _policy_hash(policy: RasterPolicy) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(policy.modes, dtype=np.int32).tobytes())
    h.update(np.ascontiguousarray(policy.bounds, dtype=np.float64).tobytes())
    h.update(str(policy.modes.shape).encode())
    return h.hexdigest()[:16]


def _identity(scn: Scenario, space: DesignSpace, reference: RasterPolicy) -> dict:
    mc = scn.montecarlo
    return {**{f"library_{k}": v for k, v in space.identity().items()},
            "scenario_fingerprint": scn.fingerprint, "scenario": scn.name,
            "reference_policy": _policy_hash(reference),
            "seeds": {"eval": scn.seeds.eval, "projection": scn.seeds.projection},
            "n_eval": mc.n_eval, "n_projection": mc.n_projection}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("cyberfree")
    except PackageNotFoundError:
        return "unknown"


def front_of_store(store: Store, objectives: Sequence[str]) -> tuple[Front, dict]:
    """The exact front of every stored design over ``objectives``, and the store's columns."""
    names = ["id", "sensors", "actuators", "n_sensors", "n_actuators", "regions",
             "entropy_nats", "kl_nats", "mean_cost", "mean_cost_se", "mean_final_distance",
             "worst_failure", "memory_bits"]
    cols = store.columns(names)
    cols["worst_failure"] = np.asarray(cols["worst_failure"], dtype=float)  # NULL: not asked
    if "worst_failure" in objectives and np.isnan(cols["worst_failure"]).any():
        raise StoreError(f"{store.path.parent}: some designs of this store were scored "
                         "without worst_failure; give another --out to sweep with it")
    cols[PARTS] = cols["n_sensors"] + cols["n_actuators"] + cols["memory_bits"]
    values = np.column_stack([np.asarray(cols[c], dtype=float)
                              for c in front_columns(objectives)])
    return pareto_front(cols["id"], values, cols[PARTS], objectives), cols


def _named_designs(scn: Scenario, space: DesignSpace) -> dict[str, int | None]:
    """Design id of the paper's low / medium / high with every library actuator (None when
    the space cannot form it); none for a cell other than the paper's (they are its
    designs)."""
    if not scn.cell_model.paper_designs:
        return {}
    index = {c: k for k, c in enumerate(space.sensors)}
    full_a = (1 << len(space.actuators)) - 1
    out: dict[str, int | None] = {}
    for name in NAMED_DESIGNS:
        try:
            sensors = parse_sensors(name, scn)
        except SensorError:
            out[name] = None
            continue
        if any(c not in index for c in sensors) or len(sensors) > space.max_sensors \
                or len(space.actuators) > space.max_actuators:
            out[name] = None
            continue
        out[name] = space.design_id(sum(1 << index[c] for c in sensors), full_a)
    return out


def _slug(label: str) -> str:
    return label.replace("/", "v").replace(",", "-").replace(":", "_")


def explore(scn: Scenario, out: str | Path, *, sensors: str | Sequence[str] | None = None,
            actuators: str | Sequence[int | str] | None = None, max_sensors: int | None = None,
            max_actuators: int | None = None, objectives: str | Sequence[str] | None = None,
            workers: int | None = None, scheduler: str | None = None,
            reference: RasterPolicy | None = None, hardware: bool = True,
            page: bool = True, progress: Progress | None = None, search: str | None = None,
            budget: int | None = None, search_seed: int = 0,
            max_exhaustive: int = MAX_EXHAUSTIVE, tables: str = "projected",
            table_objective: TableObjective | None = None, table_seed: int = 0,
            restarts: int | None = None, exact_limit: int | None = None,
            n_optimise: int | None = None,
            memory_bits: str | int | Sequence[int] | None = None) -> ExploreResult:
    """Score every design of ``scn``'s space into ``out/designs.sqlite`` and rank its front.

    Paper Alg. 2 (one pass) of ``reference`` (default: Algorithm 1's final policy) onto
    every sensor subset, each actuator subset's table scored on the same seeded starts;
    Dask engine (``workers`` local processes, or ``scheduler``); resumable store; exact
    front over ``objectives`` with hypervolume; front re-scored on a fresh seed and its
    hardware built. With ``search`` (``"nsga2"``), sensor sets are searched instead of
    enumerated until ``budget`` designs are stored (:mod:`cyberfree.explore.search`);
    without it a space larger than ``max_exhaustive`` designs or
    :data:`MAX_EXHAUSTIVE_SETS` sensor sets is refused. Everything is
    validated before anything is written.

    A run that stops early says how much the store keeps: the engine gone raises
    :class:`~cyberfree.explore.engine.EngineLost`, Ctrl-C :class:`~cyberfree.interrupt.
    Interrupted`, each with one line that counts the stored designs and says to run the
    same command to resume (docs/explore.md §4.1).

    ``tables="optimised"``: each design's table is the table optimiser's for
    ``table_objective`` (default cost) on the optimisation starts, from its projected table
    (every table scored when they number at most ``exact_limit``, default
    :data:`~cyberfree.synthesis.optimise.EXACT_LIMIT`, else a local search seeded by
    ``table_seed`` and the design's id, ``restarts`` random restarts); it is then scored
    on the evaluation starts as a projected one is (docs/explore.md §10). The store's
    identity records the table mode, the restarts, the limit and the optimisation starts
    (``n_optimise``, default the scenario's ``[montecarlo] n_optimise``).

    ``memory_bits`` (``"0,1,2"``; default 0 alone, today's store): every design exists once
    per bit count; those with b > 0 are Mealy designs whose tables are optimised for
    ``table_objective`` from the lifted memoryless optimum, whatever ``tables`` says
    (docs/explore.md §12). The store's identity records the bit counts.
    """
    t0 = time.perf_counter()
    if tables not in TABLE_MODES:
        raise SensorError(f"--tables must be one of {', '.join(TABLE_MODES)}; got {tables!r}")
    space = design_space(scn, sensors, actuators, max_sensors=max_sensors,
                         max_actuators=max_actuators, memory_bits=memory_bits)
    optimising = tables == "optimised" or any(space.memory_bits)
    if not optimising and table_objective is not None:
        raise SensorError("--table-objective is for --tables optimised or --memory-bits > 0")
    if table_objective is None:
        table_objective = TableObjective()
    restarts = RESTARTS if restarts is None else int(restarts)
    if restarts < 0:
        raise SensorError(f"--restarts must be an integer ≥ 0; got {restarts}")
    if table_seed < 0:
        raise SensorError(f"the table seed must be ≥ 0; got {table_seed}")
    exact_limit = EXACT_LIMIT if exact_limit is None else int(exact_limit)
    if exact_limit < 1:
        raise SensorError(f"--exact-limit must be an integer ≥ 1; got {exact_limit}")
    n_optimise = scn.montecarlo.optimise_starts if n_optimise is None else int(n_optimise)
    if n_optimise < 1:
        raise SensorError(f"--n-optimise must be an integer ≥ 1; got {n_optimise}")
    objs = parse_objectives(objectives)
    planned = space.size
    if search is None:
        if space.size > max_exhaustive:
            raise SensorError(f"the space has {space.size:,} designs, more than --max-exhaustive "
                              f"{max_exhaustive:,}; search it instead (--search nsga2 --budget "
                              "N) or bound it (--max-sensors, --max-actuators)")
        if space.n_sensor_sets > MAX_EXHAUSTIVE_SETS:
            raise SensorError(f"the space has {space.n_sensor_sets:,} sensor sets, each one "
                              f"Algorithm 2 projection, more than {MAX_EXHAUSTIVE_SETS:,}; "
                              "search it instead (--search nsga2 --budget N) or bound it "
                              "(--max-sensors, --sensors)")
    else:
        from .search import check_search

        planned = check_search(space, search, budget) * space.designs_per_task
        if isinstance(search_seed, bool) or not isinstance(search_seed, int | np.integer):
            raise SensorError(f"--search-seed must be an integer; got {search_seed!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SensorError(f"--out {out}: exists and is not a directory")
    if reference is None:
        from ..stages.sensors import default_reference

        reference = default_reference(scn)
    identity = _identity(scn, space, reference)
    table_run = {"tables": tables}
    if optimising:
        table_run |= {**table_objective.identity(), "table_seed": int(table_seed),
                      "table_restarts": restarts, "table_exact_limit": exact_limit,
                      "n_optimise": n_optimise,
                      "seeds_optimise": scn.seeds.optimise_seed}
    identity |= table_run
    if space.has_memory:  # a memoryless store's identity stays as it was
        identity |= {"memory_bits": list(space.memory_bits),
                     "memory_exact_limit": MEMORY_EXACT_LIMIT}
    if workers is not None and workers < 1:
        raise SensorError(f"--workers must be at least 1; got {workers}")
    worker_timeout()  # a bad $CYBERFREE_WORKER_TIMEOUT is refused before the store is made
    # a given scheduler is reached before the store is touched; a local cluster starts
    # only when there is work for it
    with interrupts_noted(), LazyEngine(workers, scheduler) as get_client:
        store = Store.open(out, identity)
        try:
            result = _sweep(store, scn, space, objs, reference, out, get_client,
                            hardware=hardware, page=page, progress=progress, t0=t0,
                            search=search, budget=budget, search_seed=int(search_seed),
                            table_run=table_run, objective=table_objective)
        except EngineLost as err:
            raise EngineLost(f"{err} after {store.count():,} of {planned:,} designs; the "
                             "store keeps them; run the same command to resume") from None
        except KeyboardInterrupt:
            raise Interrupted(f"interrupted after {store.count():,} of {planned:,} designs; "
                              f"the store in {out} keeps them; run the same command to "
                              "resume") from None
        finally:
            store.close()
    return result


def _sweep(store: Store, scn: Scenario, space: DesignSpace, objs: Sequence[str],
           reference: RasterPolicy, out: Path, get_client, *, hardware: bool, page: bool,
           progress: Progress | None, t0: float, search: str | None = None,
           budget: int | None = None, search_seed: int = 0, table_run: dict | None = None,
           objective: TableObjective | None = None) -> ExploreResult:
    store.set_run({"version": _version(), "scenario_toml": scn.to_toml()})
    table_run = table_run or {"tables": "projected"}
    _save_inputs(out, scn, reference)
    # failures are scored when asked, and on a store that holds them (so every row does)
    failures = "worst_failure" in objs or store.conn.execute(
        "SELECT 1 FROM designs WHERE worst_failure IS NOT NULL LIMIT 1").fetchone() is not None
    inputs = SweepInputs(scn, space, reference, ideal_reference(scn, "mpc"),
                         scn.montecarlo.n_eval, scn.seeds.eval, failures=failures)
    if "n_optimise" in table_run:  # optimised tables, or memory designs
        inputs = replace(inputs, tables=table_run["tables"],
                         objective=objective or TableObjective(),
                         optimise_ideal=ideal_reference(scn, "mpc",
                                                        n=table_run["n_optimise"],
                                                        seed=table_run["seeds_optimise"]),
                         search_seed=table_run["table_seed"],
                         restarts=table_run["table_restarts"],
                         exact_limit=table_run["table_exact_limit"],
                         n_optimise=table_run["n_optimise"])
    if search is not None:
        return _search(store, scn, space, objs, inputs, out, get_client, hardware=hardware,
                       page=page, progress=progress, t0=t0, algorithm=search, budget=budget,
                       seed=search_seed)
    finished = store.done_sets()
    pending = [k for k in space.task_keys() if k not in finished]
    chunks = [tuple(pending[k:k + CHUNK_SENSOR_SETS])
              for k in range(0, len(pending), CHUNK_SENSOR_SETS)]
    done, total = store.count(), space.size
    if progress:
        progress("designs", done, total)

    def stored(masks, rows):
        nonlocal done
        store_rows(store, space, masks, rows)
        done += len(rows)
        if progress:
            progress("designs", done, total)

    if chunks:
        run_tasks(get_client(), score_chunk, inputs, chunks, stored)
    evaluated = done - (total - len(pending) * space.designs_per_task)
    return finish(store, scn, space, objs, inputs, out, get_client, evaluated=evaluated,
                  hardware=hardware, page=page, progress=progress, t0=t0)


def _search(store: Store, scn: Scenario, space: DesignSpace, objs: Sequence[str],
            inputs: SweepInputs, out: Path, get_client, *, hardware: bool, page: bool,
            progress: Progress | None, t0: float, algorithm: str, budget: int, seed: int
            ) -> ExploreResult:
    from .search import hypervolume_history, search_designs

    history, scored = search_designs(store, scn, space, objs, inputs, get_client,
                                     algorithm=algorithm, budget=budget, seed=seed,
                                     progress=progress)

    def extra(front: Front) -> dict:
        return {"search": {"algorithm": algorithm, "budget": budget, "seed": seed,
                           "generations": len(history),
                           "visited": history[-1]["designs"] if history else 0},
                "hypervolume_history": hypervolume_history(history, front)}

    return finish(store, scn, space, objs, inputs, out, get_client, evaluated=scored,
                  hardware=hardware, page=page, progress=progress, t0=t0, extra=extra)


def finish(store: Store, scn: Scenario, space: DesignSpace, objs: Sequence[str],
           inputs: SweepInputs, out: Path, get_client, *, evaluated: int, hardware: bool,
           page: bool, progress: Progress | None, t0: float,
           extra: Callable[[Front], dict] | None = None) -> ExploreResult:
    """Rank the front of every stored design; re-score and build it; write the reports.

    ``extra(front)`` adds keys to ``front.json``, the run record and the ``--json`` summary
    (the search's hypervolume history, which needs the final front's normalisation).
    """
    front, cols = front_of_store(store, objs)
    _finish_front(store, front, cols, space, scn, inputs, get_client, hardware=hardware,
                  out=out, progress=progress)
    return _report(store, scn, space, objs, front, cols, out, evaluated,
                   time.perf_counter() - t0, page=page, more_keys=extra)


def _save_inputs(out: Path, scn: Scenario, reference: RasterPolicy) -> None:
    """The scenario and reference a store was made with, beside it (for ``export``)."""
    from ..io import write_text

    if not (out / "reference.npz").is_file():
        reference.save(out / "reference.npz")
    if not (out / "scenario.toml").is_file():
        write_text(out / "scenario.toml", scn.to_toml())


def _finish_front(store: Store, front: Front, cols: dict, space: DesignSpace, scn: Scenario,
                  inputs: SweepInputs, get_client, *, hardware: bool, out: Path,
                  progress: Progress | None) -> None:
    """Mark the front; re-score its tables on a fresh seed and build their hardware, each
    distinct (sensor set, table) once, skipping what an earlier run already stored."""
    ids = cols["id"]
    on_ids = ids[front.on_front]
    store.set_columns({"on_front": [(1, int(i)) for i in on_ids]}, reset=["on_front"])
    extra = store.columns(["id", "table_json", "fresh_mean_cost", "gates", "nor_gates"],
                          where="WHERE on_front = 1")
    by_table: dict[tuple[int, int, str], list[int]] = {}
    for i, text in zip(extra["id"], extra["table_json"], strict=True):
        key = (space.split_id(int(i))[0], space.bits_of(int(i)), str(text))
        by_table.setdefault(key, []).append(int(i))
    need_fresh = {key for key, members in by_table.items()
                  if any(extra["fresh_mean_cost"][np.searchsorted(extra["id"], m)] is None
                         for m in members)}
    need_hw = {key for key, members in by_table.items() if hardware
               and any(extra[c][np.searchsorted(extra["id"], m)] is None
                       for m in members for c in ("gates", "nor_gates"))}
    if need_fresh:
        fresh_seed = scn.seeds.eval + FRESH_SEED_OFFSET
        fresh = SweepInputs(scn, space, inputs.reference,
                            ideal_reference(scn, "mpc", seed=fresh_seed), inputs.n_eval,
                            fresh_seed)
        per_set: dict[tuple[int, int], list[str]] = {}
        for s_mask, bits, text in sorted(need_fresh):
            per_set.setdefault((s_mask, bits), []).append(text)
        items = [(s, b, [table_of(t, b) for t in texts]) for (s, b), texts in per_set.items()]
        batches = [items[k:k + CHUNK_SENSOR_SETS] for k in range(0, len(items), CHUNK_SENSOR_SETS)]
        updates: dict[str, list] = {"fresh_mean_cost": [], "fresh_kl_nats": [],
                                    "fresh_entropy_nats": [], "fresh_mean_final_distance": []}
        finished = 0

        def rescored(batch, results):
            nonlocal finished
            for (s_mask, bits, _), scored in zip(batch, results, strict=True):
                for text, sc in zip(per_set[(s_mask, bits)], scored, strict=True):
                    for i in by_table[(s_mask, bits, text)]:
                        updates["fresh_mean_cost"].append((sc.mean_cost, i))
                        updates["fresh_kl_nats"].append((sc.kl_nats, i))
                        updates["fresh_entropy_nats"].append((sc.entropy_nats, i))
                        updates["fresh_mean_final_distance"].append((sc.mean_final_distance, i))
            finished += len(batch)
            if progress:
                progress("fresh seed", finished, len(items))

        run_tasks(get_client(), _rescore_item, fresh, batches, rescored)
        store.set_columns(updates)
    if need_hw:
        keys = sorted(need_hw)
        items = [(s, b, table_of(t, b)) for s, b, t in keys]
        batches = [list(range(k, min(k + _BUILD_CHUNK, len(items))))
                   for k in range(0, len(items), _BUILD_CHUNK)]
        counts: dict[str, list[tuple]] = {"gates": [], "nor_gates": [], "logic_depth": [],
                                          "flip_flops": []}
        places: list[tuple] = []
        built = 0

        def stored_hw(batch, results):
            nonlocal built
            for k, res in zip(batch, results, strict=True):
                members = by_table[keys[k]]
                label = space.label(min(members, key=lambda i: (_parts(space, i), i)))
                place = f"hardware/{_slug(label)}"
                _write_hardware(out / place, label, res)
                for col, values in counts.items():
                    values.extend((res.get(col), i) for i in members)
                places.extend((place, i) for i in members)
            built += len(batch)
            if progress:
                progress("hardware", built, len(items))

        run_tasks(get_client(), _build_item, (inputs, items), batches, stored_hw)
        store.set_columns({**counts, "hardware": places})


def _parts(space: DesignSpace, design_id: int) -> int:
    """Sensors + actuators + flip-flops (one per memory bit) of a design."""
    s, a = space.split_id(design_id)
    return bin(s).count("1") + bin(a).count("1") + space.bits_of(design_id)


def table_of(text: str, memory_bits: int) -> dict:
    """A stored ``table_json``: code → mode, or with b > 0 memory bits (code, memory) →
    (mode, next memory)."""
    from ..synthesis.memory_tables import table_from_json

    doc = json.loads(text)
    if memory_bits:
        return table_from_json(doc, memory_bits)
    return {int(c): int(m) for c, m in doc.items()}


def _rescore_item(inputs: SweepInputs, batch):
    return rescore_chunk(inputs, batch)


def _build_item(shared, batch: list[int]):
    inputs, items = shared
    return build_chunk(inputs, [items[k] for k in batch])


def _write_hardware(directory: Path, label: str, res: dict) -> None:
    from ..io import write_json, write_text

    if res.get("verilog"):
        write_text(directory / "cell_logic.v", res["verilog"])
        write_text(directory / "cell_logic_case.v", res["verilog_case"])
        write_text(directory / "cell_logic_tb.v", res["testbench"])
        write_json(directory / "fabrication.json", res["fabrication"])
    write_json(directory / "hardware.json",
               {"design": label, "gates": res["gates"], "nor_gates": res["nor_gates"],
                "logic_depth": res["logic_depth"], "testbench_passed": res["bench_passed"],
                **({"memory_bits": res["memory_bits"], "flip_flops": res.get("flip_flops")}
                   if res.get("memory_bits") else {}),
                "logic": res["logic"], "literals": res["literals"], "terms": res["terms"],
                **({"not_built": res["not_built"]} if "not_built" in res else {})})


def _report(store: Store, scn: Scenario, space: DesignSpace, objs: Sequence[str], front: Front,
            cols: dict, out: Path, evaluated: int, seconds: float, *, page: bool,
            more_keys: Callable[[Front], dict] | None = None) -> ExploreResult:
    """Front groups, named designs and baselines into front.json, the page and the figure."""
    from ..io import write_json

    ids = cols["id"]
    extra = store.columns(["id", "gates", "nor_gates", "logic_depth", "flip_flops", "hardware",
                           "table_json", "fresh_mean_cost",
                           "fresh_kl_nats", "fresh_entropy_nats", "fresh_mean_final_distance"],
                          where="WHERE on_front = 1")
    pos = {int(i): k for k, i in enumerate(extra["id"])}
    front_rows = {}
    for i, k in pos.items():
        bits = space.bits_of(i)
        table = table_of(extra["table_json"][k], bits)
        front_rows[i] = {
            # the regions' modes (with memory: at memory state 0, where every run starts)
            "table": {c: v[0] for (c, m), v in table.items() if m == 0} if bits else table,
            **({"memory_table": json.loads(extra["table_json"][k])} if bits else {}),
            "hardware": extra["hardware"][k],
            **{c: None if extra[c][k] is None else int(extra[c][k])
               for c in ("gates", "nor_gates", "logic_depth", "flip_flops")},
            "fresh": {"mean_cost": _num(extra["fresh_mean_cost"][k]),
                      "kl_nats": _num(extra["fresh_kl_nats"][k]),
                      "entropy_nats": _num(extra["fresh_entropy_nats"][k]),
                      "mean_final_distance": _num(extra["fresh_mean_final_distance"][k])}}
    groups = []
    for members in front.groups:
        first = members[0]
        rec = front_rows[int(ids[first])]
        groups.append({
            "scores": {o: _num(front.values[first, j]) for j, o in enumerate(objs)},
            "metrics": _metrics(cols, first), "fresh": rec["fresh"], "gates": rec["gates"],
            "nor_gates": rec["nor_gates"], "logic_depth": rec["logic_depth"],
            "flip_flops": rec["flip_flops"], "hardware": rec["hardware"],
            "designs": [space.label(int(ids[m])) for m in members]})
    named = {}
    index = {int(i): k for k, i in enumerate(ids)}
    for name, did in _named_designs(scn, space).items():
        if did is None or did not in index:
            named[name] = None
            continue
        k = index[did]
        named[name] = {"design": space.label(did), "metrics": _metrics(cols, k),
                       **locate(front, front.values[k])}
    baselines = _baselines(scn)
    norm = {"objectives": list(objs), "ideal": front.ideal.tolist(),
            "nadir": front.nadir.tolist(), "reference_point": [1.1] * len(objs)}
    store.set_run({"front_normalisation": norm, "hypervolume": front.hypervolume,
                   "objectives": list(objs), "front_groups": len(groups),
                   "front_designs": int(front.on_front.sum())})
    files = {"store": out / STORE_FILE}
    more = more_keys(front) if more_keys is not None else {}
    store.set_run(more)
    files["front"] = write_json(out / "front.json", {
        "objectives": list(objs), "designs": int(len(ids)),
        "front_designs": int(front.on_front.sum()), "hypervolume": front.hypervolume,
        "normalisation": norm, "fresh_seed": scn.seeds.eval + FRESH_SEED_OFFSET,
        **store.table_record(),
        "named": named, "baselines": baselines, **more, "groups": groups})
    if page:
        from ..figures.explore import front_figure
        from ..figures.writer import save_figure
        from .page import write_page

        fig = front_figure(cols, front, named, baselines)
        for p in save_figure(fig, out / "front", formats=("png",)):
            files[f"figure_{p.suffix[1:]}"] = p
        files["page"] = write_page(out / "explorer.html", scn, space, cols, front, groups,
                                   named, baselines, front_rows, store_dir=out)
    return ExploreResult(out=out, space=space, designs=len(ids), evaluated=evaluated,
                         front=front, groups=groups, named=named, baselines=baselines,
                         seconds=seconds, files=files, extra=more)


def _num(v: Any) -> float | None:
    return None if v is None else float(v)


def _metrics(cols: dict, k: int) -> dict:
    return {"sensors": str(cols["sensors"][k]), "actuators": str(cols["actuators"][k]),
            "n_sensors": int(cols["n_sensors"][k]), "n_actuators": int(cols["n_actuators"][k]),
            "regions": int(cols["regions"][k]), "memory_bits": int(cols["memory_bits"][k]),
            "entropy_nats": float(cols["entropy_nats"][k]),
            "kl_nats": float(cols["kl_nats"][k]), "mean_cost": float(cols["mean_cost"][k]),
            "mean_cost_se": float(cols["mean_cost_se"][k]),
            "mean_final_distance": float(cols["mean_final_distance"][k])}


def _baselines(scn: Scenario) -> dict:
    """σ0 and the discrete MPC on the same starts (the MPC has no FSM: no h)."""
    zero = evaluate(scn, FixedMode(0), name="σ0", reference="mpc")
    mpc = ideal_evaluation(scn, "mpc")
    return {"sigma0": {"entropy_nats": 0.0, "kl_nats": zero.kl_nats,
                       "mean_cost": zero.mean_cost,
                       "mean_final_distance": zero.mean_final_distance,
                       "n_sensors": 0, "n_actuators": 0, "regions": 1},
            "mpc": {"entropy_nats": None, "kl_nats": 0.0, "mean_cost": mpc.mean_cost,
                    "mean_final_distance": mpc.mean_final_distance, "n_sensors": None,
                    "n_actuators": len(scn.cell_model.actuator_labels(scn)), "regions": None}}
