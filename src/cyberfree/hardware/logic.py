"""Truth table of a region policy and its minimised sum-of-products logic (docs/method.md §9.1).

A region policy maps the code of a sensor region (sensor k is bit k, LSB first; a
comparator "i/j" reads 1 when source i's concentration exceeds source j's) to a mode
(0 = no actuation, n = attraction to source n). Each actuator n gets one enable output
``a<n>`` that is 1 exactly when the mode is n (one-hot). Codes that never occur in the
workspace are don't-cares.

Minimisation is sympy's ``SOPform`` (Quine-McCluskey with don't-cares). Handed all 10
variables and ~1000 don't-cares it needs ~30 s per output (9: ~3 s, 8: ~0.2 s, 7: ~20 ms),
so it is run over *supports* instead: sets of sensors whose bits alone tell the actuator's
codes from the other occurring codes. Any correct SOP uses only the sensors of some
separating set, and over that set it is an SOP of the projected problem, so minimising
over the smallest separating sets (and those one sensor larger) loses little: on two
random 10-sensor tables (30 codes, 6 actuators) it gave 54 and 57 literals where SOPform
over all 10 variables (~3 min per table) gave 52 and 58.
When even the smallest separating set is too large, the problem is split on one sensor
(Shannon cofactors) first. Covers are then expanded against the off-set and made
irredundant, and every design is verified on every occurring code.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import itertools
import json
import keyword
import re
from collections.abc import Iterable, Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..cache import cache_dir
from ._files import write_text_atomic

if TYPE_CHECKING:  # sympy is imported where a cover is computed (most are kept on disk)
    import sympy

MAX_LOGIC_SENSORS = 16
"""Most sensors a design's logic is built for: its truth table has 2^sensors rows (the
paper's library has 10 distinct comparators)."""

CONFLICT = -1
"""Mode reported by :func:`evaluate_logic` when more than one enable is on (a don't-care code)."""

DESIGN_FORMAT = 2
"""Version of the ``design.json`` layout (:meth:`LogicDesign.to_dict`): 2 adds
``memory_bits`` and, with memory, ``memory_table``; a file without ``format`` is version 1
(no memory)."""

MAX_MEMORY_BITS = 2
"""Most memory bits (state-register flip-flops) a design's logic is built for."""

# Verilog-2005 / SystemVerilog keywords that a sanitised name could collide with.
_VERILOG_KEYWORDS = frozenset(
    """always and assign automatic begin buf bufif0 bufif1 case casex casez cell cmos config
    deassign default defparam design disable edge else end endcase endconfig endfunction
    endgenerate endmodule endprimitive endspecify endtable endtask event for force forever
    fork function generate genvar highz0 highz1 if ifnone incdir include initial inout input
    instance integer join large liblist library localparam macromodule medium module nand
    negedge nmos nor noshowcancelled not notif0 notif1 or output parameter pmos posedge
    primitive pull0 pull1 pulldown pullup pulsestyle_onevent pulsestyle_ondetect rcmos real
    realtime reg release repeat rnmos rpmos rtran rtranif0 rtranif1 scalared showcancelled
    signed small specify specparam strong0 strong1 supply0 supply1 table task time tran
    tranif0 tranif1 tri tri0 tri1 triand trior trireg unsigned use uwire vectored wait wand
    weak0 weak1 while wire wor xnor xor bit byte int logic longint shortint string struct
    union enum typedef class""".split()
)


class LogicVerificationError(RuntimeError):
    """Raised when minimised logic disagrees with its truth table on an occurring code."""


def variable_name(sensor: str) -> str:
    """Return an identifier safe for sympy and Verilog for a sensor name, e.g. "1/2" -> "s1_2"."""
    body = re.sub(r"[^0-9A-Za-z_]+", "_", sensor.strip()).strip("_") or "x"
    name = f"s{body}"
    if name in _VERILOG_KEYWORDS or keyword.iskeyword(name):
        name += "_"
    return name


def memory_variable(bit: int) -> str:
    """Identifier of memory bit ``bit`` (``m0``, ``m1``): a logic input fed by the state
    register; sensor identifiers all start with ``s``, so the two never collide."""
    return f"m{bit}"


def _variable_names(sensors: Sequence[str]) -> tuple[str, ...]:
    """Sanitised, unique variable names for the sensors (suffixes resolve collisions)."""
    names: list[str] = []
    seen: set[str] = set()
    for k, s in enumerate(sensors):
        name = variable_name(s)
        if name in seen:
            name = f"{name}_{k}"
        while name in seen:
            name += "_"
        seen.add(name)
        names.append(name)
    return tuple(names)


def _same_keys(table: Mapping[Any, Any], keys: Sequence[Any], missing: str, extra: str
               ) -> None:
    """ValueError unless ``table`` holds exactly ``keys`` (the first few listed)."""
    lacking = [k for k in keys if k not in table]
    if lacking:
        raise ValueError(missing.format(lacking[:5]))
    beyond = sorted(set(table) - set(keys))
    if beyond:
        raise ValueError(extra.format(beyond[:5]))


@dataclass(frozen=True)
class TruthTable:
    """Input bits -> mode (and next memory state) for the occurring input codes; the input
    of the hardware layer.

    The inputs are the sensor bits (bit k = sensor k) and, with ``memory_bits`` b > 0, the
    b memory bits above them (bit n + j = memory bit j): an input code is
    ``region_code | memory_state << n_sensors``. ``next_state`` maps each occurring input
    code to the memory state the register takes (empty when b = 0).
    """

    sensors: tuple[str, ...]
    codes: tuple[int, ...]
    table: Mapping[int, int]
    modes: tuple[int, ...]
    memory_bits: int
    next_state: Mapping[int, int]

    def __init__(
        self,
        sensors: Sequence[str],
        codes: Iterable[int],
        table: Mapping[int, int],
        modes: Iterable[int],
        memory_bits: int = 0,
        next_state: Mapping[int, int] | None = None,
    ) -> None:
        sensors_t = tuple(str(s) for s in sensors)
        codes_t = tuple(sorted({int(c) for c in codes}))
        modes_t = tuple(sorted({int(m) for m in modes} - {0}))
        n = len(sensors_t)
        if not 1 <= n <= MAX_LOGIC_SENSORS:
            raise ValueError(f"need 1..{MAX_LOGIC_SENSORS} sensors, got {n}")
        if isinstance(memory_bits, bool) or not 0 <= int(memory_bits) <= MAX_MEMORY_BITS:
            raise ValueError(f"memory_bits must be an integer in 0..{MAX_MEMORY_BITS}; "
                             f"got {memory_bits!r}")
        b = int(memory_bits)
        if len(set(sensors_t)) != n:
            raise ValueError(f"sensor names must be distinct: {sensors_t}")
        if not codes_t:
            raise ValueError("at least one occurring code is needed")
        bad = [c for c in codes_t if not 0 <= c < (1 << (n + b))]
        if bad:
            raise ValueError(f"codes out of range for {n} sensors and {b} memory bits: "
                             f"{bad[:5]}")
        nxt = {int(c): int(v) for c, v in (next_state or {}).items()}
        if b and sorted(nxt) != list(codes_t):
            raise ValueError("next_state must give the next memory state of exactly the "
                             "occurring codes")
        if not b and nxt:
            raise ValueError("next_state needs memory_bits > 0")
        if any(not 0 <= v < (1 << b) for v in nxt.values()):
            raise ValueError(f"next memory states must be in 0..{(1 << b) - 1}")
        tab = {int(c): int(m) for c, m in table.items()}
        _same_keys(tab, codes_t, "table has no mode for occurring codes {}",
                   "table has codes that are not occurring codes: {}")
        unknown = sorted({m for m in tab.values() if m != 0 and m not in modes_t})
        if unknown:
            raise ValueError(f"table uses modes {unknown} not among the modes {modes_t}")
        object.__setattr__(self, "sensors", sensors_t)
        object.__setattr__(self, "codes", codes_t)
        object.__setattr__(self, "table", MappingProxyType({c: tab[c] for c in codes_t}))
        object.__setattr__(self, "modes", modes_t)
        object.__setattr__(self, "memory_bits", b)
        object.__setattr__(self, "next_state", MappingProxyType(
            {c: nxt[c] for c in codes_t} if b else {}))

    @classmethod
    def mealy(
        cls,
        sensors: Sequence[str],
        regions: Iterable[int],
        table: Mapping[tuple[int, int], tuple[int, int]],
        modes: Iterable[int],
        memory_bits: int,
    ) -> TruthTable:
        """The truth table of a Mealy table {(region code, memory state): (mode, next
        state)} over every occurring region × every one of the 2^``memory_bits`` states."""
        n, b = len(tuple(sensors)), int(memory_bits)
        regions_t = sorted({int(c) for c in regions})
        pairs = [(c, m) for c in regions_t for m in range(1 << max(b, 0))]
        tab = {(int(c), int(m)): (int(v[0]), int(v[1])) for (c, m), v in table.items()}
        _same_keys(tab, pairs, "memory table has no entry for (code, memory) {}",
                   "memory table has pairs outside regions × states: {}")
        codes = [c | m << n for c, m in pairs]
        return cls(sensors, codes, {c | m << n: tab[(c, m)][0] for c, m in pairs}, modes, b,
                   {c | m << n: tab[(c, m)][1] for c, m in pairs} if b else None)

    def __hash__(self) -> int:
        return hash((self.sensors, self.codes, tuple(self.table.items()), self.modes,
                     self.memory_bits, tuple(self.next_state.items())))

    def __reduce__(self) -> tuple[Any, ...]:
        # The read-only mapping proxy does not pickle; rebuild from plain data instead.
        return (TruthTable, (self.sensors, self.codes, dict(self.table), self.modes,
                             self.memory_bits, dict(self.next_state) or None))

    @property
    def n_sensors(self) -> int:
        """Number of sensor bits."""
        return len(self.sensors)

    @property
    def n_inputs(self) -> int:
        """Number of input bits of the logic: sensors, then memory bits."""
        return len(self.sensors) + self.memory_bits

    @property
    def inputs(self) -> tuple[str, ...]:
        """Label per input bit: the sensor names, then ``m0``, ``m1`` for the memory bits."""
        return self.sensors + self.memory_variables

    @property
    def memory_variables(self) -> tuple[str, ...]:
        """Identifier per memory bit (``m0``, ``m1``); empty without memory."""
        return tuple(memory_variable(j) for j in range(self.memory_bits))

    @property
    def variables(self) -> tuple[str, ...]:
        """Identifier per input bit, safe in sympy and Verilog (e.g. "s1_2" for "1/2"), the
        memory bits' (``m0``, ``m1``) last."""
        return _variable_names(self.sensors) + self.memory_variables

    def split(self, code: int) -> tuple[int, int]:
        """(region code, memory state) of an input code."""
        return code & ((1 << self.n_sensors) - 1), code >> self.n_sensors

    def state_bit(self, bit: int) -> TruthTable:
        """Input code -> bit ``bit`` of the next memory state, as a one-actuator table (the
        minimiser's input for that register bit)."""
        return TruthTable(self.sensors, self.codes,
                          {c: (v >> bit) & 1 for c, v in self.next_state.items()}, (1,),
                          self.memory_bits, self.next_state)

    @property
    def used_modes(self) -> tuple[int, ...]:
        """Actuators (non-zero modes) that the table switches on somewhere, ascending."""
        return tuple(sorted({m for m in self.table.values() if m != 0}))

    @property
    def dont_cares(self) -> tuple[int, ...]:
        """Codes that never occur (only listed for tests and small tables)."""
        occurring = set(self.codes)
        return tuple(c for c in range(1 << self.n_inputs) if c not in occurring)

    def bits(self, code: int) -> tuple[int, ...]:
        """Input bits of a code, sensor 0 first (memory bits last)."""
        return tuple((code >> k) & 1 for k in range(self.n_inputs))

    @property
    def rows(self) -> tuple[tuple[int, tuple[int, ...], int], ...]:
        """(code, bits sensor-0-first, mode) for every occurring code."""
        return tuple((c, self.bits(c), self.table[c]) for c in self.codes)

    def modes_of(self, codes: np.ndarray) -> np.ndarray:
        """Table lookup for an array of codes; non-occurring codes give CONFLICT."""
        lut = np.full(1 << self.n_inputs, CONFLICT, dtype=np.int64)
        for c, m in self.table.items():
            lut[c] = m
        return lut[np.asarray(codes, dtype=np.int64)]


@dataclass(frozen=True)
class Literal:
    """One sensor bit, plain (``positive``) or complemented, inside a product term."""

    sensor: int
    positive: bool


@dataclass(frozen=True)
class Product:
    """An AND of literals (empty = constant 1); ``mask``/``value`` give its cube."""

    literals: tuple[Literal, ...]

    @property
    def mask(self) -> int:
        """Bits the term looks at."""
        return sum(1 << lit.sensor for lit in self.literals)

    @property
    def value(self) -> int:
        """Required values of the looked-at bits."""
        return sum(1 << lit.sensor for lit in self.literals if lit.positive)

    def __len__(self) -> int:
        return len(self.literals)


@dataclass(frozen=True)
class ActuatorLogic:
    """Minimised sum of products for one actuator enable ``a<mode>`` (empty = constant 0)."""

    mode: int
    terms: tuple[Product, ...]
    support: tuple[int, ...]  # sensors the SOP reads, ascending

    @property
    def output(self) -> str:
        """Name of the enable signal."""
        return f"a{self.mode}"

    @property
    def n_literals(self) -> int:
        """Literal count of the SOP (the usual two-level cost)."""
        return sum(len(t) for t in self.terms)

    @property
    def n_terms(self) -> int:
        """Number of product terms."""
        return len(self.terms)

    def expression(self, variables: Sequence[str]) -> sympy.Basic:
        """The SOP as a sympy Boolean expression over the given variable names."""
        import sympy

        syms = [sympy.Symbol(v) for v in variables]
        if not self.terms:
            return sympy.false
        products = [
            sympy.And(*[syms[lit.sensor] if lit.positive else sympy.Not(syms[lit.sensor])
                        for lit in t.literals])
            for t in self.terms
        ]
        return sympy.Or(*products)

    def evaluate(self, codes: np.ndarray) -> np.ndarray:
        """Enable value (bool) for each code, from the product terms."""
        codes = np.asarray(codes, dtype=np.int64)
        out = np.zeros(codes.shape, dtype=bool)
        for t in self.terms:
            out |= (codes & t.mask) == t.value
        return out


@dataclass(frozen=True)
class NextStateLogic(ActuatorLogic):
    """Minimised sum of products for bit ``mode`` of the next memory state (``m<j>_next``,
    what the state register takes at the next clock edge)."""

    @property
    def output(self) -> str:
        """Name of the next-state signal."""
        return f"{memory_variable(self.mode)}_next"


@dataclass(frozen=True)
class LogicDesign:
    """Minimised logic for a truth table: one SOP per used actuator (and, with memory, one
    per next-state bit), with costs."""

    truth: TruthTable
    actuators: tuple[ActuatorLogic, ...]
    method: str = field(default="sympy.SOPform over separating supports")
    next_state: tuple[NextStateLogic, ...] = ()

    @property
    def variables(self) -> tuple[str, ...]:
        """Identifier per input bit (sensors, then memory bits) of the logic."""
        return self.truth.variables

    @property
    def memory_bits(self) -> int:
        """Bits of the state register (flip-flops); 0 for combinational logic."""
        return self.truth.memory_bits

    @property
    def outputs(self) -> tuple[str, ...]:
        """Enable signal names, ascending mode."""
        return tuple(a.output for a in self.actuators)

    @property
    def functions(self) -> tuple[ActuatorLogic, ...]:
        """Every minimised output: the enables, then the next-state bits."""
        return self.actuators + self.next_state

    @property
    def n_literals(self) -> int:
        """Total literal count over all outputs (enables and next-state bits)."""
        return sum(a.n_literals for a in self.functions)

    @property
    def n_terms(self) -> int:
        """Total product-term count over all outputs (enables and next-state bits)."""
        return sum(a.n_terms for a in self.functions)

    def actuator(self, mode: int) -> ActuatorLogic:
        """The logic of actuator ``mode``."""
        for a in self.actuators:
            if a.mode == mode:
                return a
        raise KeyError(mode)

    def expressions(self) -> dict[int, sympy.Basic]:
        """Mode -> sympy expression of its enable."""
        return {a.mode: a.expression(self.variables) for a in self.actuators}

    def expression_strings(self, names: str = "variables") -> dict[str, str]:
        """Output name -> SOP text, over ``variables`` (s1_2) or ``sensors`` (1/2); memory
        bits read ``m0``, ``m1`` either way."""
        labels = self.variables if names == "variables" else self.truth.inputs
        return {a.output: _sop_text(a, labels) for a in self.functions}

    def enables(self, codes: np.ndarray) -> np.ndarray:
        """Enable bits, shape (len(codes), n_actuators), columns in ``outputs`` order."""
        codes = np.asarray(codes, dtype=np.int64).ravel()
        if not self.actuators:
            return np.zeros((codes.size, 0), dtype=bool)
        return np.stack([a.evaluate(codes) for a in self.actuators], axis=1)

    def memory_table(self) -> dict[int, list[tuple[int, int]]]:
        """Region code -> [(mode, next state) for memory states 0..2^b-1] (the truth table)."""
        t, out = self.truth, {}
        for code in t.codes:
            out.setdefault(t.split(code)[0], []).append(
                (t.table[code], t.next_state[code]))
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: sensors, regions, table (``memory_table`` with memory),
        expressions, literal counts (docs/method.md §9.6 for the memory keys)."""
        t = self.truth
        head: dict[str, Any] = {
            "format": DESIGN_FORMAT,
            "sensors": list(t.sensors),
            "variables": list(self.variables),
            "bit_order": "sensor k is bit k of a region code (LSB first)",
            "modes": list(t.modes),
            "used_modes": [a.mode for a in self.actuators],
        }
        if t.memory_bits:
            mt = self.memory_table()
            head |= {
                "memory_bits": t.memory_bits,
                "memory_order": "memory bit j is bit j of a memory state; the state is 0 at "
                                "the start (reset)",
                "regions": sorted(mt),
                "memory_table": {str(c): [list(p) for p in mt[c]] for c in sorted(mt)},
            }
        else:
            head |= {"regions": list(t.codes),
                     "table": {str(c): m for c, m in t.table.items()}}
        return head | {
            "expressions": self.expression_strings("variables"),
            "expressions_by_sensor": self.expression_strings("sensors"),
            "literals": {a.output: a.n_literals for a in self.functions},
            "terms": {a.output: a.n_terms for a in self.functions},
            "total_literals": self.n_literals,
            "total_terms": self.n_terms,
            "method": self.method,
        }


def _sop_text(a: ActuatorLogic, labels: Sequence[str]) -> str:
    """Stable SOP text such as ``(s1_2 & ~s1_5) | s1_3``; "0"/"1" for constants."""
    if not a.terms:
        return "0"
    parts = []
    for t in a.terms:
        if not t.literals:
            return "1"
        lits = [labels[x.sensor] if x.positive else f"~{labels[x.sensor]}" for x in t.literals]
        parts.append(lits[0] if len(lits) == 1 else "(" + " & ".join(lits) + ")")
    return " | ".join(parts)


def _products_from_expr(expr: sympy.Basic, index: Mapping[sympy.Symbol, int]) -> list[Product]:
    """Turn an SOPform result (Or of Ands of literals, or a constant) into products."""
    from sympy import Symbol
    from sympy.logic.boolalg import And, BooleanFalse, BooleanTrue, Not, Or

    if isinstance(expr, BooleanFalse):
        return []
    if isinstance(expr, BooleanTrue):
        return [Product(())]
    terms = expr.args if isinstance(expr, Or) else (expr,)
    products = []
    for term in terms:
        lits_expr = term.args if isinstance(term, And) else (term,)
        lits = []
        for lit in lits_expr:
            if isinstance(lit, Not):
                lits.append(Literal(index[lit.args[0]], False))
            elif isinstance(lit, Symbol):
                lits.append(Literal(index[lit], True))
            else:
                raise TypeError(f"SOPform returned a non-SOP term: {term}")
        products.append(Product(tuple(sorted(lits, key=lambda x: x.sensor))))
    return products


def _minimal_differences(on: np.ndarray, off: np.ndarray) -> list[int]:
    """XOR of every on/off pair, keeping only inclusion-minimal ones (a hitting-set input)."""
    diffs = np.unique((on[:, None] ^ off[None, :]).ravel())
    diffs = sorted(int(d) for d in diffs)
    diffs.sort(key=lambda d: bin(d).count("1"))
    kept: list[int] = []
    for d in diffs:
        if not any((k & d) == k for k in kept):
            kept.append(d)
    return kept


def separating_supports(
    on: Sequence[int], off: Sequence[int], n: int, *, slack: int = 1, limit: int = 64
) -> list[tuple[int, ...]]:
    """Sensor sets whose bits alone tell every on-code from every off-code, smallest first."""
    on_a = np.asarray(sorted(set(on)), dtype=np.int64)
    off_a = np.asarray(sorted(set(off)), dtype=np.int64)
    if off_a.size == 0 or on_a.size == 0:
        return [()]
    diffs = _minimal_differences(on_a, off_a)
    found: list[tuple[int, ...]] = []
    smallest: int | None = None
    for k in range(1, n + 1):
        if smallest is not None and k > smallest + slack:
            break
        for combo in itertools.combinations(range(n), k):
            m = sum(1 << i for i in combo)
            if all(m & d for d in diffs):
                # Supersets of an already found set add freedom only through the extra
                # variable; keep them (that is what ``slack`` is for) but after the smaller.
                found.append(combo)
                if len(found) >= limit:
                    return found
        if found and smallest is None:
            smallest = k
    return found


def _project(code: int, support: Sequence[int]) -> list[int]:
    """Bits of ``code`` at the support positions (sympy's binary list, first variable first)."""
    return [(code >> i) & 1 for i in support]


def _sopform(names: Sequence[str], minterms: list[list[int]], dontcares: list[list[int]]
             ) -> tuple[tuple[tuple[int, bool], ...], ...]:
    """sympy's ``SOPform`` over variables ``names``: its cover as terms of (variable
    position, positive) literals, in SOPform's order."""
    from sympy import Symbol
    from sympy.logic import SOPform

    syms = [Symbol(v) for v in names]
    expr = SOPform(syms, minterms, dontcares)
    local = {s: j for j, s in enumerate(syms)}
    return tuple(tuple((lit.sensor, lit.positive) for lit in p.literals)
                 for p in _products_from_expr(expr, local))


def _sop_over_support(
    on: Sequence[int], off: Sequence[int], support: tuple[int, ...], variables: Sequence[str]
) -> list[Product]:
    """SOPform over the support's variables, every unseen projected code a don't-care."""
    k = len(support)
    on_p = {tuple(_project(c, support)) for c in on}
    off_p = {tuple(_project(c, support)) for c in off}
    if on_p & off_p:
        raise ValueError("support does not separate on-set from off-set")
    names = tuple(variables[i] for i in support)
    key = (names, frozenset(on_p), frozenset(off_p))
    cover = _SOP.get(key)
    if cover is None:
        path = _sop_path(names, on_p, off_p)
        cover = _sop_from_disk(path)
        if cover is None:
            dc = [list(b) for b in itertools.product((0, 1), repeat=k)
                  if b not in on_p and b not in off_p]
            cover = _sopform(names, [list(b) for b in sorted(on_p)], dc)
            with suppress(OSError):
                write_text_atomic(path, json.dumps({"cover": cover}))
        _keep(_SOP, key, cover)
    return [Product(tuple(sorted((Literal(support[j], positive) for j, positive in term),
                                 key=lambda lit: lit.sensor)))
            for term in cover]


#: SOPform's cover (terms of (variable position, positive) literals, in SOPform's order) by
#: variables and projected on- and off-set, as computed in this process or read from disk:
#: the same sensors' actuators minimised for two stages (the sensors stage's design and the
#: noisy world's rebuilt one) or over the same support twice cost it once
_SOP: dict[tuple, tuple[tuple[tuple[int, bool], ...], ...]] = {}

#: what a kept cover is computed by: sympy's version and this file
_SOP_MAKER = hashlib.sha256(f"sympy {importlib.metadata.version('sympy')}".encode()
                            + Path(__file__).read_bytes()).hexdigest()[:16]


def _sop_path(names: tuple[str, ...], on_p: set, off_p: set) -> Path:
    """Where a cover is kept between runs, like the gate counts (docs/method.md §9.1): a
    digest of the variables, the projected on- and off-set and what computes the cover."""
    blob = json.dumps([_SOP_MAKER, names, sorted(on_p), sorted(off_p)])
    return cache_dir() / "sop" / f"{hashlib.sha256(blob.encode()).hexdigest()[:32]}.json"


def _sop_from_disk(path: Path) -> tuple[tuple[tuple[int, bool], ...], ...] | None:
    """A kept cover, or None (absent, unreadable or malformed: computed again)."""
    try:
        cover = json.loads(path.read_text(encoding="utf-8"))["cover"]
        return tuple(tuple((int(j), bool(pos)) for j, pos in term) for term in cover)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _cost(products: Sequence[Product]) -> tuple[int, int]:
    """Two-level cost: (literals, terms)."""
    return (sum(len(p) for p in products), len(products))


def _support_work(k: int) -> int:
    """Rough relative cost of SOPform over k variables with all don't-cares (x4 per variable)."""
    return 4 ** max(0, k - 5)


def _covers(p: Product, codes: np.ndarray) -> np.ndarray:
    """Which codes lie in the cube of a product."""
    return (codes & p.mask) == p.value


def _expand_and_prune(
    products: Sequence[Product], on: np.ndarray, off: np.ndarray
) -> list[Product]:
    """Drop literals while no off-code is hit, then drop terms other terms already cover."""
    expanded: list[Product] = []
    for p in products:
        lits = list(p.literals)
        for lit in list(lits):
            trial = Product(tuple(x for x in lits if x != lit))
            if not _covers(trial, off).any():
                lits.remove(lit)
        expanded.append(Product(tuple(lits)))
    unique = list(dict.fromkeys(expanded))
    # Irredundant: try removing the costliest terms first.
    keep = sorted(unique, key=lambda p: (-len(p), unique.index(p)))
    for p in list(keep):
        others = [q for q in keep if q != p]
        covered = np.zeros(on.shape, dtype=bool)
        for q in others:
            covered |= _covers(q, on)
        if covered.all():
            keep = others
    return sorted(keep, key=unique.index)


def _smallest_support_size(on: np.ndarray, off: np.ndarray, n: int) -> int:
    """Size of the smallest sensor set that separates on-codes from off-codes."""
    found = separating_supports(on.tolist(), off.tolist(), n, slack=0, limit=1)
    return len(found[0])


def _minimised_products(
    on: np.ndarray,
    off: np.ndarray,
    n: int,
    variables: Sequence[str],
    *,
    full_limit: int,
    slack: int,
    budget: int,
) -> list[Product]:
    """SOP for on- vs off-codes: SOPform over small supports, or a Shannon split first."""
    if on.size == 0:
        return []
    if off.size == 0:
        return [Product(())]
    supports = separating_supports(on.tolist(), off.tolist(), n, slack=slack, limit=256)
    if len(supports[0]) <= full_limit:
        candidates, spent = [], 0
        for sup in supports:
            w = _support_work(len(sup))
            if len(sup) > full_limit or (candidates and spent + w > budget):
                continue
            candidates.append(sup)
            spent += w
        full = tuple(range(n))
        if n <= full_limit and full not in candidates:
            candidates.append(full)
        best: list[Product] | None = None
        for sup in candidates:
            products = _sop_over_support(on.tolist(), off.tolist(), sup, variables)
            if best is None or _cost(products) < _cost(best):
                best = products
        assert best is not None
        return _expand_and_prune(best, on, off)
    # No separating set is small enough for SOPform with all its don't-cares (it would take
    # seconds to minutes): split on one sensor of a smallest separating set, minimise the
    # two cofactors (each needs fewer sensors), then expand and prune the joined cover.
    split_on = supports[0]

    def split_cost(v: int) -> tuple[int, int, int]:
        sizes = []
        for b in (0, 1):
            sub_on = on[((on >> v) & 1) == b]
            sub_off = off[((off >> v) & 1) == b]
            sizes.append(
                0
                if sub_on.size == 0 or sub_off.size == 0
                else _smallest_support_size(sub_on, sub_off, n)
            )
        return (max(sizes), sum(sizes), v)

    v = min(split_on, key=split_cost)
    products: list[Product] = []
    for b in (0, 1):
        sub_on = on[((on >> v) & 1) == b]
        sub_off = off[((off >> v) & 1) == b]
        for p in _minimised_products(
            sub_on, sub_off, n, variables, full_limit=full_limit, slack=slack, budget=budget
        ):
            lits = tuple(sorted((*p.literals, Literal(v, bool(b))), key=lambda x: x.sensor))
            products.append(Product(lits))
    return _expand_and_prune(products, on, off)


def minimise_actuator(
    truth: TruthTable,
    mode: int,
    *,
    full_limit: int = 7,
    slack: int = 1,
    budget: int = 256,
) -> ActuatorLogic:
    """Minimised SOP for enable ``a<mode>``: best SOPform cover over candidate supports."""
    codes = np.asarray(truth.codes, dtype=np.int64)
    modes = np.asarray([truth.table[int(c)] for c in codes], dtype=np.int64)
    products = _minimised_products(
        codes[modes == mode],
        codes[modes != mode],
        truth.n_inputs,
        truth.variables,
        full_limit=full_limit,
        slack=slack,
        budget=budget,
    )
    used = tuple(sorted({lit.sensor for p in products for lit in p.literals}))
    return ActuatorLogic(mode, tuple(products), used)


def minimise(
    truth: TruthTable,
    *,
    full_limit: int = 7,
    slack: int = 1,
    budget: int = 256,
) -> LogicDesign:
    """Minimised SOP per used actuator (docs/method.md §9.1), verified on every occurring code.

    With memory (``truth.memory_bits`` > 0) the memory bits are inputs like the sensors,
    and each next-state bit is one more output, minimised the same way (docs/method.md §9.6).

    For each actuator, sympy ``SOPform`` (all unseen codes don't-cares) runs over the
    candidate supports: every smallest set of sensors that separates the actuator's codes
    from the other occurring codes, and sets up to ``slack`` sensors larger, within a work
    ``budget`` (a k-sensor support costs 4**(k-5) units); with at most ``full_limit``
    sensors the full set is a candidate too. The cheapest cover (literals, then terms)
    wins. If even the smallest separating set has more than ``full_limit`` sensors
    (SOPform over 9 variables takes seconds, over 10 half a minute), the problem is split
    on one sensor first (Shannon cofactors). Raises LogicVerificationError if the result
    disagrees with the table on an occurring code.
    """
    opts = {"full_limit": full_limit, "slack": slack, "budget": budget}
    key = (truth.sensors, truth.codes, tuple(truth.table.items()), truth.modes,
           truth.memory_bits, tuple(truth.next_state.items()), full_limit, slack, budget)
    design = _MINIMISED.get(key)
    if design is not None:
        return design
    actuators = tuple(minimise_actuator(truth, m, **opts) for m in truth.used_modes)
    state = []
    for j in range(truth.memory_bits):
        bit = minimise_actuator(truth.state_bit(j), 1, **opts)
        state.append(NextStateLogic(j, bit.terms, bit.support))
    design = LogicDesign(truth, actuators, next_state=tuple(state))
    check(design)
    return _keep(_MINIMISED, key, design)


#: the designs :func:`minimise` built in this process, by truth table and options: a
#: design scored in one stage and rebuilt in another (the noisy world's) is minimised once
_MINIMISED: dict[tuple, LogicDesign] = {}
_MINIMISED_KEPT = 256


def _keep(store: dict, key: tuple, value: Any) -> Any:
    """``value`` kept in ``store`` under ``key``, the oldest entry dropped past
    :data:`_MINIMISED_KEPT`; returns ``value``."""
    while len(store) >= _MINIMISED_KEPT:
        store.pop(next(iter(store)))
    store[key] = value
    return value


def evaluate_logic(design: LogicDesign, codes: np.ndarray) -> np.ndarray:
    """Mode selected by the minimised logic for each code (not the table lookup).

    0 when no enable is on, n when only ``a<n>`` is on, ``CONFLICT`` (-1) when several
    are on, which can only happen on codes that never occur (don't-cares). Same shape
    as ``codes``.
    """
    codes = np.asarray(codes, dtype=np.int64)
    en = design.enables(codes.ravel())
    modes = np.array([a.mode for a in design.actuators], dtype=np.int64)
    count = en.sum(axis=1)
    picked = (en * modes[None, :]).sum(axis=1) if modes.size else np.zeros(count.shape, np.int64)
    out = np.where(count == 0, 0, np.where(count == 1, picked, CONFLICT))
    return out.astype(np.int64).reshape(codes.shape)


def next_states(design: LogicDesign, codes: np.ndarray) -> np.ndarray:
    """Next memory state computed by the minimised next-state logic for each input code
    (0 for every code without memory). Same shape as ``codes``."""
    codes = np.asarray(codes, dtype=np.int64)
    out = np.zeros(codes.shape, dtype=np.int64)
    for f in design.next_state:
        out |= f.evaluate(codes).astype(np.int64) << f.mode
    return out


def state_mismatches(design: LogicDesign) -> list[tuple[int, int, int]]:
    """(input code, table next state, logic next state) wherever they differ on occurring codes."""
    t = design.truth
    if not t.memory_bits:
        return []
    codes = np.asarray(t.codes, dtype=np.int64)
    got = next_states(design, codes)
    want = np.asarray([t.next_state[int(c)] for c in codes], dtype=np.int64)
    return [(int(codes[i]), int(want[i]), int(got[i])) for i in np.nonzero(got != want)[0]]


def mismatches(design: LogicDesign) -> list[tuple[int, int, int]]:
    """(code, table mode, logic mode) for every occurring code where they differ."""
    codes = np.asarray(design.truth.codes, dtype=np.int64)
    got = evaluate_logic(design, codes)
    want = np.asarray([design.truth.table[int(c)] for c in codes], dtype=np.int64)
    bad = np.nonzero(got != want)[0]
    return [(int(codes[i]), int(want[i]), int(got[i])) for i in bad]


def verify(design: LogicDesign) -> bool:
    """True iff the minimised logic gives the table's mode (one-hot), and next memory state,
    on every occurring code."""
    return not mismatches(design) and not state_mismatches(design)


def check(design: LogicDesign) -> None:
    """Raise LogicVerificationError if the logic disagrees with the table anywhere it matters."""
    for bad, what in ((mismatches(design), ""),
                      (state_mismatches(design), " on the next memory state")):
        if bad:
            shown = ", ".join(f"code {c}: table {w}, logic {g}" for c, w, g in bad[:5])
            raise LogicVerificationError(f"{len(bad)} occurring codes disagree{what}: {shown}")
