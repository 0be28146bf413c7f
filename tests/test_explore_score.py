"""The sweep's batched scoring equals the one-design pipeline, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from cyberfree import paper_scenario
from cyberfree.explore.score import SweepInputs, entropy_from_counts, score_chunk
from cyberfree.explore.space import design_space
from cyberfree.metrics import evaluate, ideal_reference, transition_entropy
from cyberfree.policies import RegionPolicy
from cyberfree.stages.sensors import default_reference
from cyberfree.synthesis.projection import project


@pytest.fixture(scope="module")
def inputs():
    scn = paper_scenario().with_changes(montecarlo={"n_eval": 200, "n_projection": 30})
    space = design_space(scn)
    return SweepInputs(scn, space, default_reference(paper_scenario()),
                       ideal_reference(scn, "mpc"), 200, scn.seeds.eval)


@pytest.mark.parametrize("s_mask", [1, 0b1001, 0b1100100110, 1023])
def test_rows_equal_project_then_evaluate(inputs, s_mask):
    scn, space = inputs.scenario, inputs.space
    rows = {r[0]: r for r in score_chunk(inputs, [s_mask])}
    assert len(rows) == 63
    sensors = space.sensors_of(s_mask)
    for a_mask in (1, 0b101010, 63):
        acts = space.actuators_of(a_mask)
        res = project(scn, inputs.reference, sensors, acts)
        ev = evaluate(scn, RegionPolicy(sensors, dict(res.one_pass)), reference=inputs.ideal)
        row = rows[space.design_id(s_mask, a_mask)]
        assert row[1] == ",".join(c.name for c in sensors)
        assert row[2] == ",".join(map(str, acts))
        assert row[5] == res.n_regions
        assert (row[6], row[7], row[8], row[10]) == (
            ev.entropy_nats, ev.kl_nats, ev.mean_cost, ev.mean_final_distance)
        assert row[9] == pytest.approx(ev.costs.std(ddof=1) / np.sqrt(ev.n))


def test_entropy_from_counts_matches_transition_entropy():
    rng = np.random.default_rng(3)
    labels = rng.integers(0, 5, size=(40, 30))
    a, b = labels[:, :-1].ravel(), labels[:, 1:].ravel()
    counts = np.zeros((5, 5), np.int64)
    np.add.at(counts, (a, b), 1)
    assert entropy_from_counts(counts.ravel()) == transition_entropy(labels).nats


@pytest.mark.parametrize("lookup", ["hashed regions", "full transition slots"])
def test_sparse_lookups_and_the_slow_path_give_the_same_rows(inputs, monkeypatch, lookup):
    """Regions found by hashing (as for more than 16 sensors) and transition slots that run
    out (the kernel runs again with more) give the rows of the direct lookup, bit for bit."""
    import cyberfree.code_index as sk

    masks = [1000, 1023]  # 1000: a cell leaves D onto a code that is no region
    expected = score_chunk(inputs, masks)
    if lookup == "hashed regions":
        monkeypatch.setattr(sk, "DIRECT_SENSORS", 0)
    else:
        monkeypatch.setattr(sk, "pair_slots", lambda n_nodes: 4)
    assert score_chunk(inputs, masks) == expected


def test_cells_leaving_d_visit_codes_that_are_no_region_and_score_exactly(inputs):
    """The off-D case is real (here: sensors 1000, actuator 6 only), and still exact."""
    scn, space = inputs.scenario, inputs.space
    s_mask, a_mask = 1000, 32
    row = {r[0]: r for r in score_chunk(inputs, [s_mask])}[space.design_id(s_mask, a_mask)]
    sensors = space.sensors_of(s_mask)
    res = project(scn, inputs.reference, sensors, space.actuators_of(a_mask))
    ev = evaluate(scn, RegionPolicy(sensors, dict(res.one_pass)), reference=inputs.ideal)
    codes = RegionPolicy(sensors, {}).codes(scn, ev.states[..., :2])
    assert not np.isin(codes, res.codes).all()
    assert (row[6], row[7], row[8], row[10]) == (
        ev.entropy_nats, ev.kl_nats, ev.mean_cost, ev.mean_final_distance)
