"""A design as an SBOL3 document (``design.nt``), the exchange format of genetic design tools.

The cell is a ``Component`` holding one ``SubComponent`` per comparator (a sensor of two
chemical sources), the logic, and one per actuator; ``Interaction``s run from the sources
to the sensors, from the sensors to the logic and from the logic to the actuators. The
logic ``Component`` carries its truth table and both Verilog forms as ``Attachment``s
whose sources are ``data:`` URIs, so the document is complete on its own (docs/method.md
§9.5).
"""

from __future__ import annotations

import base64
import hashlib
import os
from pathlib import Path
from typing import TYPE_CHECKING

from ._files import write_text_atomic
from .logic import LogicDesign
from .verilog import to_verilog, to_verilog_case

if TYPE_CHECKING:  # sbol3 (and its RDF stack) is imported where a document is made
    import sbol3

__all__ = ["DEFAULT_NAMESPACE", "sbol_document", "truth_table_csv", "write_sbol"]

DEFAULT_NAMESPACE = "https://cyberfree.invalid/design"
"""Namespace of a written document; ``.invalid`` is reserved, so give your own to publish."""


def truth_table_csv(design: LogicDesign) -> str:
    """The truth table over the occurring codes: code, one column per sensor, mode, enables
    (with memory also the memory state read and the next state, after the sensor bits and
    after the enables)."""
    t = design.truth
    mem = ["memory"] if t.memory_bits else []
    head = ["code", *t.sensors, *mem, "mode", *design.outputs,
            *(["next_memory"] if mem else [])]
    lines = [",".join(head)]
    for code in t.codes:
        mode = t.table[code]
        region, state = t.split(code)
        bits = [str((code >> k) & 1) for k in range(t.n_sensors)]
        enables = [str(int(a.mode == mode)) for a in design.actuators]
        row = [str(region), *bits, *([str(state)] if mem else []), str(mode), *enables]
        lines.append(",".join(row + ([str(t.next_state[code])] if mem else [])))
    return "\n".join(lines) + "\n"


def _attachment(ns: str, name: str, text: str, media: str, description: str
                ) -> sbol3.Attachment:
    import sbol3

    data = text.encode("utf-8")
    return sbol3.Attachment(
        f"{ns}/{name}", f"data:{media};base64,{base64.b64encode(data).decode('ascii')}",
        namespace=ns, size=len(data), hash=hashlib.sha3_256(data).hexdigest(),
        hash_algorithm="sha3-256", name=name, description=description)


def _sources(sensor: str) -> tuple[str, str] | None:
    """The two sources a comparator ``i/j`` reads (1 when c_i > c_j); None for another sensor."""
    parts = sensor.split("/")
    return (parts[0], parts[1]) if len(parts) == 2 and all(p.isdigit() for p in parts) else None


def sbol_document(design: LogicDesign, namespace: str = DEFAULT_NAMESPACE) -> sbol3.Document:
    import sbol3

    """The design as an SBOL3 document (see the module docstring for its structure)."""
    ns = namespace.rstrip("/")
    doc = sbol3.Document()
    cell = sbol3.Component(
        f"{ns}/cell", sbol3.SBO_FUNCTIONAL_ENTITY, namespace=ns, name="cell",
        description="A synthetic cell: comparators in, fixed combinational logic, actuator "
                    "enables out (at most one enable high; all low = no actuation)")
    t = design.truth

    def part(name: str, types: str, roles: list[str], description: str) -> sbol3.SubComponent:
        comp = sbol3.Component(f"{ns}/{name}", types, roles=roles, namespace=ns, name=name,
                               description=description)
        doc.add(comp)
        sub = sbol3.SubComponent(comp, name=name)
        cell.features.append(sub)
        return sub

    def interaction(kind: str, pairs: list[tuple[str, sbol3.SubComponent]], name: str,
                    description: str) -> None:
        cell.interactions.append(sbol3.Interaction(
            kind, name=name, description=description,
            participations=[sbol3.Participation(role, sub) for role, sub in pairs]))

    attachments = [
        _attachment(ns, "truth_table", truth_table_csv(design), "text/csv",
                    "Truth table over the occurring region codes (all other codes are "
                    "don't-cares): code, sensor bits (bit k = sensor k), mode, enables"),
        _attachment(ns, "cell_logic_v", to_verilog(design), "text/x-verilog",
                    "cell_logic.v: the logic as minimised sum-of-products assigns"),
        _attachment(ns, "cell_logic_case_v", to_verilog_case(design), "text/x-verilog",
                    "cell_logic_case.v: the same logic as one case statement (truth-table "
                    "form)"),
    ]
    for a in attachments:
        doc.add(a)
    logic_comp = sbol3.Component(
        f"{ns}/logic", sbol3.SBO_DNA, roles=[sbol3.SO_ENGINEERED_REGION], namespace=ns,
        name="logic", attachments=attachments,
        description=(f"Combinational logic from {t.n_sensors} comparator bits to "
                     f"{len(design.actuators)} one-hot enables" if not t.memory_bits else
                     f"Logic from {t.n_sensors} comparator bits and {t.memory_bits} memory "
                     f"bit(s) to {len(design.actuators)} one-hot enables and the next state")
                    + ", to be built from genetic "
                    "NOT/NOR gates: " + "; ".join(
                        f"{o} = {e}" for o, e in design.expression_strings("sensors").items()))
    doc.add(logic_comp)
    logic = sbol3.SubComponent(logic_comp, name="logic")
    sources: dict[str, sbol3.SubComponent] = {}
    sensors: list[sbol3.SubComponent] = []
    for sensor, var in zip(t.sensors, design.variables[:t.n_sensors], strict=True):
        pair = _sources(sensor)
        what = f"1 when c_{pair[0]} > c_{pair[1]}" if pair else "its sensed bit"
        sub = part(f"sensor_{var}", sbol3.SBO_DNA, [sbol3.SO_PROMOTER],
                   f"Comparator {sensor}: an input promoter active ({what})")
        sensors.append(sub)
        for src in pair or ():
            if src not in sources:
                sources[src] = part(f"source_{src}", sbol3.SBO_SIMPLE_CHEMICAL, [],
                                    f"The chemical emitted by source {src}")
        if pair:
            interaction(sbol3.SBO_STIMULATION,
                        [(sbol3.SBO_STIMULATOR, sources[pair[0]]),
                         (sbol3.SBO_STIMULATED, sub)],
                        f"{var}_reads_{pair[0]}", f"c_{pair[0]} raises comparator {sensor}")
            interaction(sbol3.SBO_INHIBITION,
                        [(sbol3.SBO_INHIBITOR, sources[pair[1]]), (sbol3.SBO_INHIBITED, sub)],
                        f"{var}_reads_{pair[1]}", f"c_{pair[1]} lowers comparator {sensor}")
    cell.features.append(logic)
    for var, sub in zip(design.variables[:t.n_sensors], sensors, strict=True):
        interaction(sbol3.SBO_CONTROL, [(sbol3.SBO_MODIFIER, sub), (sbol3.SBO_MODIFIED, logic)],
                    f"{var}_to_logic", f"comparator bit {var} is an input of the logic")
    if design.memory_bits:
        b = design.memory_bits
        reg = part("state_register", sbol3.SBO_DNA, [sbol3.SO_ENGINEERED_REGION],
                   f"State register: {b} memory bit(s), loaded with the logic's next state "
                   "once per sampling period and 0 at the start (docs/method.md §9.6)")
        interaction(sbol3.SBO_CONTROL, [(sbol3.SBO_MODIFIER, logic), (sbol3.SBO_MODIFIED, reg)],
                    "logic_to_state", "the logic's next-state outputs load the register")
        interaction(sbol3.SBO_CONTROL, [(sbol3.SBO_MODIFIER, reg), (sbol3.SBO_MODIFIED, logic)],
                    "state_to_logic", "the memory bits are inputs of the logic")
    for a in design.actuators:
        sub = part(f"actuator_{a.output}", sbol3.SBO_DNA, [sbol3.SO_CDS],
                   f"Actuator {a.mode}: attraction to source {a.mode}, expressed while "
                   f"enable {a.output} is high")
        interaction(sbol3.SBO_CONTROL, [(sbol3.SBO_MODIFIER, logic), (sbol3.SBO_MODIFIED, sub)],
                    f"logic_to_{a.output}", f"the logic's output {a.output} enables "
                                           f"actuator {a.mode}")
    doc.add(cell)
    return doc


def write_sbol(design: LogicDesign, path: str | os.PathLike[str],
               namespace: str = DEFAULT_NAMESPACE) -> Path:
    """Write the design's SBOL3 document as sorted N-Triples, atomically."""
    import sbol3

    text = sbol_document(design, namespace).write_string(sbol3.SORTED_NTRIPLES)
    return write_text_atomic(path, text)
