"""Score a batch of designs: one projection per sensor set, every actuator subset from it.

Paper Alg. 2 (one pass) per sensor set against the reference policy, with every mode of
the actuator library as a candidate; in a one-pass projection a region's mean cost under a
mode does not depend on the other candidates, so each actuator subset's table is the
argmin over the columns of its own modes (ties to the lowest mode, as
:func:`~cyberfree.synthesis.projection.project` breaks them). The distinct tables of a
sensor set then run on the evaluation starts in one call of the cell model's generated
table-scoring loop (docs/models.md §2), whose scores equal those of
:func:`cyberfree.metrics.evaluate` on the same design, bit for bit (docs/explore.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..metrics import Reference, kl_divergences
from ..policies import RasterPolicy, mode_actuators
from ..scenario import Scenario
from ..sensors import Comparator, sensed_regions, sensor_pairs
from ..simulate import initial_conditions
from ..synthesis.memory_tables import (
    lift,
    mealy_table,
    mealy_vector,
    memory_choices,
    split,
    table_json,
)
from ..synthesis.optimise import (
    EXACT_LIMIT,
    RESTARTS,
    TableMemo,
    TableObjective,
    TableScores,
    optimise_table,
)
from ..synthesis.projection import candidate_modes, projection_costs, stratified_starts
from .space import DesignSpace

__all__ = ["SweepInputs", "ScoredTable", "project_sensor_set", "score_vectors",
           "score_chunk", "rescore_chunk", "entropy_from_counts", "table_scorer",
           "optimise_sensor_set", "TableRun", "TABLE_MODES", "MEMORY_EXACT_LIMIT"]

#: how a sweep fills a design's table: Algorithm 2's projection, or the table optimiser
TABLE_MODES = ("projected", "optimised")
#: most Mealy tables a sweep's memory design enumerates exactly (more: the local search);
#: far below the one-design optimiser's limit, as a sweep optimises thousands of designs
MEMORY_EXACT_LIMIT = 4096


@dataclass(frozen=True, eq=False)
class SweepInputs:
    """Everything a worker needs, shipped once: scenario, space, reference, ideal P, starts."""

    scenario: Scenario
    space: DesignSpace
    reference: RasterPolicy = field(repr=False)
    ideal: Reference = field(repr=False)
    n_eval: int = 0
    seed: int = 0
    failures: bool = False  # also score each design with each of its actuators broken
    tables: str = "projected"  # or "optimised": each design's table by the optimiser
    objective: TableObjective = field(default_factory=TableObjective)
    optimise_ideal: Reference | None = field(default=None, repr=False)  # P on those starts
    search_seed: int = 0  # the local search's seed (mixed with each design's id)
    restarts: int = RESTARTS
    exact_limit: int = EXACT_LIMIT  # memoryless tables enumerated up to this many
    n_optimise: int | None = None  # optimisation starts (None: the scenario's n_optimise)
    memory_exact_limit: int = MEMORY_EXACT_LIMIT  # Mealy tables enumerated up to this many

    @property
    def starts(self) -> np.ndarray:
        return initial_conditions(self.scenario, self.n_eval, self.seed)

    @property
    def optimise_starts(self) -> np.ndarray:
        """The optimiser's own starts (``[seeds] optimise``; ``n_optimise`` of them, by
        default the scenario's ``[montecarlo] n_optimise``)."""
        scn = self.scenario
        n = scn.montecarlo.optimise_starts if self.n_optimise is None else self.n_optimise
        return initial_conditions(scn, n, scn.seeds.optimise_seed)


@dataclass(frozen=True, eq=False)
class ScoredTable:
    """One distinct code → mode table of a sensor set (or a Mealy table, (code, memory) →
    (mode, next memory)), and its closed-loop scores."""

    table: dict
    entropy_nats: float
    kl_nats: float
    mean_cost: float
    mean_cost_se: float
    mean_final_distance: float


def entropy_from_counts(counts: np.ndarray) -> float:
    """Graph entropy (nats) from transition counts listed in (from, to) code order.

    The same expression as :func:`cyberfree.metrics.transition_entropy`, so equal counts in
    equal order give the same float.
    """
    counts = counts[counts > 0]
    p = counts / counts.sum()
    return max(0.0, float(-(p * np.log(p)).sum()))


def _entropy(k: int, pair_keys: np.ndarray, pair_counts: np.ndarray) -> float:
    """Entropy of one table's transitions. Keys ``from · 2^k + to`` sort as
    :func:`~cyberfree.metrics.transition_counts` lists the pairs: by (from, to) code."""
    used = pair_keys >= 0
    order = np.argsort(pair_keys[used], kind="stable")
    return entropy_from_counts(pair_counts[used][order])


def _tables_of(cost: np.ndarray, modes: tuple[int, ...], space: DesignSpace
               ) -> tuple[list[np.ndarray], dict[int, int]]:
    """Distinct per-region mode vectors over the actuator subsets, and subset mask → index."""
    filled = np.where(np.isnan(cost), np.inf, cost)
    col = {m: k for k, m in enumerate(modes)}
    distinct: dict[bytes, int] = {}
    vectors: list[np.ndarray] = []
    which: dict[int, int] = {}
    for a_mask in space.actuator_masks():
        cols = [col[m] for m in space.modes_of(a_mask)]  # ascending: ties to the lowest mode
        best = np.asarray(modes, dtype=np.int64)[cols][np.argmin(filled[:, cols], axis=1)]
        key = best.tobytes()
        if key not in distinct:
            distinct[key] = len(vectors)
            vectors.append(best)
        which[a_mask] = distinct[key]
    return vectors, which


def project_sensor_set(inputs: SweepInputs, sensors: Sequence[Comparator]
                       ) -> tuple[np.ndarray, list[np.ndarray], dict[int, int]]:
    """Paper Alg. 2, one pass, onto ``sensors`` with every mode of the actuator library as
    a candidate.

    Returns the region codes of D, the distinct per-region mode vectors over the space's
    actuator subsets, and actuator mask → vector index.
    """
    scn = inputs.scenario
    modes = candidate_modes(scn, inputs.space.library_modes())
    # the one-pass projection of project(): the same stratified starts and candidate costs
    starts = stratified_starts(scn, sensors, scn.montecarlo.n_projection, scn.seeds.projection)
    codes = np.asarray(sensed_regions(scn, sensors).codes, dtype=np.int64)
    cost, _ = projection_costs(scn, inputs.reference, sensors, modes, starts, codes)
    vectors, which = _tables_of(cost, modes, inputs.space)
    return codes, vectors, which


def score_vectors(inputs: SweepInputs, sensors: Sequence[Comparator], codes: np.ndarray,
                  vectors: Sequence[np.ndarray], starts: np.ndarray | None = None, *,
                  memory_bits: int = 0) -> list[ScoredTable]:
    """Closed-loop scores of region tables (one mode per code of ``codes``) over the
    inputs' evaluation starts, in one compiled call. With ``memory_bits`` b > 0 the vectors
    are Mealy tables (:mod:`cyberfree.synthesis.memory_tables`, R·2^b positions) and each
    :attr:`ScoredTable.table` is (code, memory) → (mode, next memory)."""
    if memory_bits:
        tables = [mealy_table(codes, vec, memory_bits) for vec in vectors]
    else:
        tables = [{int(c): int(m) for c, m in zip(codes, vec, strict=True)} for vec in vectors]
    s = _table_scores(inputs, sensors, codes, vectors, starts, memory_bits, full=True)
    return [ScoredTable(table=table, entropy_nats=float(s["entropy"][t]),
                        kl_nats=float(s["kl"][t]),
                        mean_cost=float(s["cost"][t]), mean_cost_se=float(s["cost_se"][t]),
                        mean_final_distance=float(s["final_distance"][t]))
            for t, table in enumerate(tables)]


def _table_scores(inputs: SweepInputs, sensors: Sequence[Comparator], codes: np.ndarray,
                  vectors: Sequence[np.ndarray], starts: np.ndarray | None, memory_bits: int,
                  *, full: bool) -> dict[str, np.ndarray]:
    """Per table: entropy, KL to the inputs' ideal and mean cost (with ``full`` also the
    standard error and the mean final distance), each computed over all tables at once."""
    starts = inputs.starts if starts is None else starts
    run = TableRun(inputs.scenario, tuple(sensors), codes, starts, memory_bits)
    return run.scores(vectors, inputs.ideal, full=full)


class TableRun:
    """One sensor set's table-scoring call with everything but the tables fixed: the cell
    model's generated loop, its world, the region index and the starts, set up once for
    the many batches a table optimiser scores (docs/explore.md §10)."""

    def __init__(self, scn: Scenario, sensors: tuple[Comparator, ...], codes: np.ndarray,
                 starts: np.ndarray, memory_bits: int = 0):
        from ..code_index import pair_slots, region_index
        from ..noise import noise_of, physical_actuators
        from ..simulate import model_kernels, model_noise

        self.scn, self.k, self.memory_bits = scn, len(sensors), memory_bits
        self.n_nodes = len(codes)
        gx, gy = scn.montecarlo.kl_grid
        (x0, x1), (y0, y1) = scn.bounds
        noise = noise_of(scn)
        par, npar, stride = model_noise(scn)
        acts = mode_actuators(scn)
        gk = model_kernels(scn, acts.shape[1])
        noisy = npar[0] > 0.0 or npar[1] != 0.0
        if memory_bits:
            self._fn = gk.score_memory_noisy if noisy else gk.score_memory_quiet
        else:
            self._fn = gk.score_tables_noisy if noisy else gk.score_tables_quiet
        self._head = (np.ascontiguousarray(starts), np.arange(len(starts), dtype=np.int64),
                      np.uint64(noise.seed), float(npar[0]), bool(npar[1]), stride, scn.steps,
                      scn.dt, scn.dynamics.eps ** 2, par, sensor_pairs(sensors))
        self._index = region_index(codes, self.k)
        self._tail = (np.ascontiguousarray(scn.source_xy),
                      physical_actuators(scn, acts, noise.fail),
                      np.ascontiguousarray(scn.goal_state), np.ascontiguousarray(scn.Q),
                      np.ascontiguousarray(scn.P1),
                      np.array([x0, y0, gx / (x1 - x0), gy / (y1 - y0)]), gx, gy)
        self._slots = pair_slots(self.n_nodes << memory_bits)

    def __call__(self, vectors: Sequence[np.ndarray]):
        """Per table (T of them) its costs (T, n), final states, histogram and transition
        keys and counts; with the noise of the scenario's world, trajectory i drawing its
        noise as start i, as :func:`cyberfree.metrics.evaluate` draws it. Mealy tables run
        in the loop with memory, their transitions over (region, memory) nodes."""
        bits, n_nodes = self.memory_bits, self.n_nodes
        nmem = 1 << bits
        # the last node: codes off D, σ0 (and, with memory, the state kept)
        modes = np.zeros((len(vectors), (n_nodes + 1) * nmem), np.int64)
        if bits:
            mnext = np.tile(np.arange(nmem, dtype=np.int64), (len(vectors), n_nodes + 1))
            for t, vec in enumerate(vectors):
                modes[t, :n_nodes * nmem], mnext[t, :n_nodes * nmem] = split(vec, bits)
            table_args: tuple = (modes, mnext, nmem, bits)
        else:
            for t, vec in enumerate(vectors):
                modes[t, :n_nodes] = vec
            table_args = (modes,)
        while True:  # more distinct transitions than slots (rare): again with 4× as many
            cost, final, hist, pair_keys, pair_counts, full = self._fn(
                *self._head, *table_args, *self._index, self._slots, *self._tail)
            if not full.any():
                return cost, final, hist, pair_keys, pair_counts
            self._slots *= 4

    def entropies(self, pair_keys: np.ndarray, pair_counts: np.ndarray) -> list[float]:
        """Graph entropy (nats) of each table's transitions."""
        return [_entropy(self.k, pair_keys[t], pair_counts[t]) for t in range(len(pair_keys))]

    def scores(self, vectors: Sequence[np.ndarray], ideal: Reference, *, full: bool,
               entropy: bool = True, kl: bool = True) -> dict[str, np.ndarray]:
        """Per table: entropy and KL to ``ideal`` (each NaN when not asked for) and mean
        cost; with ``full`` also the cost's standard error and the mean final distance."""
        cost, final, hist, pair_keys, pair_counts = self(vectors)
        mc = self.scn.montecarlo
        nan = np.full(len(vectors), np.nan)
        out = {"entropy": np.array(self.entropies(pair_keys, pair_counts), dtype=float)
               if entropy else nan,
               "kl": kl_divergences(ideal.histogram, hist, mc.kl_alpha) if kl else nan,
               "cost": cost.mean(axis=1)}
        if full:
            n = cost.shape[1]
            goal = self.scn.goal_state[:2]
            out["cost_se"] = cost.std(axis=1, ddof=1) / np.sqrt(n) if n > 1 else \
                np.zeros(len(cost))
            out["final_distance"] = np.hypot(final[:, :, 0] - goal[0],
                                             final[:, :, 1] - goal[1]).mean(axis=1)
        return out


def table_scorer(inputs: SweepInputs, sensors: Sequence[Comparator], codes: np.ndarray,
                 starts: np.ndarray, ideal: Reference, memory_bits: int = 0, *,
                 entropy: bool = True, kl: bool = True):
    """The table optimiser's scorer: (T, R) mode vectors (or (T, R·2^b) Mealy vectors with
    ``memory_bits`` b) → cost, KL to ``ideal``, entropy over ``starts``, by the sweep's own
    kernels (:class:`TableRun`, set up once). Without ``entropy`` (``kl``) the entropies
    (KLs) are NaN: a sweep's optimiser reads only what its objective needs."""
    run = TableRun(inputs.scenario, tuple(sensors), codes, starts, memory_bits)

    def score(vectors: np.ndarray) -> TableScores:
        s = run.scores(list(vectors), ideal, full=False, entropy=entropy, kl=kl)
        return TableScores(s["cost"], s["kl"], s["entropy"])

    return score


def design_seed(seed: int, design_id: int, memory_bits: int = 0) -> int:
    """The local search's seed for one design: the run's seed mixed with the design's id
    (without a memory axis's bits) and, for b > 0, its bit count, so a design's table does
    not depend on which chunk or worker optimised it, nor on the store's memory axis."""
    key = [int(seed), int(design_id)] + ([int(memory_bits)] if memory_bits else [])
    return int(np.random.SeedSequence(key).generate_state(1)[0])


def optimise_sensor_set(inputs: SweepInputs, s_mask: int, sensors: Sequence[Comparator],
                        codes: np.ndarray, vectors: Sequence[np.ndarray],
                        which: dict[int, int], memory_bits: int = 0):
    """Every actuator subset's table of one sensor set optimised for the inputs' table
    objective on the optimisation starts, from its projected table (with ``memory_bits``
    b > 0: Mealy tables with 2^b states, from the given memoryless tables lifted, seeded
    random tables the restarts; docs/explore.md §12). Tables scored for one subset are
    remembered for the next (a table's score does not depend on the subset).

    Returns the distinct optimised vectors, actuator mask → index, and per index the
    optimisation-start (cost, KL) of that vector.
    """
    space = inputs.space
    ideal = inputs.optimise_ideal
    if ideal is None:
        raise ValueError("optimised tables need inputs.optimise_ideal")
    # the objective J alone needs no KL while searching: the results' KLs come after
    need_kl = inputs.objective.kind != "cost"
    memo = TableMemo(table_scorer(inputs, sensors, codes, inputs.optimise_starts, ideal,
                                  memory_bits, entropy=False, kl=need_kl))
    out: list[np.ndarray] = []
    opt_scores: list[tuple[float, float]] = []
    index: dict[bytes, int] = {}
    new_which: dict[int, int] = {}
    n_act = len(space.actuators)
    for a_mask, t in which.items():
        modes = space.modes_of(a_mask)
        choices: list = [modes] * len(codes)
        start = vectors[t]
        if memory_bits:
            choices, start = memory_choices(choices, memory_bits), lift(start, memory_bits)
        limit = inputs.memory_exact_limit if memory_bits else inputs.exact_limit
        res = optimise_table(memo, choices, start, inputs.objective,
                             seed=design_seed(inputs.search_seed, s_mask << n_act | a_mask,
                                              memory_bits),
                             restarts=inputs.restarts, limit=limit)
        key = res.vector.tobytes()
        if key not in index:
            index[key] = len(out)
            out.append(res.vector)
            opt_scores.append((res.cost, res.kl))
        new_which[a_mask] = index[key]
    if not need_kl and out:
        kls = table_scorer(inputs, sensors, codes, inputs.optimise_starts, ideal, memory_bits,
                           entropy=False)(np.stack(out)).kl
        opt_scores = [(c, float(k)) for (c, _), k in zip(opt_scores, kls, strict=True)]
    return out, new_which, opt_scores


def rescore_chunk(inputs: SweepInputs, items: Sequence[tuple[int, int, Sequence[dict]]]
                  ) -> list[list[ScoredTable]]:
    """Score given tables ``(sensor mask, memory bits, [table, …])`` on the inputs' starts
    (the front's re-scoring on a fresh seed); a table maps code → mode, or with b > 0
    memory bits (code, memory) → (mode, next memory)."""
    starts = inputs.starts
    out = []
    for s_mask, bits, tables in items:
        sensors = inputs.space.sensors_of(s_mask)
        codes = np.array(sorted({c[0] if bits else c for c in tables[0]}), dtype=np.int64)
        vectors = [mealy_vector(codes, t, bits) if bits else
                   np.array([t[int(c)] for c in codes], dtype=np.int64) for t in tables]
        out.append(score_vectors(inputs, sensors, codes, vectors, starts, memory_bits=bits))
    return out


def score_chunk(inputs: SweepInputs, keys: Sequence[int]) -> list[tuple]:
    """Score every design of the given tasks (sensor sets, or in a space with a memory axis
    (sensor set, bit count) keys): rows in the order of the store's
    :data:`~cyberfree.explore.store.ROW_FIELDS`.

    A task with b > 0 memory bits optimises each actuator subset's Mealy table from its
    memoryless optimum lifted (the memoryless table optimised from the projected one, as
    ``--tables optimised`` makes it, whatever the sweep's ``--tables``)."""
    import json

    space = inputs.space
    starts = inputs.starts
    rows = []
    for key in keys:
        s_mask, bits = space.split_task(key)
        sensors = space.sensors_of(s_mask)
        codes, vectors, which = project_sensor_set(inputs, sensors)
        opt: list[tuple[float | None, float | None]] = [(None, None)] * len(vectors)
        if inputs.tables == "optimised" or bits:
            vectors, which, opt = optimise_sensor_set(inputs, s_mask, sensors, codes,
                                                      vectors, which)
        if bits:
            vectors, which, opt = optimise_sensor_set(inputs, s_mask, sensors, codes,
                                                      vectors, which, bits)
        scored = score_vectors(inputs, sensors, codes, vectors, starts, memory_bits=bits)
        broken = _failure_costs(inputs, sensors, codes, vectors, starts, bits) \
            if inputs.failures else None
        names = ",".join(c.name for c in sensors)
        texts = [json.dumps(table_json(s.table, bits) if bits else
                            {str(c): m for c, m in s.table.items()}) for s in scored]
        for a_mask, t in which.items():
            s = scored[t]
            acts = space.actuators_of(a_mask)
            worst = None if broken is None else max(
                broken.get((t, a), s.mean_cost) for a in acts)
            rows.append((space.design_id(s_mask, a_mask, bits), names,
                         ",".join(map(str, acts)), len(sensors), len(acts), len(codes),
                         s.entropy_nats, s.kl_nats, s.mean_cost, s.mean_cost_se,
                         s.mean_final_distance, texts[t], worst, *opt[t], bits))
    return rows


def _failure_costs(inputs: SweepInputs, sensors: Sequence[Comparator], codes: np.ndarray,
                   vectors: Sequence[np.ndarray], starts: np.ndarray, memory_bits: int = 0
                   ) -> dict[tuple[int, int], float]:
    """(table index, actuator) → mean cost with that actuator broken, for every actuator a
    table uses (the actuators of its modes), as the model's world applies a failure
    (``noise.fail``, the model's ``broken_rows``): a broken source of the paper's cell exerts
    no force, a Janus swimmer without torque still runs when told to turn. Each table is
    scored once per actuator its modes use (a Mealy table's modes: its values >> b)."""
    from dataclasses import replace

    from ..noise import noise_of, with_noise

    uses = inputs.space.mode_uses
    scn = inputs.scenario
    fail = noise_of(scn).fail
    out: dict[tuple[int, int], float] = {}
    for a in inputs.space.actuators:
        using = [t for t, vec in enumerate(vectors)
                 if any(a in uses[m] for m in set((vec >> memory_bits).tolist()))]
        if not using:
            continue
        broken = replace(inputs, scenario=with_noise(scn, fail=sorted({*fail, a})))
        scored = score_vectors(broken, sensors, codes, [vectors[t] for t in using], starts,
                               memory_bits=memory_bits)
        out.update({(t, a): s.mean_cost for t, s in zip(using, scored, strict=True)})
    return out
