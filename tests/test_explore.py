"""``cyberfree explore`` / ``export`` end to end on small spaces: the store, resume after a
kill, the same results for any worker count and on a cluster, the front, bad input."""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner
from stores import design_rows, kill_when_stored, run_cli, stored_rows_and_marked, write_inputs

from cyberfree import paper_scenario
from cyberfree.cli import main
from cyberfree.explore import explore
from cyberfree.explore.store import Store
from cyberfree.stages.sensors import default_reference

SMALL = {"montecarlo": {"n_eval": 200, "n_projection": 30}}
LIBRARY = dict(sensors="1/2,1/5,2/3", actuators="1,4")  # 7 x 3 = 21 designs


@pytest.fixture(scope="module")
def small():
    return paper_scenario().with_changes(**SMALL)


@pytest.fixture(scope="module")
def files(tmp_path_factory, small):
    """A small scenario file and the paper's Algorithm 1 policy, for command-line runs."""
    return write_inputs(tmp_path_factory.mktemp("explore-inputs"), small)


@pytest.fixture(scope="module")
def swept(tmp_path_factory, small):
    out = tmp_path_factory.mktemp("sweep") / "store"
    return explore(small, out, workers=1, reference=default_reference(paper_scenario()),
                   **LIBRARY)


rows = design_rows


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_store_holds_every_design_with_the_documented_columns(swept):
    assert swept.designs == swept.evaluated == 21
    with sqlite3.connect(swept.out / "designs.sqlite") as conn:
        cols = {r[1]: r[2] for r in conn.execute("PRAGMA table_info(designs)")}
        run_keys = {r[0] for r in conn.execute("SELECT key FROM run")}
        labels = {(s, a) for s, a in conn.execute("SELECT sensors, actuators FROM designs")}
    for name, kind in {"sensors": "TEXT", "actuators": "TEXT", "n_sensors": "INTEGER",
                       "n_actuators": "INTEGER", "regions": "INTEGER", "entropy_nats": "REAL",
                       "kl_nats": "REAL", "mean_cost": "REAL", "mean_cost_se": "REAL",
                       "mean_final_distance": "REAL", "on_front": "INTEGER",
                       "gates": "INTEGER", "nor_gates": "INTEGER",
                       "logic_depth": "INTEGER"}.items():
        assert cols[name] == kind, name
    assert {"scenario_fingerprint", "library_sensors", "library_actuators", "reference_policy",
            "seeds", "version", "hypervolume", "front_normalisation"} <= run_keys
    assert ("1/2,1/5", "1,4") in labels and ("1/2,1/5,2/3", "1") in labels
    assert len(labels) == 21


def test_front_is_exact_and_grouped(swept):
    values = np.array([[r[6], r[7], r[8]] for r in rows(swept.out)])
    with sqlite3.connect(swept.out / "designs.sqlite") as conn:
        on = np.array([r[0] for r in conn.execute("SELECT on_front FROM designs ORDER BY id")])
        gates = conn.execute("SELECT gates, nor_gates, logic_depth FROM designs "
                             "WHERE on_front = 1").fetchall()
    brute = np.array([not any(np.all(o <= v) and np.any(o < v) for o in values)
                      for v in values])
    assert np.array_equal(on.astype(bool), brute)
    assert all(None not in g for g in gates)  # hardware built for every front member
    assert all(nor >= depth >= 0 for _, nor, depth in gates)
    doc = json.loads((swept.out / "front.json").read_text())
    assert sum(len(g["designs"]) for g in doc["groups"]) == int(on.sum())
    for g in doc["groups"]:
        parts = [len(d.split(":")[0].split(",")) + len(d.split(":")[1].split(","))
                 for d in g["designs"]]
        assert parts == sorted(parts)
        assert g["fresh"]["mean_cost"] is not None and g["fresh"]["mean_cost"] != \
            g["metrics"]["mean_cost"]
    assert 0 < doc["hypervolume"] <= 1.1 ** 3
    assert doc["named"]["low"]["design"] == "1/2,1/5:1,4" and doc["named"]["medium"] is None


def test_a_store_without_the_nor_columns_still_opens(swept, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(swept.out, old)
    with sqlite3.connect(old / "designs.sqlite") as conn:
        for col in ("nor_gates", "logic_depth"):
            conn.execute(f"ALTER TABLE designs DROP COLUMN {col}")
    store = Store.open(old)
    try:
        got = store.columns(["id", "gates", "nor_gates"], where="WHERE on_front = 1")
    finally:
        store.close()
    assert all(g is not None for g in got["gates"]) and all(n is None for n in got["nor_gates"])


def test_same_results_for_two_workers_and_resume_is_free(swept, small, tmp_path):
    out = tmp_path / "two"
    again = explore(small, out, workers=2, reference=default_reference(paper_scenario()),
                    **LIBRARY)
    assert rows(out) == rows(swept.out)
    assert again.hypervolume == swept.hypervolume
    resumed = explore(small, out, workers=2, reference=default_reference(paper_scenario()),
                      **LIBRARY)
    assert resumed.evaluated == 0 and rows(out) == rows(swept.out)


def test_other_objectives_recompute_the_front_without_rescoring(swept, files):
    res = run("explore", "--out", swept.out, "--scenario", files / "small.toml",
              "--reference", files / "policy.npz", "--sensors", LIBRARY["sensors"],
              "--actuators", LIBRARY["actuators"], "--objectives", "cost,parts", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["evaluated"] == 0 and data["designs"] == 21
    assert set(data) == {"designs", "evaluated", "front", "hypervolume", "seconds"}
    assert all(set(g["scores"]) == {"cost", "parts"} for g in data["front"])


def test_a_different_sweep_in_the_same_dir_is_refused_untouched(swept, files):
    before = (swept.out / "designs.sqlite").stat().st_mtime_ns, rows(swept.out)
    res = run("explore", "--out", swept.out, "--scenario", files / "small.toml",
              "--reference", files / "policy.npz", "--sensors", "1/2,1/5",
              "--actuators", LIBRARY["actuators"])
    assert res.exit_code == 2
    assert "library_sensors" in res.output and res.output.count("\n") == 1
    assert ((swept.out / "designs.sqlite").stat().st_mtime_ns, rows(swept.out)) == before


def test_export_writes_the_hardware_of_a_stored_design(swept, tmp_path):
    res = run("export", swept.out, "--design", "1/2,2/3:4", "--out", tmp_path / "hw", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["design"] == "1/2,2/3:4" and data["sensors"] == ["1/2", "2/3"]
    for name in ("design.json", "cell_logic.v", "cell_logic_case.v", "cell_logic_tb.v",
                 "fabrication.json", "design.nt", "circuit.svg"):
        assert (tmp_path / "hw" / name).is_file()
    assert data["nor_gates"] is not None and data["logic_depth"] is not None
    bad = run("export", swept.out, "--design", "1/2,3/6:4", "--out", tmp_path / "no")
    assert bad.exit_code == 2 and "3/6" in bad.output and not (tmp_path / "no").exists()


@pytest.mark.parametrize("args, words", [
    (["--sensors", "1/2,9/9"], "--sensors"),
    (["--sensors", "1/2,3/4"], "same way"),
    (["--sensors", ","], "empty"),
    (["--actuators", "1,7"], "--actuators"),
    (["--actuators", ""], "empty"),
    (["--objectives", "entropy,speed"], "--objectives"),
    (["--objectives", "kl"], "at least two"),
    (["--max-sensors", "0"], "--max-sensors"),
    (["--workers", "0"], "--workers"),
])
def test_bad_input_is_one_line_and_writes_nothing(files, tmp_path, args, words):
    out = tmp_path / "never"
    res = run("explore", "--out", out, "--scenario", files / "small.toml",
              "--reference", files / "policy.npz", *args)
    assert res.exit_code == 2, res.output
    assert words in res.output and res.output.count("\n") == 1
    assert not out.exists()


def test_a_dir_that_is_a_file_or_not_a_store_is_refused(files, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    for out in (f, other):
        res = run("explore", "--out", out, "--scenario", files / "small.toml",
                  "--reference", files / "policy.npz", *_library_args())
        assert res.exit_code == 2 and res.output.count("\n") == 1
    assert f.read_text() == "x" and [p.name for p in other.iterdir()] == ["notes.txt"]


def test_unreachable_scheduler_fails_within_seconds(files, tmp_path):
    t0 = time.perf_counter()
    res = run("explore", "--out", tmp_path / "s", "--scenario", files / "small.toml",
              "--reference", files / "policy.npz", "--scheduler", "tcp://127.0.0.1:9",
              *_library_args())
    assert res.exit_code == 2 and "--scheduler" in res.output
    assert time.perf_counter() - t0 < 30
    assert not (tmp_path / "s").exists()


def _library_args():
    return ["--sensors", LIBRARY["sensors"], "--actuators", LIBRARY["actuators"]]


def test_kill_9_then_resume_equals_an_uninterrupted_run(files, small, tmp_path):
    """15 sensor sets = 2 tasks; kill the whole process group after the first is stored
    (a stale lock left behind). The uninterrupted run's rows need no front."""
    library = {"sensors": "1/2,1/3,1/5,2/3", "actuators": "1,4"}
    explore(small, tmp_path / "full", workers=1, hardware=False, page=False,
            reference=default_reference(paper_scenario()), **library)
    args = ["--scenario", files / "small.toml", "--reference", files / "policy.npz",
            "--sensors", library["sensors"], "--actuators", library["actuators"],
            "--workers", "1"]
    out = tmp_path / "killed"
    pid = kill_when_stored(["explore", "--out", out, *args], out, sets=1)
    n_rows, marked = stored_rows_and_marked(out)
    assert n_rows == marked  # only whole tasks
    # the killed run's lock file stays behind, naming it; it does not block the next run
    assert (out / "designs.sqlite.lock").read_text().startswith(f"pid {pid} ")
    assert run_cli(["explore", "--out", out, *args]) == 0
    assert rows(out) == rows(tmp_path / "full")


def test_a_scheduler_and_workers_started_here_give_the_same_store(swept, files, tmp_path):
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    py = [sys.executable, "-m"]
    procs = [subprocess.Popen([*py, "distributed.cli.dask_scheduler", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.time() + 60
        while not sched_file.exists() and time.time() < deadline:
            time.sleep(0.2)
        procs.append(subprocess.Popen(
            [*py, "distributed.cli.dask_worker", "--scheduler-file", str(sched_file),
             "--nthreads", "1", "--nworkers", "2", "--no-dashboard"],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "cluster"
        res = run("explore", "--out", out, "--scenario", files / "small.toml",
                  "--reference", files / "policy.npz", "--scheduler", sched_file,
                  *_library_args(), "--json")
        assert res.exit_code == 0, res.output
        assert rows(out) == rows(swept.out)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def _numba_threads():
    import numba

    return numba.get_num_threads()


def test_local_workers_run_the_kernels_on_one_thread_each():
    """Workers are the parallel part; a kernel that also spread over every core would
    oversubscribe the machine."""
    from cyberfree.explore.engine import engine

    with engine(workers=1) as client:
        assert set(client.run(_numba_threads).values()) == {1}
