"""Algorithm 2: projection of a policy onto the regions of a sensor set (paper Alg. 2).

For every region r of the sensor set and every candidate mode s, rollouts start inside r
(stratified, seeded), apply s while the cell is in r and the reference policy C outside,
and stop within δ of the goal or after ``i_max`` steps. The cost is the time to the goal
(a run that never reaches it costs ``i_max·dt + penalty·final distance``); each region gets
the mode of least mean cost, ties to the lowest mode. All regions × modes × starts run in one
compiled batch, and the means are order-independent sums, so the table does not depend on
rollout order, region order or thread count.

The paper's projection is one pass against C. With ``iterate=True`` the pass is repeated
with the projected region policy as the new outside policy (same starts) until the table
stops changing (or repeats an earlier one, or ``max_rounds`` is reached). Every round's
table is kept. Round k+1 also measures round k's table as a closed-loop design (its own
mode inside each region, itself outside), so each visited table has an exact stratified
time-to-goal cost; the result is the visited table of least such cost. Without
convergence this is a well-defined choice where "the last table" would be arbitrary.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ..policies import Plan, Policy, RegionPolicy
from ..scenario import Scenario
from ..sensors import (
    Comparator,
    parse_sensors,
    region_map,
    sample_in_regions,
    sample_in_sensed,
    sensed_codes,
    sensed_regions,
    sensor_pairs,
)
from ..simulate import MAX_VISIT_CODES, RolloutResult, rollout_with, visit_bits

__all__ = ["ProjectionResult", "RegionTable", "project", "candidate_modes", "stratified_starts",
           "projection_costs", "mode_rollouts"]


def _frozen(arr: np.ndarray) -> np.ndarray:
    out = np.array(arr, copy=True)
    out.setflags(write=False)
    return out


class RegionTable:
    """What a table over the regions of its ``sensors`` (region ``codes``) says of itself:
    a projection's (:class:`ProjectionResult`) or a learned one's."""

    sensors: tuple[Comparator, ...]
    codes: np.ndarray

    @property
    def sensor_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sensors)

    @property
    def n_regions(self) -> int:
        return int(self.codes.shape[0])


@dataclass(frozen=True, eq=False)
class ProjectionResult(RegionTable):
    """What Algorithm 2 found (docs/method.md §8). Arrays are read-only; equality is identity.

    ``codes`` are the regions (occurring codes of ``sensors`` in D, sorted); ``cost[k, m]`` is
    the mean time-to-goal cost of region ``codes[k]`` under candidate ``modes[m]`` in the last
    round (NaN for a region without starts); ``table`` maps every code to its mode.
    ``history`` holds each round's table (``history[0]`` is the paper's one-pass projection)
    and ``round_costs`` each round's cost matrix; ``rounds`` counts the passes run.
    ``table_costs[k]`` is the closed-loop time-to-goal cost of ``history[k]`` as a design
    (mean over all starts). ``table`` is the visited table of least such cost (round
    ``chosen_round``, 1-based; always round 1 for one pass), and ``cost`` that round's
    matrix. ``converged`` is True when the last pass reproduced the previous table
    (iterated projection only; a cycle or ``max_rounds`` ends it with False).
    """

    sensors: tuple[Comparator, ...]
    modes: tuple[int, ...]
    codes: np.ndarray
    cost: np.ndarray
    table: Mapping[int, int]
    counts: np.ndarray
    rounds: int
    converged: bool
    history: tuple[Mapping[int, int], ...]
    table_costs: tuple[float, ...]
    chosen_round: int
    round_costs: tuple[np.ndarray, ...] = field(repr=False)
    n_per_region: int = 0
    seed: int = 0
    delta: float = 0.1
    i_max: int = 1000
    penalty: float = 100.0
    iterate: bool = False

    @property
    def policy(self) -> RegionPolicy:
        """The projected design as a region policy (unlisted codes get σ0)."""
        return RegionPolicy(self.sensors, dict(self.table))

    @property
    def one_pass(self) -> Mapping[int, int]:
        """The paper's single-pass table (round 1)."""
        return self.history[0]

    def best_cost(self) -> np.ndarray:
        """Mean cost of each region's chosen mode (last round)."""
        col = {m: k for k, m in enumerate(self.modes)}
        idx = np.array([col[self.table[int(c)]] for c in self.codes], dtype=np.int64)
        return self.cost[np.arange(self.n_regions), idx] if self.n_regions else np.zeros(0)

    def to_dict(self) -> dict:
        """JSON-ready summary: sensors, modes, table (string codes), rounds, per-round tables."""
        return {
            "sensors": list(self.sensor_names),
            "modes": list(self.modes),
            "regions": self.n_regions,
            "table": {str(int(c)): int(self.table[int(c)]) for c in self.codes},
            "one_pass_table": {str(int(c)): int(self.one_pass[int(c)]) for c in self.codes},
            "rounds": self.rounds,
            "converged": self.converged,
            "chosen_round": self.chosen_round,
            "table_costs": list(self.table_costs),
            "iterate": self.iterate,
            "changed_by_iteration": sum(int(self.one_pass[int(c)] != self.table[int(c)])
                                        for c in self.codes),
            "n_per_region": self.n_per_region,
            "seed": self.seed,
            "delta": self.delta,
            "i_max": self.i_max,
            "penalty": self.penalty,
            "cost": [[None if not np.isfinite(v) else float(v) for v in row]
                     for row in self.cost],
        }


def candidate_modes(scn: Scenario, modes: Sequence[int] | None) -> tuple[int, ...]:
    """Sorted unique candidate modes with σ0 always included (docs/method.md §8.2)."""
    if modes is None:
        modes = range(scn.n_modes)
    out = sorted({0, *(int(m) for m in modes)})
    bad = [m for m in out if not 0 <= m < scn.n_modes]
    if bad:
        raise ValueError(f"modes must be in 0..{scn.n_modes - 1}; got {bad}")
    return tuple(out)


def stratified_starts(scn: Scenario, sensors: Sequence[Comparator], n_per_region: int,
                      seed: int) -> np.ndarray:
    """``n_per_region`` starts inside each region of ``sensors`` (docs/method.md §8.2), the
    other coordinates from the cell model (at rest for the paper's cell).

    Exact uniform sampling in each convex cell of the clipped arrangement (the outcome of
    per-region rejection sampling, without rejections). Returns states (R·N, d).
    """
    if not scn.cell_model.senses_position_only():
        return sample_in_sensed(scn, sensed_regions(scn, sensors), n_per_region, seed)
    xy, _ = sample_in_regions(region_map(scn, sensors), n_per_region, seed)
    return with_rest(scn, xy, seed)


def with_rest(scn: Scenario, xy: np.ndarray, seed: int) -> np.ndarray:
    """States at positions ``xy`` (n, 2) with the model's other coordinates, drawn from a
    stream of ``seed`` apart from the positions' (none drawn for the paper's cell)."""
    cell = scn.cell_model
    starts = np.zeros((xy.shape[0], cell.dim))
    starts[:, :2] = xy
    starts[:, 2:] = cell.sample_rest(np.random.default_rng([int(seed), 1]), len(xy))
    return starts


def _group_means(values: np.ndarray, group: np.ndarray, n_groups: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``values`` per group, summed in sorted-value order (order independent)."""
    order = np.lexsort((values, group))
    g, v = group[order], values[order]
    counts = np.bincount(g, minlength=n_groups)
    sums = np.zeros(n_groups)
    if v.size:
        first = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
        sums[g[first]] = np.add.reduceat(v, first)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return means, counts


def mode_rollouts(scn: Scenario, outside: Policy | Plan, sensors: Sequence[Comparator],
                  modes: np.ndarray, starts: np.ndarray, start_codes: np.ndarray, *,
                  delta: float, i_max: int, penalty: float, rows: np.ndarray | None = None,
                  visit_codes: np.ndarray | None = None) -> RolloutResult:
    """The goal-mode rollouts of Alg. 2's inner loop in one call: every start once per mode,
    in mode-major blocks, the mode held while in the start's own region. ``rows``: only
    these of the mode-major rollouts, each as it runs in the whole batch; ``visit_codes``:
    as for :func:`~cyberfree.simulate.rollout_with`."""
    n = len(starts)
    batch = np.tile(starts, (len(modes), 1))
    b_codes = np.tile(start_codes, len(modes))
    b_modes = np.repeat(modes, n)
    # in a noisy world every mode of a start meets the start's noise: a (start, mode) cost
    # then does not depend on the other candidates (as in a quiet world)
    nidx = np.tile(np.arange(n, dtype=np.int64), len(modes))
    if rows is not None:
        batch, b_codes, b_modes, nidx = batch[rows], b_codes[rows], b_modes[rows], nidx[rows]
    return rollout_with(scn, outside, batch, steps=i_max, goal_delta=delta, penalty=penalty,
                        inside=(tuple(sensors), b_codes, b_modes), noise_index=nidx,
                        visit_codes=visit_codes)


@dataclass(frozen=True, eq=False)
class _Round:
    """A round's rollouts against a region table outside (its code → mode array), and the
    regions each read: the next round reruns only those a changed entry can reach."""

    table: np.ndarray
    cost: np.ndarray
    visits: np.ndarray


def _round_costs(scn: Scenario, outside: Policy, sensors: Sequence[Comparator],
                 modes: np.ndarray, starts: np.ndarray, codes: np.ndarray, region: np.ndarray,
                 start_codes: np.ndarray, previous: _Round | None, *, delta: float,
                 i_max: int, penalty: float) -> tuple[np.ndarray, _Round | None]:
    """Every (start, mode) rollout's cost against ``outside``, mode-major. Against a region
    table of ``sensors`` the rollouts record the regions they read; a rollout of
    ``previous`` that read no region whose entry has changed since (its own region holds
    its mode either way) is the same rollout, and is not run again (docs/method.md §8.3)."""
    plan = outside.plan(scn) if isinstance(outside, RegionPolicy) else None
    if plan is None or len(codes) > MAX_VISIT_CODES or not np.array_equal(
            plan.sens, sensor_pairs(sensors)):
        res = mode_rollouts(scn, outside if plan is None else plan, sensors, modes, starts,
                            start_codes, delta=delta, i_max=i_max, penalty=penalty)
        return res.cost, None
    table = plan.table
    changed = None if previous is None else np.flatnonzero(previous.table != table)
    if changed is None or not np.all(np.isin(changed, codes)):
        res = mode_rollouts(scn, plan, sensors, modes, starts, start_codes, delta=delta,
                            i_max=i_max, penalty=penalty, visit_codes=codes)
        return res.cost, _Round(table, res.cost, res.visits)
    bit = visit_bits(len(codes))
    touched = np.bitwise_or.reduce(bit[np.searchsorted(codes, changed)], initial=np.int64(0))
    own = np.tile(bit[region], len(modes))
    rows = np.flatnonzero(previous.visits & touched & ~own)
    cost, visits = previous.cost.copy(), previous.visits.copy()
    if len(rows):
        res = mode_rollouts(scn, plan, sensors, modes, starts, start_codes, delta=delta,
                            i_max=i_max, penalty=penalty, rows=rows, visit_codes=codes)
        cost[rows], visits[rows] = res.cost, res.visits
    return cost, _Round(table, cost, visits)


def projection_costs(scn: Scenario, outside: Policy, sensors: Sequence[Comparator],
                     modes: Sequence[int], starts: np.ndarray, codes: np.ndarray, *,
                     delta: float = 0.1, i_max: int = 1000, penalty: float = 100.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Mean time-to-goal cost per (region, mode) and starts per region: one rollout call.

    Every start is run once per mode, holding that mode while in its own start region and
    ``outside`` elsewhere (the inner loop of Alg. 2). Returns ``cost`` (R, S) with NaN where
    a region has no starts, and ``counts`` (R,).
    """
    cost, counts, _ = _projection_round(scn, outside, sensors, modes, starts, codes, None,
                                        delta=delta, i_max=i_max, penalty=penalty)
    return cost, counts


def _projection_round(scn: Scenario, outside: Policy, sensors: Sequence[Comparator],
                      modes: Sequence[int], starts: np.ndarray, codes: np.ndarray,
                      previous: _Round | None, *, delta: float, i_max: int, penalty: float
                      ) -> tuple[np.ndarray, np.ndarray, _Round | None]:
    """:func:`projection_costs`, and the round's record for the next (:func:`_round_costs`)."""
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, scn.cell_model.dim)
    codes = np.asarray(codes, dtype=np.int64)
    modes_arr = np.asarray(modes, dtype=np.int64)
    n, n_modes = len(starts), len(modes_arr)
    start_codes = sensed_codes(starts, scn, sensors)
    region = np.searchsorted(codes, start_codes)
    region_c = np.minimum(region, max(len(codes) - 1, 0))
    known = (len(codes) > 0) & (codes[region_c] == start_codes)
    if not np.all(known):
        raise ValueError("some starts lie in no listed region (codes must cover them)")
    cost, record = _round_costs(scn, outside, sensors, modes_arr, starts, codes, region_c,
                                start_codes, previous, delta=delta, i_max=i_max,
                                penalty=penalty)
    group = np.tile(region_c, n_modes) * n_modes + np.repeat(np.arange(n_modes), n)
    means, counts = _group_means(cost, group, len(codes) * n_modes)
    return (means.reshape(len(codes), n_modes), counts.reshape(len(codes), n_modes)[:, 0],
            record)


def _argmin_table(codes: np.ndarray, modes: tuple[int, ...], cost: np.ndarray) -> dict[int, int]:
    """Mode of least mean cost per region; ties and regions without starts → lowest mode."""
    filled = np.where(np.isnan(cost), np.inf, cost)
    best = np.argmin(filled, axis=1)  # first minimum = lowest mode (modes are sorted)
    return {int(c): int(modes[b]) for c, b in zip(codes, best, strict=True)}


def project(scn: Scenario, reference: Policy, sensors: str | Sequence[str | Comparator],
            modes: Sequence[int] | None = None, *, n_per_region: int | None = None,
            seed: int | None = None, delta: float = 0.1, i_max: int = 1000,
            penalty: float = 100.0, iterate: bool = False, max_rounds: int = 10,
            starts: np.ndarray | None = None) -> ProjectionResult:
    """Project ``reference`` onto the regions of ``sensors`` with candidate ``modes`` (Alg. 2).

    Paper Alg. 2; docs/method.md §8. ``sensors`` is a design name, a list like ``"1/2,3/6"``
    or Comparators;
    ``modes`` defaults to every mode 0..n (σ0 is always added). Starts: ``n_per_region``
    (default ``scn.montecarlo.n_projection``) per region, stratified and seeded with
    ``seed`` (default ``scn.seeds.projection``); or explicit ``starts`` (n, 2 or d), each
    assigned to the region it lies in. ``iterate`` repeats the pass with the projected
    policy outside until the table repeats (at most ``max_rounds`` rounds, same starts).
    """
    sens = parse_sensors(sensors, scn) if isinstance(sensors, str) else parse_sensors(
        list(sensors), scn)
    cand = candidate_modes(scn, modes)
    if delta <= 0 or not np.isfinite(delta):
        raise ValueError(f"delta must be a positive distance; got {delta}")
    if i_max <= 0:
        raise ValueError(f"i_max must be a positive step count; got {i_max}")
    if max_rounds <= 0:
        raise ValueError(f"max_rounds must be positive; got {max_rounds}")
    n_per_region = scn.montecarlo.n_projection if n_per_region is None else int(n_per_region)
    seed = scn.seeds.projection if seed is None else int(seed)
    if n_per_region <= 0:
        raise ValueError(f"n_per_region must be a positive count; got {n_per_region}")
    codes = np.asarray(sensed_regions(scn, sens).codes, dtype=np.int64)
    if starts is None:
        s = stratified_starts(scn, sens, n_per_region, seed)
    else:
        s = np.asarray(starts, dtype=np.float64)
        d = scn.cell_model.dim
        if s.ndim != 2 or s.shape[1] not in (2, d):
            raise ValueError(f"starts must have shape (n, 2) or (n, {d}); got {s.shape}")
        if len(s) == 0:
            raise ValueError("starts is empty: give at least one start")
        if s.shape[1] == 2:
            s = with_rest(scn, s, seed)
        # a start outside D (or on a boundary) may read a code that is not a region of D
        extra = np.setdiff1d(sensed_codes(s, scn, sens), codes)
        codes = np.union1d(codes, extra).astype(np.int64)

    tables: list[dict[int, int]] = []
    costs: list[np.ndarray] = []
    own: list[float] = []  # closed-loop time-to-goal cost of tables[k], known after round k+1
    outside: Policy = reference
    counts = np.zeros(len(codes), np.int64)
    converged = False
    record = None
    for _ in range(max_rounds if iterate else 1):
        cost, counts, record = _projection_round(scn, outside, sens, cand, s, codes, record,
                                                 delta=delta, i_max=i_max, penalty=penalty)
        if tables:  # inside r the previous table's own mode, outside the previous table
            own.append(_own_cost(cost, counts, codes, cand, tables[-1]))
        table = _argmin_table(codes, cand, cost)
        repeat = table in tables
        converged = bool(tables) and table == tables[-1]
        tables.append(table)
        costs.append(_frozen(cost))
        if repeat:  # settled (same as last round) or cycling (an earlier round): stop
            break
        outside = RegionPolicy(sens, table)
    if tables[-1] in tables[:-1]:
        own.append(own[tables.index(tables[-1])])
    else:  # one closed-loop pass of the last table from the same starts
        own.append(_policy_cost(scn, RegionPolicy(sens, tables[-1]), s, delta=delta,
                                i_max=i_max, penalty=penalty))
    best = int(np.argmin(own))  # first minimum: the earliest round among equals
    return ProjectionResult(
        sensors=sens, modes=cand, codes=_frozen(codes), cost=costs[best],
        table=MappingProxyType(dict(tables[best])), counts=_frozen(counts),
        rounds=len(costs), converged=converged, chosen_round=best + 1,
        history=tuple(MappingProxyType(dict(t)) for t in tables),
        table_costs=tuple(float(v) for v in own), round_costs=tuple(costs),
        n_per_region=n_per_region if starts is None else 0, seed=seed, delta=float(delta),
        i_max=int(i_max), penalty=float(penalty), iterate=bool(iterate))


def _own_cost(cost: np.ndarray, counts: np.ndarray, codes: np.ndarray, modes: tuple[int, ...],
              table: Mapping[int, int]) -> float:
    """Mean over all starts of the cost of each region's own mode in ``table``."""
    col = {m: k for k, m in enumerate(modes)}
    idx = np.array([col[table[int(c)]] for c in codes], dtype=np.int64)
    per_region = cost[np.arange(len(codes)), idx]
    ok = counts > 0
    return float((per_region[ok] * counts[ok]).sum() / counts[ok].sum())


def _policy_cost(scn: Scenario, policy: Policy, starts: np.ndarray, *, delta: float,
                 i_max: int, penalty: float) -> float:
    """Mean time-to-goal cost of ``policy`` from ``starts`` (summed in sorted order)."""
    res = rollout_with(scn, policy, starts, steps=i_max, goal_delta=delta, penalty=penalty)
    return float(np.sort(res.cost).sum() / len(res.cost))
