"""``cyberfree explore`` on a cell model other than the paper's (the Janus swimmer): its
design space, rows equal to project() + evaluate(), failures in its own world, the sweep,
the search, the page and the export."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from cyberfree import paper_scenario
from cyberfree.cli import main
from cyberfree.explore import explore
from cyberfree.explore.export import export_stored
from cyberfree.explore.page import regions_picture
from cyberfree.explore.score import SweepInputs, score_chunk
from cyberfree.explore.space import design_space, parse_design
from cyberfree.explore.store import ROW_FIELDS
from cyberfree.metrics import evaluate, ideal_reference
from cyberfree.noise import with_noise
from cyberfree.policies import FixedMode, RasterPolicy, RegionPolicy
from cyberfree.scenario import load_scenario
from cyberfree.sensors import (
    SensorError,
    distinct_comparators,
    equivalence_classes,
    parse_sensors,
    sensed_regions,
)
from cyberfree.synthesis.projection import project

SMALL = {"montecarlo": {"n_eval": 200, "n_projection": 30}}
USES = {0: set(), 1: {1}, 2: {1, 2}, 3: {1, 2}}  # σ0, run, left, right


@pytest.fixture(scope="module")
def janus():
    return load_scenario("janus").with_changes(**SMALL)


@pytest.fixture(scope="module")
def reference(janus):
    """A raster of every mode (seeded), so the projected tables use run, left and right."""
    return RasterPolicy(np.random.default_rng(0).integers(0, 4, (8, 12)), janus.bounds)


def test_the_janus_space_is_its_actuator_subsets_and_the_modes_they_make(janus):
    space = design_space(janus)
    assert space.actuators == (1, 2) and space.actuator_names == ("propulsion", "torque")
    assert space.actuator_masks() == [1, 2, 3]
    # {propulsion}: σ0 and run; {torque}: σ0 only (a cell that can only turn); both: all
    assert [space.modes_of(m) for m in (1, 2, 3)] == [(0, 1), (0,), (0, 1, 2, 3)]
    assert space.size == (2 ** 15 - 1) * 3  # the cap's 15 comparators all read differently
    assert design_space(janus, max_actuators=1).actuator_masks() == [1, 2]


def test_sensor_classes_follow_what_the_cell_reads(janus):
    """The cap reads which source is stronger ahead: comparators on one bisector (1/2 and
    3/4) split the states differently. Heading-blind (κ = 0) it senses its position alone,
    and the classes are the paper's bisector lines."""
    assert all(len(c) == 1 for c in equivalence_classes(janus)) \
        and len(equivalence_classes(janus)) == 15
    assert design_space(janus, sensors="1/2,3/4").sensor_names == ("1/2", "3/4")
    blind = janus.with_changes(model={"kind": "janus", "anisotropy": 0.0})
    assert design_space(blind).sensors == distinct_comparators(blind)
    assert design_space(blind).size == 1023 * 3
    with pytest.raises(SensorError, match="same way"):
        design_space(blind, sensors="1/2,3/4")


def test_the_paper_space_is_unchanged():
    space = design_space(paper_scenario())
    assert space.size == 64_449 and space.sensors == distinct_comparators(paper_scenario())
    assert all(space.modes_of(m) == (0, *space.actuators_of(m)) for m in space.actuator_masks())


def test_actuators_by_id_or_name(janus):
    assert design_space(janus, actuators="Torque").actuators == (2,)
    assert design_space(janus, actuators="propulsion, 2").actuators == (1, 2)
    space = design_space(janus)
    assert space.label(parse_design(space, "1/2:torque,propulsion")) == "1/2:1,2"
    with pytest.raises(SensorError, match="propulsion"):
        design_space(janus, actuators="wheel")


@pytest.mark.parametrize("value, words", [("3", "1..2"), ("wheel", "1 propulsion, 2 torque"),
                                          ("", "empty")])
def test_unknown_actuators_are_one_line(tmp_path, value, words):
    out = tmp_path / "never"
    res = CliRunner().invoke(main, ["explore", "--scenario", "janus", "--actuators", value,
                                    "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "--actuators" in res.output and words in res.output
    assert res.output.count("\n") == 1 and not out.exists()


@pytest.fixture(scope="module")
def inputs(janus, reference):
    return SweepInputs(janus, design_space(janus), reference, ideal_reference(janus, "mpc"),
                       200, janus.seeds.eval, failures=True)


def _check_rows(inputs, s_mask) -> set[int]:
    """Every design of sensor set ``s_mask`` as project() + evaluate() score it; returns
    the modes its tables use."""
    scn, space = inputs.scenario, inputs.space
    rows = {r[0]: dict(zip(ROW_FIELDS, r, strict=True)) for r in score_chunk(inputs, [s_mask])}
    assert len(rows) == 3
    sensors = space.sensors_of(s_mask)
    used: set[int] = set()
    for a_mask in space.actuator_masks():
        res = project(scn, inputs.reference, sensors, space.modes_of(a_mask))
        policy = RegionPolicy(sensors, dict(res.one_pass))
        ev = evaluate(scn, policy, reference=inputs.ideal)
        row = rows[space.design_id(s_mask, a_mask)]
        assert json.loads(row["table_json"]) == {str(c): m for c, m in res.one_pass.items()}
        assert set(res.one_pass.values()) <= set(space.modes_of(a_mask))
        assert row["regions"] == res.n_regions
        assert (row["entropy_nats"], row["kl_nats"], row["mean_cost"],
                row["mean_final_distance"]) == (ev.entropy_nats, ev.kl_nats, ev.mean_cost,
                                                ev.mean_final_distance)
        assert row["mean_cost_se"] == pytest.approx(ev.costs.std(ddof=1) / np.sqrt(ev.n))
        # a failure is the design in the world with that actuator broken (the model's rows)
        modes = set(res.one_pass.values())
        broken = [evaluate(with_noise(scn, fail=[a]), policy, reference=None).mean_cost
                  if any(a in USES[m] for m in modes) else ev.mean_cost
                  for a in space.actuators_of(a_mask)]
        assert row["worst_failure"] == max(broken)
        used |= modes
    return used


@pytest.mark.parametrize("s_mask", [1, 0b1001, 0b1100100110, 1023])
def test_janus_rows_equal_project_then_evaluate(inputs, s_mask):
    used = _check_rows(inputs, s_mask)
    if s_mask == 1023:
        assert used == {0, 1, 2, 3}  # the check covers turning modes


def test_the_torque_only_design_is_the_null_policy(inputs):
    space = inputs.space
    row = dict(zip(ROW_FIELDS, score_chunk(inputs, [0b1001])[1], strict=True))
    assert row["actuators"] == "2" and set(json.loads(row["table_json"]).values()) == {0}
    assert row["mean_cost"] == evaluate(inputs.scenario, FixedMode(0), reference=None).mean_cost
    assert row["id"] == space.design_id(0b1001, 2)


def test_rows_with_receptor_noise_equal_evaluate(janus, reference):
    """Noisy readings: the FSM counts the regions visited, from the recorded trajectories."""
    scn = with_noise(janus, sensor=0.5)
    noisy = SweepInputs(scn, design_space(scn), reference, ideal_reference(scn, "mpc"), 200,
                        scn.seeds.eval, failures=True)
    _check_rows(noisy, 0b110)


def test_a_janus_sweep_its_page_and_export(tmp_path, janus, reference):
    out = tmp_path / "store"
    res = explore(janus, out, sensors="1/2,1/5,2/3", workers=1, reference=reference,
                  objectives="entropy,kl,cost,worst_failure")
    assert res.designs == 21 and res.named == {}
    assert res.baselines["mpc"]["n_actuators"] == 2
    assert res.baselines["sigma0"]["mean_cost"] == evaluate(janus, FixedMode(0)).mean_cost
    front = json.loads((out / "front.json").read_text())
    assert front["named"] == {} and front["designs"] == 21
    page = (out / "explorer.html").read_text()
    assert "1 propulsion, 2 torque" in page and "run, left, right" in page
    label = next(g["designs"][0] for g in res.groups if g["designs"][0].endswith(":1,2"))
    built = export_stored(out, label, tmp_path / "hw")
    stored = json.loads(next(r for r in _rows(out) if r[0] == label)[1])
    assert built["table"] == stored


def test_regions_of_a_cap_design_are_its_read_codes(janus):
    """No map of D for a cell whose regions depend on its heading: every read code with
    its mode's name; the paper's cell keeps its map."""
    sensors = parse_sensors("1/2,1/5", janus)
    codes = [int(c) for c in sensed_regions(janus, sensors).codes]
    text = regions_picture(janus, sensors, {c: k % 4 for k, c in enumerate(codes)})
    assert "<svg" not in text and all(f"<td>{c}</td>" in text for c in codes)
    assert all(name in text for name in ("σ0", "run", "left", "right")[:len(codes)])
    paper = paper_scenario()
    assert regions_picture(paper, parse_sensors("1/2", paper), {0: 1}).startswith("<svg")


def _rows(out):
    import sqlite3

    with sqlite3.connect(out / "designs.sqlite") as conn:
        return [(f"{s}:{a}", t) for s, a, t in
                conn.execute("SELECT sensors, actuators, table_json FROM designs")]


def test_a_janus_search_from_the_command_line(tmp_path, janus, reference):
    (tmp_path / "janus.toml").write_text(janus.to_toml())
    reference.save(tmp_path / "ref.npz")
    res = CliRunner().invoke(main, [
        "explore", "--scenario", str(tmp_path / "janus.toml"), "--reference",
        str(tmp_path / "ref.npz"), "--out", str(tmp_path / "found"), "--search", "nsga2",
        "--budget", "45", "--workers", "1", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["designs"] == 45 and data["search"]["visited"] == 45
    assert all(d.split(":")[1] in ("1", "2", "1,2") for g in data["front"] for d in g["designs"])


def test_a_janus_sweep_with_memory_exports_and_scores_its_mealy_designs(tmp_path, janus,
                                                                        reference):
    """``--memory-bits 0,1`` on the swimmer: every design once per bit count, a Mealy
    design never worse than its memoryless sibling on the optimisation starts, and an
    exported one scored by ``cyberfree score`` as stored."""
    scn = janus.with_changes(montecarlo={"n_optimise": 48})
    out = tmp_path / "memory"
    res = explore(scn, out, sensors="1/2,1/5", workers=1, reference=reference,
                  hardware=False, page=False, tables="optimised", memory_bits="0,1",
                  restarts=1)
    assert res.designs == 2 * 3 * 3
    import sqlite3

    with sqlite3.connect(out / "designs.sqlite") as conn:
        rows = conn.execute("SELECT sensors, actuators, memory_bits, optimise_mean_cost, "
                            "mean_cost FROM designs").fetchall()
    by = {(s, a, b): (o, c) for s, a, b, o, c in rows}
    assert all(by[(s, a, 1)][0] <= by[(s, a, 0)][0] for s, a, b in by if b == 0)
    built = export_stored(out, "1/2,1/5:1,2:1", tmp_path / "hw")
    assert built["memory_bits"] == 1
    (tmp_path / "scn.toml").write_text(scn.to_toml())
    scored = CliRunner().invoke(main, ["score", str(tmp_path / "hw" / "design.json"),
                                       "--scenario", str(tmp_path / "scn.toml"), "--json"])
    assert scored.exit_code == 0, scored.output
    assert json.loads(scored.output)["mean_cost"] == by[("1/2,1/5", "1,2", 1)][1]
