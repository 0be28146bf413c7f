"""``cyberfree explore --search``: budget, history, seeds and the bad inputs, on a small
space (5 comparators x actuators 1, 4: 31 sensor sets x 3). A search killed, interrupted
and resumed to the uninterrupted store: test_explore_faults.py."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cyberfree import paper_scenario
from cyberfree.cli import main
from cyberfree.explore.search import population_size, set_fitness
from cyberfree.explore.space import design_space
from cyberfree.stages.sensors import default_reference

SENSORS, ACTUATORS = "1/2,1/3,1/4,1/5,2/3", "1,4"
BUDGET = 45  # 15 of the 31 sensor sets


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("search-inputs")
    scn = paper_scenario().with_changes(montecarlo={"n_eval": 200, "n_projection": 30})
    (root / "small.toml").write_text(scn.to_toml())
    default_reference(paper_scenario()).save(root / "policy.npz")
    return root


def args(files, out, *more):
    return ["explore", "--out", str(out), "--scenario", str(files / "small.toml"),
            "--reference", str(files / "policy.npz"), "--sensors", SENSORS,
            "--actuators", ACTUATORS, "--workers", "1", *map(str, more)]


def rows(directory: Path) -> list[tuple]:
    with sqlite3.connect(directory / "designs.sqlite") as conn:
        return conn.execute("SELECT id, entropy_nats, kl_nats, mean_cost, mean_cost_se, "
                            "mean_final_distance, table_json FROM designs ORDER BY id").fetchall()


@pytest.fixture(scope="module")
def searched(files, tmp_path_factory):
    out = tmp_path_factory.mktemp("search") / "s"
    res = CliRunner().invoke(main, args(files, out, "--search", "nsga2", "--budget", BUDGET,
                                        "--search-seed", 3, "--json"))
    assert res.exit_code == 0, res.output
    return out, json.loads(res.stdout)


def test_search_stores_its_budget_with_a_history(searched):
    out, data = searched
    assert {"designs", "evaluated", "front", "hypervolume", "seconds", "search",
            "hypervolume_history"} <= set(data)
    assert data["designs"] == data["evaluated"] == len(rows(out)) <= BUDGET
    assert data["designs"] > BUDGET - 3  # whole sensor sets of 3 designs each
    hist = data["hypervolume_history"]
    hvs = [h["hypervolume"] for h in hist]
    assert hvs == sorted(hvs) and hvs[-1] == pytest.approx(data["hypervolume"])
    first = set(hist[0]["sensor_sets"])
    assert {1, 2, 4, 8, 16} <= first  # generation 0 holds every singleton
    sets = [m for h in hist for m in h["sensor_sets"]]
    assert len(sets) == len(set(sets)) == data["designs"] // 3


def test_another_seed_searches_differently(searched, files, tmp_path):
    out, _ = searched
    res = CliRunner().invoke(main, args(files, tmp_path / "o", "--search", "nsga2", "--budget",
                                        BUDGET, "--search-seed", 4))
    assert res.exit_code == 0, res.output
    assert rows(tmp_path / "o") != rows(out)


@pytest.mark.parametrize("more, words", [
    (["--search", "nsga2", "--budget", 0], "--budget"),
    (["--search", "nsga2", "--budget", 20], "one generation"),
    (["--search", "nsga2"], "--budget"),
    (["--search", "simplex", "--budget", 100], "--search"),
    (["--search", "nsga2", "--budget", 100, "--search-seed", "x"], "--search-seed"),
    (["--budget", 100], "--budget is for --search"),
    (["--max-exhaustive", 10], "--search"),
])
def test_bad_search_input_is_one_line_and_writes_nothing(files, tmp_path, more, words):
    out = tmp_path / "never"
    res = CliRunner().invoke(main, args(files, out, *more))
    assert res.exit_code == 2, res.output
    assert words in res.output and res.output.count("\n") == 1
    assert not out.exists()


def test_fitness_takes_each_objective_best_and_size_as_sensors():
    vals = np.array([[1.0, 0.5, 200.0], [2.0, 0.3, 210.0]])
    fit = set_fitness(vals, 3, ("entropy", "kl", "cost"))
    assert fit.tolist() == [3.0, 0.3, 200.0]
    assert set_fitness(vals[:, 1:], 2, ("kl", "cost")).tolist() == [0.3, 200.0, 2.0]


def test_population_covers_the_singletons():
    scn = paper_scenario()
    assert population_size(design_space(scn)) == 10
    assert population_size(design_space(scn, "1/2,1/3")) == 8
