"""The table optimiser: exact against local search, determinism, the same kernels as a
projected design, ``design optimise`` / ``explore --tables`` / ``compare`` end to end, and
bad input (one line, exit 2)."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest
from click.testing import CliRunner
from stores import design_rows, write_inputs

from cyberfree import paper_scenario
from cyberfree.cli import main
from cyberfree.explore.score import (
    SweepInputs,
    design_seed,
    optimise_sensor_set,
    project_sensor_set,
    table_scorer,
)
from cyberfree.explore.space import design_space
from cyberfree.metrics import ideal_reference
from cyberfree.stages.sensors import default_reference
from cyberfree.synthesis.optimise import (
    OptimiseError,
    TableScores,
    all_tables,
    exact_optimum,
    local_search,
    optimise_table,
    table_front,
    table_objective,
)

TINY = {"montecarlo": {"n_eval": 96, "n_projection": 20, "n_optimise": 48}}
LIBRARY = ["--sensors", "1/2,1/5", "--actuators", "1,4"]  # 3 sensor sets x 3 = 9 designs


@pytest.fixture(scope="module")
def tiny():
    return paper_scenario().with_changes(**TINY)


@pytest.fixture(scope="module")
def files(tmp_path_factory, tiny):
    return write_inputs(tmp_path_factory.mktemp("optimise-inputs"), tiny)


@pytest.fixture(scope="module")
def low(tiny):
    """The paper's low design on the tiny scenario: codes, projected table, both scorers."""
    space = design_space(tiny, sensors="1/2,1/5", actuators="1,2,4")
    inputs = SweepInputs(tiny, space, default_reference(paper_scenario()),
                         ideal_reference(tiny, "mpc"), tiny.montecarlo.n_eval, tiny.seeds.eval)
    sensors = space.sensors_of(3)
    codes, vectors, which = project_sensor_set(inputs, sensors)
    full = (1 << len(space.actuators)) - 1
    opt_ideal = ideal_reference(tiny, "mpc", n=tiny.montecarlo.optimise_starts,
                                seed=tiny.seeds.optimise_seed)
    return {"codes": codes, "projected": vectors[which[full]],
            "choices": [space.modes_of(full)] * len(codes),
            "opt": table_scorer(inputs, sensors, codes, inputs.optimise_starts, opt_ideal),
            "eval": table_scorer(inputs, sensors, codes, inputs.starts, inputs.ideal)}


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def _toy_scorer(tables: np.ndarray) -> TableScores:
    """A separable score with a known optimum: region r wants mode r % 3."""
    want = np.arange(tables.shape[1]) % 3
    cost = (np.abs(tables - want) * (1 + np.arange(tables.shape[1]))).sum(axis=1).astype(float)
    kl = (tables == 0).sum(axis=1).astype(float)
    return TableScores(cost, kl, np.zeros(len(tables)))


def test_enumeration_is_every_table_once():
    t = all_tables([(0, 1, 2), (0, 4), (0, 1, 2)])
    assert t.shape == (18, 3) and len({r.tobytes() for r in t}) == 18


def test_exact_and_local_search_agree(low):
    for obj in (table_objective("cost"), table_objective("kl"),
                table_objective("cost+kl", 50.0)):
        ex = exact_optimum(low["opt"], low["choices"], low["projected"], obj)
        ls = local_search(low["opt"], low["choices"], low["projected"], obj, seed=3)
        assert ex.exact and ex.tables_scored == 4 ** len(low["codes"])
        assert ls.value == pytest.approx(ex.value, rel=0, abs=0)
        assert ls.tables_scored < ex.tables_scored
    toy = local_search(_toy_scorer, [(0, 1, 2)] * 6, np.zeros(6, np.int64),
                       table_objective("cost"), seed=0)
    assert toy.vector.tolist() == [0, 1, 2, 0, 1, 2] and toy.value == 0.0


def test_optimum_beats_the_projection_and_ties_keep_projected_modes(low):
    obj = table_objective("cost")
    ex = exact_optimum(low["opt"], low["choices"], low["projected"], obj)
    proj = low["opt"](low["projected"][None, :])
    assert ex.value <= proj.cost[0]
    # a constant score: every table ties, so the projected table itself is chosen
    flat = optimise_table(lambda t: TableScores(np.ones(len(t)), np.ones(len(t)),
                                                np.zeros(len(t))),
                          low["choices"], low["projected"], obj)
    assert flat.vector.tolist() == low["projected"].tolist() and flat.changed_regions == 0


def test_local_search_is_deterministic_for_a_seed():
    choices = [(0, 1, 2, 3)] * 7
    rng = np.random.default_rng(1)
    weights = rng.normal(size=(7, 4))

    def rugged(t):
        cost = weights[np.arange(7), t].sum(axis=1) + 0.7 * np.sin(t.sum(axis=1))
        return TableScores(cost, -cost, np.zeros(len(t)))

    runs = [local_search(rugged, choices, np.zeros(7, np.int64), table_objective("cost"),
                         seed=s) for s in (5, 5, 6)]
    assert runs[0].vector.tolist() == runs[1].vector.tolist()
    assert runs[0].tables_scored == runs[1].tables_scored
    best = exact_optimum(rugged, choices, np.zeros(7, np.int64), table_objective("cost"))
    assert min(r.value for r in runs) >= best.value


def test_table_front_exact_and_nsga2(low):
    front = table_front(low["eval"], low["choices"], low["projected"])
    assert front.exact and len(front.tables) >= 1
    assert np.all(np.diff(front.scores.cost) >= 0) and np.all(np.diff(front.scores.kl) <= 0)
    searched = table_front(low["eval"], low["choices"], low["projected"], limit=10, seed=1,
                           population=8, generations=3)
    assert not searched.exact
    # every searched front point is weakly dominated by a point of the exact front
    for c, k in zip(searched.scores.cost, searched.scores.kl, strict=True):
        assert np.any((front.scores.cost <= c + 1e-9) & (front.scores.kl <= k + 1e-9))


def test_objective_rules():
    for kind, weight, word in (("speed", None, "--table-objective"), ("cost+kl", -1.0, "--weight"),
                               ("cost", 2.0, "--weight"), ("cost+kl", None, "--weight")):
        with pytest.raises(OptimiseError, match=word):
            table_objective(kind, weight)


def test_design_optimise_scores_as_the_built_design(files, tmp_path):
    out = tmp_path / "low"
    res = run("design", "optimise", "--sensors", "low", "--actuators", "1,2,4",
              "--table-objective", "cost+kl", "--weight", "20", "--scenario",
              files / "small.toml", "--reference", files / "policy.npz", "--out", out, "--json")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert summary["optimisation"]["method"] == "exact"
    for name in ("design.json", "cell_logic.v", "cell_logic_tb.v", "tables.json", "tables.png",
                 "design.png"):
        assert (out / name).is_file(), name
    tables = json.loads((out / "tables.json").read_text())
    assert {"front", "projected", "optimised"} <= set(tables)
    assert tables["optimised"]["table"] == summary["table"]
    assert all({"table", "mean_cost", "kl_nats", "entropy_nats"} <= set(e)
               for e in tables["front"])
    scored = run("score", out / "design.json", "--scenario", files / "small.toml", "--json")
    assert scored.exit_code == 0, scored.output
    again = json.loads(scored.output)
    # the sweep's kernels (optimiser, tables.json) and the built design's score agree
    assert again["mean_cost"] == summary["mean_cost"] == tables["optimised"]["mean_cost"]
    assert again["kl_nats"] == summary["kl_nats"] == tables["optimised"]["kl_nats"]


@pytest.mark.parametrize("args, word", [
    (["--table-objective", "speed"], "--table-objective"),
    (["--table-objective", "cost+kl", "--weight", "-1"], "--weight"),
    (["--weight", "3"], "--weight"),
    (["--sensors", "medium", "--exact"], "--exact"),
    (["--restarts", "-1"], "--restarts"),
    (["--n-optimise", "0"], "--n-optimise"),
])
def test_bad_input_is_one_line_and_exit_2(files, tmp_path, args, word):
    base = ["design", "optimise", "--scenario", files / "small.toml", "--out", tmp_path / "o"]
    if "--sensors" not in args:
        base += ["--sensors", "low"]
    res = run(*base, *args)
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and word in lines[0]
    assert not (tmp_path / "o").exists()


def test_sweep_search_without_kl_finds_the_tables_a_full_scorer_finds(tiny):
    """A sweep optimising J alone scores no KL while it searches; its tables, and the
    optimisation-start (J, KL) it stores, are those of a search whose scorer computes all."""
    from dataclasses import replace

    space = design_space(tiny, sensors="1/2,1/5", actuators="1,2,4")
    opt_ideal = ideal_reference(tiny, "mpc", n=tiny.montecarlo.optimise_starts,
                                seed=tiny.seeds.optimise_seed)
    inputs = replace(SweepInputs(tiny, space, default_reference(paper_scenario()),
                                 ideal_reference(tiny, "mpc"), tiny.montecarlo.n_eval,
                                 tiny.seeds.eval), tables="optimised", optimise_ideal=opt_ideal,
                     restarts=1, exact_limit=8)  # the 2- and 4-mode subsets search locally
    s_mask = 3
    sensors = space.sensors_of(s_mask)
    codes, vectors, which = project_sensor_set(inputs, sensors)
    found, where, scores = optimise_sensor_set(inputs, s_mask, sensors, codes, vectors, which)
    full = table_scorer(inputs, sensors, codes, inputs.optimise_starts, opt_ideal)
    n_act = len(space.actuators)
    for a_mask, t in which.items():
        res = optimise_table(full, [space.modes_of(a_mask)] * len(codes), vectors[t],
                             table_objective("cost"),
                             seed=design_seed(0, s_mask << n_act | a_mask), restarts=1, limit=8)
        np.testing.assert_array_equal(found[where[a_mask]], res.vector)
        assert scores[where[a_mask]] == (res.cost, res.kl) and np.isfinite(res.kl)


def test_explore_optimised_compare_and_refused_resume(files, tiny, tmp_path):
    from cyberfree.explore import explore

    lib = {"sensors": "1/2,1/5", "actuators": "1,4", "hardware": False, "page": False,
           "reference": default_reference(paper_scenario())}
    opt, proj, two = tmp_path / "opt", tmp_path / "proj", tmp_path / "two"
    res = explore(tiny, opt, workers=1, tables="optimised",
                  table_objective=table_objective("cost"), **lib)
    explore(tiny, proj, workers=1, **lib)
    # two workers store the same optimised tables and scores as one
    explore(tiny, two, workers=2, tables="optimised", **lib)
    assert design_rows(two) == design_rows(opt) and res.designs == 9
    with sqlite3.connect(opt / "designs.sqlite") as conn:
        o = conn.execute("SELECT id, mean_cost, optimise_mean_cost, table_json FROM designs "
                         "ORDER BY id").fetchall()
    with sqlite3.connect(proj / "designs.sqlite") as conn:
        p = conn.execute("SELECT id, mean_cost, optimise_mean_cost FROM designs "
                         "ORDER BY id").fetchall()
    assert len(o) == len(p) == 9 and all(r[2] is not None for r in o)
    assert all(r[2] is None for r in p)
    assert json.loads((opt / "front.json").read_text())["tables"] == "optimised"
    # resuming a store as the other kind is refused in one line, before any work
    common = ["--scenario", files / "small.toml", "--reference", files / "policy.npz",
              *LIBRARY, "--workers", "1"]
    for store, mode in ((proj, "optimised"), (opt, "projected")):
        again = run("explore", "--out", store, "--tables", mode, *common)
        assert again.exit_code == 2 and len(again.output.strip().splitlines()) == 1
        assert "tables" in again.output
    # the search's options are the store's identity too; they need optimised tables
    again = run("explore", "--out", opt, "--tables", "optimised", "--exact-limit", "5", *common)
    assert again.exit_code == 2 and "table_exact_limit" in again.output
    again = run("explore", "--out", tmp_path / "none", "--restarts", "1", *common)
    assert again.exit_code == 2 and len(again.output.strip().splitlines()) == 1
    assert "--restarts" in again.output and not (tmp_path / "none").exists()
    # export builds the stored (optimised) table and reproduces its scores
    exp = run("export", opt, "--design", "1/2,1/5:1,4", "--out", tmp_path / "exp", "--json")
    assert exp.exit_code == 0, exp.output
    with sqlite3.connect(opt / "designs.sqlite") as conn:
        (stored,) = conn.execute("SELECT table_json FROM designs WHERE sensors = '1/2,1/5' "
                                 "AND actuators = '1,4'").fetchone()
    assert json.loads(exp.output)["table"] == json.loads(stored)
    fig = tmp_path / "both.png"
    cmp = run("compare", opt, proj, "--figure", fig, "--json")
    assert cmp.exit_code == 0, cmp.output
    data = json.loads(cmp.output)
    assert fig.is_file() and [s["tables"] for s in data["stores"]] == ["optimised", "projected"]
    assert all(0 <= s["hypervolume"] <= 1.1 ** 3 for s in data["stores"])
    text = run("compare", opt, proj, "--figure", fig)
    assert text.exit_code == 0 and "hypervolume" in text.output
