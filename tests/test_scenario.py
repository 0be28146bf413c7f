"""Scenario validation at the edge: one line naming the field and the rule."""

import tomllib
from importlib import resources

import numpy as np
import pytest

import cyberfree as cf


def paper_dict():
    text = (resources.files("cyberfree") / "scenarios" / "paper.toml").read_text()
    return tomllib.loads(text)


def write(tmp_path, data):
    lines = []
    for key, value in data.items():
        if not isinstance(value, dict):
            lines.append(f"{key} = {_toml(value)}")
    for key, value in data.items():
        if isinstance(value, dict):
            lines.append(f"[{key}]")
            lines += [f"{k} = {_toml(v)}" for k, v in value.items()]
    path = tmp_path / "s.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _toml(v):
    import json

    return json.dumps(v)


def test_paper_values(scn):
    assert scn.n_sources == 6 and scn.steps == 250 and scn.horizon_steps == 5
    np.testing.assert_allclose(scn.goal_state, [2 - np.pi / 20, 4 - np.pi / 15, 0, 0])
    np.testing.assert_array_equal(np.diag(scn.Q), [10, 10, 0.001, 0.001])


def test_toml_round_trip(tmp_path, scn):
    path = tmp_path / "copy.toml"
    path.write_text(scn.to_toml())
    assert cf.load_scenario(path) == scn


@pytest.mark.parametrize("mutate, fragment", [
    (lambda d: d.update(colour=1), "unknown key 'colour'"),
    (lambda d: d["dynamics"].update(dtt=1), "unknown key 'dynamics.dtt'"),
    (lambda d: d["dynamics"].update(dt="fast"), "dynamics.dt"),
    (lambda d: d["dynamics"].update(dt=-0.02), "dynamics.dt: Input should be greater than 0"),
    (lambda d: d["dynamics"].update(vmax=0), "dynamics.vmax"),
    (lambda d: d["dynamics"].update(eps=0), "dynamics.eps"),
    (lambda d: d["dynamics"].update(tf=0), "dynamics.tf"),
    (lambda d: d["mpc"].update(horizon=-1), "mpc.horizon"),
    (lambda d: d["sources"].update(positions=[]), "sources.positions"),
    (lambda d: d["goal"].update(state=[9.0, 1.0, 0.0, 0.0]), "inside the workspace"),
    (lambda d: d["cost"].update(Q=[1.0, 2.0, 3.0]), "cost.Q: must be a length-4 diagonal"),
    (lambda d: d["cost"].update(P1=[[1.0, 0.0], [0.0, 1.0]]), "cost.P1"),
    (lambda d: d["workspace"].update(x=[4.0, 0.0]), "workspace.x"),
    (lambda d: d["montecarlo"].update(n_eval=0), "montecarlo.n_eval"),
    (lambda d: d.pop("goal"), "missing key 'goal'"),
])
def test_invalid_scenarios_name_field_and_rule(tmp_path, mutate, fragment):
    data = paper_dict()
    mutate(data)
    with pytest.raises(cf.ScenarioError) as err:
        cf.load_scenario(write(tmp_path, data))
    msg = str(err.value)
    assert fragment in msg and "\n" not in msg


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(cf.ScenarioError, match="neither a built-in"):
        cf.load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(cf.ScenarioError, match="not valid TOML"):
        cf.load_scenario(bad)


def test_with_changes_validates(scn):
    small = scn.with_changes(montecarlo={"n_eval": 10})
    assert small.montecarlo.n_eval == 10 and small.fingerprint != scn.fingerprint
    with pytest.raises(cf.ScenarioError, match="n_eval"):
        scn.with_changes(montecarlo={"n_eval": -1})
