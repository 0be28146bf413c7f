"""End-to-end command line on small sizes: JSON contracts, exit codes, no partial output."""

import json

import pytest
from click.testing import CliRunner

from cyberfree.cli import main


def run(*args):
    return CliRunner().invoke(main, list(args))


def test_every_command_has_help():
    for cmd in ([], ["simulate"], ["evaluate"], ["bench"], ["reproduce"], ["design"]):
        res = run(*cmd, "--help")
        assert res.exit_code == 0 and "Usage" in res.output


def test_simulate_json_contract():
    res = run("simulate", "--start", "1,1", "--mode", "3", "--steps", "7", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert set(data) == {"positions", "velocities", "modes", "cost"}
    assert len(data["positions"]) == 8 and data["positions"][0] == [1.0, 1.0]
    assert len(data["velocities"]) == 8 and data["modes"] == [3] * 7
    res = run("simulate", "--start", "1,1,0.1,0", "--controller", "mpc", "--steps", "5",
              "--json")
    assert res.exit_code == 0 and len(json.loads(res.output)["modes"]) == 5


def test_evaluate_json_contract():
    res = run("evaluate", "--controller", "zero", "--n", "50", "--seed", "3", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert set(data) == {"controller", "n", "mean_cost", "mean_final_distance", "kl_nats",
                         "entropy_nats"}
    assert data["n"] == 50 and data["entropy_nats"] == 0.0 and data["kl_nats"] > 0
    res = run("evaluate", "--controller", "mpc", "--n", "50", "--seed", "3", "--json")
    data = json.loads(res.output)
    assert data["kl_nats"] == 0.0 and data["entropy_nats"] is None


def test_evaluate_out_writes_files(tmp_path):
    res = run("evaluate", "--controller", "zero", "--n", "20", "--out", str(tmp_path / "ev"))
    assert res.exit_code == 0, res.output
    assert (tmp_path / "ev" / "evaluation.json").is_file()
    assert (tmp_path / "ev" / "trajectories_zero.png").is_file()


def test_bench_json_contract(monkeypatch):
    """The keys and their sense on small sizes (the paper's Monte Carlo sizes are
    ``make bench``'s, benchmarks/bench_rollouts.py)."""
    import cyberfree.bench as bench
    from cyberfree import paper_scenario

    small = paper_scenario().with_changes(montecarlo={"n_eval": 40, "n_projection": 20})
    monkeypatch.setattr(bench, "paper_scenario", lambda: small)
    res = run("bench", "--n", "2000", "--repeats", "1", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["rollout_steps_per_s"] > 0 and data["threads"] >= 1
    assert data["projection_steps_per_s"] > 0 and data["projection_trajectories"] > 0
    assert data["scoring_steps_per_s"] > 0 and data["scoring_designs"] == 63


@pytest.mark.parametrize("args, fragment", [
    (["simulate", "--start", "1,a", "--mode", "1"], "--start"),
    (["simulate", "--start", "1,1"], "exactly one of"),
    (["simulate", "--start", "1,1", "--mode", "9"], "--mode must be in 0..6"),
    (["simulate", "--start", "1,1", "--mode", "1", "--steps", "0"], "--steps"),
    (["evaluate", "--controller", "zero", "--n", "0"], "--n"),
    (["evaluate", "--controller", "zero", "--scenario", "missing.toml"], "neither a built-in"),
    (["bench", "--n", "-1"], "positive"),
])
def test_bad_input_exits_2_with_one_line(args, fragment):
    res = run(*args)
    assert res.exit_code == 2
    assert fragment in res.output
    assert "Traceback" not in res.output


def test_bad_scenario_file_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[dynamics]\ndt = -1\n')
    res = run("evaluate", "--controller", "zero", "--scenario", str(bad), "--out",
              str(tmp_path / "out"))
    assert res.exit_code == 2 and "error:" in res.output
    assert not (tmp_path / "out").exists()
