"""``cyberfree design actuation-first`` end to end on small sizes; the stage; the figures."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from cyberfree.cli import main
from cyberfree.metrics import evaluate
from cyberfree.policies import load_policy

KEYS = {"iterations", "stop_reason", "chattering"}
ITERATE_KEYS = {"k", "gamma", "mean_cost", "entropy_nats", "kl_nats", "mean_final_distance",
                "nodes"}
CHATTERING_KEYS = {"entropy_nats", "nodes", "kl_nats", "mean_final_distance"}
SMALL = ["--resolution", "10x15", "--chattering-resolution", "20x30"]


@pytest.fixture(scope="module")
def small_scn():
    from cyberfree import paper_scenario

    return paper_scenario().with_changes(montecarlo={"n_eval": 120, "n_line_search": 50})


@pytest.fixture(scope="module")
def toml(small_scn, tmp_path_factory):
    path = tmp_path_factory.mktemp("scn") / "small.toml"
    path.write_text(small_scn.to_toml())
    return str(path)


def invoke(*args):
    return CliRunner().invoke(main, ["design", "actuation-first", *args])


def test_json_contract_and_outputs(toml, small_scn, tmp_path):
    out = tmp_path / "af"
    res = invoke("--scenario", toml, *SMALL, "--out", str(out), "--json")
    assert res.exit_code == 0, res.output + res.stderr
    data = json.loads(res.stdout)  # stdout holds the JSON and nothing else
    assert set(data) == KEYS
    assert all(set(row) == ITERATE_KEYS for row in data["iterations"])
    assert set(data["chattering"]) == CHATTERING_KEYS
    assert data["iterations"][0]["k"] == 0 and data["iterations"][0]["entropy_nats"] == 0.0
    assert res.stderr == ""  # progress is silent with --json
    for stem in ("fig3_line_search", "fig4_chattering", "fig5_actuation_first"):
        assert (out / f"{stem}.png").stat().st_size > 0 and (out / f"{stem}.svg").is_file()
    saved = json.loads((out / "result.json").read_text())
    assert saved["fingerprint"] == small_scn.fingerprint
    assert [r["mean_cost"] for r in saved["iterations"]] == [
        r["mean_cost"] for r in data["iterations"]]
    policy = load_policy(out / "policy.npz")
    assert policy.shape == (10, 15)
    ev = evaluate(small_scn, policy, reference="mpc")
    final = data["iterations"][-1]
    assert ev.kl_nats == final["kl_nats"] and ev.entropy_nats == final["entropy_nats"]
    assert ev.mean_final_distance == final["mean_final_distance"]
    assert load_policy(out / "chattering_policy.npz").shape == (20, 30)


def test_human_output_and_progress(toml):
    res = invoke("--scenario", toml, *SMALL, "--eps-h", "0.5", "--eps-j", "5")
    assert res.exit_code == 0, res.output + res.stderr
    assert "stopped:" in res.stdout and "chattering (20x30)" in res.stdout
    assert "k=0 start" in res.stderr and "gamma=" in res.stderr


@pytest.mark.parametrize("args, needle", [
    (["--resolution", "40x"], "--resolution"),
    (["--resolution", "0x15"], "--resolution"),
    (["--resolution", "abc"], "--resolution"),
    (["--chattering-resolution", "8"], "--chattering-resolution"),
    (["--eps-h", "0"], "--eps-h"),
    (["--eps-h", "-1"], "--eps-h"),
    (["--eps-j", "nan"], "--eps-j"),
    (["--eps-j", "ten"], "--eps-j"),
    (["--scenario", "no-such-scenario.toml"], "scenario"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(args, needle, tmp_path):
    out = tmp_path / "never"
    res = invoke(*args, "--out", str(out))
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0]
    assert res.stdout == "" and not out.exists()


def test_out_must_be_a_directory(tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    res = invoke("--out", str(target))
    assert res.exit_code == 2 and "not a directory" in res.stderr
    assert target.read_text() == "x"


def test_stage_metrics_and_figures(small_scn, tmp_path):
    from cyberfree.stages.actuation_first import run_stage
    from cyberfree.synthesis.line_search import actuation_first_cached

    lines: list[str] = []
    metrics, figures, result = run_stage(small_scn, tmp_path / "figures", lines.append,
                                         resolution=(10, 15), chattering_resolution=(20, 30))
    assert {"iterations", "stop_reason", "chattering", "parameters"} <= set(metrics)
    assert len(metrics["iterations"]) == len(result.iterates)
    assert set(figures) == {"fig3_line_search", "fig4_chattering", "fig5_actuation_first"}
    assert all(p.is_file() for paths in figures.values() for p in paths)
    assert lines and lines[-1].startswith("actuation first:")
    json.dumps(metrics)  # JSON-ready
    # a later stage reuses the result without recomputing
    assert actuation_first_cached(small_scn, resolution=(10, 15)) is result
    assert np.array_equal(actuation_first_cached(small_scn, resolution=(10, 15)).final.modes,
                          result.final.modes)
