"""Closed-loop table optimisation: the region → mode table that minimises a table objective.

Algorithm 2 fills a design's table by projecting a reference policy, a heuristic; here the
table itself is the variable and its closed-loop rollouts are the judge (docs/method.md
§17). A *table objective* is the mean cost J, the K-L divergence to the
ideal controller, or J + λ·KL. The search works on any batch scorer (many tables per
compiled call, :func:`cyberfree.explore.score.score_vectors` for a sweep): exact, every
table scored, when the tables number at most :data:`EXACT_LIMIT`; else a seeded steepest
descent over single-region changes with random restarts, started from the projected
table. :func:`table_front` gives the Pareto set of a design's tables over (cost, KL):
exact where enumerable, else pymoo's NSGA-II over tables.

Ties (tables with equal objective, e.g. differing only in regions no start reaches) go to
the table with the fewest regions changed from the projected one, then the lowest index,
so a region no rollout visits keeps its projected mode and the result depends on nothing
but the scores and the seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TABLE_OBJECTIVES", "EXACT_LIMIT", "BATCH_TABLES", "RESTARTS", "TableObjective",
           "TableScores", "Scorer", "TableMemo", "OptimiseError", "OptimisedTable", "TableFront",
           "table_objective", "table_count", "all_tables", "optimise_table",
           "exact_optimum", "local_search", "table_front"]

#: the objectives a table can be optimised for
TABLE_OBJECTIVES = ("cost", "kl", "cost+kl")
#: most tables the exact optimiser scores (7^5 = 16,807 fit; 7^6 = 117,649 do not)
EXACT_LIMIT = 100_000
#: tables per call of the scorer (one compiled call each)
BATCH_TABLES = 1024
#: random restarts of the local search after the descent from the projected table
RESTARTS = 3
#: NSGA-II over tables: population and generations of a non-enumerable design's front
FRONT_POPULATION = 48
FRONT_GENERATIONS = 30


class OptimiseError(ValueError):
    """A table objective, weight or search option that breaks a rule."""


@dataclass(frozen=True)
class TableObjective:
    """What a table minimises: ``cost`` (J), ``kl`` (KL to the ideal) or ``cost+kl``
    (J + weight · KL)."""

    kind: str = "cost"
    weight: float = 0.0

    def value(self, cost: np.ndarray, kl: np.ndarray) -> np.ndarray:
        cost, kl = np.asarray(cost, dtype=float), np.asarray(kl, dtype=float)
        if self.kind == "cost":
            return cost
        if self.kind == "kl":
            return kl
        return cost + self.weight * kl

    def identity(self) -> dict:
        """The store's record of it (the weight only where it counts)."""
        return {"table_objective": self.kind,
                "table_weight": self.weight if self.kind == "cost+kl" else None}

    @property
    def label(self) -> str:
        return f"cost+{self.weight:g}·kl" if self.kind == "cost+kl" else self.kind


def table_objective(kind: str | None = "cost", weight: float | None = None) -> TableObjective:
    """A validated table objective; :class:`OptimiseError` names the rule broken."""
    kind = "cost" if kind is None else str(kind).strip()
    if kind not in TABLE_OBJECTIVES:
        raise OptimiseError(f"--table-objective must be one of {', '.join(TABLE_OBJECTIVES)}; "
                            f"got {kind!r}")
    if weight is not None and kind != "cost+kl":
        raise OptimiseError(f"--weight is only for --table-objective cost+kl; got it with "
                            f"{kind!r}")
    if kind == "cost+kl":
        if weight is None:
            raise OptimiseError("--table-objective cost+kl needs --weight λ (a number ≥ 0)")
        if not np.isfinite(weight) or weight < 0:
            raise OptimiseError(f"--weight must be a finite number ≥ 0; got {weight}")
        return TableObjective(kind, float(weight))
    return TableObjective(kind)


@dataclass(frozen=True, eq=False)
class TableScores:
    """Closed-loop scores of a batch of tables, one entry per table."""

    cost: np.ndarray
    kl: np.ndarray
    entropy: np.ndarray

    @staticmethod
    def concat(parts: Sequence[TableScores]) -> TableScores:
        return TableScores(*(np.concatenate([getattr(p, k) for p in parts]) if parts
                             else np.zeros(0) for k in ("cost", "kl", "entropy")))


#: (T, R) int64 mode vectors → their scores
Scorer = Callable[[np.ndarray], TableScores]


@dataclass(frozen=True, eq=False)
class OptimisedTable:
    """The best table found: its mode vector, scores on the optimisation starts, how."""

    vector: np.ndarray
    value: float
    cost: float
    kl: float
    entropy: float
    exact: bool
    tables_scored: int
    changed_regions: int
    objective: TableObjective
    seed: int | None = None
    restarts: int = 0
    #: the local optimum reached from each origin (the start, then each restart); the
    #: exact optimum alone when enumerated
    candidates: tuple[np.ndarray, ...] = ()

    def record(self) -> dict:
        return {"objective": self.objective.kind, "weight": self.objective.weight,
                "method": "exact" if self.exact else "local_search",
                "value": self.value, "mean_cost": self.cost, "kl_nats": self.kl,
                "entropy_nats": self.entropy, "tables_scored": self.tables_scored,
                "changed_regions": self.changed_regions, "seed": self.seed,
                "restarts": self.restarts}


def _choices(choices: Sequence[Sequence[int]]) -> list[np.ndarray]:
    out = [np.asarray(sorted(set(int(m) for m in c)), dtype=np.int64) for c in choices]
    if any(len(c) == 0 for c in out):
        raise OptimiseError("every region needs at least one candidate mode")
    return out


def table_count(choices: Sequence[Sequence[int]]) -> int:
    """How many tables there are: the product of the regions' candidate counts."""
    n = 1
    for c in choices:
        n *= len(set(c))
    return n


def all_tables(choices: Sequence[Sequence[int]], lo: int = 0, hi: int | None = None
               ) -> np.ndarray:
    """Tables ``lo .. hi-1`` of the mixed-radix enumeration (region 0 varies fastest)."""
    ch = _choices(choices)
    hi = table_count(ch) if hi is None else hi
    idx = np.arange(lo, hi, dtype=np.int64)
    out = np.empty((len(idx), len(ch)), np.int64)
    for r, c in enumerate(ch):
        out[:, r] = c[idx % len(c)]
        idx //= len(c)
    return out


def _score_batched(scorer: Scorer, tables: np.ndarray) -> TableScores:
    return TableScores.concat([scorer(tables[k:k + BATCH_TABLES])
                               for k in range(0, len(tables), BATCH_TABLES)])


def _pick(values: np.ndarray, tables: np.ndarray, start: np.ndarray) -> int:
    """Index of the least value; ties to fewest regions changed from ``start``, then first."""
    best = values.min()
    tied = np.flatnonzero(values == best)
    changed = (tables[tied] != start[None, :]).sum(axis=1)
    return int(tied[np.argmin(changed)])


def _scored_all(scorer: Scorer, choices: list[np.ndarray]) -> tuple[np.ndarray, TableScores]:
    tables = np.empty((0, len(choices)), np.int64)
    parts = []
    n = table_count(choices)
    chunks = []
    for lo in range(0, n, BATCH_TABLES):
        t = all_tables(choices, lo, min(n, lo + BATCH_TABLES))
        chunks.append(t)
        parts.append(scorer(t))
    if chunks:
        tables = np.concatenate(chunks)
    return tables, TableScores.concat(parts)


def exact_optimum(scorer: Scorer, choices: Sequence[Sequence[int]], start: np.ndarray,
                  objective: TableObjective, *, limit: int = EXACT_LIMIT) -> OptimisedTable:
    """Every table scored (at most ``limit``); the best by ``objective``."""
    ch = _choices(choices)
    n = table_count(ch)
    if n > limit:
        raise OptimiseError(f"--exact: this design has {n:,} tables, more than the exact "
                            f"optimiser's limit of {limit:,}; leave --exact out to search")
    start = np.asarray(start, dtype=np.int64)
    tables, s = _scored_all(scorer, ch)
    k = _pick(objective.value(s.cost, s.kl), tables, start)
    return _result(tables[k], s, k, objective, exact=True, scored=n, start=start,
                   candidates=(tables[k].copy(),))


def _result(vector, s: TableScores, k: int, objective, *, exact, scored, start, seed=None,
            restarts=0, candidates=()) -> OptimisedTable:
    return OptimisedTable(vector=np.array(vector, dtype=np.int64), candidates=candidates,
                          value=float(objective.value(s.cost[k], s.kl[k])),
                          cost=float(s.cost[k]), kl=float(s.kl[k]),
                          entropy=float(s.entropy[k]), exact=exact, tables_scored=scored,
                          changed_regions=int((np.asarray(vector) != start).sum()),
                          objective=objective, seed=seed, restarts=restarts)


class TableMemo:
    """Scores of every table seen, so a revisit costs nothing."""

    def __init__(self, scorer: Scorer):
        self.scorer = scorer
        self.seen: dict[bytes, tuple[float, float, float]] = {}

    def __call__(self, tables: np.ndarray) -> TableScores:
        keys = [t.tobytes() for t in tables]
        new = [k for k, key in enumerate(keys) if key not in self.seen]
        uniq: dict[bytes, int] = {}
        for k in new:
            uniq.setdefault(keys[k], k)
        if uniq:
            rows = np.array([tables[k] for k in uniq.values()], dtype=np.int64)
            s = _score_batched(self.scorer, rows)
            for j, key in enumerate(uniq):
                self.seen[key] = (float(s.cost[j]), float(s.kl[j]), float(s.entropy[j]))
        vals = np.array([self.seen[key] for key in keys], dtype=float).reshape(-1, 3)
        return TableScores(vals[:, 0], vals[:, 1], vals[:, 2])


def _neighbours(vector: np.ndarray, choices: list[np.ndarray]) -> np.ndarray:
    """Every table one region away from ``vector``, region by region, modes ascending."""
    rows = []
    for r, c in enumerate(choices):
        for m in c:
            if m != vector[r]:
                v = vector.copy()
                v[r] = m
                rows.append(v)
    return np.array(rows, dtype=np.int64).reshape(-1, len(vector))


def local_search(scorer: Scorer, choices: Sequence[Sequence[int]], start: np.ndarray,
                 objective: TableObjective, *, seed: int = 0, restarts: int = RESTARTS,
                 max_steps: int = 1000) -> OptimisedTable:
    """Steepest descent over single-region changes from ``start`` (the projected table),
    then from ``restarts`` random tables drawn from ``seed``; the best local optimum.

    Every step scores the whole neighbourhood (regions × other modes) in one batch and moves
    to its best table if strictly better; ties as :func:`exact_optimum` breaks them.
    """
    ch = _choices(choices)
    start = np.asarray(start, dtype=np.int64)
    memo = TableMemo(scorer)
    rng = np.random.default_rng(seed)
    origins = [start] + [np.array([c[rng.integers(len(c))] for c in ch], dtype=np.int64)
                         for _ in range(restarts)]
    best_v, best_s = None, None
    reached = []
    for origin in origins:
        v = origin.copy()
        s = memo(v[None, :])
        val = float(objective.value(s.cost, s.kl)[0])
        for _ in range(max_steps):
            nb = _neighbours(v, ch)
            if len(nb) == 0:
                break
            ns = memo(nb)
            nval = objective.value(ns.cost, ns.kl)
            k = _pick(nval, nb, start)
            if not nval[k] < val:
                break
            v, val = nb[k], float(nval[k])
        s = memo(v[None, :])
        reached.append(v.copy())
        if best_v is None or _better(val, v, best_s, best_v, objective, start):
            best_v, best_s = v, s
    return _result(best_v, best_s, 0, objective, exact=False, scored=len(memo.seen),
                   start=start, seed=seed, restarts=restarts, candidates=tuple(reached))


def _better(val: float, v: np.ndarray, best_s: TableScores, best_v: np.ndarray,
            objective: TableObjective, start: np.ndarray) -> bool:
    old = float(objective.value(best_s.cost, best_s.kl)[0])
    if val != old:
        return val < old
    return int((v != start).sum()) < int((best_v != start).sum())


def optimise_table(scorer: Scorer, choices: Sequence[Sequence[int]], start: np.ndarray,
                   objective: TableObjective, *, seed: int = 0, exact: bool | None = None,
                   limit: int = EXACT_LIMIT, restarts: int = RESTARTS) -> OptimisedTable:
    """The best table for ``objective``: exact when the tables number at most ``limit``
    (``exact=True`` insists, refused beyond it; ``False`` always searches), else
    :func:`local_search` from ``start``."""
    n = table_count(choices)
    if exact or (exact is None and n <= limit):
        return exact_optimum(scorer, choices, start, objective, limit=limit)
    return local_search(scorer, choices, start, objective, seed=seed, restarts=restarts)


@dataclass(frozen=True, eq=False)
class TableFront:
    """The Pareto set of a design's tables over (cost, KL), cost ascending."""

    tables: np.ndarray  # (F, R) mode vectors
    scores: TableScores
    exact: bool
    tables_scored: int
    extra: dict = field(default_factory=dict)


def _nondominated(cost: np.ndarray, kl: np.ndarray, tables: np.ndarray, start: np.ndarray
                  ) -> np.ndarray:
    """Indices of the non-dominated (cost, KL) points, one table per point (fewest changes
    from ``start``), cost ascending."""
    import moocore

    pts = np.column_stack([cost, kl])
    on = np.flatnonzero(moocore.is_nondominated(pts, keep_weakly=True))
    keep: dict[tuple[float, float], int] = {}
    for i in on:
        key = (float(cost[i]), float(kl[i]))
        j = keep.get(key)
        if j is None or (tables[i] != start).sum() < (tables[j] != start).sum():
            keep[key] = int(i)
    return np.array(sorted(keep.values(), key=lambda i: (cost[i], kl[i])), dtype=np.int64)


def table_front(scorer: Scorer, choices: Sequence[Sequence[int]], start: np.ndarray, *,
                seed: int = 0, limit: int = EXACT_LIMIT, seeds: Sequence[np.ndarray] = (),
                population: int = FRONT_POPULATION, generations: int = FRONT_GENERATIONS
                ) -> TableFront:
    """The (cost, KL) Pareto set of the design's tables: every table scored when they
    number at most ``limit``, else NSGA-II over tables (integer genes, one per region,
    ``start`` and ``seeds`` in its first population; seeded)."""
    ch = _choices(choices)
    start = np.asarray(start, dtype=np.int64)
    if table_count(ch) <= limit:
        tables, s = _scored_all(scorer, ch)
        idx = _nondominated(s.cost, s.kl, tables, start)
        return TableFront(tables[idx], TableScores(s.cost[idx], s.kl[idx], s.entropy[idx]),
                          True, len(tables))
    memo = TableMemo(scorer)
    _nsga2_tables(memo, ch, [start, *seeds], seed=seed, population=population,
                  generations=generations)
    tables = np.array([np.frombuffer(k, dtype=np.int64) for k in memo.seen])
    vals = np.array(list(memo.seen.values()))
    idx = _nondominated(vals[:, 0], vals[:, 1], tables, start)
    return TableFront(tables[idx], TableScores(vals[idx, 0], vals[idx, 1], vals[idx, 2]),
                      False, len(tables), {"population": population,
                                           "generations": generations, "seed": seed})


def _nsga2_tables(memo: TableMemo, ch: list[np.ndarray], seeds: Sequence[np.ndarray], *,
                  seed: int, population: int, generations: int) -> None:
    """pymoo's NSGA-II on gene r = the index of region r's mode among its candidates."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.operators.repair.rounding import RoundingRepair
    from pymoo.optimize import minimize

    n = len(ch)
    upper = np.array([len(c) - 1 for c in ch], dtype=float)

    def decode(x: np.ndarray) -> np.ndarray:
        g = np.clip(np.rint(x), 0, upper).astype(np.int64)
        return np.column_stack([ch[r][g[:, r]] for r in range(n)])

    class _Tables(Problem):
        def __init__(self):
            super().__init__(n_var=n, n_obj=2, xl=np.zeros(n), xu=np.maximum(upper, 1e-9),
                             vtype=int)

        def _evaluate(self, x, out, *args, **kwargs):
            s = memo(decode(np.atleast_2d(x)))
            out["F"] = np.column_stack([s.cost, s.kl])

    rng = np.random.default_rng(seed)
    first = [np.array([int(np.searchsorted(ch[r], v[r])) for r in range(n)], dtype=float)
             for v in seeds]
    while len(first) < population:
        first.append(np.array([rng.integers(len(c)) for c in ch], dtype=float))
    algo = NSGA2(pop_size=population, sampling=np.array(first[:population]),
                 crossover=SBX(prob=0.9, eta=3.0, vtype=float, repair=RoundingRepair()),
                 mutation=PM(eta=3.0, vtype=float, repair=RoundingRepair()),
                 eliminate_duplicates=True)
    minimize(_Tables(), algo, ("n_gen", generations), seed=seed, verbose=False)
