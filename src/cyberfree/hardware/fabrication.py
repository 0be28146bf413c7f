"""Does a design fit a genetic logic flow? Its size against a published NOT/NOR gate library.

``fabrication.json`` (docs/method.md §9.4): the design's inputs, outputs, generic gates, NOR
gates and logic depth, and ``genetic_fit``: which of them exceed the limits of the E. coli
repressor gate library that Cello designs with (the figures and their source below).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .logic import LogicDesign

__all__ = ["GENETIC_LIBRARY", "GeneticLibrary", "fabrication_record"]


@dataclass(frozen=True)
class GeneticLibrary:
    """Size limits of a genetic gate library, with where each figure comes from."""

    name: str
    inputs: int
    outputs: int
    nor_gates: int
    logic_depth: int
    source: str
    flip_flops: int = 0


GENETIC_LIBRARY = GeneticLibrary(
    name="Cello E. coli NOT/NOR repressor library (UCF Eco1C1G1T1)",
    inputs=3,
    outputs=1,
    nor_gates=12,
    logic_depth=5,
    source=("Nielsen et al., Genetic circuit design automation, Science 352:aac7341 (2016), "
            "and its user constraints file Eco1C1G1T1, also shipped with Cello 2.0 (Jones et "
            "al., Nat. Protoc. 17:1097-1113, 2022): 20 NOT/NOR gates built from 12 orthogonal "
            "TetR-family repressors, at most 12 NOR/NOT gates per circuit (one per repressor), "
            "3 input sensors and 1 output; the deepest circuit of the file's 255-circuit motif "
            "library (every 3-input, 1-output function) has 5 gate layers; its gates are "
            "combinational, so it holds no flip-flop"),
)
"""The library ``genetic_fit`` measures against (docs/method.md §9.4)."""

_CHECKED = ("inputs", "outputs", "nor_gates", "logic_depth", "flip_flops")


def fabrication_record(design: LogicDesign, stats: Mapping[str, Any] | None,
                       library: GeneticLibrary = GENETIC_LIBRARY) -> dict[str, Any]:
    """The ``fabrication.json`` contract of a design and its yosys ``stats`` (None: no counts).

    ``genetic_fit.exceeds`` names every measured quantity above the library's limit;
    ``genetic_fit.fits`` is true when none does, false when one does, and null when a
    count is missing and nothing measured exceeds. ``flip_flops`` is the state register
    (the design's memory bits, docs/method.md §9.6) and ``parts`` = sensors + actuators +
    flip-flops.
    """
    b = design.memory_bits
    have = {"inputs": design.truth.n_sensors, "outputs": len(design.actuators),
            "gates": None if stats is None else int(stats["num_cells"]),
            "nor_gates": None if stats is None else int(stats["nor_gates"]),
            "logic_depth": None if stats is None else int(stats["logic_depth"]),
            "flip_flops": b,
            "parts": design.truth.n_sensors + len(design.actuators) + b}
    limits = {k: getattr(library, k) for k in _CHECKED}
    exceeds = [k for k in _CHECKED if have[k] is not None and have[k] > limits[k]]
    unknown = any(have[k] is None for k in _CHECKED)
    return {
        **have,
        "gate_library": None if stats is None else stats["gates"],
        "yosys": None if stats is None else stats.get("yosys"),
        "yosys_package": None if stats is None else stats.get("yosys_package"),
        "combinational": not b,
        "note": ("combinational logic: every enable is a function of the present comparator "
                 "bits only, the class of circuit genetic NOT/NOR design flows build") if not b
        else (f"sequential logic: {b} flip-flop(s) of state, loaded once per sampling period; "
              "genetic NOT/NOR flows build the combinational part, the register needs a "
              "genetic memory element (docs/method.md §9.6)"),
        "genetic_fit": {"fits": False if exceeds else (None if unknown else True),
                        "exceeds": exceeds, "limits": limits,
                        "library": {"name": library.name, "source": library.source}},
    }
