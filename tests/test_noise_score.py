"""Scores in the noisy world: the sweep equals the one-design pipeline under the same noise,
worst_failure is the worst single failure, and ``cyberfree score`` scores a saved design."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

from cyberfree import paper_scenario
from cyberfree.cli import main
from cyberfree.explore.score import SweepInputs, score_chunk
from cyberfree.explore.space import design_space
from cyberfree.metrics import evaluate, ideal_reference
from cyberfree.noise import with_noise
from cyberfree.policies import RasterPolicy, RegionPolicy
from cyberfree.synthesis.projection import project


def _reference(scn):
    """A cheap reference policy: a fixed raster (the numbers only need to be the same)."""
    i, j = np.meshgrid(np.arange(8), np.arange(12), indexing="ij")
    return RasterPolicy((i + 2 * j) % 7, scn.bounds)


@pytest.fixture(scope="module")
def noisy_inputs():
    scn = with_noise(paper_scenario().with_changes(montecarlo={"n_eval": 120,
                                                               "n_projection": 20}),
                     diffusion=0.004, sensor=0.25, seed=3)
    space = design_space(scn, "1/2,1/5,1/3", "1,2,4")
    return SweepInputs(scn, space, _reference(scn), ideal_reference(scn, "mpc"), 120,
                       scn.seeds.eval, failures=True)


def test_noisy_rows_equal_project_then_evaluate_and_worst_failure(noisy_inputs):
    scn, space = noisy_inputs.scenario, noisy_inputs.space
    s_mask = 0b111
    rows = {r[0]: r for r in score_chunk(noisy_inputs, [s_mask])}
    sensors = space.sensors_of(s_mask)
    for a_mask in (1, 0b101, 0b111):
        acts = space.actuators_of(a_mask)
        res = project(scn, noisy_inputs.reference, sensors, acts)
        pol = RegionPolicy(sensors, dict(res.one_pass))
        ev = evaluate(scn, pol, reference=noisy_inputs.ideal)
        row = rows[space.design_id(s_mask, a_mask)]
        assert (row[6], row[7], row[8], row[10]) == (
            ev.entropy_nats, ev.kl_nats, ev.mean_cost, ev.mean_final_distance)
        worst = max(evaluate(with_noise(scn, fail=[a]), pol, reference=None).mean_cost
                    for a in acts)
        assert row[12] == worst


def test_quiet_sweep_rows_have_no_worst_failure_unless_asked(noisy_inputs):
    scn = paper_scenario().with_changes(montecarlo={"n_eval": 60, "n_projection": 10})
    space = design_space(scn, "1/2,1/5", "1,2")
    inputs = SweepInputs(scn, space, _reference(scn), ideal_reference(scn, "mpc"), 60,
                         scn.seeds.eval)
    plain = score_chunk(inputs, [0b11])
    assert all(r[12] is None for r in plain)
    asked = score_chunk(replace(inputs, failures=True), [0b11])
    assert [r[:12] for r in asked] == [r[:12] for r in plain]
    for r in asked:
        assert r[12] is not None and np.isfinite(r[12])


@pytest.fixture(scope="module")
def design_file(tmp_path_factory):
    from cyberfree.stages.sensors import project_design

    scn = paper_scenario().with_changes(montecarlo={"n_eval": 80, "n_projection": 20})
    out = tmp_path_factory.mktemp("design") / "d"
    path = tmp_path_factory.mktemp("scn") / "small.toml"
    path.write_text(scn.to_toml())
    built = project_design(scn, "1/2,1/5,1/3", _reference(scn), out=out, figures=False,
                           bench=False)
    return out / "design.json", path, built


def _cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_score_in_the_quiet_world_equals_the_design_evaluation(design_file):
    path, scn_path, built = design_file
    res = _cli("score", path, "--scenario", scn_path, "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["mean_cost"] == built.evaluation.mean_cost
    assert out["kl_nats"] == built.evaluation.kl_nats
    assert out["hardware"].startswith("built logic")
    assert out["noise"]["diffusion"] == 0.0 and out["notes"] == []


def test_score_noisy_failures_and_sweep(design_file, tmp_path):
    path, scn_path, built = design_file
    res = _cli("score", path, "--scenario", scn_path, "--sensor-noise", "0.3", "--failures",
               "--sweep", "diffusion=0,0.01", "--out", tmp_path / "s", "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["noise"]["sensor"] == 0.3
    assert out["mean_cost"] != built.evaluation.mean_cost
    assert [r["fail"] for r in out["failures"]["rows"]] == [1, 2, 3, 4, 5, 6]
    rows = out["robustness"]["rows"]
    assert {r["name"] for r in rows} >= {"discrete MPC", "null policy σ0"}
    assert [r["level"] for r in rows if r["name"] == "discrete MPC"] == [0.0, 0.01]
    assert (tmp_path / "s" / "score.json").is_file()
    assert (tmp_path / "s" / "robustness.png").is_file()


def test_score_every_actuator_broken_is_allowed_with_a_note(design_file):
    path, scn_path, _ = design_file
    res = _cli("score", path, "--scenario", scn_path, "--fail", "1,2,3,4,5,6", "--json")
    assert res.exit_code == 0, res.output
    assert any("every actuator is broken" in n for n in json.loads(res.output)["notes"])


def test_score_on_another_scenario_is_refused(design_file, tmp_path):
    path, scn_path, _ = design_file
    other = tmp_path / "other.toml"
    other.write_text(f'base = "{scn_path}"\n[goal]\nstate = [2.0, 3.0, 0.0, 0.0]\n')
    res = _cli("score", path, "--scenario", other)
    assert res.exit_code == 2
    assert "made on scenario" in res.stderr and res.stderr.count("\n") == 1
    noisy = tmp_path / "noisy.toml"  # the same cell in a noisy world is the same cell
    noisy.write_text(f'base = "{scn_path}"\n[noise]\ndiffusion = 0.002\n')
    assert _cli("score", path, "--scenario", noisy, "--json").exit_code == 0


def test_evaluate_noise_options(tmp_path):
    quiet = _cli("evaluate", "--controller", "zero", "--n", "50", "--json")
    zero = _cli("evaluate", "--controller", "zero", "--n", "50", "--diffusion", "0", "--json")
    assert quiet.output == zero.output  # a table of zeros: the same numbers, the same output
    noisy = json.loads(_cli("evaluate", "--controller", "mpc", "--n", "50", "--diffusion",
                            "0.01", "--sensor-noise", "0.2", "--json").output)
    assert noisy["noise"]["diffusion"] == 0.01
    assert any("read the state" in n for n in noisy["notes"])
    dead = json.loads(_cli("evaluate", "--controller", "mpc", "--n", "20", "--fail",
                           "1,2,3,4,5,6", "--json").output)
    assert any("every actuator is broken" in n for n in dead["notes"])


def test_explore_worst_failure_front_and_a_store_without_it(tmp_path):
    scn_path = tmp_path / "small.toml"
    scn_path.write_text('base = "paper"\n[montecarlo]\nn_eval = 40\nn_projection = 8\n')
    args = ["explore", "--scenario", scn_path, "--sensors", "1/2,1/5", "--actuators", "1,2",
            "--workers", "1", "--json"]
    res = _cli(*args, "--out", tmp_path / "wf", "--objectives", "cost,worst_failure")
    assert res.exit_code == 0, res.output
    out = json.loads(res.output[res.output.index("{"):])
    assert all("worst_failure" in g["scores"] for g in out["front"])
    assert all(np.isfinite(g["scores"]["worst_failure"]) for g in out["front"])
    assert _cli(*args, "--out", tmp_path / "wf").exit_code == 0  # re-ranked without it
    assert _cli(*args, "--out", tmp_path / "plain").exit_code == 0
    res = _cli(*args, "--out", tmp_path / "plain", "--objectives", "cost,worst_failure")
    assert res.exit_code == 2 and "scored without worst_failure" in res.stderr
