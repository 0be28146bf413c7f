"""Chemical-comparator sensors and the regions they sense (paper Sec. VI; docs/method.md §7).

A comparator ``(i, j)`` reads 1 where source i's concentration ``1 / max(r_i, eps)^2``
exceeds source j's, i.e. on source i's side of the perpendicular bisector of the two
sources. A set of comparators splits the workspace D into convex *regions*, one per
vector of sensor bits (the region *code*, bit k = reading of sensor k). This module
names and parses sensor sets, computes codes for positions, finds which comparators
are equivalent on D, and builds the exact region geometry (a line arrangement clipped
to D) used to count regions and to draw stratified starts for the projection (docs/method.md §8.2).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cyberfree.scenario import Scenario

__all__ = [
    "Comparator",
    "RegionMap",
    "SensorError",
    "NAMED_DESIGNS",
    "bisector",
    "comparator_library",
    "count_regions",
    "sample_in_sensed",
    "sample_states",
    "sensed_codes",
    "sensed_regions",
    "distinct_comparators",
    "equivalence_classes",
    "parse_sensors",
    "region_codes",
    "region_map",
    "sample_in_regions",
    "sensor_pairs",
]

NAMED_DESIGNS = ("low", "medium", "high")
#: a region code is an int64 bit field, one bit per sensor
MAX_CODE_SENSORS = 62
_REL_TOL = 1e-9  # geometric tolerance, relative to the size of D
_CHUNK = 1 << 15  # positions per block in region_codes (bounds memory, not a per-point loop)
_NAME_RE = re.compile(r"^\s*(\d+)\s*/\s*(\d+)\s*$")


class SensorError(ValueError):
    """A sensor specification that breaks a rule; the message names the rule and the item."""


@dataclass(frozen=True, order=True)
class Comparator:
    """Chemical comparator (i, j), 1-based, i < j: reads 1 where c_i > c_j (docs/method.md §7.1)."""

    i: int
    j: int

    def __post_init__(self) -> None:
        """Reject ids that are not 1-based integers with i < j (one canonical form per pair)."""
        for v in (self.i, self.j):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise SensorError(f"comparator ids must be integers >= 1; got ({self.i}, {self.j})")
        if not self.i < self.j:
            raise SensorError(f"comparator needs i < j; got ({self.i}, {self.j})")

    @property
    def name(self) -> str:
        """The name ``"i/j"`` used in specs, tables and figures."""
        return f"{self.i}/{self.j}"

    @property
    def pair0(self) -> tuple[int, int]:
        """The 0-based source indices ``(i - 1, j - 1)`` for array indexing."""
        return (int(self.i) - 1, int(self.j) - 1)

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True, eq=False)
class RegionMap:
    """Exact convex cells of D sensed by a set of comparators, one per code (docs/method.md §7.2).

    ``codes`` is sorted; ``polygons[k]`` (counter-clockwise vertices, shape (m, 2)),
    ``areas[k]`` and ``centroids[k]`` belong to ``codes[k]``. Arrays are read-only;
    equality is identity (arrays have no single truth value).
    """

    sensors: tuple[Comparator, ...]
    codes: np.ndarray
    polygons: tuple[np.ndarray, ...]
    areas: np.ndarray
    centroids: np.ndarray

    @property
    def n_regions(self) -> int:
        """Number of regions (distinct codes occurring in D)."""
        return int(self.codes.shape[0])

    def index_of(self, codes: np.ndarray) -> np.ndarray:
        """Region index for each code (-1 where the code does not occur in D), for lookups."""
        codes = np.asarray(codes, dtype=np.int64)
        pos = np.searchsorted(self.codes, codes)
        pos_c = np.minimum(pos, max(self.n_regions - 1, 0))
        hit = (self.n_regions > 0) & (self.codes[pos_c] == codes)
        return np.where(hit, pos_c, -1).astype(np.int64)


# ----------------------------------------------------------------------------------------
# Library and parsing
# ----------------------------------------------------------------------------------------
def comparator_library(scn: Scenario) -> tuple[Comparator, ...]:
    """All comparators i < j of the scenario's sources, lexicographic (paper Sec. VI)."""
    n = scn.n_sources
    return tuple(Comparator(i, j) for i in range(1, n + 1) for j in range(i + 1, n + 1))


def _parse_item(item: object, n: int) -> Comparator:
    """One sensor name or Comparator, checked against n sources (see parse_sensors)."""
    if isinstance(item, Comparator):
        i, j = int(item.i), int(item.j)
        label = item.name
    elif isinstance(item, str):
        label = item.strip()
        if not label:
            raise SensorError("sensor list has an empty item (check for a stray comma)")
        m = _NAME_RE.match(label)
        if m is None:
            raise SensorError(
                f"sensor {label!r} is malformed: a comparator is written 'i/j' with "
                "source ids i and j, e.g. '1/2'"
            )
        i, j = int(m.group(1)), int(m.group(2))
    else:
        raise SensorError(f"sensor {item!r} is neither a name 'i/j' nor a Comparator")
    if i == j:
        raise SensorError(f"sensor {label!r} compares source {i} with itself; need i != j")
    for v in (i, j):
        if not 1 <= v <= n:
            raise SensorError(
                f"sensor {label!r} names unknown source {v}; source ids are 1..{n}"
            )
    return Comparator(min(i, j), max(i, j))


def parse_sensors(spec: str | Sequence[str | Comparator], scn: Scenario) -> tuple[Comparator, ...]:
    """Sensors from a design name or a list of comparator names, in bit order (docs/method.md §7.3).

    ``spec`` is ``"low"`` (1/2, 1/5), ``"medium"`` (1/2, 1/3, …, 1/n: source 1 against
    every other source), ``"high"`` (``distinct_comparators``), a comma-separated string
    such as ``"1/2, 3/6"`` or a sequence of names / :class:`Comparator`. The user's order
    is kept (it is the bit order of region codes). A reversed name ``"2/1"`` is normalised
    to ``1/2`` (the same sensor with its output inverted spans the same regions). Raises
    :class:`SensorError` for an empty list, a malformed name ("1-2", "a/b", "1/1"), an
    unknown source id, or a duplicate (after normalisation).
    """
    n = scn.n_sources
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key == "low":
            items: Sequence[str | Comparator] = ("1/2", "1/5")
        elif key == "medium":
            items = tuple(f"1/{j}" for j in range(2, n + 1))
        elif key == "high":
            items = distinct_comparators(scn)
        elif not key:
            raise SensorError("sensor list is empty: give a design (low, medium, high) "
                              "or comparators like '1/2,3/6'")
        else:
            items = spec.split(",")
        design = key if key in NAMED_DESIGNS else None
    else:
        items = list(spec)
        design = None
        if not items:
            raise SensorError("sensor list is empty: give at least one comparator like '1/2'")
    try:
        sensors = tuple(_parse_item(it, n) for it in items)
    except SensorError as err:
        if design is not None:
            raise SensorError(f"sensor design '{design}' does not fit this scenario "
                              f"({n} sources): {err}") from None
        raise
    if not sensors:
        raise SensorError("sensor list is empty: give at least one comparator like '1/2'")
    seen: set[Comparator] = set()
    for s in sensors:
        if s in seen:
            raise SensorError(f"sensor '{s.name}' is listed twice; each comparator may "
                              "appear once")
        seen.add(s)
    if len(sensors) > MAX_CODE_SENSORS:
        raise SensorError(f"too many sensors ({len(sensors)}); at most {MAX_CODE_SENSORS} fit "
                          "in a region code")
    return sensors


def sensor_pairs(sensors: Sequence[Comparator]) -> np.ndarray:
    """The sensors as an int64 (ns, 2) array of 0-based source indices, for compiled kernels."""
    return np.asarray([s.pair0 for s in sensors], dtype=np.int64).reshape(-1, 2)


# ----------------------------------------------------------------------------------------
# Readings
# ----------------------------------------------------------------------------------------
def region_codes(positions: np.ndarray, scn: Scenario,
                 sensors: Sequence[Comparator]) -> np.ndarray:
    """Region code of each position (..., 2): bit k is sensor k's reading (docs/method.md §7.1).

    Reading ``max(r_i, eps) < max(r_j, eps)`` (squared, so no root and no division): a
    position on a source gives ``eps`` there and stays finite.
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim == 0 or pos.shape[-1] != 2:
        raise ValueError(f"positions must have shape (..., 2); got {pos.shape}")
    sensors = tuple(sensors)
    if len(sensors) > MAX_CODE_SENSORS:
        raise SensorError(f"too many sensors ({len(sensors)}); at most {MAX_CODE_SENSORS} fit "
                          "in a region code")
    out_shape = pos.shape[:-1]
    flat = pos.reshape(-1, 2)
    codes = np.zeros(flat.shape[0], dtype=np.int64)
    if not sensors:
        return codes.reshape(out_shape)
    pairs = sensor_pairs(sensors)
    used = np.unique(pairs)
    src = scn.source_xy[used]  # (u, 2)
    col = np.searchsorted(used, pairs)  # (ns, 2) rows into the distance block
    eps2 = float(scn.dynamics.eps) ** 2
    for start in range(0, flat.shape[0], _CHUNK):  # blocks bound memory and stay in cache
        x, y = flat[start:start + _CHUNK, 0], flat[start:start + _CHUNK, 1]
        r2 = np.maximum((x[None, :] - src[:, :1]) ** 2 + (y[None, :] - src[:, 1:]) ** 2, eps2)
        acc = codes[start:start + _CHUNK]  # a view: filled in place
        for k, (ci, cj) in enumerate(col):  # loop over sensors, vectorised over positions
            acc |= (r2[ci] < r2[cj]).astype(np.int64) << np.int64(k)
    return codes.reshape(out_shape)


def sensed_codes(states: np.ndarray, scn: Scenario,
                 sensors: Sequence[Comparator]) -> np.ndarray:
    """Region code of each state (n, d) as the cell model reads it (docs/models.md §1): from
    the position alone (:func:`region_codes`) or, for a model whose readings depend on more
    (the Janus cap), through its compiled reading."""
    st = np.ascontiguousarray(np.asarray(states, dtype=np.float64))
    cell = scn.cell_model
    if cell.senses_position_only():
        return region_codes(st[..., :2], scn, sensors)
    from .models.generate import kernels_for
    from .noise import NoiseModel

    flat = st.reshape(-1, cell.dim)
    par = np.ascontiguousarray(cell.step_parameters(scn, NoiseModel()), dtype=np.float64)
    gk = kernels_for(type(cell), cell.dim, cell.mode_rows(scn).shape[1], scn.n_sources,
                     len(par))
    codes = gk.state_codes(flat, par, np.ascontiguousarray(scn.source_xy),
                           float(scn.dynamics.eps) ** 2, sensor_pairs(tuple(sensors)))
    return codes.reshape(st.shape[:-1])


#: states sampled to find the regions of a cell whose readings depend on more than position
CENSUS_STATES = 200_000
#: their seed (a fixed one: the regions of a design are a property of the cell)
CENSUS_SEED = 20260101


def sample_states(scn: Scenario, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` states: positions uniform in D, the other coordinates from the cell model."""
    (x0, x1), (y0, y1) = scn.bounds
    cell = scn.cell_model
    st = np.zeros((n, cell.dim))
    st[:, 0] = rng.uniform(x0, x1, n)
    st[:, 1] = rng.uniform(y0, y1, n)
    st[:, 2:] = cell.sample_rest(rng, n)
    return st


def sensed_regions(scn: Scenario, sensors: Sequence[Comparator]) -> RegionMap:
    """The regions a cell can sense with ``sensors``: the exact polygons of D
    (:func:`region_map`) when readings depend on the position alone; otherwise the codes
    read over :data:`CENSUS_STATES` sampled states (no polygons; ``areas`` is the share
    of states, ``centroids`` their mean position), docs/models.md §1."""
    sensors = tuple(sensors)
    if scn.cell_model.senses_position_only():
        return region_map(scn, sensors)
    key = (scn.fingerprint, tuple(c.name for c in sensors))
    if key in _CENSUS_MAPS:
        return _CENSUS_MAPS[key]
    st = _census_states(scn)
    codes = sensed_codes(st, scn, sensors)
    uniq, inv, counts = np.unique(codes, return_inverse=True, return_counts=True)
    (x0, x1), (y0, y1) = scn.bounds
    cx = np.bincount(inv, weights=st[:, 0], minlength=len(uniq)) / counts
    cy = np.bincount(inv, weights=st[:, 1], minlength=len(uniq)) / counts
    rmap = RegionMap(sensors, _frozen(uniq.astype(np.int64)), (),
                     _frozen(counts / counts.sum() * (x1 - x0) * (y1 - y0)),
                     _frozen(np.column_stack([cx, cy])))
    if len(_CENSUS_MAPS) >= _CENSUS_MEMO:
        _CENSUS_MAPS.pop(next(iter(_CENSUS_MAPS)))
    _CENSUS_MAPS[key] = rmap
    return rmap


_CENSUS_MEMO = 256  # census region maps kept per process (a projection reads its own twice)
_CENSUS_MAPS: dict[tuple, RegionMap] = {}
_CENSUS_STATES: dict[str, np.ndarray] = {}


def _census_states(scn: Scenario) -> np.ndarray:
    """The census states of a scenario's cell (drawn once per process)."""
    if scn.fingerprint not in _CENSUS_STATES:
        _CENSUS_STATES.clear()
        _CENSUS_STATES[scn.fingerprint] = sample_states(
            scn, CENSUS_STATES, np.random.default_rng(CENSUS_SEED))
    return _CENSUS_STATES[scn.fingerprint]


class _DrawStream:
    """The rejection sampler's stream of states for one (scenario, seed), kept per process
    in rounds of ``CENSUS_STATES // 4`` with their codes under every comparator of the
    scenario: a projection onto any sensor set draws the same states in the same order, so
    a sweep draws and reads them once and picks each set's bits (docs/models.md §1)."""

    _current: _DrawStream | None = None

    def __init__(self, scn: Scenario, seed: int) -> None:
        self.key = (scn.fingerprint, int(seed))
        self.scn = scn
        self.rng = np.random.default_rng(seed)
        self.rounds: list[tuple[np.ndarray, np.ndarray]] = []
        lib = comparator_library(scn)
        self.library = lib if len(lib) <= MAX_CODE_SENSORS else None
        self.bit = {c: k for k, c in enumerate(lib)}

    @classmethod
    def of(cls, scn: Scenario, seed: int) -> _DrawStream:
        """The stream of (scn, seed), this process's one kept stream when it matches."""
        cur = cls._current
        if cur is None or cur.key != (scn.fingerprint, int(seed)):
            cur = cls._current = cls(scn, seed)
        return cur

    def round(self, r: int, sensors: Sequence[Comparator]) -> tuple[np.ndarray, np.ndarray]:
        """Round r's states and their codes under ``sensors`` (rounds are drawn in order)."""
        while len(self.rounds) <= r:
            st = sample_states(self.scn, CENSUS_STATES // 4, self.rng)
            lib = (sensed_codes(st, self.scn, self.library) if self.library is not None
                   else np.zeros(0, np.int64))
            self.rounds.append((st, lib))
        st, lib = self.rounds[r]
        if self.library is None:  # more comparators than one code holds: read the set's
            return st, sensed_codes(st, self.scn, sensors)
        codes = np.zeros(len(st), np.int64)
        for q, c in enumerate(sensors):
            codes |= ((lib >> np.int64(self.bit[c])) & np.int64(1)) << np.int64(q)
        return st, codes


_LUT_SENSORS = 20


def sample_in_sensed(scn: Scenario, rmap: RegionMap, n_per_region: int, seed: int,
                     max_draws: int = 20 * CENSUS_STATES) -> np.ndarray:
    """Up to ``n_per_region`` states reading each code of ``rmap``, by rejection from
    :func:`sample_states` (seeded), grouped in codes order (docs/models.md §1). A code too
    rare to fill in ``max_draws`` states keeps the states found."""
    want = rmap.n_regions
    found: list[list[np.ndarray]] = [[] for _ in range(want)]
    have = np.zeros(want, np.int64)
    drawn = 0
    stream = _DrawStream.of(scn, seed)
    lut = None  # code → region index by one gather, where the codes are few
    if len(rmap.sensors) <= _LUT_SENSORS:
        lut = np.full(1 << len(rmap.sensors), -1, np.int64)
        lut[rmap.codes] = np.arange(want)
    while drawn < max_draws and have.min(initial=n_per_region) < n_per_region:
        st, codes = stream.round(drawn // (CENSUS_STATES // 4), rmap.sensors)
        drawn += len(st)
        idx = rmap.index_of(codes) if lut is None else lut[codes]
        # the states of codes still short, grouped by code in draw order within (16-bit
        # keys: numpy's stable radix sort); codes off the map (-1) are never short
        short = np.append(have < n_per_region, False)
        cand = np.flatnonzero(short[idx])
        sub = idx[cand]
        order = np.argsort(sub.astype(np.int16) if want < 1 << 15 else sub, kind="stable")
        first = np.searchsorted(sub[order], np.arange(want + 1))
        for k in np.flatnonzero(short[:-1]):
            take = cand[order[first[k]:first[k + 1]]][: n_per_region - have[k]]
            if len(take):
                found[k].append(st[take])
                have[k] += len(take)
    parts = [np.concatenate(f) for f in found if f]
    return np.concatenate(parts) if parts else np.zeros((0, scn.cell_model.dim))


# ----------------------------------------------------------------------------------------
# Bisector geometry and equivalence
# ----------------------------------------------------------------------------------------
def bisector(comp: Comparator, scn: Scenario) -> tuple[np.ndarray, float]:
    """Unit normal n and offset c of the bisector: reads 1 iff n·p < c (docs/method.md §7.1).

    For coincident sources (no bisector) returns n = 0, c = 0: the comparator never reads 1.
    """
    a, b = scn.source_xy[list(comp.pair0)]
    n = b - a
    c = 0.5 * (float(b @ b) - float(a @ a))
    norm = float(np.hypot(*n))
    if norm == 0.0:
        return np.zeros(2), 0.0
    return n / norm, c / norm


def _scale(scn: Scenario) -> float:
    """Length scale of D for geometric tolerances."""
    b = scn.bounds
    return float(max(b[0, 1] - b[0, 0], b[1, 1] - b[1, 0], np.abs(b).max()))


def _corners(scn: Scenario) -> np.ndarray:
    """Corners of D, counter-clockwise from (x0, y0)."""
    (x0, x1), (y0, y1) = scn.bounds
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _lines(scn: Scenario, sensors: Sequence[Comparator]) -> tuple[np.ndarray, np.ndarray]:
    """Canonical (sign-fixed) unit lines (k, 3) = (nx, ny, c) and whether each cuts D's interior."""
    rows = [bisector(s, scn) for s in sensors]
    lines = np.array([[n[0], n[1], c] for n, c in rows], dtype=np.float64).reshape(-1, 3)
    nx, ny = lines[:, 0], lines[:, 1]
    flip = (nx < -1e-12) | ((np.abs(nx) <= 1e-12) & (ny < 0))
    lines = np.where(flip[:, None], -lines, lines)
    tol = _REL_TOL * _scale(scn)
    s = _corners(scn) @ lines[:, :2].T - lines[:, 2]  # (4, k) signed distances
    nonzero = np.hypot(nx, ny) > 0
    cuts = nonzero & (s.max(axis=0) > tol) & (s.min(axis=0) < -tol)
    return lines, cuts


def _line_groups(scn: Scenario, sensors: Sequence[Comparator]) -> tuple[np.ndarray, np.ndarray]:
    """Group label per sensor (same label = same split of D) and whether the group cuts D."""
    lines, cuts = _lines(scn, sensors)
    tol = _REL_TOL * _scale(scn)
    same = (np.abs(lines[:, None, :2] - lines[None, :, :2]).max(axis=2) <= 1e-9) & (
        np.abs(lines[:, None, 2] - lines[None, :, 2]) <= tol)
    same &= cuts[:, None] & cuts[None, :]
    same |= ~cuts[:, None] & ~cuts[None, :]  # all constant-on-D sensors split D trivially
    label = np.argmax(same, axis=1)  # first equivalent sensor (same is reflexive)
    return label, cuts


def equivalence_classes(scn: Scenario) -> tuple[tuple[Comparator, ...], ...]:
    """Library comparators grouped by identical split of D up to complement (docs/method.md §7.1).

    Exact, from the bisector lines: two comparators whose bisectors cut the interior of
    D are equivalent iff the lines coincide. Comparators whose bisector misses the
    interior of D are constant on D; they all induce the trivial split and form one class
    together. Each class is sorted; classes are ordered by their first member.
    A cell that reads more than its position (the Janus cap: comparators on one bisector
    then differ) groups comparators that read alike, or complementary, on every census
    state of :func:`sensed_regions` (docs/method.md §14).
    """
    lib = comparator_library(scn)
    if not lib:
        return ()
    if not scn.cell_model.senses_position_only():
        return _census_classes(scn, lib)
    label, _ = _line_groups(scn, lib)
    classes = [tuple(sorted(s for s, lab in zip(lib, label, strict=True) if lab == g))
               for g in np.unique(label)]
    return tuple(sorted(classes, key=lambda c: c[0]))


_CENSUS_CLASSES: dict[str, tuple[tuple[Comparator, ...], ...]] = {}


def _census_classes(scn: Scenario, lib: Sequence[Comparator]
                    ) -> tuple[tuple[Comparator, ...], ...]:
    """Comparators grouped by their readings on the census states, up to complement."""
    if scn.fingerprint in _CENSUS_CLASSES:
        return _CENSUS_CLASSES[scn.fingerprint]
    states = _census_states(scn)
    groups: dict[bytes, list[Comparator]] = {}
    for c in lib:
        bits = sensed_codes(states, scn, [c]).astype(np.uint8)
        if bits[0]:
            bits ^= 1  # a complement splits the same way
        groups.setdefault(bits.tobytes(), []).append(c)
    out = tuple(sorted((tuple(sorted(g)) for g in groups.values()), key=lambda g: g[0]))
    _CENSUS_CLASSES[scn.fingerprint] = out
    return out


def distinct_comparators(scn: Scenario) -> tuple[Comparator, ...]:
    """First member of each equivalence class: the library without redundant splits.

    The equivalence is decided exactly, up to complement (docs/method.md §7.1).
    """
    return tuple(c[0] for c in equivalence_classes(scn))


# ----------------------------------------------------------------------------------------
# Exact region geometry
# ----------------------------------------------------------------------------------------
def _polygon_area_centroid(poly: np.ndarray) -> tuple[float, np.ndarray]:
    """Shoelace area and area centroid of a counter-clockwise polygon."""
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * float(cross.sum())
    if area <= 0.0:
        return 0.0, poly.mean(axis=0)
    cx = float(((x + xn) * cross).sum()) / (6.0 * area)
    cy = float(((y + yn) * cross).sum()) / (6.0 * area)
    return area, np.array([cx, cy])


def _clip(poly: np.ndarray, s: np.ndarray, keep_negative: bool, tol: float) -> np.ndarray:
    """Part of a convex polygon on one side of a line, given vertex signed distances s.

    Vertices within tol of the line count as on it (kept on both sides, no new vertex),
    so no zero-area sliver is created.
    """
    sd = s if keep_negative else -s
    inside = sd <= tol
    s_next = np.roll(sd, -1)
    p_next = np.roll(poly, -1, axis=0)
    crosses = ((sd < -tol) & (s_next > tol)) | ((sd > tol) & (s_next < -tol))
    t = np.divide(sd, sd - s_next, out=np.zeros_like(sd), where=crosses)
    cut = poly + t[:, None] * (p_next - poly)
    cand = np.stack([poly, cut], axis=1).reshape(-1, 2)  # vertex k, then crossing on edge k
    mask = np.stack([inside, crosses], axis=1).reshape(-1)
    return cand[mask]


def region_map(scn: Scenario, sensors: Sequence[Comparator]) -> RegionMap:
    """Exact regions of D for a sensor set: D split by each distinct bisector (docs/method.md §7.2).

    Starts from the rectangle D and cuts every convex cell by each distinct bisector line
    in turn (half-plane clipping with a small tolerance); coincident lines of equivalent
    sensors cut once, and lines missing D's interior do not cut. Each final cell's code is
    ``region_codes`` of its centroid, so every bit is assigned, equivalent sensors included.
    """
    sensors = tuple(sensors)
    tol = _REL_TOL * _scale(scn)
    polys: list[np.ndarray] = [_corners(scn)]
    if sensors:
        label, cuts = _line_groups(scn, sensors)
        lines, _ = _lines(scn, sensors)
        for k in np.unique(label[cuts]):
            n, c = lines[k, :2], lines[k, 2]
            nxt: list[np.ndarray] = []
            for poly in polys:  # loop over cells (few), not over points
                s = poly @ n - c
                if s.max() > tol and s.min() < -tol:
                    nxt.extend((_clip(poly, s, True, tol), _clip(poly, s, False, tol)))
                else:
                    nxt.append(poly)
            polys = nxt
    ac = [_polygon_area_centroid(p) for p in polys]
    keep = [k for k, (a, _) in enumerate(ac) if a > tol * tol]
    polys = [polys[k] for k in keep]
    areas = np.array([ac[k][0] for k in keep], dtype=np.float64)
    centroids = np.array([ac[k][1] for k in keep], dtype=np.float64).reshape(-1, 2)
    codes = region_codes(centroids, scn, sensors)
    order = np.argsort(codes, kind="stable")
    codes = codes[order]
    if np.any(np.diff(codes) == 0):  # cannot happen for a line arrangement; guard anyway
        raise RuntimeError("region_map: two cells share a code; sensor geometry is degenerate")
    return RegionMap(
        sensors=sensors,
        codes=_frozen(codes),
        polygons=tuple(_frozen(polys[k]) for k in order),
        areas=_frozen(areas[order]),
        centroids=_frozen(centroids[order]),
    )


def _frozen(arr: np.ndarray) -> np.ndarray:
    """A read-only copy, so a frozen RegionMap cannot be changed through its arrays."""
    out = np.array(arr, copy=True)
    out.setflags(write=False)
    return out


def count_regions(scn: Scenario, sensors: Sequence[Comparator]) -> int:
    """Number of distinct sensed regions of D, exact (docs/method.md §7.2)."""
    return region_map(scn, sensors).n_regions


def sample_in_regions(rmap: RegionMap, n_per_region: int,
                      seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n uniform points inside each region, grouped in codes order, seeded (docs/method.md §8.2).

    Each convex cell is fan-triangulated; a triangle is picked with probability
    proportional to its area and a point drawn uniformly in it. Returns ``starts``
    (R * n, 2) and ``region_index`` (R * n,) int64 into ``rmap.codes``.
    """
    if n_per_region < 0:
        raise ValueError(f"n_per_region must be >= 0; got {n_per_region}")
    nreg = rmap.n_regions
    rng = np.random.default_rng(seed)
    if nreg == 0 or n_per_region == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    sizes = np.array([p.shape[0] - 2 for p in rmap.polygons], dtype=np.int64)
    a = np.concatenate([np.repeat(p[:1], p.shape[0] - 2, axis=0) for p in rmap.polygons])
    b = np.concatenate([p[1:-1] for p in rmap.polygons])
    c = np.concatenate([p[2:] for p in rmap.polygons])
    u, v = (b - a).T, (c - a).T
    tri_area = np.abs(0.5 * (u[0] * v[1] - u[1] * v[0]))
    tri_reg = np.repeat(np.arange(nreg), sizes)
    first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    cum = np.cumsum(tri_area)
    reg_lo = cum[first] - tri_area[first]  # cumulative area before each region
    reg_area = np.bincount(tri_reg, weights=tri_area, minlength=nreg)
    region_index = np.repeat(np.arange(nreg, dtype=np.int64), n_per_region)
    w = rng.random(region_index.shape[0])
    r = rng.random((region_index.shape[0], 2))
    target = reg_lo[region_index] + w * reg_area[region_index]
    tri = np.searchsorted(cum, target, side="right")
    tri = np.clip(tri, first[region_index], first[region_index] + sizes[region_index] - 1)
    flip = r.sum(axis=1) > 1.0
    r = np.where(flip[:, None], 1.0 - r, r)
    starts = a[tri] + r[:, :1] * (b[tri] - a[tri]) + r[:, 1:] * (c[tri] - a[tri])
    return starts, region_index
