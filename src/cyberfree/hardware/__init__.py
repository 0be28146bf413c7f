"""Region policy -> buildable logic: truth table, minimised SOP, Verilog, diagrams.

The reading of the paper's hardware step: docs/method.md §9.

Input is plain data (sensor names, occurring region codes, code -> mode table, actuator
ids); nothing here depends on the rest of cyberfree.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._files import write_text_atomic
from .diagrams import (
    DDNode,
    DecisionDiagram,
    circuit_drawing,
    circuit_svg,
    decision_diagram,
    decision_diagram_figure,
    decision_diagram_svg,
)
from .logic import (
    CONFLICT,
    MAX_SENSORS,
    ActuatorLogic,
    Literal,
    LogicDesign,
    LogicVerificationError,
    Product,
    TruthTable,
    check,
    evaluate_logic,
    minimise,
    minimise_actuator,
    mismatches,
    separating_supports,
    variable_name,
    verify,
)
from .verilog import (
    DEFAULT_GATES,
    BenchResult,
    ToolFailedError,
    ToolNotFoundError,
    gate_count,
    run_testbench,
    simulate_testbench,
    synthesis_stats,
    testbench,
    to_verilog,
)

__all__ = [
    "HardwareCheck",
    "check_hardware",
    "CONFLICT",
    "DEFAULT_GATES",
    "EXPORT_FILES",
    "MAX_SENSORS",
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
    "gate_count",
    "minimise",
    "minimise_actuator",
    "mismatches",
    "run_testbench",
    "separating_supports",
    "simulate_testbench",
    "synthesis_stats",
    "testbench",
    "to_verilog",
    "variable_name",
    "verify",
]

EXPORT_FILES = {
    "design": "design.json",
    "verilog": "cell_logic.v",
    "testbench": "cell_logic_tb.v",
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
    """What the tools say of a design: yosys cells (None without yosys) and the bench verdict
    (None without iverilog or when not run)."""

    stats: Mapping[str, Any] | None
    bench_passed: bool | None

    @property
    def gates(self) -> int | None:
        return None if self.stats is None else int(self.stats["num_cells"])


def check_hardware(design: LogicDesign, *, bench: bool = True) -> HardwareCheck:
    """Synthesise with yosys for the gate count and run the generated bench under iverilog."""
    passed = None
    if bench:
        try:
            passed = bool(run_testbench(design))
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
) -> dict[str, Path]:
    """Write design.json, cell_logic.v, cell_logic_tb.v, decision_diagram.svg, circuit.svg.

    Every file is written atomically into ``outdir`` (created if missing). design.json
    holds the design's ``to_dict()`` plus the yosys gate count (null without yosys) and
    the given ``metrics``. Returns key -> path, keys as in ``EXPORT_FILES``.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    stats = synthesis_stats(design) if check is None else check.stats
    doc = design.to_dict()
    doc["gate_count"] = None if stats is None else stats["num_cells"]
    doc["gate_cells"] = None if stats is None else stats["cells"]
    doc["gate_library"] = DEFAULT_GATES
    doc["metrics"] = dict(metrics or {})
    paths = {key: out / name for key, name in EXPORT_FILES.items()}
    text = json.dumps(_finite(doc), indent=2, default=_json_default, allow_nan=False) + "\n"
    write_text_atomic(paths["verilog"], to_verilog(design))
    write_text_atomic(paths["testbench"], testbench(design))
    decision_diagram_svg(design, paths["decision_diagram"], colors=colors)
    circuit_svg(design, paths["circuit"], colors=colors)
    write_text_atomic(paths["design"], text)  # last: its presence marks a complete export
    return paths
