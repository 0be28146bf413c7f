"""Which designs exist: subsets of a sensor library × subsets of an actuator library.

A design is a non-empty subset of the scenario's distinct comparators (one per
equivalence class, in library order: for a cell that senses its position alone the exact
classes of the bisector lines, for another cell the classes its readings make over the
sampled census states) and a non-empty subset of its cell model's physical
actuators (1-based, ``cell_model.actuator_labels``). Its modes are σ0 and every mode whose
actuators (``cell_model.mode_uses``) are all in the subset: for the paper's cell mode i
uses actuator i, for the Janus swimmer ``run`` needs propulsion and ``left``/``right``
propulsion and torque. Its id packs both subsets as bit masks over the two libraries,
``id = sensor_mask << n_actuators | actuator_mask``, so ids are stable for a given pair
of libraries and sort sensor set by sensor set (docs/explore.md). A space with a memory
axis (bit counts other than just 0) holds every design once per bit count b, with
``id = (sensor_mask << n_actuators | actuator_mask) << 2 | b`` (docs/explore.md §12).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from ..code_index import MAX_PAIR_SENSORS
from ..scenario import Scenario
from ..sensors import Comparator, SensorError, equivalence_classes

__all__ = ["DesignSpace", "design_space", "parse_design", "parse_memory_bits", "MEMORY_ID_BITS"]

#: bits of a design id that hold its memory bit count (in a space with a memory axis)
MEMORY_ID_BITS = 2


def _popcount(mask: int) -> int:
    return bin(mask).count("1")


@dataclass(frozen=True)
class DesignSpace:
    """The sensor and actuator libraries a sweep draws from, its size bounds, the cell's
    actuator names (actuator i is ``actuator_names[i - 1]``) and the actuators each of its
    modes needs (row order, σ0 first with none)."""

    sensors: tuple[Comparator, ...]
    actuators: tuple[int, ...]
    max_sensors: int
    max_actuators: int
    actuator_names: tuple[str, ...]
    mode_uses: tuple[frozenset[int], ...]
    #: the memory bit counts each (sensor set, actuator subset) is designed with, ascending
    memory_bits: tuple[int, ...] = (0,)

    @property
    def has_memory(self) -> bool:
        """Whether the space has a memory axis (its ids then carry the bit count)."""
        return self.memory_bits != (0,)

    @property
    def sensor_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.sensors)

    def sensor_masks(self) -> list[int]:
        """Every admissible sensor subset as a mask, ascending."""
        return [m for m in range(1, 1 << len(self.sensors))
                if _popcount(m) <= self.max_sensors]

    def actuator_masks(self) -> list[int]:
        """Every admissible actuator subset as a mask, ascending."""
        return [m for m in range(1, 1 << len(self.actuators))
                if _popcount(m) <= self.max_actuators]

    @property
    def size(self) -> int:
        return len(self.sensor_masks()) * len(self.actuator_masks()) * len(self.memory_bits)

    def design_id(self, sensor_mask: int, actuator_mask: int, memory_bits: int = 0) -> int:
        base = (sensor_mask << len(self.actuators)) | actuator_mask
        return (base << MEMORY_ID_BITS) | memory_bits if self.has_memory else base

    def split_id(self, design_id: int) -> tuple[int, int]:
        """(sensor mask, actuator mask) of a design id (its bit count: :meth:`bits_of`)."""
        n = len(self.actuators)
        base = design_id >> MEMORY_ID_BITS if self.has_memory else design_id
        return base >> n, base & ((1 << n) - 1)

    def bits_of(self, design_id: int) -> int:
        """The memory bits of a design id (0 in a space without a memory axis)."""
        return design_id & ((1 << MEMORY_ID_BITS) - 1) if self.has_memory else 0

    # -- tasks: a unit of scoring is one sensor set at one bit count --------------------
    def task_key(self, sensor_mask: int, memory_bits: int = 0) -> int:
        """The store's key of (sensor set, bit count): the sensor mask itself without a
        memory axis, ``sensor_mask << 2 | b`` with one."""
        return (sensor_mask << MEMORY_ID_BITS) | memory_bits if self.has_memory \
            else sensor_mask

    def split_task(self, key: int) -> tuple[int, int]:
        """(sensor mask, memory bits) of a task key."""
        if not self.has_memory:
            return key, 0
        return key >> MEMORY_ID_BITS, key & ((1 << MEMORY_ID_BITS) - 1)

    def task_keys(self) -> list[int]:
        """Every task of the space, sensor set by sensor set, bit counts ascending."""
        return [self.task_key(m, b) for m in self.sensor_masks() for b in self.memory_bits]

    def task_ids(self, key: int) -> list[int]:
        """The design ids a task scores: its sensor set's actuator subsets at its bit count."""
        s, b = self.split_task(key)
        return [self.design_id(s, a, b) for a in self.actuator_masks()]

    @property
    def designs_per_task(self) -> int:
        return len(self.actuator_masks())

    def sensors_of(self, mask: int) -> tuple[Comparator, ...]:
        return tuple(c for k, c in enumerate(self.sensors) if mask >> k & 1)

    def actuators_of(self, mask: int) -> tuple[int, ...]:
        return tuple(a for k, a in enumerate(self.actuators) if mask >> k & 1)

    def modes_of(self, mask: int) -> tuple[int, ...]:
        """The modes an actuator subset makes, ascending: σ0 and every mode whose actuators
        are all in the subset."""
        have = set(self.actuators_of(mask))
        return tuple(m for m, uses in enumerate(self.mode_uses) if uses <= have)

    def library_modes(self) -> tuple[int, ...]:
        """The modes of the whole actuator library (the projection's candidates)."""
        return self.modes_of((1 << len(self.actuators)) - 1)

    def label(self, design_id: int) -> str:
        """``"1/2,1/5:1,2,4"``: the design's sensors and actuators, library order; a design
        with b > 0 memory bits adds them, ``"1/2,1/5:1,2,4:1"``."""
        s, a = self.split_id(design_id)
        b = self.bits_of(design_id)
        return (",".join(c.name for c in self.sensors_of(s)) + ":"
                + ",".join(map(str, self.actuators_of(a))) + (f":{b}" if b else ""))

    @property
    def n_sensor_sets(self) -> int:
        return len(self.sensor_masks())

    def identity(self) -> dict:
        return {"sensors": list(self.sensor_names), "actuators": list(self.actuators),
                "max_sensors": self.max_sensors, "max_actuators": self.max_actuators}


def _sensor_library(scn: Scenario, spec: str | Sequence[str] | None) -> tuple[Comparator, ...]:
    from ..sensors import parse_sensors

    classes = equivalence_classes(scn)
    if spec is None:
        return tuple(c[0] for c in classes)
    try:
        chosen = parse_sensors(spec if isinstance(spec, str) else list(spec), scn)
    except SensorError as err:
        raise SensorError(f"--sensors: {err}") from None
    if not chosen:
        raise SensorError("--sensors: the sensor library is empty; give at least one comparator")
    cls_of = {c: k for k, cls in enumerate(classes) for c in cls}
    seen: dict[int, Comparator] = {}
    for c in chosen:
        k = cls_of[c]
        if k in seen:
            raise SensorError(f"--sensors: {seen[k].name} and {c.name} split the workspace the "
                              "same way; give one comparator of each class")
        seen[k] = c
    return tuple(sorted(chosen, key=lambda c: (c.i, c.j)))


def _actuator_names(scn: Scenario) -> str:
    labels = scn.cell_model.actuator_labels(scn)
    return ", ".join(f"{k} {name}" for k, name in enumerate(labels, start=1))


def actuator_id(scn: Scenario, item: str | int, option: str) -> int:
    """The 1-based id of one of the cell's physical actuators, given by id or by name
    (case-insensitive); SensorError naming ``option`` and the cell's actuators otherwise."""
    labels = scn.cell_model.actuator_labels(scn)
    n = len(labels)
    text = str(item).strip()
    by_name = {name.lower(): k for k, name in enumerate(labels, start=1)}
    if text.lower() in by_name:
        return by_name[text.lower()]
    try:
        a = int(text)
    except ValueError:
        raise SensorError(f"{option}: {text!r} is not an actuator of the "
                          f"{scn.cell_model.kind} cell ({_actuator_names(scn)})") from None
    if not 1 <= a <= n:
        raise SensorError(f"{option}: actuator {a} does not exist; this scenario has "
                          f"1..{n} (σ0 is always available)")
    return a


def _actuator_library(scn: Scenario, spec: str | Sequence[int | str] | None
                      ) -> tuple[int, ...]:
    n = len(scn.cell_model.actuator_labels(scn))
    if spec is None:
        return tuple(range(1, n + 1))
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out = {actuator_id(scn, item, "--actuators") for item in items if str(item).strip()}
    if not out:
        raise SensorError("--actuators: the actuator library is empty; give at least one of "
                          f"1..{n}")
    return tuple(sorted(out))


def design_space(scn: Scenario, sensors: str | Sequence[str] | None = None,
                 actuators: str | Sequence[int | str] | None = None, *,
                 max_sensors: int | None = None, max_actuators: int | None = None,
                 memory_bits: str | int | Sequence[int] | None = None) -> DesignSpace:
    """The design space of ``scn``: validated libraries (default: all distinct comparators,
    all of the cell model's actuators, by id or name), optional bounds on the number of
    sensors and actuators of a design, and its memory bit counts (default 0 alone)."""
    bits = parse_memory_bits(memory_bits)
    lib_s = _sensor_library(scn, sensors)
    lib_a = _actuator_library(scn, actuators)
    for name, value in (("--max-sensors", max_sensors), ("--max-actuators", max_actuators)):
        if value is not None and value < 1:
            raise SensorError(f"{name} must be at least 1; got {value}")
    most = len(lib_s) if max_sensors is None else min(max_sensors, len(lib_s))
    if most > MAX_PAIR_SENSORS:
        raise SensorError(f"--max-sensors: a design is scored with at most {MAX_PAIR_SENSORS} "
                          f"sensors (its transitions are keyed by a code pair in 64 bits); "
                          f"the library has {len(lib_s)}: give --max-sensors "
                          f"{MAX_PAIR_SENSORS} or fewer")
    cell = scn.cell_model
    return DesignSpace(lib_s, lib_a, most,
                       len(lib_a) if max_actuators is None else min(max_actuators, len(lib_a)),
                       tuple(cell.actuator_labels(scn)),
                       tuple(frozenset(u) for u in cell.mode_uses(scn)), bits)


def parse_memory_bits(spec: str | int | Sequence[int] | None) -> tuple[int, ...]:
    """The validated, ascending bit counts of ``--memory-bits`` (``"0,1,2"``; default 0);
    :class:`SensorError` naming it and its rule otherwise."""
    from ..policies import MAX_MEMORY_BITS

    rule = (f"--memory-bits must list distinct bit counts in 0..{MAX_MEMORY_BITS}, like "
            "0,1")
    if spec is None:
        return (0,)
    if isinstance(spec, bool):
        raise SensorError(f"{rule}; got {spec!r}")
    items = [spec] if isinstance(spec, int) else \
        spec.split(",") if isinstance(spec, str) else list(spec)
    out = []
    for item in items:
        text = str(item).strip()
        if isinstance(item, bool) or not text.isdigit() or int(text) > MAX_MEMORY_BITS:
            raise SensorError(f"{rule}; got {spec!r}")
        out.append(int(text))
    if not out or len(set(out)) != len(out):
        raise SensorError(f"{rule}; got {spec!r}")
    return tuple(sorted(out))


def parse_design(space: DesignSpace, text: str) -> int:
    """The id of a design written ``"1/2,1/5:1,2,4"`` (sensors : actuators), or
    ``"1/2,1/5:1,2,4:1"`` (: memory bits, in a store with a memory axis)."""
    if text.count(":") not in (1, 2):
        raise SensorError("--design must be SENSORS:ACTUATORS[:BITS] like '1/2,1/5:1,2,4' or "
                          f"'1/2,1/5:1,2,4:1'; got {text!r}")
    s_text, a_text, *b_text = (p.strip() for p in text.split(":"))
    bits = 0
    if b_text:
        if not b_text[0].isdigit() or int(b_text[0]) not in space.memory_bits:
            raise SensorError(f"--design: memory bits {b_text[0]!r} are not in the store's "
                              f"bit counts ({', '.join(map(str, space.memory_bits))})")
        bits = int(b_text[0])
    elif 0 not in space.memory_bits:
        raise SensorError(f"--design: this store holds designs with "
                          f"{', '.join(map(str, space.memory_bits))} memory bits; give them "
                          f"as a third field, like {text}:{space.memory_bits[0]}")
    names = [s.strip() for s in s_text.split(",") if s.strip()]
    acts = [a.strip() for a in a_text.split(",") if a.strip()]
    if not names or not acts:
        raise SensorError(f"--design needs at least one sensor and one actuator; got {text!r}")
    index = {c.name: k for k, c in enumerate(space.sensors)}
    s_mask = 0
    for name in names:
        if name not in index:
            raise SensorError(f"--design: sensor {name!r} is not in the store's library "
                              f"({', '.join(space.sensor_names)})")
        s_mask |= 1 << index[name]
    a_index = {a: k for k, a in enumerate(space.actuators)}
    by_name = {space.actuator_names[a - 1].lower(): a for a in space.actuators}
    a_mask = 0
    for a in acts:
        a_id = int(a) if a.isdigit() else by_name.get(a.lower())
        if a_id not in a_index:
            raise SensorError(f"--design: actuator {a!r} is not in the store's library "
                              f"({', '.join(map(str, space.actuators))})")
        a_mask |= 1 << a_index[a_id]
    return space.design_id(s_mask, a_mask, bits)
