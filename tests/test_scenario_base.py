"""Scenario files on a base, the rules every scenario obeys, `cyberfree scenario show/check`,
and the memory cap of a run."""

import json
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner

import cyberfree as cf
from cyberfree.cli import main
from cyberfree.memory import MemoryLimitError, parse_bytes, rollout_bytes
from cyberfree.scenario import merge_tables

#: on-disk caches and recorded results are keyed by it: it must never change by accident
PAPER_FINGERPRINT = "8133802142b63531"

FIVE_LINES = """base = "paper"
name = "triangle"
dynamics.vmax = 0.5
[sources]
positions = [[1.0, 5.0], [3.0, 5.0], [2.0, 1.0]]
"""


def run(*args, env=None):
    return CliRunner().invoke(main, list(args), env=env)


def test_paper_fingerprint_is_pinned(scn):
    assert scn.fingerprint == PAPER_FINGERPRINT


def test_paper_as_a_full_file_keeps_its_fingerprint(tmp_path, scn):
    full = tmp_path / "paper_copy.toml"
    full.write_text(scn.to_toml())
    assert cf.load_scenario(full).fingerprint == PAPER_FINGERPRINT
    empty = tmp_path / "same.toml"
    empty.write_text('base = "paper"\nname = "paper"\n')
    assert cf.load_scenario(empty).fingerprint == PAPER_FINGERPRINT


def test_five_lines_give_a_cell(tmp_path, scn):
    path = tmp_path / "triangle.toml"
    path.write_text(FIVE_LINES)
    cell = cf.load_scenario(path)
    assert cell.name == "triangle" and cell.n_sources == 3 and cell.dynamics.vmax == 0.5
    # every other value is the base's: a table given in part keeps its other keys
    assert cell.dynamics.dt == scn.dynamics.dt and cell.dynamics.tf == scn.dynamics.tf
    assert cell.cost == scn.cost and cell.montecarlo == scn.montecarlo
    # the resolved scenario is what is fingerprinted: the same as its full file
    full = tmp_path / "full.toml"
    full.write_text(cell.to_toml())
    assert "base" not in tomllib.loads(full.read_text())
    assert cf.load_scenario(full).fingerprint == cell.fingerprint != PAPER_FINGERPRINT


def test_base_chain_relative_to_each_file_lists_replaced_whole(tmp_path):
    (tmp_path / "cells").mkdir()
    (tmp_path / "cells" / "wide.toml").write_text(
        'base = "paper"\n[workspace]\nx = [0.0, 8.0]\n[montecarlo]\nkl_grid = [80, 60]\n')
    (tmp_path / "runs").mkdir()
    child = tmp_path / "runs" / "fast.toml"
    child.write_text('base = "../cells/wide.toml"\n[dynamics]\nvmax = 0.8\n'
                     '[sources]\npositions = [[1.0, 1.0], [7.0, 5.0]]\n')
    scn = cf.load_scenario(child)
    assert scn.name == "fast"  # a file without a name is called by its stem
    assert scn.workspace.x == [0.0, 8.0] and scn.workspace.y == [0.0, 6.0]
    assert scn.montecarlo.kl_grid == [80, 60] and scn.montecarlo.n_eval == 1000
    assert scn.sources.positions == [[1.0, 1.0], [7.0, 5.0]]
    assert scn.dynamics.vmax == 0.8 and scn.dynamics.dt == 0.02


def test_merge_tables_is_per_key_and_replaces_non_tables():
    base = {"a": {"x": 1, "y": [1, 2]}, "b": 2, "c": {"d": {"e": 1, "f": 2}}}
    over = {"a": {"y": [3]}, "b": {"new": 1}, "c": {"d": {"f": 5}}}
    assert merge_tables(base, over) == {"a": {"x": 1, "y": [3]}, "b": {"new": 1},
                                        "c": {"d": {"e": 1, "f": 5}}}
    assert base["a"] == {"x": 1, "y": [1, 2]}  # inputs untouched


@pytest.mark.parametrize("text, fragment", [
    ('base = "nowhere.toml"\n', "'nowhere.toml' is neither a built-in"),
    ("base = 3\n", "base must be a built-in name"),
    ('base = ""\n', "base must be a built-in name"),
    ('base = "loop.toml"\n', "loop back"),
    ('base = "paper"\n[dynamics]\nvmx = 1.0\n', "unknown key 'dynamics.vmx'"),
    ('base = "paper"\ndynamics = 3\n', "dynamics"),
    ('base = "paper"\n[sources]\npositions = [[1.0, 1.0], [1.0, 1.0]]\n', "same point"),
])
def test_bad_bases_are_one_line(tmp_path, text, fragment):
    path = tmp_path / "loop.toml"
    path.write_text(text)
    with pytest.raises(cf.ScenarioError) as err:
        cf.load_scenario(path)
    assert fragment in str(err.value) and "\n" not in str(err.value)


def _cost(matrix):
    return lambda d: d["cost"].update(Q=matrix)


IDENTITY = np.eye(4).tolist()


@pytest.mark.parametrize("mutate, fragment", [
    (_cost([[1.0, 1.0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]),
     "cost.Q: must be symmetric"),
    (_cost([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, -1.0, 0], [0, 0, 0, 1.0]]),
     "cost.Q: must be positive semi-definite"),
    (_cost([1.0, 0.0, 1.0, 1.0]), "cost.Q: position weights"),
    (_cost([1.0, 1.0, -0.5, 1.0]), "cost.Q: must be positive semi-definite"),
    (lambda d: d["cost"].update(P1=[[1, 2], [3]]), "cost.P1: must be a length-d diagonal"),
    (lambda d: d["cost"].update(P1=[1e300, 1.0, 1.0, 1.0]), "cost.P1.0: Input should be less"),
    (_cost([[1e13, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]),
     "cost.Q.0.0: Input should be less"),
    (_cost([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, "x", 0], [0, 0, 0, 1.0]]),
     "cost.Q.2.2: Input should be a valid number"),
    (lambda d: d["cost"].update(P1=[0.0, 0.0, 1.0, 1.0]), "cost.P1: position weights"),
    (lambda d: d["sources"].update(positions=[[1.0, 5.0], [3.0, 5.0], [1.0, 5.0]]),
     "sources 1 and 3 are the same point"),
    (lambda d: d["sources"].update(positions=[[float(i), 1.0] for i in range(40)]),
     "sources.positions"),
    (lambda d: d["dynamics"].update(dt="0.02"), "dynamics.dt: Input should be a valid number"),
    (lambda d: d["dynamics"].update(vmax=True), "dynamics.vmax"),
    (lambda d: d["montecarlo"].update(n_eval="1000"), "montecarlo.n_eval"),
    (lambda d: d["montecarlo"].update(n_eval=1000.0), "montecarlo.n_eval"),
    (lambda d: d["seeds"].update(eval=1.5), "seeds.eval"),
    (lambda d: d["seeds"].update(eval=2**64), "seeds.eval"),
    (lambda d: d.update(name=7), "name"),
    (lambda d: d["dynamics"].update(eps=float("nan")), "dynamics.eps"),
    (lambda d: d["goal"].update(state=[1.0, 1.0, float("inf"), 0.0]), "goal.state"),
    (lambda d: d["cost"].update(Q=[float("nan"), 1.0, 1.0, 1.0]), "cost.Q"),
    (lambda d: d["workspace"].update(x=[0.0, float("inf")]), "workspace.x"),
    (lambda d: d["workspace"].update(x=[0.0, 1e-9]), "workspace.x must be at least"),
    (lambda d: d["sources"].update(positions=[[1e300, 0.0], [1.0, 1.0]]), "sources.positions"),
    (lambda d: d["dynamics"].update(dt=1e-9), "at most 10000000 steps"),
    (lambda d: d["mpc"].update(horizon=6.0), "mpc.horizon must be at most"),
    (lambda d: d["mpc"].update(lattice_spacing=0.001), "mpc.lattice_spacing"),
])
def test_rules_name_field_and_rule(tmp_path, scn, mutate, fragment):
    data = scn.model_dump()
    mutate(data)
    with pytest.raises(cf.ScenarioError) as err:
        cf.load_scenario(_write(tmp_path, data))
    msg = str(err.value)
    assert fragment in msg and "\n" not in msg


def _write(tmp_path, data):
    from test_bad_input import toml_text

    path = tmp_path / "s.toml"
    path.write_text(toml_text(data))
    return path


def test_integers_pass_for_floats(tmp_path, scn):
    data = scn.model_dump()
    data["dynamics"]["tf"] = 5
    data["sources"]["positions"] = [[1, 5], [3, 5], [1, 3]]
    loaded = cf.load_scenario(_write(tmp_path, data))
    assert loaded.dynamics.tf == 5.0 and loaded.n_sources == 3


# ----------------------------------------------------------------------------------------
# Facts and the scenario commands
# ----------------------------------------------------------------------------------------
def test_paper_facts(scn):
    facts = cf.scenario_facts(scn)
    assert len(facts.sources) == 6 and facts.comparators == 15 and len(facts.distinct) == 10
    assert sum(len(c) for c in facts.classes) == 15
    assert facts.regions == {"low": 4, "medium": 11, "high": 28}
    assert facts.design_space == (2**10 - 1) * (2**6 - 1)
    assert facts.fingerprint == PAPER_FINGERPRINT and facts.steps == 250


def test_show_prints_a_loadable_full_file_and_the_facts(tmp_path):
    path = tmp_path / "triangle.toml"
    path.write_text(FIVE_LINES)
    res = run("scenario", "show", str(path))
    assert res.exit_code == 0, res.output
    shown = tmp_path / "shown.toml"
    shown.write_text(res.stdout)
    assert cf.load_scenario(shown).fingerprint == cf.load_scenario(path).fingerprint
    assert "distinct: 3 (1/2, 1/3, 2/3)" in res.stdout
    assert "low n/a" in res.stdout and "medium 4" in res.stdout
    assert "(2^3 - 1) sensor sets x (2^3 - 1) actuator sets = 49 designs" in res.stdout


def test_show_json_contract():
    res = run("scenario", "show", "paper", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert set(data) == {"scenario", "facts", "memory_cap"}
    assert data["scenario"] == cf.paper_scenario().model_dump()
    assert data["facts"]["regions"] == {"low": 4, "medium": 11, "high": 28}
    assert data["facts"]["design_space"] == 64449
    assert data["facts"]["fingerprint"] == PAPER_FINGERPRINT


def test_check_ok_and_refusal(tmp_path):
    res = run("scenario", "check", "paper")
    assert res.exit_code == 0 and res.stdout == "ok\n"
    res = run("scenario", "check", "paper", "--json")
    assert json.loads(res.stdout) == {"ok": True, "name": "paper",
                                      "fingerprint": PAPER_FINGERPRINT}
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "paper"\n[cost]\nQ = [1.0, 1.0, -1.0, 1.0]\n')
    res = run("scenario", "check", str(bad))
    assert res.exit_code == 2 and res.stdout == ""
    assert res.stderr.startswith("error: scenario bad.toml: cost.Q: must be positive semi")
    assert res.stderr.count("\n") == 1
    res = run("scenario", "check", str(bad), "--json")
    assert res.exit_code == 2 and json.loads(res.stdout)["ok"] is False


def test_check_refuses_an_evaluation_over_the_memory_cap(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text('base = "paper"\n[montecarlo]\nn_eval = 100000000\n')
    res = run("scenario", "check", str(big))
    assert res.exit_code == 2
    assert "montecarlo.n_eval" in res.stderr and "CYBERFREE_MAX_MEMORY" in res.stderr
    res = run("scenario", "check", str(big), env={"CYBERFREE_MAX_MEMORY": "10TiB"})
    assert res.exit_code == 0 and res.stdout == "ok\n"


# ----------------------------------------------------------------------------------------
# Memory cap
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, expected", [
    ("4GiB", 4 * 2**30), ("512 MiB", 512 * 2**20), ("2e9", 2 * 10**9), ("1.5G", 15 * 10**8),
    ("100", 100), ("8kb", 8000),
])
def test_parse_bytes(text, expected):
    assert parse_bytes(text) == expected


@pytest.mark.parametrize("text", ["", "lots", "-1G", "0", "4 parsecs", "nan", "inf", "1e999"])
def test_parse_bytes_refuses(text):
    with pytest.raises(MemoryLimitError, match="CYBERFREE_MAX_MEMORY"):
        parse_bytes(text)


def test_rollout_bytes_counts_what_is_recorded():
    plain = rollout_bytes(1000, 250, record=False)
    recorded = rollout_bytes(1000, 250, record=True)
    assert recorded - plain == 1000 * (251 * 32 + 250 * 4)
    assert rollout_bytes(10, 5, record=False, histogram=(40, 60)) - rollout_bytes(
        10, 5, record=False) == 64 * 40 * 60 * 8


def test_rollout_refused_before_allocating(scn, monkeypatch):
    monkeypatch.setenv("CYBERFREE_MAX_MEMORY", "1MiB")
    starts = cf.initial_conditions(scn, 100, seed=0)
    cf.rollout(scn, cf.FixedMode(0), starts)  # costs and final states only: fits
    with pytest.raises(MemoryLimitError) as err:
        cf.rollout(scn, cf.FixedMode(0), starts, record=True, steps=100_000)
    msg = str(err.value)
    assert "needs" in msg and "MiB" in msg and "--n" in msg and "--steps" in msg
    with pytest.raises(MemoryLimitError, match="starts"):
        cf.initial_conditions(scn, 10**12, seed=0)


def test_max_memory_option(monkeypatch):
    monkeypatch.setenv("CYBERFREE_MAX_MEMORY", "4GiB")  # restored after the option sets it
    res = run("--max-memory", "1KiB", "simulate", "--start", "1,1", "--mode", "1")
    assert res.exit_code == 2 and "memory cap of 1.0 KiB" in res.stderr
    res = run("--max-memory", "1GiB", "simulate", "--start", "1,1", "--mode", "1",
              "--steps", "3", "--json")
    assert res.exit_code == 0, res.output
    res = run("--max-memory", "plenty", "simulate", "--start", "1,1", "--mode", "1")
    assert res.exit_code == 2 and res.stderr.startswith("error: --max-memory must be a size")
