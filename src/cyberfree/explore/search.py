"""Search a design space too large to enumerate: multi-objective evolution over sensor sets.

The genotype is a sensor set (one bit per library comparator); scoring it scores all of
its actuator subsets at once, as the exhaustive sweep does, and every one becomes a stored
design. pymoo's NSGA-II (NSGA-III for more than three fitness objectives) runs through its
ask/tell interface in the driver; each generation is scored on the same Dask engine into
the same ``designs.sqlite``. A sensor set the store already holds is read, not re-scored,
so a killed search resumes by replaying the same generations from its store
(docs/explore.md §8). In a space with a memory axis the bit count is one more decision
variable: the genotype adds the bits of an index into the space's bit counts, and an
individual is one (sensor set, bit count) task (docs/explore.md §12).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..scenario import Scenario
from ..sensors import SensorError
from .front import Front, front_columns, pareto_front
from .score import score_chunk
from .space import DesignSpace
from .store import Store, store_rows

__all__ = ["ALGORITHMS", "SIZE_OBJECTIVES", "search_designs", "set_fitness", "population_size"]

ALGORITHMS = ("nsga2", "nsga3")
#: objectives that measure a design's size: a sensor set's fitness replaces them by its
#: number of sensors, the part of size the genotype decides
SIZE_OBJECTIVES = ("entropy", "regions", "sensors", "parts")
_MUTATION_BITS = 1.5  # expected bits flipped per child


def population_size(space: DesignSpace) -> int:
    """One individual per library comparator (the singletons seed it), at least 8."""
    return max(8, len(space.sensors))


def _memory_genes(space: DesignSpace) -> int:
    """Genes that pick a bit count: the bits of an index into ``space.memory_bits``."""
    return (len(space.memory_bits) - 1).bit_length()


def _decode(space: DesignSpace, x: np.ndarray) -> int:
    """The task key of a genotype: sensor bits, then the bit-count index (past the last
    count: the last)."""
    n = len(space.sensors)
    k = min(_mask(x[n:]), len(space.memory_bits) - 1)
    return space.task_key(_mask(x[:n]), space.memory_bits[k])


def _encode(space: DesignSpace, key: int) -> list[bool]:
    s_mask, bits = space.split_task(key)
    k = space.memory_bits.index(bits)
    return [bool(s_mask >> j & 1) for j in range(len(space.sensors))] + \
        [bool(k >> j & 1) for j in range(_memory_genes(space))]


def set_fitness(values: np.ndarray, n_sensors: int, objectives: Sequence[str]) -> np.ndarray:
    """A sensor set's fitness from its designs' objective values (rows): per objective the
    best of its designs, size objectives replaced by the set's number of sensors (once; with
    memory, the sensors plus the bits, the size the genotype decides)."""
    out = []
    size_done = False
    for j, o in enumerate(objectives):
        if o in SIZE_OBJECTIVES:
            if not size_done:
                out.append(float(n_sensors))
                size_done = True
        else:
            out.append(float(values[:, j].min()))
    if not size_done:
        out.append(float(n_sensors))
    return np.asarray(out)


def check_search(space: DesignSpace, algorithm: str, budget: int | None) -> int:
    """Validate the search options; return the tasks (sensor sets, at one bit count each)
    the budget allows."""
    if algorithm not in ALGORITHMS:
        raise SensorError(f"--search: unknown algorithm {algorithm!r}; choose from "
                          f"{', '.join(ALGORITHMS)}")
    per_set = space.designs_per_task
    generation = population_size(space) * per_set
    if budget is None:
        raise SensorError("--search needs --budget N (designs to store)")
    if budget < generation:
        raise SensorError(f"--budget must cover at least one generation: "
                          f"{population_size(space)} sensor sets x {per_set} designs = "
                          f"{generation} designs; got {budget}")
    return min(budget // per_set, space.n_sensor_sets * len(space.memory_bits))


def _algorithm(name: str, n_var: int, n_obj: int, pop: int, seed: int):
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.algorithms.moo.nsga3 import NSGA3
    from pymoo.core.problem import Problem
    from pymoo.operators.crossover.hux import HalfUniformCrossover
    from pymoo.operators.mutation.bitflip import BitflipMutation
    from pymoo.operators.sampling.rnd import BinaryRandomSampling
    from pymoo.util.ref_dirs import get_reference_directions

    ops = dict(sampling=BinaryRandomSampling(), crossover=HalfUniformCrossover(prob=0.9),
               mutation=BitflipMutation(prob=1.0, prob_var=min(1.0, _MUTATION_BITS / n_var)),
               eliminate_duplicates=True)
    if name == "nsga3" or n_obj > 3:
        dirs = get_reference_directions("energy", n_obj, pop, seed=seed)
        algo = NSGA3(ref_dirs=dirs, pop_size=pop, **ops)
    else:
        algo = NSGA2(pop_size=pop, **ops)
    problem = Problem(n_var=n_var, n_obj=n_obj, xl=0, xu=1, vtype=bool)
    algo.setup(problem, seed=seed, termination=("n_gen", 1 << 30))
    return algo


def _mask(x: np.ndarray) -> int:
    return int(sum(1 << k for k, bit in enumerate(x) if bit))


def search_designs(store: Store, scn: Scenario, space: DesignSpace, objectives: Sequence[str],
                   inputs, get_client, *, algorithm: str, budget: int, seed: int,
                   progress=None) -> tuple[list[dict], int]:
    """Run the search into ``store``; returns the per-generation record (designs visited,
    their ids) and how many designs were scored now (not read from the store)."""
    from pymoo.core.population import Population

    from .engine import run_tasks

    n_sets = check_search(space, algorithm, budget)
    per_set = space.designs_per_task
    n_sensors = len(space.sensors)
    n_var = n_sensors + _memory_genes(space)
    pop = population_size(space)
    rng = np.random.default_rng(seed)
    names = ["id", *front_columns(objectives), "n_sensors", "memory_bits"]
    visited: list[int] = []
    seen: set[int] = set()
    history: list[dict] = []
    scored_now = 0

    def evaluate(masks: list[int]) -> np.ndarray:
        nonlocal scored_now
        done = store.done_sets()
        todo = [m for m in masks if m not in done]
        if todo:
            def stored(task, rows):
                store_rows(store, space, task, rows)
            run_tasks(get_client(), score_chunk, inputs, [(m,) for m in todo], stored)
            scored_now += len(todo) * per_set
        fit = []
        for m in masks:
            s_mask, bits = space.split_task(m)
            lo, hi = space.design_id(s_mask, 0), space.design_id(s_mask + 1, 0)
            cols = store.columns(names, where=f"WHERE id >= {lo} AND id < {hi} "
                                              f"AND memory_bits = {bits}")
            vals = np.column_stack([np.asarray(cols[c], dtype=float)
                                    for c in front_columns(objectives)])
            fit.append(set_fitness(vals, bin(s_mask).count("1") + bits, objectives))
        return np.asarray(fit)

    def record(new: list[int]) -> None:
        ids = np.array([i for m in visited for i in space.task_ids(m)], dtype=np.int64)
        history.append({"generation": len(history), "designs": len(visited) * per_set,
                        "ids": ids, "sets": [space.split_task(m)[0] for m in new],
                        **({"memory_bits": [space.split_task(m)[1] for m in new]}
                           if space.has_memory else {})})
        if progress:
            cols = store.columns(names)
            keep = np.isin(cols["id"], ids)
            vals = np.column_stack([np.asarray(cols[c], dtype=float)[keep]
                                    for c in front_columns(objectives)])
            hv = pareto_front(cols["id"][keep], vals, np.zeros(int(keep.sum())),
                              objectives).hypervolume
            progress("generations", len(visited) * per_set, n_sets * per_set,
                     f"hypervolume {hv:.4f} (of its own front)")

    # generation 0: every singleton (with memory: the k-th at the (k mod count)-th bit
    # count), then random small sets up to the population size
    bit_counts = space.memory_bits
    first = [space.task_key(1 << k, bit_counts[k % len(bit_counts)]) for k in range(n_sensors)]
    while len(first) < min(pop, space.n_sensor_sets * len(bit_counts)):  # a small space
        x = rng.random(n_var) < rng.choice([0.15, 0.3, 0.5])
        if x[:n_sensors].any() and _decode(space, x) not in first:
            first.append(_decode(space, x))
    first = first[:max(pop, n_sensors)][:n_sets]
    X = np.array([_encode(space, m) for m in first])
    F = evaluate(first)
    visited.extend(first)
    seen.update(first)
    record(first)
    algo = _algorithm(algorithm, n_var, F.shape[1], pop, seed)
    popu = Population.new("X", X)
    popu.set("F", F)
    algo.tell(infills=popu)
    while len(visited) < n_sets:
        X = algo.ask().get("X").astype(bool)
        masks = []
        for x in X:  # a child seen before teaches nothing: mutate it until it is new
            for _ in range(4 * n_var):
                m = _decode(space, x)
                if x[:n_sensors].any() and m not in seen and m not in masks:
                    break
                x[rng.integers(n_var)] ^= True
            m = _decode(space, x)
            if x[:n_sensors].any() and m not in seen and m not in masks:
                masks.append(m)
        masks = masks[:n_sets - len(visited)]
        if not masks:
            break  # the space is exhausted around the population
        F = evaluate(masks)
        visited.extend(masks)
        seen.update(masks)
        record(masks)
        off = Population.new("X", np.array([_encode(space, m) for m in masks]))
        off.set("F", F)
        algo.tell(infills=off)
    return history, scored_now


def hypervolume_history(history: list[dict], front: Front) -> list[dict]:
    """Hypervolume of the designs visited after each generation, normalised as the final
    front is (its ideal 0, nadir 1, reference point 1.1), and the sensor sets (masks over
    the library) each generation added (with memory: and their bit counts)."""
    import moocore

    from .front import REFERENCE_POINT

    pos = {int(i): k for k, i in enumerate(front.ids)}
    ref = np.full(len(front.objectives), REFERENCE_POINT)
    out = []
    for h in history:
        rows = np.array([pos[int(i)] for i in h["ids"] if int(i) in pos], dtype=np.int64)
        pts = front.normalise(front.values[rows])
        pts = pts[np.all(pts < REFERENCE_POINT, axis=1)]
        hv = float(moocore.hypervolume(pts, ref=ref)) if len(pts) else 0.0
        out.append({"generation": h["generation"], "designs": h["designs"],
                    "hypervolume": hv, "sensor_sets": [int(m) for m in h["sets"]],
                    **({"memory_bits": h["memory_bits"]} if "memory_bits" in h else {})})
    return out

