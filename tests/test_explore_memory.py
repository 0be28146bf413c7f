"""Memory as a design axis of ``cyberfree explore`` (docs/explore.md §12): a memoryless store
as before, every design once per bit count with ids that carry it, b = 1 never worse than
its memoryless sibling on the optimisation starts, export and score of a Mealy design, the
search over bit counts, a resume with other bit counts refused, bad --memory-bits."""

from __future__ import annotations

import json
import sqlite3

import pytest
from click.testing import CliRunner
from stores import write_inputs

from cyberfree import paper_scenario
from cyberfree.cli import main
from cyberfree.explore import explore
from cyberfree.explore.export import export_stored
from cyberfree.explore.score import SweepInputs, score_chunk
from cyberfree.explore.space import design_space, parse_design
from cyberfree.explore.store import ROW_FIELDS, StoreError
from cyberfree.metrics import ideal_reference
from cyberfree.sensors import SensorError
from cyberfree.stages.sensors import default_reference

TINY = {"montecarlo": {"n_eval": 96, "n_projection": 20, "n_optimise": 48}}
LIBRARY = dict(sensors="1/2,1/5", actuators="1,4")  # 3 sensor sets x 3 actuator subsets


@pytest.fixture(scope="module")
def tiny():
    return paper_scenario().with_changes(**TINY)


@pytest.fixture(scope="module")
def reference():
    return default_reference(paper_scenario())


@pytest.fixture(scope="module")
def memory_store(tmp_path_factory, tiny, reference):
    out = tmp_path_factory.mktemp("memory") / "store"
    res = explore(tiny, out, workers=1, reference=reference, tables="optimised",
                  memory_bits="0,1", **LIBRARY)
    return res


def _rows(directory):
    with sqlite3.connect(directory / "designs.sqlite") as conn:
        conn.row_factory = sqlite3.Row
        return [dict(r) for r in conn.execute("SELECT * FROM designs ORDER BY id")]


def test_memoryless_store_keeps_its_ids_rows_and_identity(tmp_path, tiny, reference):
    """``--memory-bits 0`` is the memoryless sweep: ids ``s << n | a``, the rows the scoring
    of a space without a memory axis gives, no memory key in the store's identity."""
    zero = explore(tiny, tmp_path / "zero", workers=1, reference=reference, hardware=False,
                   page=False, memory_bits="0", **LIBRARY)
    space = design_space(tiny, **LIBRARY)
    inputs = SweepInputs(tiny, space, reference, ideal_reference(tiny, "mpc"),
                         tiny.montecarlo.n_eval, tiny.seeds.eval)
    want = sorted(score_chunk(inputs, space.sensor_masks()))
    rows = _rows(zero.out)
    assert [r["id"] for r in rows] == [(s << 2) | a for s in (1, 2, 3) for a in (1, 2, 3)]
    assert [tuple(r[f] for f in ROW_FIELDS) for r in rows] == want
    assert {r["memory_bits"] for r in rows} == {0}
    with sqlite3.connect(zero.out / "designs.sqlite") as conn:
        keys = {k for (k,) in conn.execute("SELECT key FROM run")}
    assert "memory_bits" not in keys and "memory_exact_limit" not in keys


def test_every_design_once_per_bit_count(memory_store):
    rows = _rows(memory_store.out)
    space = memory_store.space
    assert memory_store.designs == len(rows) == 18
    pairs = {}
    for r in rows:
        pairs.setdefault((r["sensors"], r["actuators"]), {})[r["memory_bits"]] = r
        s, a = space.split_id(r["id"])
        assert r["id"] == ((s << 2 | a) << 2) | r["memory_bits"]
    assert len(pairs) == 9 and all(set(p) == {0, 1} for p in pairs.values())
    for p in pairs.values():  # the lifted memoryless optimum is a start: never worse
        assert p[1]["optimise_mean_cost"] <= p[0]["optimise_mean_cost"]
        table = json.loads(p[1]["table_json"])
        assert all(len(v) == 2 and all(len(e) == 2 for e in v) for v in table.values())
    assert any(p[1]["optimise_mean_cost"] < p[0]["optimise_mean_cost"] for p in pairs.values())
    front = json.loads((memory_store.out / "front.json").read_text())
    assert front["memory_bits"] == [0, 1]
    labels = [d for g in front["groups"] for d in g["designs"]]
    assert any(lab.endswith(":1") for lab in labels)


def test_design_syntax_with_bits(memory_store):
    space = memory_store.space
    one = parse_design(space, "1/2,1/5:1,4:1")
    zero = parse_design(space, "1/2,1/5:1,4")
    assert one == zero + 1 == parse_design(space, "1/2,1/5:1,4:0") + 1
    assert space.label(one) == "1/2,1/5:1,4:1" and space.label(zero) == "1/2,1/5:1,4"
    with pytest.raises(SensorError, match="memory bits '2'"):
        parse_design(space, "1/2:1:2")
    plain = design_space(paper_scenario(), **LIBRARY)
    with pytest.raises(SensorError, match="memory bits '1'"):
        parse_design(plain, "1/2:1:1")


def test_export_of_a_memory_design_is_scored_by_score(memory_store, tiny, tmp_path):
    out = tmp_path / "export"
    summary = export_stored(memory_store.out, "1/2,1/5:1,4:1", out)
    assert summary["memory_bits"] == 1 and summary["design"] == "1/2,1/5:1,4:1"
    doc = json.loads((out / "design.json").read_text())
    assert doc["memory_bits"] == 1 and doc["flip_flops"] in (None, 1)
    row = next(r for r in _rows(memory_store.out)
               if r["id"] == parse_design(memory_store.space, "1/2,1/5:1,4:1"))
    assert doc["memory_table"] == json.loads(row["table_json"])
    scn_path = tmp_path / "tiny.toml"
    scn_path.write_text(tiny.to_toml())
    res = CliRunner().invoke(main, ["score", str(out / "design.json"), "--scenario",
                                    str(scn_path), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["mean_cost"] == row["mean_cost"]


def test_resume_with_other_bit_counts_is_refused(memory_store, tiny, reference):
    # the bit counts are named first, whatever else differs (here the table mode too)
    for bits, tables in (("0", "projected"), ("0,1,2", "optimised")):
        with pytest.raises(StoreError, match="memory_bits: stored") as err:
            explore(tiny, memory_store.out, workers=1, reference=reference,
                    tables=tables, memory_bits=bits, **LIBRARY)
        assert "\n" not in str(err.value)


def test_search_takes_the_bit_count_as_a_variable(tmp_path, tiny, reference):
    res = explore(tiny, tmp_path / "search", workers=1, reference=reference, hardware=False,
                  page=False, memory_bits="0,1", search="nsga2", budget=8,
                  objectives="cost,memory_bits", sensors="1/2,1/5", actuators="1")
    rows = _rows(res.out)
    assert {r["memory_bits"] for r in rows} == {0, 1}
    hist = res.extra["hypervolume_history"]
    assert all(len(h["memory_bits"]) == len(h["sensor_sets"]) for h in hist)
    assert len(rows) == sum(len(h["sensor_sets"]) for h in hist)


@pytest.mark.parametrize("bits", ["3", "", "1,1", "-1", "a"])
def test_bad_memory_bits_one_line_exit_2(tmp_path, tiny, bits):
    root = write_inputs(tmp_path, tiny)
    out = tmp_path / "never"
    res = CliRunner().invoke(main, ["explore", "--out", str(out), "--scenario",
                                    str(root / "small.toml"), "--memory-bits", bits])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "--memory-bits" in lines[0] and "0..2" in lines[0]
    assert not out.exists()
