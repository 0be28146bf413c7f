"""Algorithm 1 (docs/method.md §6) on a cell model other than the paper's (docs/models.md §4):
the rest samples a cell's MIG is averaged over, one iteration by hand on the Janus swimmer,
the chattering policy with sampled headings, a Janus swimmer whose starts share a heading
(where Algorithm 1 finds descent), and ``design actuation-first`` end to end on Janus."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from cyberfree.cli import main
from cyberfree.controllers import mode_insertion_gradient
from cyberfree.models import JanusSwimmer
from cyberfree.policies import RasterPolicy, load_policy
from cyberfree.scenario import load_scenario
from cyberfree.simulate import initial_conditions, rollout
from cyberfree.synthesis.chattering import chattering_policy
from cyberfree.synthesis.line_search import (
    StopReason,
    actuation_first,
    cell_states,
    rest_samples,
)

SMALL_MC = {"n_eval": 100, "n_line_search": 60}


class HeadedJanus(JanusSwimmer):
    """The Janus swimmer with every start facing +x (heading 0): the heading is known at
    the start, so the position raster can use it."""

    kind = "headed-janus"

    def sample_rest(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.zeros((n, 1))


@pytest.fixture(scope="module")
def janus(cache):
    return load_scenario("janus").with_changes(montecarlo=SMALL_MC)


@pytest.fixture(scope="module")
def janus_run(janus):
    return actuation_first(janus, resolution=(6, 9))


def test_rest_samples(scn, janus):
    point = rest_samples(scn, 8)
    assert point.shape == (1, 2) and not point.any()  # at rest: one state is the mean
    heads = rest_samples(janus, 8)
    assert heads.shape == (8, 1) and np.all((heads >= 0) & (heads < 2 * np.pi))
    assert len(np.unique(heads)) == 8
    assert np.array_equal(heads, rest_samples(janus, 8))
    assert np.array_equal(heads, rest_samples(janus, 8, seed=janus.seeds.line_search))
    assert not np.array_equal(heads, rest_samples(janus, 8, seed=janus.seeds.line_search + 1))
    with pytest.raises(ValueError):
        rest_samples(janus, 0)
    grid = RasterPolicy.null(janus, (2, 3))
    assert cell_states(grid).shape == (6, 4) and not cell_states(grid)[:, 2:].any()
    states = cell_states(grid, heads)
    assert states.shape == (48, 3)
    assert np.array_equal(states[:8, :2], np.repeat(grid.cell_centres()[0, :1], 8, axis=0))
    assert np.array_equal(states[8:16, 2:], heads)


def test_first_iteration_by_hand(janus, janus_run):
    """d⁰ of a cell is the mean of the MIG over the 8 sampled headings at its centre;
    iteration 1's candidates come from the update rule on it."""
    heads = rest_samples(janus, 8)
    null = RasterPolicy.null(janus, (6, 9))
    centres = null.cell_centres()
    d = np.empty((6, 9, janus.n_modes))
    for i in range(6):
        for j in range(9):
            s = np.column_stack([np.tile(centres[i, j], (8, 1)), heads])
            d[i, j] = mode_insertion_gradient(janus, s, nominal=null).mean(axis=0)
    assert np.allclose(janus_run.iterates[0].mig, d, rtol=1e-12, atol=1e-14)
    assert np.abs(d[..., 1:]).max() > 0  # the sampling error of 8 headings, not zero
    assert janus_run.parameters["n_rest"] == 8
    starts = initial_conditions(janus, 60, janus.seeds.line_search)
    assert janus_run.iterates[0].mean_cost == pytest.approx(
        rollout(janus, null, starts).cost.mean())
    assert janus_run.profile is not None and janus_run.profile.mig.shape == (400, 4)


def test_janus_run_obeys_the_rules(janus_run):
    """From σ0 the heading-averaged MIG is the sampling error of the headings (it vanishes
    for a symmetric set, tests/test_models_mig.py); a run never raises J."""
    its = janus_run.iterates
    for prev, cur in zip(its, its[1:], strict=False):
        assert cur.mean_cost <= prev.mean_cost - 10.0
    assert janus_run.final_iterate.mean_cost <= its[0].mean_cost
    assert janus_run.stop_reason in StopReason
    assert set(np.unique(janus_run.final.modes)) <= {0, 1, 2, 3}


def test_janus_chattering_samples_headings(janus, janus_run):
    chat = chattering_policy(janus, janus_run.final, resolution=(6, 9), evaluation=False)
    assert chat.rest.shape == (6, 9, 1) and chat.velocities is chat.rest
    assert np.all((chat.rest >= 0) & (chat.rest < 2 * np.pi))
    assert chat.costs.shape == (6, 9, 4)
    assert np.array_equal(chat.policy.modes, np.argmin(chat.costs, axis=-1))
    assert len(np.unique(chat.policy.modes)) > 1  # the sampled heading decides


def test_a_known_start_heading_gives_descent(cache):
    """With every start facing +x, the MIG at heading 0 points the way: Algorithm 1
    accepts iterations and lowers J from the null policy's."""
    scn = load_scenario("janus").with_changes(
        model={"kind": f"{__name__}:HeadedJanus"}, montecarlo=SMALL_MC)
    assert isinstance(scn.cell_model, HeadedJanus)
    res = actuation_first(scn, resolution=(10, 15))
    assert res.parameters["n_rest"] == 1
    assert len(res.iterates) >= 2
    null, fin = res.iterates[0], res.final_iterate
    assert fin.mean_cost < null.mean_cost - 10.0
    assert fin.eval_cost < null.eval_cost
    assert len(np.unique(fin.policy.modes)) > 1


def invoke(*args):
    return CliRunner().invoke(main, ["design", "actuation-first", *args])


def test_cli_end_to_end_on_janus(janus, tmp_path):
    toml = tmp_path / "janus-small.toml"
    toml.write_text('base = "janus"\nname = "janus-small"\n\n[montecarlo]\n'
                    f'n_eval = {SMALL_MC["n_eval"]}\nn_line_search = {SMALL_MC["n_line_search"]}\n')
    out = tmp_path / "af"
    res = invoke("--scenario", str(toml), "--resolution", "6x9", "--chattering-resolution",
                 "12x18", "--rest-samples", "4", "--out", str(out), "--json")
    assert res.exit_code == 0, res.output + res.stderr
    data = json.loads(res.stdout)
    its = data["iterations"]
    assert its[0]["k"] == 0 and its[-1]["mean_cost"] <= its[0]["mean_cost"]
    for stem in ("fig3_line_search", "fig4_chattering", "fig5_actuation_first"):
        assert (out / f"{stem}.png").stat().st_size > 0 and (out / f"{stem}.svg").is_file()
    svg = (out / "fig3_line_search.svg").read_text()
    assert all(name in svg for name in ("run", "left", "right"))
    saved = json.loads((out / "result.json").read_text())
    assert saved["scenario"] == "janus-small" and saved["parameters"]["n_rest"] == 4
    assert load_policy(out / "policy.npz").shape == (6, 9)
    assert load_policy(out / "chattering_policy.npz").shape == (12, 18)


@pytest.mark.parametrize("value", ["0", "-2", "two", "1.5"])
def test_bad_rest_samples_is_one_line_exit_2(value, tmp_path):
    out = tmp_path / "never"
    res = invoke("--rest-samples", value, "--out", str(out))
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "--rest-samples" in lines[0]
    assert not out.exists()
