"""``cyberfree explore`` under faults, injected with real processes: a killed worker (of a
sweep and of a search), a killed scheduler, every worker gone, Ctrl-C (also of
``reproduce``), a second writer, a stale lock; each ends as docs/explore.md §4.1 says, and
the resumed store equals an uninterrupted run's. Faults share runs where one run can carry
several (each run costs a cluster's start)."""

from __future__ import annotations

import os
import re
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from stores import (
    CLI,
    design_rows,
    start_cli,
    stored_rows_and_marked,
    stored_sets,
    wait_stored,
    worker_pids,
    write_inputs,
)

from cyberfree import paper_scenario
from cyberfree.explore import explore
from cyberfree.explore.store import LOCK_FILE, Store, StoreError
from cyberfree.interrupt import interrupts_noted, raise_if_interrupted
from cyberfree.stages.sensors import default_reference

SMALL = {"montecarlo": {"n_eval": 400, "n_projection": 20}}  # tasks long enough to act on
SENSORS, ACTUATORS = "1/2,1/3,1/4,1/5,2/3", "1,4"  # 31 sensor sets = 4 tasks, x 3 = 93 designs
DESIGNS = 93
BUDGET, SEED = 45, 3  # a search of 15 of the 31 sets
RESUME = "run the same command to resume"


@pytest.fixture(scope="module")
def small():
    return paper_scenario().with_changes(**SMALL)


@pytest.fixture(scope="module")
def files(tmp_path_factory, small):
    return write_inputs(tmp_path_factory.mktemp("fault-inputs"), small)


@pytest.fixture(scope="module")
def reference_rows(tmp_path_factory, small, cache):
    """The uninterrupted sweep's rows (its front is not needed to compare stores)."""
    out = tmp_path_factory.mktemp("uninterrupted") / "store"
    explore(small, out, sensors=SENSORS, actuators=ACTUATORS, workers=1, hardware=False,
            page=False, reference=default_reference(paper_scenario()))
    return rows(out)


rows = design_rows


def command(files: Path, out: Path, *more) -> list[str]:
    return ["explore", "--out", str(out), "--scenario", str(files / "small.toml"),
            "--reference", str(files / "policy.npz"), "--sensors", SENSORS,
            "--actuators", ACTUATORS, *map(str, more)]


def ended(proc: subprocess.Popen, timeout: float = 120) -> tuple[int, str, float]:
    """Exit code, stderr and seconds until ``proc`` ended."""
    t0 = time.perf_counter()
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, err, time.perf_counter() - t0


def last_line(err: str) -> str:
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    return err.strip().splitlines()[-1]


def test_a_search_after_ctrl_c_a_killed_worker_and_kill_9(files, small, tmp_path):
    """Ctrl-C of a search: exit 130, its one line counting the budget; the resume survives
    its only worker killed mid-task, then is killed whole (kill -9: only whole tasks kept,
    its lock left behind, naming it); the next resume ends with the uninterrupted search's
    store: the same seed, the same store."""
    searched = tmp_path / "uninterrupted"
    explore(small, searched, sensors=SENSORS, actuators=ACTUATORS, workers=1, hardware=False,
            page=False, reference=default_reference(paper_scenario()), search="nsga2",
            budget=BUDGET, search_seed=SEED)
    out = tmp_path / "killed"
    cmd = command(files, out, "--workers", 1, "--search", "nsga2", "--budget", BUDGET,
                  "--search-seed", SEED, "--json")
    proc = start_cli(cmd)
    wait_stored(proc, out, 1)
    os.killpg(proc.pid, signal.SIGINT)
    code, err, seconds = ended(proc)
    assert code == 130 and seconds < 30, err
    kept = len(rows(out))
    assert last_line(err) == (f"interrupted after {kept} of {BUDGET} designs; the store in "
                              f"{out} keeps them; {RESUME}")
    proc = start_cli(cmd)
    wait_stored(proc, out, stored_sets(out) + 1)  # one sensor set per task: the next runs
    os.kill(worker_pids(proc.pid)[0], signal.SIGKILL)
    wait_stored(proc, out, stored_sets(out) + 1)  # the replaced worker stores the next
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()
    n_rows, marked = stored_rows_and_marked(out)
    assert n_rows == marked < BUDGET  # only whole tasks, and some left to do
    assert (out / LOCK_FILE).read_text().startswith(f"pid {proc.pid} ")
    code, err, _ = ended(start_cli(cmd))  # the stale lock does not block it
    assert code == 0, err
    assert rows(out) == rows(searched)


class _Cluster:
    """A ``dask scheduler`` and a ``dask worker`` of one process, each in its own group."""

    def __init__(self, root: Path):
        self.file = root / "scheduler.json"
        self.env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
        self.scheduler = self._start("dask_scheduler", "--port", "0", "--scheduler-file",
                                     self.file)
        deadline = time.time() + 60
        while not self.file.exists():
            assert time.time() < deadline, "no scheduler file"
            time.sleep(0.1)
        self.workers: list[subprocess.Popen] = []
        self.add_worker()

    def _start(self, module: str, *args) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", f"distributed.cli.{module}",
                                 "--no-dashboard", *map(str, args)], env=self.env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)

    def add_worker(self) -> None:
        self.workers.append(self._start("dask_worker", "--scheduler-file", self.file,
                                        "--nthreads", "1", "--nworkers", "1"))

    @staticmethod
    def kill(proc: subprocess.Popen) -> None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            self.kill(p)


def test_a_lost_engine_ends_in_one_line_and_the_store_resumes(files, tmp_path, reference_rows):
    """Every worker gone, then the scheduler gone: exit 2 within seconds, one line each;
    the same command (here on a local cluster) completes the store."""
    cluster = _Cluster(tmp_path)
    out = tmp_path / "store"
    env = {**os.environ, "CYBERFREE_WORKER_TIMEOUT": "3"}
    try:
        proc = start_cli(command(files, out, "--scheduler", cluster.file), env=env)
        wait_stored(proc, out, 1)
        cluster.kill(cluster.workers[0])
        code, err, seconds = ended(proc)
        line = last_line(err)
        assert code == 2 and seconds < 30, err
        kept = stored_sets(out) * 3
        assert re.fullmatch(rf"error: every Dask worker of the scheduler at tcp://\S+ went away "
                            rf"after {kept} of {DESIGNS} designs; the store keeps them; {RESUME}",
                            line), line
        cluster.add_worker()
        proc = start_cli(command(files, out, "--scheduler", cluster.file), env=env)
        wait_stored(proc, out, stored_sets(out) + 1)
        cluster.kill(cluster.scheduler)
        code, err, seconds = ended(proc)
        line = last_line(err)
        assert code == 2 and seconds < 30, err
        kept = stored_sets(out) * 3
        assert kept < DESIGNS, "the fault came after the last task"
        assert re.fullmatch(rf"error: the Dask scheduler at tcp://\S+ went away after {kept} of "
                            rf"{DESIGNS} designs; the store keeps them; {RESUME}", line), line
    finally:
        cluster.close()
    with sqlite3.connect(out / "designs.sqlite") as conn:
        assert conn.execute("SELECT COUNT(*) FROM designs").fetchone()[0] == kept
    code, err, _ = ended(start_cli(command(files, out, "--workers", 1, "--json")))
    assert code == 0, err
    assert rows(out) == reference_rows


def test_ctrl_c_a_second_writer_and_a_killed_worker(files, tmp_path, reference_rows):
    """SIGINT to the process group: exit 130 and one line that counts what is kept. The
    resume holds the store: a second process on it is refused in one line naming it, and
    the resume's only worker, killed mid-task, is replaced; the store ends whole."""
    out = tmp_path / "store"
    proc = start_cli(command(files, out, "--workers", 1))
    wait_stored(proc, out, 1)
    os.killpg(proc.pid, signal.SIGINT)
    code, err, seconds = ended(proc)
    line = last_line(err)
    assert code == 130 and seconds < 30, err
    kept = len(rows(out))
    assert 0 < kept < DESIGNS
    assert line == (f"interrupted after {kept} of {DESIGNS} designs; the store in {out} keeps "
                    f"them; {RESUME}")

    first = start_cli(command(files, out, "--workers", 1, "--json"))
    deadline = time.time() + 60
    while not (out / LOCK_FILE).read_text().startswith(f"pid {first.pid} "):
        assert time.time() < deadline and first.poll() is None
        time.sleep(0.05)
    second = subprocess.run([CLI, *command(files, out, "--workers", 1)], capture_output=True,
                            text=True, timeout=120)
    assert second.returncode == 2
    assert second.stderr.count("\n") == 1 and f"pid {first.pid} on " in second.stderr
    assert "another cyberfree process" in second.stderr and "writing this store" in \
        second.stderr
    wait_stored(first, out, stored_sets(out) + 1)  # the next task runs on the only worker
    pids = worker_pids(first.pid)
    assert len(pids) == 1
    os.kill(pids[0], signal.SIGKILL)
    code, err, _ = ended(first)
    assert code == 0, err
    assert rows(out) == reference_rows


def _hold_lock(directory: Path) -> subprocess.Popen:
    """A process that opens ``directory``'s store as its writer and then waits."""
    code = ("import sys, time\nfrom cyberfree.explore.store import Store\n"
            "Store.open(sys.argv[1], {'sweep': 1})\nprint('locked', flush=True)\ntime.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(directory)], text=True,
                            stdout=subprocess.PIPE)
    assert proc.stdout.readline() == "locked\n"
    return proc


def test_the_lock_refuses_a_live_writer_and_not_a_killed_one(tmp_path):
    holder = _hold_lock(tmp_path / "s")
    try:
        with pytest.raises(StoreError, match=rf"another cyberfree process \(pid {holder.pid} on "):
            Store.open(tmp_path / "s", {"sweep": 1})
    finally:
        holder.kill()
        holder.wait()
    assert (tmp_path / "s" / LOCK_FILE).read_text().startswith(f"pid {holder.pid} ")
    store = Store.open(tmp_path / "s", {"sweep": 1})  # the dead holder's lock is gone
    assert (tmp_path / "s" / LOCK_FILE).read_text().startswith(f"pid {os.getpid()} ")
    with pytest.raises(StoreError, match=f"pid {os.getpid()} "):
        Store.open(tmp_path / "s", {"sweep": 1})  # a writer is alone even in its process
    Store.open(tmp_path / "s").close()  # readers take no lock
    store.close()
    Store.open(tmp_path / "s", {"sweep": 1}).close()


@pytest.mark.skipif(threading.current_thread() is not threading.main_thread(),
                    reason="signal handlers are set in the main thread only")
def test_a_ctrl_c_a_finaliser_swallowed_stops_the_loop_at_its_next_check(monkeypatch,
                                                                         sigint_raises):
    """Python prints a KeyboardInterrupt raised in ``__del__`` with its traceback and goes
    on (a search once ran to its end that way; a Dask future collected as Ctrl-C came
    printed one): there Ctrl-C is only noted, and raised at the loop's next check (the
    engine checks between results); the note ends with the block."""

    class Interrupts:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10_000):  # the handler runs in here
                pass

    swallowed = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: swallowed.append(u.exc_type))
    with interrupts_noted():
        Interrupts()  # collected at once: its finaliser raises nothing
        assert swallowed == []
        with pytest.raises(KeyboardInterrupt):
            raise_if_interrupted()
    raise_if_interrupted()


def test_ctrl_c_of_a_reproduction_leaves_nothing(tmp_path):
    out = tmp_path / "repro"
    proc = start_cli(["reproduce", "--quick", "--out", out])
    assert proc.stdout.readline().startswith("[1/5]")
    os.killpg(proc.pid, signal.SIGINT)
    code, err, seconds = ended(proc)
    assert code == 130 and seconds < 60, err
    assert last_line(err) == (f"interrupted: --out {out} was not created (the partial outputs "
                              "are removed); run the same command to start again")
    assert list(tmp_path.iterdir()) == []
