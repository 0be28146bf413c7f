"""Helpers of the store tests: the console command, and faults injected at chosen moments
(a kill -9 of the whole run, a killed worker, Ctrl-C) once the store holds enough."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

CLI = str(Path(sys.executable).parent / "cyberfree")


def _as_at_a_terminal() -> None:
    """SIGINT at its default in the child, as a command started at a terminal has it: a
    suite run from a background job inherits it ignored, and Ctrl-C would reach nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_cli(args: list, env: dict | None = None) -> subprocess.Popen:
    """``cyberfree ARGS`` in its own process group (text stdout and stderr piped)."""
    return subprocess.Popen([CLI, *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=env, preexec_fn=_as_at_a_terminal)


def stored_sets(store: Path) -> int:
    """Sensor sets the store has marked (0 before it exists)."""
    try:  # read-only: polling must never create an empty file where the store will be
        with sqlite3.connect(f"file:{store / 'designs.sqlite'}?mode=ro", uri=True) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM sets").fetchone()[0])
    except sqlite3.Error:
        return 0


def stored_rows_and_marked(store: Path) -> tuple[int, int]:
    """Rows in the store's designs table, and the designs its marked sensor sets hold: equal
    when only whole tasks were kept."""
    with sqlite3.connect(store / "designs.sqlite") as conn:
        (n_rows,) = conn.execute("SELECT COUNT(*) FROM designs").fetchone()
        (marked,) = conn.execute("SELECT COALESCE(SUM(designs), 0) FROM sets").fetchone()
    return int(n_rows), int(marked)


def wait_stored(proc: subprocess.Popen, store: Path, sets: int, timeout: float = 300) -> None:
    """Return once ``store`` has marked ``sets`` sensor sets; fail if ``proc`` ends first."""
    deadline = time.time() + timeout
    while stored_sets(store) < sets:
        assert proc.poll() is None, f"ended before {sets} sets were stored: {proc.stderr.read()}"
        assert time.time() < deadline, f"{sets} sets not stored within {timeout} s"
        time.sleep(0.05)


def worker_pids(pid: int) -> list[int]:
    """The Dask worker processes a local cluster of process ``pid`` started: forked from
    its fork server (whose command line they share), or spawned."""
    import psutil

    out = []
    for child in psutil.Process(pid).children(recursive=True):
        try:
            line = " ".join(child.cmdline())
            if "spawn_main" in line or ("forkserver" in line and child.ppid() != pid):
                out.append(child.pid)
        except psutil.Error:
            pass
    return out


def kill_when_stored(args: list, store: Path, sets: int, timeout: float = 300) -> int:
    """Start ``cyberfree ARGS`` in its own process group; once ``store`` has marked ``sets``
    sensor sets, kill the whole group with SIGKILL. Returns the killed process's id."""
    proc = start_cli(args)
    try:
        wait_stored(proc, store, sets, timeout)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    return proc.pid


def run_cli(args: list, timeout: float = 600) -> int:
    return subprocess.run([CLI, *map(str, args)], capture_output=True,
                          timeout=timeout).returncode


def design_rows(directory: Path) -> list[tuple]:
    """Every stored design's scores, by id: what two stores must share to be equal."""
    with sqlite3.connect(directory / "designs.sqlite") as conn:
        return conn.execute(
            "SELECT id, sensors, actuators, n_sensors, n_actuators, regions, entropy_nats, "
            "kl_nats, mean_cost, mean_cost_se, mean_final_distance, table_json FROM designs "
            "ORDER BY id").fetchall()


def write_inputs(root: Path, scn) -> Path:
    """``root/small.toml`` (``scn``) and ``root/policy.npz`` (the paper's Algorithm 1
    policy), the inputs of command-line runs."""
    from cyberfree import paper_scenario
    from cyberfree.stages.sensors import default_reference

    (root / "small.toml").write_text(scn.to_toml())
    default_reference(paper_scenario()).save(root / "policy.npz")
    return root
