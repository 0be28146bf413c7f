import fcntl
import json
import os
import signal
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

#: where the tests keep the kernels generated for cell models between runs (gitignored)
KERNELS = Path(__file__).resolve().parent.parent / ".test-kernels"
#: and yosys's gate counts (named by all they are made from; tests that check yosys itself
#: run it with ``use_disk=False``)
YOSYS = Path(__file__).resolve().parent.parent / ".test-yosys"


@pytest.fixture(scope="session")
def scn():
    from cyberfree import paper_scenario

    return paper_scenario()


@pytest.fixture(scope="session", autouse=True)
def _shared_kernels(tmp_path_factory):
    """The private cache's ``kernels`` and ``yosys`` folders are ones kept between runs: a
    generated file or a count is named by a digest of everything it is made from, so a
    later run loads what numba compiled, or what yosys counted, instead of making it again
    (the rest of the cache stays per run)."""
    for kept, name in ((KERNELS, "kernels"), (YOSYS, "yosys")):
        link = tmp_path_factory.getbasetemp() / "cache" / name
        kept.mkdir(exist_ok=True)
        link.parent.mkdir(parents=True, exist_ok=True)
        if not link.exists():
            link.symlink_to(kept, target_is_directory=True)


@pytest.fixture(scope="session", autouse=True)
def _shared_loops(_shared_kernels, tmp_path_factory):
    """Under pytest-xdist, the paper cell's loops that most test files run are compiled
    once, split between the test processes, before their first tests (loops_ahead.py)."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if workers < 2:
        return
    from loops_ahead import compile_shared_loops

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CYBERFREE_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))
        compile_shared_loops(KERNELS, int(os.environ["PYTEST_XDIST_WORKER"][2:]), workers)


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """Keep on-disk caches of the tests out of the user's home."""
    monkeypatch.setenv("CYBERFREE_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """The private cache for module-scoped fixtures, which run before the per-test one."""
    path = tmp_path_factory.getbasetemp() / "cache"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CYBERFREE_CACHE", str(path))
        yield path


@pytest.fixture(scope="session")
def quick_reproduction(tmp_path_factory):
    """One ``reproduce --quick`` run shared by the tests that read its outputs. Under
    pytest-xdist the first worker to ask makes it in the run's common folder and the others
    wait for it there (a lock file), then read it: one run for the whole session."""
    from cyberfree import paper_scenario
    from cyberfree.reproduce import Reproduction, run_reproduction

    def make(out):
        return run_reproduction(paper_scenario(), out, quick=True, echo=lambda _m: None)

    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return make(tmp_path_factory.mktemp("repro") / "quick")
    root = tmp_path_factory.getbasetemp().parent  # this run's, shared by its workers
    out = root / "quick-reproduction"
    with open(root / "quick-reproduction.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not (out / "metrics.json").is_file():  # moved into place whole, at its end
            return make(out)
    return Reproduction(out, json.loads((out / "metrics.json").read_text(encoding="utf-8")))


@pytest.fixture
def sigint_raises():
    """SIGINT raises KeyboardInterrupt for the test's duration, as at a terminal: a suite
    run from a background job inherits it ignored."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)
