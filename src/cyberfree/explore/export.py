"""The hardware of any stored design: ``cyberfree export STORE_DIR --design S:A --out D``.

The design is rebuilt from what the store recorded (its scenario, libraries and reference
policy) with the one-design pipeline of :func:`cyberfree.stages.sensors.project_design`,
and must reproduce the stored table and scores exactly: a store that disagrees is refused.
A store of optimised tables (``explore --tables optimised``) builds the table it stored, and
so does a memory design (``--design S:A:B``, b > 0 bits): its stored Mealy table is built
with its state register by ``table_design(memory_bits=b)`` and scored as a
:class:`~cyberfree.policies.MemoryPolicy` (docs/explore.md §12).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..policies import load_policy
from ..scenario import load_scenario
from .space import design_space, parse_design
from .store import Store, StoreError

__all__ = ["export_stored", "open_sweep"]


def open_sweep(store_dir: str | Path):
    """The scenario, design space and reference policy a store was made with."""
    store_dir = Path(store_dir)
    store = Store.open(store_dir)
    try:
        run = store.run_values()
    finally:
        store.close()
    try:
        scn = load_scenario(store_dir / "scenario.toml")
        reference = load_policy(store_dir / "reference.npz")
    except (OSError, ValueError, KeyError) as err:
        raise StoreError(f"{store_dir}: incomplete store ({err})") from None
    if scn.fingerprint != run.get("scenario_fingerprint"):
        raise StoreError(f"{store_dir}/scenario.toml does not match the store's scenario")
    space = design_space(scn, run["library_sensors"], run["library_actuators"],
                         max_sensors=run["library_max_sensors"],
                         max_actuators=run["library_max_actuators"],
                         memory_bits=run.get("memory_bits", [0]))
    return scn, space, reference


def export_stored(store_dir: str | Path, design: str, out: str | Path) -> dict:
    """Write the hardware exports of stored design ``design`` (``"1/2,1/5:1,2,4"``, or
    ``"1/2,1/5:1,2,4:1"`` with its memory bits) to ``out``; returns its summary (the
    ``export --json`` contract)."""
    from ..stages.sensors import project_design
    from .sweep import table_of

    scn, space, reference = open_sweep(store_dir)
    design_id = parse_design(space, design)
    store = Store.open(store_dir)
    try:
        row = store.design(design_id)
        tables = store.table_record()
    finally:
        store.close()
    if row is None:
        raise StoreError(f"--design {design}: not scored in {store_dir} yet (run the same "
                         "explore command to finish the sweep)")
    s_mask, a_mask = space.split_id(design_id)
    bits = space.bits_of(design_id)
    from ..hardware import MAX_LOGIC_SENSORS

    if bin(s_mask).count("1") > MAX_LOGIC_SENSORS:
        raise StoreError(f"--design {design}: export builds designs of at most {MAX_LOGIC_SENSORS} "
                         "sensors (the logic minimiser's limit); its scores are in the store")
    choose = None
    if tables["tables"] == "optimised" or bits:  # the table the sweep chose
        stored = table_of(row["table_json"], bits)
        record = {**tables, "method": "stored", "memory_bits": bits,
                  "optimise_mean_cost": row["optimise_mean_cost"],
                  "optimise_kl_nats": row["optimise_kl_nats"]}

        def choose(_projection):
            return stored, record
    built = project_design(scn, list(space.sensors_of(s_mask)), reference,
                           modes=space.modes_of(a_mask), out=out, name=space.label(design_id),
                           reference_label=str(Path(store_dir) / "reference.npz"),
                           design_table="one_pass" if choose is None else "optimised",
                           choose_table=choose, memory_bits=bits)
    summary = built.summary()
    table = json.loads(json.dumps(summary["table"]))
    ev = built.evaluation
    same = (table == json.loads(row["table_json"]) and ev.mean_cost == row["mean_cost"]
            and ev.kl_nats == row["kl_nats"] and ev.entropy_nats == row["entropy_nats"])
    if not same:
        raise StoreError(f"{store_dir}: the stored scores of {design} differ from a rebuild "
                         "(the store was made by another version or edited)")
    return {"design": space.label(design_id), **summary, "memory_bits": bits,
            "files": {k: str(v) for k, v in built.files.items()}}
