"""Sensing first: continuous actuation per sensed region, then projection onto actuators.

Paper Sec. VII-VIII; docs/method.md §10. The sensors are fixed (by default every distinct comparator
of the library); each sensed region gets an imaginary chemical source placed anywhere in
the workspace. The locations are found by coordinate sweeps: every region starts pointing
at the goal; in a sweep each region in turn takes the location that minimises the mean
episode cost of seeded rollouts starting inside it, the other regions held fixed; the
sweeps stop when no location moves more than ``tol``. The search over one region's
location is batched: all candidate locations of a round are scored by one call of the
shared compiled rollout kernel (:func:`region_location_costs`).

The continuous policy is then projected (Algorithm 2, :mod:`cyberfree.synthesis.projection`)
onto actuator subsets of the library, σ0 always included, and every design is evaluated
against the continuous-actuation MPC (docs/method.md §2, §5.3).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ..noise import noise_of
from ..policies import ContinuousRegionPolicy
from ..scenario import Scenario
from ..sensors import (
    Comparator,
    RegionMap,
    distinct_comparators,
    region_map,
    sample_in_regions,
)
from ..simulate import MAX_VISIT_CODES, RolloutResult, rollout_with, visit_bits

__all__ = [
    "ActuatorError",
    "DEFAULT_ACTUATORS",
    "default_actuator_subsets",
    "SensingFirstSynthesis",
    "LocationSearch",
    "continuous_region_policy",
    "region_location_costs",
    "search_location",
    "parse_actuators",
    "subset_name",
]

#: the paper's three actuator subsets (Fig. 13 right, Fig. 14)
DEFAULT_ACTUATORS: tuple[str, ...] = ("1,2,3,4,5,6", "1,2,3", "1,4")


def default_actuator_subsets(scn: Scenario) -> tuple[tuple[int, ...], ...]:
    """The paper's subsets generalised: every source, then {1, 2, 3} and {1, 4} where the
    scenario has those sources (on the paper scenario: exactly DEFAULT_ACTUATORS)."""
    n = scn.n_sources
    out = [tuple(range(1, n + 1))]
    out += [s for s in ((1, 2, 3), (1, 4)) if max(s) <= n and s not in out]
    return tuple(out)

_IDS_RE = re.compile(r"^\s*\d+\s*(,\s*\d+\s*)*$")


class ActuatorError(ValueError):
    """An actuator subset that breaks a rule; the message names the item and the rule."""


# ----------------------------------------------------------------------------------------
# Actuator subsets
# ----------------------------------------------------------------------------------------
def subset_name(subset: Sequence[int]) -> str:
    """Canonical name of an actuator subset: sorted ids joined by commas, e.g. ``"1,4"``."""
    return ",".join(str(int(a)) for a in subset)


def parse_actuators(spec: str | Sequence[str | Sequence[int]],
                    scn: Scenario) -> tuple[tuple[int, ...], ...]:
    """Actuator subsets from ``"1,2,3;1,4"`` or a sequence of such items (docs/method.md §10.2).

    Each subset is a comma-separated list of source ids 1..n (σ0 is implied and never
    written); subsets are separated by ``;``. Ids are sorted within a subset; duplicate
    subsets are dropped keeping the first. Raises :class:`ActuatorError` for an empty
    spec or subset, a malformed item ("1-2", "a"), an unknown id, or an id listed twice
    in one subset.
    """
    n = scn.n_sources
    if isinstance(spec, str):
        if not spec.strip():
            raise ActuatorError("actuator list is empty: give subsets like '1,2,3;1,4'")
        items: list[Any] = spec.split(";")
    else:
        items = list(spec)
        if not items:
            raise ActuatorError("actuator list is empty: give subsets like '1,2,3;1,4'")
    out: list[tuple[int, ...]] = []
    for item in items:
        if isinstance(item, str):
            text = item.strip()
            if not text:
                raise ActuatorError("actuator list has an empty subset (check for a stray ';')")
            if not _IDS_RE.match(text):
                raise ActuatorError(
                    f"actuator subset {text!r} is malformed: write source ids separated by "
                    "commas, subsets by ';', e.g. '1,2,3;1,4'")
            ids = [int(v) for v in text.split(",")]
            label = text
        else:
            try:
                ids = [int(v) for v in item]
            except (TypeError, ValueError):
                raise ActuatorError(f"actuator subset {item!r} is not a list of source ids") \
                    from None
            label = subset_name(ids)
            if not ids:
                raise ActuatorError("actuator list has an empty subset")
        for a in ids:
            if not 1 <= a <= n:
                raise ActuatorError(f"actuator subset '{label}' names unknown source {a}; "
                                    f"source ids are 1..{n} (σ0 is always included)")
        if len(set(ids)) != len(ids):
            raise ActuatorError(f"actuator subset '{label}' lists a source twice")
        subset = tuple(sorted(ids))
        if subset not in out:
            out.append(subset)
    return tuple(out)


# ----------------------------------------------------------------------------------------
# Batched evaluation of candidate locations for one region
# ----------------------------------------------------------------------------------------
def _policy(sensors: tuple[Comparator, ...], codes: np.ndarray,
            xy: np.ndarray) -> ContinuousRegionPolicy:
    return ContinuousRegionPolicy(sensors, {int(c): (float(p[0]), float(p[1]))
                                            for c, p in zip(codes, xy, strict=True)})


def region_location_costs(scn: Scenario, policy: ContinuousRegionPolicy, code: int,
                          starts: np.ndarray, candidates: np.ndarray, *,
                          per_start: bool = False) -> np.ndarray:
    """Mean episode cost of ``starts`` for each candidate location of region ``code``.

    Candidate k is the policy with region ``code``'s source moved to ``candidates[k]``,
    everything else unchanged. All K × N trajectories run in one call of the shared
    compiled rollout kernel (:func:`cyberfree.simulate.rollout` with a per-trajectory
    location inside the region). Fixed horizon tf, cost ``Σ dt·ℓ + m`` (docs/method.md §1). Returns
    shape (K,), or (K, N) per-start costs with ``per_start=True``.
    """
    res = _location_rollouts(scn, policy, code, starts, candidates)
    costs = res.cost.reshape(len(res.cost) // len(starts), len(starts))
    return costs if per_start else costs.mean(axis=1)


def _location_rollouts(scn: Scenario, policy: ContinuousRegionPolicy, code: int,
                       starts: np.ndarray, candidates: np.ndarray,
                       visit_codes: np.ndarray | None = None) -> RolloutResult:
    """The rollouts of :func:`region_location_costs`, candidate-major (and, with
    ``visit_codes``, the regions each read: :func:`~cyberfree.simulate.rollout_with`)."""
    starts = np.ascontiguousarray(np.asarray(starts, dtype=np.float64).reshape(-1, 4))
    cand = np.ascontiguousarray(np.asarray(candidates, dtype=np.float64).reshape(-1, 2))
    if len(starts) == 0 or len(cand) == 0:
        raise ValueError("need at least one start and one candidate location")
    n, k = len(starts), len(cand)
    return rollout_with(scn, policy, np.tile(starts, (k, 1)),
                        inside=(policy.sensors, np.full(n * k, code), np.repeat(cand, n, axis=0)),
                        visit_codes=visit_codes)


def _lattice(bounds: np.ndarray, spacing: float) -> np.ndarray:
    (x0, x1), (y0, y1) = bounds
    nx = max(1, int(np.floor((x1 - x0) / spacing + 1e-9)))
    ny = max(1, int(np.floor((y1 - y0) / spacing + 1e-9)))
    xs = np.linspace(x0, x1, nx + 1)
    ys = np.linspace(y0, y1, ny + 1)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


_COMPASS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def _neighbours(centre: np.ndarray, step: float, bounds: np.ndarray) -> np.ndarray:
    """The 8 compass points at ``step`` around ``centre``, clipped to D, centre and repeats
    dropped (at a corner of D several clip to one point), in compass order."""
    cx, cy = (float(v) for v in centre)
    (x0, x1), (y0, y1) = bounds.tolist()
    distinct: dict[tuple[float, float], None] = {}  # first occurrences, in order
    for i, j in _COMPASS:  # in Python: eight points cost less than numpy's calls
        p = (min(max(cx + step * i, x0), x1), min(max(cy + step * j, y0), y1))
        if p != (cx, cy):
            distinct.setdefault(p)
    return np.array(list(distinct), dtype=np.float64).reshape(-1, 2)


def _scored_once(cost: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    """``cost`` that rolls out each distinct point once and answers repeats from memory: a
    compass search that moves scores again 3 to 5 of its new neighbours (the centre it left
    and that centre's neighbours). Exact where a point's cost is its own whatever else is in
    the batch, as in a quiet world; noise draws follow a trajectory's place in the batch."""
    known: dict[tuple[float, float], float] = {}

    def remembered(points: np.ndarray) -> np.ndarray:
        keys = [(float(x), float(y)) for x, y in np.asarray(points, np.float64).reshape(-1, 2)]
        new = list(dict.fromkeys(k for k in keys if k not in known))
        if new:
            known.update(zip(new, np.asarray(cost(np.array(new)), np.float64).tolist(),
                             strict=True))
        return np.array([known[k] for k in keys], dtype=np.float64)

    return remembered


@dataclass(frozen=True)
class LocationSearch:
    """Outcome of :func:`search_location`: best point, its cost, the start's cost."""

    best: tuple[float, float]
    cost: float
    start_cost: float
    evaluations: int


def search_location(cost: Callable[[np.ndarray], np.ndarray], start: Sequence[float],
                    bounds: np.ndarray, *, lattice: np.ndarray | None = None,
                    step: float = 0.25, min_step: float = 0.25 / 32,
                    max_rounds: int = 200) -> LocationSearch:
    """Minimise a batched cost over points of the box ``bounds`` (docs/method.md §10.1).

    ``cost(points (K, 2)) -> (K,)`` is called once per round with every candidate of the
    round. First ``start`` and the ``lattice`` points (if any) are scored together and the
    cheapest kept (ties keep the earlier point, so ``start`` wins a tie). Then a compass
    pattern search: score the 8 neighbours at ``step``; move to the cheapest if it is
    strictly cheaper, else halve ``step``; stop below ``min_step``. Deterministic.
    """
    bounds = np.asarray(bounds, dtype=np.float64)
    cur = np.asarray(start, dtype=np.float64).reshape(2)
    cand = cur[None, :] if lattice is None else np.vstack([cur, np.asarray(lattice)])
    c = np.asarray(cost(cand), dtype=np.float64)
    evaluations = len(cand)
    start_cost = float(c[0])
    k = int(np.argmin(c))
    best, best_cost = cand[k].copy(), float(c[k])
    rounds = 0
    while step >= min_step and rounds < max_rounds:
        rounds += 1
        nb = _neighbours(best, step, bounds)
        if len(nb) == 0:
            step /= 2.0
            continue
        c = np.asarray(cost(nb), dtype=np.float64)
        evaluations += len(nb)
        k = int(np.argmin(c))
        if c[k] < best_cost:
            best, best_cost = nb[k].copy(), float(c[k])
        else:
            step /= 2.0
    return LocationSearch(best=(float(best[0]), float(best[1])), cost=best_cost,
                          start_cost=start_cost, evaluations=evaluations)


# ----------------------------------------------------------------------------------------
# The continuous region policy
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SensingFirstSynthesis:
    """A continuous region policy and how it was found (docs/method.md §10.1).

    ``locations``: region code → source location; ``region_costs``: code → mean episode
    cost of that region's starts at the end; ``history[s]``: mean episode cost over all
    stratified starts after sweep s (``history[0]``: every region at the goal);
    ``moves[s - 1]``: the largest location change in sweep s.
    """

    sensors: tuple[Comparator, ...]
    regions: RegionMap = field(repr=False)
    locations: Mapping[int, tuple[float, float]]
    region_costs: Mapping[int, float]
    sweeps: int
    converged: bool
    history: tuple[float, ...]
    moves: tuple[float, ...]
    n_per_region: int
    seed: int
    lattice: float
    tol: float

    @property
    def policy(self) -> ContinuousRegionPolicy:
        return ContinuousRegionPolicy(self.sensors, dict(self.locations))

    @property
    def n_regions(self) -> int:
        return self.regions.n_regions

    def to_dict(self) -> dict:
        return {"sensors": [s.name for s in self.sensors], "regions": self.n_regions,
                "locations": {str(c): [float(x), float(y)]
                              for c, (x, y) in sorted(self.locations.items())},
                "sweeps": self.sweeps, "converged": self.converged,
                "history": list(self.history), "moves": list(self.moves),
                "n_per_region": self.n_per_region, "seed": self.seed,
                "lattice": self.lattice, "tol": self.tol}


def continuous_region_policy(
    scn: Scenario,
    sensors: Sequence[Comparator] | None = None,
    *,
    n_per_region: int | None = None,
    seed: int | None = None,
    lattice: float = 0.5,
    min_step: float | None = None,
    tol: float = 1e-3,
    max_sweeps: int = 10,
    lattice_every_sweep: bool = False,
    local_step: float | None = None,
    initial: Mapping[int, tuple[float, float]] | None = None,
    progress: Callable[[str], None] | None = None,
) -> SensingFirstSynthesis:
    """Choose a source location per sensed region by coordinate sweeps (docs/method.md §10.1).

    ``sensors`` default to every distinct comparator. Each region's starts are
    ``n_per_region`` (default ``montecarlo.n_projection``) seeded points drawn uniformly
    inside it (default seed ``seeds.sensing_first``), at rest; the same starts serve every
    sweep (common random numbers). Every region starts at the goal (or at ``initial``).
    In a sweep, regions in code order each take the location that minimises the mean
    episode cost of their own starts, the others held fixed (:func:`search_location`):
    the first sweep scores a lattice of ``lattice`` spacing over D plus the current
    location, then refines by compass search from step ``lattice/2`` down to ``min_step``
    (default ``lattice/64``); later sweeps refine from the current location only, from step
    ``local_step`` (default ``lattice/8``; the search can still walk any distance),
    unless ``lattice_every_sweep``. A region moves only when strictly cheaper. Sweeps stop when
    no location moves more than ``tol`` or after ``max_sweeps``. Every candidate batch is
    one compiled, parallel call (:func:`region_location_costs`); deterministic.
    """
    if not scn.cell_model.continuous_actuation:
        from ..models.base import ModelError

        raise ModelError(f"sensing first designs a continuous actuation (a source anywhere "
                         f"per region), the point cell's; the {scn.cell_model.kind} cell acts "
                         "through its modes (use design project-sensors or explore)")
    sensors = tuple(distinct_comparators(scn) if sensors is None else sensors)
    if not sensors:
        raise ValueError("sensing first needs at least one sensor")
    n_per_region = scn.montecarlo.n_projection if n_per_region is None else int(n_per_region)
    seed = scn.seeds.sensing_first if seed is None else int(seed)
    min_step = lattice / 64.0 if min_step is None else float(min_step)
    local_step = lattice / 8.0 if local_step is None else float(local_step)
    if n_per_region <= 0:
        raise ValueError(f"n_per_region must be a positive count; got {n_per_region}")
    if not (lattice > 0 and min_step > 0 and local_step > 0 and tol >= 0 and max_sweeps >= 1):
        raise ValueError("need lattice, min_step, local_step > 0, tol >= 0, max_sweeps >= 1")
    rmap = region_map(scn, sensors)
    codes = np.asarray(rmap.codes, dtype=np.int64)
    nreg = len(codes)
    pos, idx = sample_in_regions(rmap, n_per_region, seed)
    starts = np.zeros((len(pos), 4))
    starts[:, :2] = pos
    per_region = [np.ascontiguousarray(starts[idx == r]) for r in range(nreg)]
    bounds = scn.bounds
    xy = np.tile(scn.goal_state[:2], (nreg, 1))
    for r, c in enumerate(codes):
        if initial is not None and int(c) in initial:
            xy[r] = np.clip(initial[int(c)], bounds[:, 0], bounds[:, 1])
    coarse = _lattice(bounds, lattice)
    say = progress or (lambda _msg: None)

    def region_costs(loc: np.ndarray) -> np.ndarray:
        pol = _policy(sensors, codes, loc)
        return np.array([region_location_costs(scn, pol, int(codes[r]), per_region[r],
                                               loc[r:r + 1])[0] for r in range(nreg)])

    region_cost = region_costs(xy)
    history = [float(region_cost.mean())]
    moves: list[float] = []
    say(f"sensing first: {nreg} regions x {n_per_region} starts; every region at the goal: "
        f"mean cost {history[0]:.3f}")
    converged = False
    sweeps = 0
    # a region's search is a function of its start, its step sizes and the locations of the
    # regions its candidates' rollouts read: one that read no region moved since, from where
    # it ended (it did not move), is the same search, and is not run again
    track = nreg <= MAX_VISIT_CODES  # one bit a region
    visit_codes = codes if track else None
    bit = visit_bits(nreg if track else 0)
    moved_at = np.full(nreg, -1, np.int64)  # the search in which a region last moved
    last: dict[int, tuple[int, int, LocationSearch]] = {}  # r -> (search, reads, outcome)
    searches = 0
    quiet = noise_of(scn).quiet  # a candidate's cost is its own: each scored once a search
    for sweep in range(1, max_sweeps + 1):
        sweeps = sweep
        largest = 0.0
        evaluations = 0
        repeated = 0
        full = sweep == 1 or lattice_every_sweep
        for r in range(nreg):
            pol = _policy(sensors, codes, xy)
            code = int(codes[r])
            prev = last.get(r) if sweep > 2 or lattice_every_sweep else None
            if prev is not None and not any(moved_at[q] > prev[0] for q in range(nreg)
                                            if prev[1] & bit[q]):
                found = prev[2]
                repeated += found.evaluations
            else:
                reads = [np.int64(0)]

                def cost(points, pol=pol, code=code, r=r, reads=reads):
                    res = _location_rollouts(scn, pol, code, per_region[r], points,
                                             visit_codes)
                    if track:
                        reads[0] |= np.bitwise_or.reduce(res.visits, initial=np.int64(0))
                    return res.cost.reshape(-1, len(per_region[r])).mean(axis=1)

                found = search_location(_scored_once(cost) if quiet else cost, xy[r], bounds,
                                        lattice=coarse if full else None,
                                        step=lattice / 2.0 if full else local_step,
                                        min_step=min_step)
                if track and found.cost >= found.start_cost:
                    last[r] = (searches, int(reads[0] & ~bit[r]), found)
                else:
                    last.pop(r, None)
            evaluations += found.evaluations
            if found.cost < found.start_cost:
                largest = max(largest, float(np.hypot(*(np.asarray(found.best) - xy[r]))))
                xy[r] = found.best
                moved_at[r] = searches
            searches += 1
        region_cost = region_costs(xy)
        history.append(float(region_cost.mean()))
        moves.append(largest)
        say(f"  sweep {sweep}: mean cost {history[-1]:.3f}, largest move {largest:.4f} "
            f"({evaluations} candidate locations"
            + (f", {repeated} as in the sweep before" if repeated else "") + ")")
        if largest <= tol:
            converged = True
            break
    return SensingFirstSynthesis(
        sensors=sensors, regions=rmap,
        locations=MappingProxyType({int(c): (float(p[0]), float(p[1]))
                                    for c, p in zip(codes, xy, strict=True)}),
        region_costs=MappingProxyType({int(c): float(v)
                                       for c, v in zip(codes, region_cost, strict=True)}),
        sweeps=sweeps, converged=converged, history=tuple(history), moves=tuple(moves),
        n_per_region=n_per_region, seed=seed, lattice=float(lattice), tol=float(tol))


# ----------------------------------------------------------------------------------------
# Projection onto actuator subsets (Sec. VIII)
# ----------------------------------------------------------------------------------------
