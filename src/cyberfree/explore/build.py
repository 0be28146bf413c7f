"""Hardware of front designs, built on the engine: minimised logic, Verilog, bench, gates.

One build per distinct (sensor set, table): the truth table over the regions of D (other
codes are don't-cares), the minimised sum of products, the Verilog module in both forms
and its self-checking bench, the pinned yosys's gate counts (generic, NOR/NOT, depth),
the fabrication record and the bench verdict under iverilog, as
:func:`cyberfree.stages.sensors.project_design` builds them. The circuit's outputs are the
actuators the table uses; an actuator of the design that no region chooses would be a
constant-0 enable with no gates (docs/explore.md). A Mealy design (b > 0 memory bits) is
built with its state register (docs/method.md §9.6); its bench replays the table's own
walks from reset (``cyberfree export`` of the design also replays recorded runs).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["build_chunk", "build_one"]


def _logic(sensor_names: Sequence[str], table: Mapping, memory_bits: int):
    """The minimised logic of a region table; None past the minimiser's sensor limit."""
    from ..hardware import MAX_LOGIC_SENSORS, design_from_policy, mealy_design

    if len(sensor_names) > MAX_LOGIC_SENSORS:
        return None
    if memory_bits:
        codes = sorted({int(c) for c, _ in table})
        modes = sorted({int(v[0]) for v in table.values()} - {0})
        return mealy_design(list(sensor_names), codes, dict(table), modes, memory_bits)
    codes = sorted(int(c) for c in table)
    modes = sorted({int(m) for m in table.values()} - {0})
    return design_from_policy(list(sensor_names), codes,
                              {int(c): int(m) for c, m in table.items()}, modes)


def _built(logic, n_sensors: int, memory_bits: int) -> dict[str, Any]:
    """The record of one design's logic (None: not built, with the reason)."""
    from ..hardware import (
        MAX_LOGIC_SENSORS,
        check_hardware,
        fabrication_record,
        testbench,
        to_verilog,
        to_verilog_case,
    )

    if logic is None:
        return {"gates": None, "nor_gates": None, "logic_depth": None, "flip_flops": None,
                "memory_bits": memory_bits, "bench_passed": None,
                "logic": {}, "literals": None, "terms": None, "verilog": None,
                "verilog_case": None, "testbench": None, "fabrication": None,
                "not_built": f"{n_sensors} sensors: the logic minimiser takes at most "
                             f"{MAX_LOGIC_SENSORS}"}
    hw = check_hardware(logic, bench=True)
    return {**hw.record(), "memory_bits": memory_bits, "bench_passed": hw.bench_passed,
            "logic": logic.expression_strings("sensors"),
            "literals": logic.n_literals, "terms": logic.n_terms,
            "verilog": to_verilog(logic), "verilog_case": to_verilog_case(logic),
            "testbench": testbench(logic), "fabrication": fabrication_record(logic, hw.stats)}


def build_one(sensor_names: Sequence[str], table: Mapping, memory_bits: int = 0
              ) -> dict[str, Any]:
    """Logic, HDL and tool verdicts of one region table (code → mode; with ``memory_bits``
    b > 0 (code, memory) → (mode, next memory)); a design with more sensors than the logic
    minimiser takes is recorded as not built, with the reason."""
    return _built(_logic(sensor_names, table, memory_bits), len(sensor_names), memory_bits)


def build_chunk(inputs: Any, items: Sequence[tuple[int, int, Mapping]]
                ) -> list[dict[str, Any]]:
    """:func:`build_one` for each ``(sensor mask, memory bits, table)`` of a sweep's
    space, the gates of all counted by one yosys process."""
    from ..hardware import synthesis_stats_many

    space = inputs.space
    names = [[c.name for c in space.sensors_of(s_mask)] for s_mask, _, _ in items]
    logics = [_logic(n, table, bits) for n, (_, bits, table) in zip(names, items, strict=True)]
    synthesis_stats_many([g for g in logics if g is not None])  # counted once, kept
    return [_built(g, len(n), bits)
            for g, n, (_, bits, _) in zip(logics, names, items, strict=True)]
