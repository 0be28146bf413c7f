"""The Pareto front of a sweep, its hypervolume, and where named designs stand.

All objectives are minimised. The front is exact (moocore's non-dominated filter over every
stored design), ties included: every design whose score vector no other design dominates
is on it. Designs with equal score vectors form one group. The hypervolume is taken with
each objective normalised to the front's ideal (0) and nadir (1) points and the reference
point at 1.1 (docs/explore.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["OBJECTIVES", "parse_objectives", "front_columns", "Front", "pareto_front", "locate",
           "REFERENCE_POINT", "PARTS"]

#: a design's parts: its sensors, actuators and the flip-flops of its state register (one
#: per memory bit)
PARTS = "n_sensors + n_actuators + memory_bits"
#: objective name → (store column or expression, label)
OBJECTIVES: Mapping[str, tuple[str, str]] = {
    "entropy": ("entropy_nats", "h (nats)"),
    "kl": ("kl_nats", "KL (nats)"),
    "cost": ("mean_cost", "mean cost J"),
    "final_distance": ("mean_final_distance", "final distance"),
    "sensors": ("n_sensors", "sensors"),
    "actuators": ("n_actuators", "actuators"),
    "regions": ("regions", "regions"),
    "parts": (PARTS, "parts (sensors + actuators + flip-flops)"),
    "worst_failure": ("worst_failure", "worst single-failure cost J"),
    "memory_bits": ("memory_bits", "memory bits"),
}
DEFAULT_OBJECTIVES = ("entropy", "kl", "cost")
#: the hypervolume's reference point in every normalised objective
REFERENCE_POINT = 1.1


def parse_objectives(spec: str | Sequence[str] | None) -> tuple[str, ...]:
    """Validated objective names (at least two, no repeats), in the order given."""
    from ..sensors import SensorError

    if spec is None:
        return DEFAULT_OBJECTIVES
    items = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec)]
    items = [s for s in items if s]
    unknown = [s for s in items if s not in OBJECTIVES]
    if unknown:
        raise SensorError(f"--objectives: unknown objective {unknown[0]!r}; choose from "
                          f"{', '.join(OBJECTIVES)}")
    if len(items) < 2 or len(set(items)) != len(items):
        raise SensorError("--objectives needs at least two different objectives; got "
                          f"{','.join(items) or 'none'}")
    return tuple(items)


def front_columns(objectives: Sequence[str]) -> list[str]:
    """The store column (or expression) each objective reads, in the order given."""
    return [OBJECTIVES[o][0] for o in objectives]


@dataclass(frozen=True, eq=False)
class Front:
    """Which designs are on the front, their groups, the normalisation and hypervolume."""

    objectives: tuple[str, ...]
    ids: np.ndarray  # every design, ascending
    values: np.ndarray  # (n, k) objective values of every design
    on_front: np.ndarray  # (n,) bool
    groups: tuple[tuple[int, ...], ...]  # indices into ids, one tuple per score vector
    ideal: np.ndarray
    nadir: np.ndarray
    hypervolume: float

    def normalise(self, values: np.ndarray) -> np.ndarray:
        span = np.where(self.nadir > self.ideal, self.nadir - self.ideal, 1.0)
        return (np.asarray(values, dtype=float) - self.ideal) / span


def pareto_front(ids: np.ndarray, values: np.ndarray, parts: np.ndarray,
                 objectives: Sequence[str]) -> Front:
    """The exact front of ``values`` (n, k); groups list their designs fewest parts first."""
    import moocore

    values = np.asarray(values, dtype=float)
    ids = np.asarray(ids, dtype=np.int64)
    if len(values) == 0:
        raise ValueError("no designs to rank")
    on = np.asarray(moocore.is_nondominated(values, keep_weakly=True), dtype=bool)
    idx = np.flatnonzero(on)
    front = values[idx]
    _, inverse = np.unique(front, axis=0, return_inverse=True)
    groups: dict[int, list[int]] = {}
    for i, g in zip(idx, inverse.reshape(-1), strict=True):
        groups.setdefault(int(g), []).append(int(i))
    ordered = [tuple(sorted(members, key=lambda i: (parts[i], ids[i])))
               for _, members in sorted(groups.items())]
    ideal = front.min(axis=0)
    nadir = front.max(axis=0)
    f = Front(tuple(objectives), ids, values, on, tuple(ordered), ideal, nadir, 0.0)
    hv = float(moocore.hypervolume(f.normalise(front), ref=np.full(len(objectives),
                                                                   REFERENCE_POINT)))
    return Front(f.objectives, ids, values, on, f.groups, ideal, nadir, hv)


def locate(front: Front, point: np.ndarray) -> dict:
    """Where a score vector stands: on the front, or how many designs dominate it and its
    additive ε-indicator to the front: the least ε by which every normalised objective of
    the design must drop for it to weakly dominate a front member (0 on the front)."""
    point = np.asarray(point, dtype=float)
    dominated_by = int(np.sum(np.all(front.values <= point, axis=1)
                              & np.any(front.values < point, axis=1)))
    gap = front.normalise(point)[None, :] - front.normalise(front.values[front.on_front])
    eps = float(gap.max(axis=1).min())
    return {"on_front": dominated_by == 0, "dominated_by": dominated_by,
            "epsilon_additive": max(eps, 0.0) if dominated_by else 0.0}
