"""Optimised Mealy tables (docs/method.md §17.1): the batch scorer with memory against the
rollout and evaluate, b = 0 as today, the lifted memoryless optimum as a start, determinism
and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import cyberfree as cf
from cyberfree import paper_scenario
from cyberfree.cli import main
from cyberfree.explore.score import TableRun
from cyberfree.explore.tables import optimise_design
from cyberfree.metrics import evaluate
from cyberfree.noise import with_noise
from cyberfree.policies import MemoryPolicy
from cyberfree.scenario import load_scenario
from cyberfree.sensors import sensed_regions
from cyberfree.synthesis.memory_tables import lift, mealy_table, memory_choices
from cyberfree.synthesis.optimise import table_objective

TINY = {"montecarlo": {"n_eval": 96, "n_projection": 20, "n_optimise": 48}}  # test_optimise's


@pytest.fixture(scope="module")
def tiny():
    return paper_scenario().with_changes(**TINY)


def _random_vectors(codes, modes, bits, count, seed):
    rng = np.random.default_rng(seed)
    ch = memory_choices([modes] * len(codes), bits)
    return [np.array([c[rng.integers(len(c))] for c in ch], dtype=np.int64)
            for _ in range(count)]


@pytest.mark.parametrize("cell, world, sensors, bits", [
    ("paper", {}, "1/2,1/5", 1),
    ("paper", {"diffusion": 0.01, "sensor": 0.2}, "1/2,1/3,1/5", 2),
    ("janus", {"sensor": 0.2}, "1/2,1/3,1/5", 1),  # the swimmer's diffusions, receptor noise
])
def test_batch_scorer_is_the_rollout_and_evaluate(cell, world, sensors, bits):
    """Per Mealy table, cost, final states and KL histogram equal cf.rollout's of the same
    MemoryPolicy, and h equals metrics.evaluate's (nodes (region, memory)), bit for bit."""
    base = paper_scenario() if cell == "paper" else load_scenario("janus")
    scn = with_noise(base, **world) if world else base
    comps = cf.parse_sensors(sensors, scn)
    codes = np.asarray(sensed_regions(scn, comps).codes, dtype=np.int64)
    modes = list(range(scn.n_modes))
    vectors = _random_vectors(codes, modes, bits, 3, seed=len(codes) + bits)
    vectors.append(lift(vectors[0][:len(codes)] >> bits, bits))  # memory that stays 0
    n, seed = 40, 7
    starts = cf.initial_conditions(scn, n, seed)
    gx, gy = scn.montecarlo.kl_grid
    run = TableRun(scn, tuple(comps), codes, starts, bits)
    costs, finals, hists, pair_keys, pair_counts = run(vectors)
    runs = run.entropies(pair_keys, pair_counts), costs, finals, hists
    for vec, h, cost, final, hist in zip(vectors, *runs, strict=True):
        policy = MemoryPolicy(comps, mealy_table(codes, vec, bits), bits)
        res = cf.rollout(scn, policy, starts, histogram=(gx, gy))
        np.testing.assert_array_equal(cost, res.cost)
        np.testing.assert_array_equal(final, res.final)
        np.testing.assert_array_equal(hist, res.histogram)
        ev = evaluate(scn, policy, reference=None, n=n, seed=seed)
        assert h == ev.entropy_nats
        assert ev.mean_cost == float(cost.mean())


@pytest.fixture(scope="module")
def reference():
    from cyberfree.stages.sensors import default_reference

    return default_reference(paper_scenario())


@pytest.fixture(scope="module")
def one_bit(tiny, reference):
    """A 1-bit design of two sensors and actuators 1, 4 (6^8 Mealy tables: local search)."""
    return optimise_design(tiny, "1/2,1/5", "1,4", objective=table_objective("cost"), seed=3,
                           reference=reference, memory_bits=1, restarts=1)


def test_zero_bits_is_the_memoryless_optimiser_and_its_lift(tiny, reference, one_bit):
    """b = 0 is today's design; the memory search starts from exactly that optimum, and its
    lift scores on the memory kernel as the built memoryless design on evaluate."""
    plain = optimise_design(tiny, "1/2,1/5", "1,4", objective=table_objective("cost"),
                            seed=3, reference=reference, bench=False, restarts=1)
    s = plain.summary()
    assert "memory_bits" not in s  # memory keys only for designs with memory
    mem = one_bit.summary()["memoryless"]
    assert mem["table"] == s["table"]
    assert mem["optimisation"] == {k: v for k, v in s["optimisation"].items()
                                   if k not in ("tables", "optimisation_starts")}
    for key in ("mean_cost", "kl_nats", "entropy_nats", "mean_final_distance"):
        assert mem["evaluation"][key] == s[key], key


def test_memory_cannot_do_worse_and_a_seed_repeats(tiny, reference, one_bit):
    s = one_bit.summary()
    opt = s["optimisation"]
    assert s["memory_bits"] == 1 and s["memory_states"] == 2
    assert opt["method"] == "local_search" and opt["tables"] == 6 ** 8
    # the lifted memoryless optimum is the first start and a candidate
    assert opt["value"] <= s["memoryless"]["optimisation"]["value"]
    assert s["evaluation_value"] <= s["memoryless"]["evaluation_value"]
    assert set(s["memory_table"]) == {str(c) for c in sensed_regions(
        tiny, cf.parse_sensors("1/2,1/5", tiny)).codes}
    assert all(len(rows) == 2 for rows in s["memory_table"].values())
    # the design scores as the rollout of its MemoryPolicy on the evaluation starts
    ev = evaluate(tiny, one_bit.policy, reference="mpc")
    assert (ev.mean_cost, ev.kl_nats, ev.entropy_nats) == (
        s["mean_cost"], s["kl_nats"], s["entropy_nats"])
    again = optimise_design(tiny, "1/2,1/5", "1,4", objective=table_objective("cost"), seed=3,
                            reference=reference, memory_bits=1, restarts=1).summary()
    assert again == s


def test_exact_memory_optimum(tiny, reference):
    """Few enough Mealy tables (6^4) are all scored; the optimum is no worse than b = 0."""
    res = optimise_design(tiny, "1/2", "1,4", objective=table_objective("cost+kl", 5.0),
                          reference=reference, memory_bits=1, exact=True).summary()
    assert res["optimisation"]["method"] == "exact"
    assert res["optimisation"]["tables_scored"] == 6 ** 4
    assert res["optimisation"]["value"] <= res["memoryless"]["optimisation"]["value"]


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.parametrize("bits", ["3", "-1"])
def test_bad_memory_bits_is_one_line_and_exit_2(tmp_path, bits):
    res = _run("design", "optimise", "--sensors", "low", "--memory-bits", bits,
               "--out", tmp_path / "o")
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "--memory-bits" in lines[0] and "0..2" in lines[0]
    assert not (tmp_path / "o").exists()


def test_cli_memory_json(tiny, tmp_path):
    from stores import write_inputs

    files = write_inputs(tmp_path, tiny)
    res = _run("design", "optimise", "--sensors", "1/2", "--actuators", "1,4",
               "--memory-bits", "1", "--scenario", files / "small.toml", "--reference",
               files / "policy.npz", "--json")
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert s["memory_bits"] == 1 and s["optimisation"]["method"] == "exact"
    assert {"sensors", "regions", "table", "entropy_nats", "kl_nats", "mean_cost", "gates",
            "optimisation", "projected", "memory_table", "fresh", "memoryless"} <= set(s)


def test_memory_out(tiny, tmp_path):
    """``--out`` with memory writes the built Mealy design and the search's record."""
    from stores import write_inputs

    files = write_inputs(tmp_path, tiny)
    out = tmp_path / "o"
    res = _run("design", "optimise", "--sensors", "1/2", "--actuators", "1,4",
               "--memory-bits", "1", "--scenario", files / "small.toml", "--reference",
               files / "policy.npz", "--out", out, "--json")
    assert res.exit_code == 0, res.output
    assert (out / "design.json").is_file() and (out / "tables.json").is_file()
    assert (out / "tables.png").is_file()
    tables = json.loads((out / "tables.json").read_text())
    assert tables["memory_bits"] == 1
    # the (cost, KL) front of the Mealy tables: non-dominated, both optima placed against it
    pts = [(e["mean_cost"], e["kl_nats"]) for e in tables["front"]]
    assert pts and all(len(v) == 2 for e in tables["front"] for v in e["memory_table"].values())
    assert not any(a[0] <= b[0] and a[1] <= b[1] and a != b for a in pts for b in pts)
    for key in ("optimised", "memoryless"):
        assert tables[key]["dominated_by"] >= 0
        assert tables[key]["on_front"] == (tables[key]["dominated_by"] == 0)
    s = json.loads(res.output)
    assert s["front_tables"] == len(pts)
    assert 0 <= s["flip_flops"] <= 1 and s["gates"] is not None and s["memory_bits"] == 1
