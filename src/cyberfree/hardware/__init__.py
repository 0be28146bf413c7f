"""Region policy -> buildable logic: truth table, minimised SOP, Verilog, counts, SBOL3.

The reading of the paper's hardware step: docs/method.md §9.

Input is plain data (sensor names, occurring region codes, code -> mode table, actuator
ids); nothing here depends on the rest of cyberfree but where it keeps computed covers and
counts (:mod:`cyberfree.cache`) and the processes it can hand drawings to
(:mod:`cyberfree.workers`).
"""

from __future__ import annotations

import importlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..workers import hand_over
from ._files import write_text_atomic
from .fabrication import GENETIC_LIBRARY, GeneticLibrary, fabrication_record
from .logic import (
    CONFLICT,
    DESIGN_FORMAT,
    MAX_LOGIC_SENSORS,
    MAX_MEMORY_BITS,
    ActuatorLogic,
    Literal,
    LogicDesign,
    LogicVerificationError,
    NextStateLogic,
    Product,
    TruthTable,
    check,
    evaluate_logic,
    memory_variable,
    minimise,
    minimise_actuator,
    mismatches,
    next_states,
    separating_supports,
    state_mismatches,
    variable_name,
    verify,
)
from .sbol import DEFAULT_NAMESPACE, sbol_document, truth_table_csv, write_sbol
from .synthesis import (
    DEFAULT_GATES,
    NOR_GATES,
    gate_count,
    logic_depth,
    synthesis_stats,
    synthesis_stats_many,
    yosys_package_version,
)
from .verilog import (
    BenchResult,
    Step,
    ToolFailedError,
    ToolNotFoundError,
    run_testbench,
    simulate_testbench,
    table_walks,
    testbench,
    to_verilog,
    to_verilog_case,
)

if TYPE_CHECKING:
    from .diagrams import (
        DDNode,
        DecisionDiagram,
        circuit_drawing,
        circuit_svg,
        decision_diagram,
        decision_diagram_figure,
        decision_diagram_svg,
    )

#: the diagrams' names, imported on first use: schemdraw and matplotlib are most of this
#: package's import time, and logic, Verilog, benches and gate counts need neither
_DIAGRAMS = ("DDNode", "DecisionDiagram", "circuit_drawing", "circuit_svg", "decision_diagram",
             "decision_diagram_figure", "decision_diagram_svg")


def __getattr__(name: str) -> Any:
    if name not in _DIAGRAMS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(".diagrams", __name__), name)
    globals()[name] = value
    return value


__all__ = [
    "HardwareCheck",
    "check_hardware",
    "CONFLICT",
    "DESIGN_FORMAT",
    "MAX_MEMORY_BITS",
    "NextStateLogic",
    "Step",
    "mealy_design",
    "memory_variable",
    "next_states",
    "state_mismatches",
    "table_walks",
    "DEFAULT_GATES",
    "DEFAULT_NAMESPACE",
    "EXPORT_FILES",
    "GENETIC_LIBRARY",
    "GeneticLibrary",
    "NOR_GATES",
    "MAX_LOGIC_SENSORS",
    "ActuatorLogic",
    "BenchResult",
    "DDNode",
    "DecisionDiagram",
    "Literal",
    "LogicDesign",
    "LogicVerificationError",
    "Product",
    "ToolFailedError",
    "ToolNotFoundError",
    "TruthTable",
    "check",
    "circuit_drawing",
    "circuit_svg",
    "decision_diagram",
    "decision_diagram_figure",
    "decision_diagram_svg",
    "design_from_policy",
    "evaluate_logic",
    "export_design",
    "fabrication_record",
    "gate_count",
    "logic_depth",
    "minimise",
    "minimise_actuator",
    "mismatches",
    "run_testbench",
    "separating_supports",
    "simulate_testbench",
    "synthesis_stats",
    "synthesis_stats_many",
    "testbench",
    "to_verilog",
    "to_verilog_case",
    "truth_table_csv",
    "variable_name",
    "verify",
    "write_sbol",
    "sbol_document",
    "yosys_package_version",
]

EXPORT_FILES = {
    "design": "design.json",
    "verilog": "cell_logic.v",
    "verilog_case": "cell_logic_case.v",
    "testbench": "cell_logic_tb.v",
    "fabrication": "fabrication.json",
    "sbol": "design.nt",
    "decision_diagram": "decision_diagram.svg",
    "circuit": "circuit.svg",
}
"""Keys of :func:`export_design`'s result and the file each one names."""


def design_from_policy(
    sensor_names: list[str] | tuple[str, ...],
    codes: Any,
    table: Mapping[int, int],
    modes: Any,
    **minimise_options: Any,
) -> LogicDesign:
    """Truth table + minimisation in one call, for callers holding plain policy data."""
    return minimise(TruthTable(sensor_names, codes, table, modes), **minimise_options)


def mealy_design(
    sensor_names: list[str] | tuple[str, ...],
    codes: Any,
    table: Mapping[tuple[int, int], tuple[int, int]],
    modes: Any,
    memory_bits: int,
    **minimise_options: Any,
) -> LogicDesign:
    """:func:`design_from_policy` for a Mealy table {(region code, memory state): (mode,
    next state)} over every occurring code × every memory state (docs/method.md §9.6)."""
    truth = TruthTable.mealy(sensor_names, codes, table, modes, memory_bits)
    return minimise(truth, **minimise_options)


def _finite(obj: Any) -> Any:
    """Replace NaN/inf by None (strict JSON has no such numbers), recursively."""
    if isinstance(obj, float | np.floating) and not math.isfinite(float(obj)):
        return None
    if isinstance(obj, Mapping):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _finite(obj.tolist())
    return obj


def _json_default(obj: Any) -> Any:
    """Make numpy scalars/arrays and paths JSON-serialisable."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


@dataclass(frozen=True)
class HardwareCheck:
    """What the tools say of a design: the pinned yosys's counts (None without it) and the
    bench verdict on both Verilog forms (None without iverilog or when not run)."""

    stats: Mapping[str, Any] | None
    bench_passed: bool | None

    def _stat(self, key: str) -> int | None:
        return None if self.stats is None else int(self.stats[key])

    @property
    def gates(self) -> int | None:
        """Gates in the generic library (``DEFAULT_GATES``)."""
        return self._stat("num_cells")

    @property
    def nor_gates(self) -> int | None:
        """Gates when mapped onto NOR and NOT only (repressor logic)."""
        return self._stat("nor_gates")

    @property
    def logic_depth(self) -> int | None:
        """NOR/NOT gates on the longest input → output path."""
        return self._stat("logic_depth")

    @property
    def flip_flops(self) -> int | None:
        """Flip-flops of the state register (0 without memory)."""
        return self._stat("flip_flops")

    def record(self) -> dict[str, int | None]:
        """``gates``, ``nor_gates``, ``logic_depth`` and ``flip_flops``, as stored and
        reported."""
        return {"gates": self.gates, "nor_gates": self.nor_gates,
                "logic_depth": self.logic_depth, "flip_flops": self.flip_flops}


def check_hardware(design: LogicDesign, *, bench: bool = True,
                   replay: Sequence[Sequence[Step]] | None = None) -> HardwareCheck:
    """Count gates with the pinned yosys and run the generated bench under iverilog against
    both Verilog forms (sum of products and truth table): passed only if both pass. With
    memory the bench also replays ``replay`` (recorded runs, :func:`testbench`)."""
    passed = None
    if bench:
        tb = testbench(design, replay=replay)
        try:
            passed = bool(run_testbench(design, bench=tb)) and bool(
                run_testbench(design, bench=tb, source=to_verilog_case(design)))
        except ToolNotFoundError:  # no iverilog here: the verdict is unknown, not a failure
            passed = None
    return HardwareCheck(stats=synthesis_stats(design), bench_passed=passed)


def export_design(
    design: LogicDesign,
    outdir: str | os.PathLike[str],
    metrics: Mapping[str, Any] | None = None,
    *,
    colors: Mapping[int, str] | None = None,
    check: HardwareCheck | None = None,
    namespace: str = DEFAULT_NAMESPACE,
    replay: Sequence[Sequence[Step]] | None = None,
) -> dict[str, Path]:
    """Write every file of ``EXPORT_FILES`` into ``outdir`` (created if missing), atomically.

    design.json holds the design's ``to_dict()``, the pinned yosys's counts (null without
    it; with memory also ``flip_flops``) and the given ``metrics``; fabrication.json the
    genetic-flow record (:func:`fabrication_record`); design.nt the SBOL3 document
    (:func:`sbol_document`); the bench of a design with memory replays ``replay``.
    Returns key -> path, keys as in ``EXPORT_FILES``. Within
    :func:`~cyberfree.workers.in_background` (as in a reproduction) the diagrams and the
    SBOL3 document are made by its processes (matplotlib, schemdraw and sbol3 are loaded
    there, not here) and are there once the block ends.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    stats = synthesis_stats(design) if check is None else check.stats
    doc = design.to_dict()
    doc["gate_count"] = None if stats is None else stats["num_cells"]
    doc["gate_cells"] = None if stats is None else stats["cells"]
    doc["gate_library"] = DEFAULT_GATES
    doc["nor_gates"] = None if stats is None else stats["nor_gates"]
    doc["nor_cells"] = None if stats is None else stats["nor_cells"]
    doc["logic_depth"] = None if stats is None else stats["logic_depth"]
    doc["yosys"] = None if stats is None else stats["yosys"]
    doc["yosys_package"] = None if stats is None else stats["yosys_package"]
    if design.memory_bits:
        doc["flip_flops"] = None if stats is None else stats["flip_flops"]
    doc["metrics"] = dict(metrics or {})
    paths = {key: out / name for key, name in EXPORT_FILES.items()}
    text = json.dumps(_finite(doc), indent=2, default=_json_default, allow_nan=False) + "\n"
    fab = json.dumps(fabrication_record(design, stats), indent=2) + "\n"
    write_text_atomic(paths["verilog"], to_verilog(design))
    write_text_atomic(paths["verilog_case"], to_verilog_case(design))
    write_text_atomic(paths["testbench"], testbench(design, replay=replay))
    write_text_atomic(paths["fabrication"], fab)
    if not hand_over(_drawn_and_described, design, paths, colors, namespace, weight=0.5):
        _drawn_and_described(design, paths, colors, namespace)
    # last: its presence marks a complete export (in a background block, once it ends)
    write_text_atomic(paths["design"], text)
    return paths


def _drawn_and_described(design: LogicDesign, paths: Mapping[str, Path],
                         colors: Mapping[int, str] | None, namespace: str) -> None:
    """The exports drawn (decision diagram, circuit) or described (SBOL3) by libraries the
    others need none of."""
    from .diagrams import circuit_svg, decision_diagram_svg

    write_sbol(design, paths["sbol"], namespace)
    decision_diagram_svg(design, paths["decision_diagram"], colors=colors)
    circuit_svg(design, paths["circuit"], colors=colors)
