"""Designs with memory as hardware (docs/method.md §9.6): the logic of the mode and next-state
bits, the clocked register in both Verilog forms, a bench replaying recorded runs, yosys's
flip-flop count, design.json format 2, and scoring a saved memory design."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

import cyberfree as cf
from cyberfree.cli import main
from cyberfree.hardware import (
    design_from_policy,
    evaluate_logic,
    mealy_design,
    next_states,
    run_testbench,
    testbench,
    to_verilog,
    to_verilog_case,
)
from cyberfree.policies import FixedMode, MemoryPolicy
from cyberfree.robust import DesignFileError, load_design_file, score_policy
from cyberfree.stages.sensors import project_design, recorded_steps

C_STAR = 0


def _switch(codes):
    """"Head for source 1 until the code first equals c*, then for source 4 for ever"."""
    table = {}
    for c in codes:
        table[(int(c), 0)] = (4, 1) if c == C_STAR else (1, 0)
        table[(int(c), 1)] = (4, 1)
    return table


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    scn = cf.paper_scenario().with_changes(montecarlo={"n_eval": 80, "n_projection": 20})
    path = tmp_path_factory.mktemp("scn") / "small.toml"
    path.write_text(scn.to_toml())
    out = tmp_path_factory.mktemp("design") / "d"
    codes = cf.sensed_regions(scn, cf.parse_sensors("1/2,1/5", scn)).codes
    table = _switch(codes)
    design = project_design(scn, "1/2,1/5", FixedMode(1), design_table="optimised",
                            choose_table=lambda res: (table, {"how": "by hand"}),
                            memory_bits=1, out=out, figures=False)
    return scn, path, out, table, design


def test_zero_bits_is_todays_hardware():
    """A Mealy table with no memory builds exactly the region table's logic and Verilog."""
    names, codes = ["1/2", "1/5", "1/3"], [0, 1, 3, 5, 7]
    region = {c: 1 + c % 3 for c in codes}
    a = design_from_policy(names, codes, region, [1, 2, 3])
    b = mealy_design(names, codes, {(c, 0): (m, 0) for c, m in region.items()}, [1, 2, 3], 0)
    assert to_verilog(a) == to_verilog(b) and to_verilog_case(a) == to_verilog_case(b)
    assert testbench(a) == testbench(b) and a.to_dict() == b.to_dict()
    assert "clk" not in to_verilog(a) and "memory_bits" not in a.to_dict()
    assert a.to_dict()["format"] == 2


def test_one_bit_logic_equals_the_table_on_d(built):
    scn, _, _, table, design = built
    logic = design.logic
    n = len(design.sensors)
    pairs = sorted(table)
    codes = np.array([c | m << n for c, m in pairs])
    assert evaluate_logic(logic, codes).tolist() == [table[p][0] for p in pairs]
    assert next_states(logic, codes).tolist() == [table[p][1] for p in pairs]
    assert design.hardware.flip_flops == 1 and design.gates > 0
    assert design.recheck["equal"]
    v = to_verilog(logic)
    assert "always @(posedge clk)" in v and "m0 <= m0_next;" in v and "if (rst)" in v
    assert "always @(posedge clk)" in to_verilog_case(logic)


def test_bench_replays_a_recorded_run(built):
    scn, _, _, table, design = built
    policy = MemoryPolicy(design.sensors, table, 1)
    starts = cf.initial_conditions(scn, 3, 0)
    runs = recorded_steps(scn, policy, starts, design.region_map.codes)
    assert any(m for run in runs for (_, m, _, _) in run)  # the register is used
    if shutil.which("iverilog") is None:
        assert design.bench_passed is None
        pytest.skip("iverilog is not installed")
    assert design.bench_passed is True
    assert run_testbench(design.logic, bench=testbench(design.logic, replay=runs))
    c, m, mode, nxt = runs[0][0]
    bad = [[(c, m, mode, 1 - nxt)]]  # a wrong next state must fail
    assert not run_testbench(design.logic, bench=testbench(design.logic, replay=bad))


def test_saved_memory_design_scores_as_the_memory_policy(built):
    scn, scn_path, out, table, design = built
    doc = json.loads((out / "design.json").read_text())
    assert doc["format"] == 2 and doc["memory_bits"] == 1 and doc["flip_flops"] == 1
    assert doc["memory_table"][str(C_STAR)] == [[4, 1], [4, 1]]
    fab = json.loads((out / "fabrication.json").read_text())
    assert fab["parts"] == 2 + 2 + 1 and fab["combinational"] is False
    saved = load_design_file(out / "design.json", scn)
    assert isinstance(saved.policy, MemoryPolicy)
    got = score_policy(scn, saved.policy, name="d", n=60, seed=2)
    want = score_policy(scn, MemoryPolicy(design.sensors, table, 1), name="d", n=60, seed=2)
    assert got == want
    res = CliRunner().invoke(main, ["score", str(out / "design.json"), "--scenario",
                                    str(scn_path), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["mean_cost"] == design.evaluation.mean_cost
    res = CliRunner().invoke(main, ["score", str(out / "design.json"), "--scenario",
                                    str(scn_path), "--sensor-noise", "0.2", "--diffusion",
                                    "0.001", "--fail", "3", "--json"])
    assert res.exit_code == 0, res.output
    noisy = json.loads(res.output)
    assert noisy["noise"]["fail"] == [3] and noisy["mean_cost"] != design.evaluation.mean_cost


def test_old_file_without_format_reads_as_no_memory(built, tmp_path):
    scn, _, _, _, _ = built
    out = tmp_path / "old"
    project_design(scn, "1/2,1/5", FixedMode(1), out=out, figures=False, bench=False)
    doc = json.loads((out / "design.json").read_text())
    del doc["format"]
    (out / "design.json").write_text(json.dumps(doc))
    assert isinstance(load_design_file(out / "design.json", scn).policy, cf.RegionPolicy)


@pytest.mark.parametrize("change, rule", [
    ({"memory_bits": 3}, "memory_bits must be an integer in 0..2"),
    ({"memory_table": {"0": [[4, 1]], "1": [[1, 0]], "2": [[1, 0]], "3": [[1, 0]]}},
     "memory_table must give each region 2 [mode, next state] pairs"),
    ({"memory_table": {"0": [[4, 1], [4, 1]]}}, "memory_table must list exactly its regions"),
])
def test_bad_memory_design_file_is_one_line_exit_2(built, tmp_path, change, rule):
    scn, scn_path, out, _, _ = built
    doc = json.loads((out / "design.json").read_text()) | change
    bad = tmp_path / "design.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(DesignFileError) as err:
        load_design_file(bad, scn)
    assert str(err.value).startswith(f"{bad}: {rule}")
    assert "not a design file" not in str(err.value)
    res = CliRunner().invoke(main, ["score", str(bad), "--scenario", str(scn_path)])
    assert res.exit_code == 2
    assert rule in res.stderr and res.stderr.count("\n") == 1


def test_table_design_refuses_a_memory_table_of_the_wrong_size(built):
    scn, _, _, table, _ = built
    short = {k: v for k, v in table.items() if k != (C_STAR, 1)}
    with pytest.raises(ValueError, match="maps every"):
        project_design(scn, "1/2,1/5", FixedMode(1), design_table="optimised",
                       choose_table=lambda res: (short, {}), memory_bits=1, figures=False)


def test_a_state_bit_that_stays_zero_is_drawn_and_built(tmp_path):
    """A next-state output that is never on (the memory keeps 0) is a constant: the circuit
    draws it as 0 into its register, and both Verilog forms pass the bench."""
    names, codes = ["1/2", "1/5"], [0, 1, 2, 3]
    table = {(c, m): (1 + c % 2, 0) for c in codes for m in range(2)}
    design = mealy_design(names, codes, table, [1, 2], 1)
    assert next_states(design, np.array([0, 1, 2, 3, 4, 5, 6, 7])).tolist() == [0] * 8
    from cyberfree.hardware import circuit_svg, decision_diagram_svg

    circuit_svg(design, tmp_path / "circuit.svg")
    decision_diagram_svg(design, tmp_path / "dd.svg")
    assert (tmp_path / "circuit.svg").stat().st_size > 0
    assert "m0_next" in to_verilog(design) and "m0_next" in to_verilog_case(design)
    if shutil.which("iverilog"):
        assert run_testbench(design) and run_testbench(design, source=to_verilog_case(design))
