"""Policies: what a cell does where (docs/method.md §4), and how they reach the kernels.

Every policy lowers itself to a :class:`Plan`: a handful of plain arrays and the kind of
rollout that reads them (one compiled loop per kind, generated for the cell model,
docs/models.md §2). Actuator indices in a plan point into ``acts`` (the mode rows; for the
paper's cell ``(x, y, w)``); for discrete modes the actuator index *is* the mode number
(0 = σ0, n = attraction to source n).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from .scenario import Scenario
from .sensors import Comparator, region_codes, sensed_codes, sensor_pairs

__all__ = [
    "Plan",
    "Policy",
    "FixedMode",
    "RasterPolicy",
    "RegionPolicy",
    "ContinuousRegionPolicy",
    "mode_actuators",
    "MemoryPolicy",
    "MAX_MEMORY_BITS",
    "load_policy",
]

_I32 = np.int32
PlanKind = Literal["raster", "region", "memory", "mpc", "mig"]


def mode_actuators(scn: Scenario) -> np.ndarray:
    """Rows of the cell's discrete modes, row 0 σ0 (docs/models.md); for the paper's cell
    row n attracts to source n, ``(x, y, 1)`` (docs/method.md §1)."""
    return np.ascontiguousarray(scn.cell_model.mode_rows(scn), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class Plan:
    """A policy as kernel arrays. Build with :meth:`Policy.plan`; treat as read-only."""

    #: the rollout kind: a raster cell or a region code → mode (``raster``, ``region``), a
    #: Mealy table (``memory``), exhaustive or SAC-style MPC (``mpc``, ``mig``)
    kind: PlanKind
    acts: np.ndarray
    raster: np.ndarray = field(default_factory=lambda: np.zeros((1, 1), _I32))
    rbox: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0, 1.0]))
    sens: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    table: np.ndarray = field(default_factory=lambda: np.zeros(1, _I32))
    osens: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    cands: np.ndarray = field(default_factory=lambda: np.zeros(1, _I32))
    nominal: int = 0
    #: a memory plan: ``table`` and ``mnext`` indexed ``code · n_memory + memory state``
    mnext: np.ndarray = field(default_factory=lambda: np.zeros(1, _I32))
    n_memory: int = 1


class Policy(ABC):
    """A map from state to actuator. Concrete policies are small frozen dataclasses."""

    @abstractmethod
    def plan(self, scn: Scenario) -> Plan:
        """Lower the policy to kernel arrays for scenario ``scn``."""

    def actuators(self, scn: Scenario, positions: np.ndarray) -> np.ndarray:
        """Actuator index applied at each position (..., 2), velocity-free policies only."""
        raise TypeError(f"{type(self).__name__} depends on velocity; no position map")


def _raster_box(bounds: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    (x0, x1), (y0, y1) = bounds
    return np.array([x0, y0, shape[0] / (x1 - x0), shape[1] / (y1 - y0)])


def raster_index(positions: np.ndarray, bounds: np.ndarray, shape: tuple[int, int]):
    """Cell (i, j) of each position on a raster over ``bounds``, clamped (docs/method.md §4)."""
    box = _raster_box(bounds, shape)
    p = np.asarray(positions, dtype=float)
    fi = np.clip((p[..., 0] - box[0]) * box[2], 0.0, shape[0] - 1.0).astype(np.int64)
    fj = np.clip((p[..., 1] - box[1]) * box[3], 0.0, shape[1] - 1.0).astype(np.int64)
    return fi, fj


@dataclass(frozen=True)
class FixedMode(Policy):
    """Hold one mode everywhere (σ0 is the null policy of Algorithm 1)."""

    mode: int = 0

    def plan(self, scn: Scenario) -> Plan:
        if not 0 <= self.mode < scn.n_modes:
            raise ValueError(f"mode must be in 0..{scn.n_modes - 1}; got {self.mode}")
        return Plan(kind="raster", acts=mode_actuators(scn),
                    raster=np.full((1, 1), self.mode, _I32))

    def actuators(self, scn: Scenario, positions: np.ndarray) -> np.ndarray:
        return np.full(np.shape(positions)[:-1], self.mode, np.int64)


@dataclass(frozen=True, eq=False)
class RasterPolicy(Policy):
    """One mode per cell of a grid over the workspace (docs/method.md §4); shape (nx, ny)."""

    modes: np.ndarray
    bounds: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "modes", np.ascontiguousarray(self.modes, dtype=_I32))
        object.__setattr__(self, "bounds", np.asarray(self.bounds, dtype=float))
        if self.modes.ndim != 2 or self.modes.size == 0:
            raise ValueError(f"raster modes must be a non-empty 2-D array; got {self.modes.shape}")

    @classmethod
    def null(cls, scn: Scenario, shape: tuple[int, int] = (40, 60)) -> RasterPolicy:
        """σ0 everywhere on a raster of ``shape`` (the start of Algorithm 1)."""
        return cls(np.zeros(shape, _I32), scn.bounds)

    @property
    def shape(self) -> tuple[int, int]:
        return self.modes.shape  # type: ignore[return-value]

    def cell_centres(self) -> np.ndarray:
        """Centres of the cells, shape (nx, ny, 2)."""
        (x0, x1), (y0, y1) = self.bounds
        nx, ny = self.shape
        xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
        ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
        return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)

    def plan(self, scn: Scenario) -> Plan:
        if self.modes.min() < 0 or self.modes.max() >= scn.n_modes:
            raise ValueError(f"raster modes must be in 0..{scn.n_modes - 1}")
        return Plan(kind="raster", acts=mode_actuators(scn), raster=self.modes,
                    rbox=_raster_box(self.bounds, self.shape))

    def actuators(self, scn: Scenario, positions: np.ndarray) -> np.ndarray:
        i, j = raster_index(positions, self.bounds, self.shape)
        return self.modes[i, j].astype(np.int64)

    def save(self, path: str | Path) -> None:
        """Write the policy to ``.npz`` (atomically)."""
        from .io import atomic_path

        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, kind="raster", modes=self.modes, bounds=self.bounds)


def _code_table(n_sensors: int, mapping: Mapping[int, int], default: int) -> np.ndarray:
    table = np.full(1 << n_sensors, default, _I32)
    for code, value in mapping.items():
        table[int(code)] = int(value)
    return table


@dataclass(frozen=True, eq=False)
class _SensedPolicy(Policy):
    """Common part of the policies that see the world through comparators (docs/method.md §7)."""

    sensors: tuple[Comparator, ...]

    @property
    def pairs(self) -> np.ndarray:
        """0-based source pairs, one row per sensor (the kernels' form)."""
        return sensor_pairs(self.sensors)

    @property
    def sensor_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.sensors)

    def codes(self, scn: Scenario, positions: np.ndarray) -> np.ndarray:
        """Region code of each position (..., 2) or state (..., d): bit k is sensor k's
        reading. A cell whose readings depend on more than its position (the Janus cap)
        needs whole states."""
        arr = np.asarray(positions, dtype=np.float64)
        cell = scn.cell_model
        if cell.senses_position_only():
            return region_codes(arr[..., :2], scn, self.sensors)
        if arr.shape[-1] != cell.dim:
            from .models.base import ModelError

            raise ModelError(f"the {cell.kind} cell's readings depend on its whole state "
                             f"({', '.join(cell.state_names)}); a position map does not apply")
        return sensed_codes(arr, scn, self.sensors)


@dataclass(frozen=True, eq=False)
class RegionPolicy(_SensedPolicy):
    """Sensor bits → mode (docs/method.md §4); a code not in ``table`` gets σ0."""

    table: Mapping[int, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensors", tuple(self.sensors))
        object.__setattr__(self, "table", {int(k): int(v) for k, v in dict(self.table).items()})

    def plan(self, scn: Scenario) -> Plan:
        return Plan(kind="region", acts=mode_actuators(scn), sens=self.pairs,
                    table=_code_table(len(self.sensors), self.table, 0))

    def actuators(self, scn: Scenario, positions: np.ndarray) -> np.ndarray:
        table = _code_table(len(self.sensors), self.table, 0)
        return table[self.codes(scn, positions)].astype(np.int64)


#: most memory bits a design keeps between steps
MAX_MEMORY_BITS = 2


@dataclass(frozen=True, eq=False)
class MemoryPolicy(_SensedPolicy):
    """Sensor bits and a memory state → mode and next memory state (a Mealy machine with
    2^``memory_bits`` states, docs/method.md §4): the state is 0 at every start; each step the
    cell reads its code c, applies ``table[(c, m)][0]`` and keeps ``table[(c, m)][1]``. A
    pair not in ``table`` gets σ0 and keeps its memory state."""

    table: Mapping[tuple[int, int], tuple[int, int]] = field(default_factory=dict)
    memory_bits: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensors", tuple(self.sensors))
        bits = self.memory_bits
        if isinstance(bits, bool) or not isinstance(bits, int | np.integer) \
                or not 0 <= bits <= MAX_MEMORY_BITS:
            raise ValueError(f"memory_bits must be an integer in 0..{MAX_MEMORY_BITS}; "
                             f"got {bits!r}")
        m = 1 << int(bits)
        table = {}
        for key, value in dict(self.table).items():
            (code, mem), (mode, nxt) = key, value
            if not (0 <= int(mem) < m and 0 <= int(nxt) < m):
                raise ValueError(f"memory states must be in 0..{m - 1}; got {key} -> {value}")
            table[(int(code), int(mem))] = (int(mode), int(nxt))
        object.__setattr__(self, "memory_bits", int(bits))
        object.__setattr__(self, "table", table)

    @property
    def n_memory(self) -> int:
        return 1 << self.memory_bits

    def plan(self, scn: Scenario) -> Plan:
        m = self.n_memory
        size = (1 << len(self.sensors)) * m
        modes = np.zeros(size, _I32)
        mnext = np.tile(np.arange(m, dtype=_I32), size // m)  # default: keep the state
        for (code, mem), (mode, nxt) in self.table.items():
            modes[code * m + mem] = mode
            mnext[code * m + mem] = nxt
        return Plan(kind="memory", acts=mode_actuators(scn), sens=self.pairs,
                    table=modes, mnext=mnext, n_memory=m)


@dataclass(frozen=True, eq=False)
class ContinuousRegionPolicy(_SensedPolicy):
    """Sensor bits → an imaginary source location (x, y) (docs/method.md §4, §10).

    A code without a location gets σ0. Actuator k + 1 of the plan is the k-th location
    in sorted code order.
    """

    locations: Mapping[int, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensors", tuple(self.sensors))
        object.__setattr__(self, "locations", {
            int(k): (float(v[0]), float(v[1])) for k, v in dict(self.locations).items()})

    def plan(self, scn: Scenario) -> Plan:
        if not scn.cell_model.continuous_actuation:
            from .models.base import ModelError

            raise ModelError(f"continuous actuation (a source anywhere) is the point cell's; "
                             f"the {scn.cell_model.kind} cell acts through its modes")
        codes = sorted(self.locations)
        acts = np.zeros((len(codes) + 1, 3))
        for k, code in enumerate(codes):
            acts[k + 1] = (*self.locations[code], 1.0)
        table = _code_table(len(self.sensors), {c: k + 1 for k, c in enumerate(codes)}, 0)
        return Plan(kind="region", acts=acts, sens=self.pairs, table=table)


def load_policy(path: str | Path) -> RasterPolicy:
    """Read a policy written by :meth:`RasterPolicy.save`."""
    with np.load(path, allow_pickle=False) as data:
        if str(data["kind"]) != "raster":
            raise ValueError(f"{path}: unknown policy kind {data['kind']}")
        return RasterPolicy(data["modes"], data["bounds"])
