"""The fork server workers start from: started once with the first caller's environment;
a caller that needs other values gets spawned workers, one that needs none the server."""

from __future__ import annotations

import multiprocessing
import subprocess
import sys

import pytest

CHECK = """
import os
from cyberfree.workers import ready_context
os.environ.pop("CYBERFREE_TEST_VALUE", None)
print(ready_context([], {"CYBERFREE_TEST_VALUE": "1"}).get_start_method(),
      ready_context([], {"CYBERFREE_TEST_VALUE": "1"}).get_start_method(),
      ready_context([], {"CYBERFREE_TEST_VALUE": "2"}).get_start_method(),
      ready_context([]).get_start_method(),
      "CYBERFREE_TEST_VALUE" in os.environ)
"""


@pytest.mark.skipif("forkserver" not in multiprocessing.get_all_start_methods(),
                    reason="no fork server on this platform")
def test_the_server_is_started_once_and_other_values_are_spawned():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out == ["forkserver", "forkserver", "spawn", "forkserver", "False"]


def _note(path, text, pause):
    import time

    time.sleep(pause)
    with open(path, "a", encoding="utf-8") as f:
        f.write(text)


@pytest.mark.skipif("forkserver" not in multiprocessing.get_all_start_methods(),
                    reason="no fork server on this platform")
def test_waiting_jobs_run_heaviest_first_and_a_failure_is_raised_at_the_end(tmp_path):
    """One process: the heaviest job handed over runs first, then those waiting, heaviest
    first and in the order handed over among equals; every job has run when the block
    ends, and a job that failed raises there."""
    from cyberfree.workers import hand_over, in_background

    log = tmp_path / "order.txt"
    with in_background(1, []):
        assert hand_over(_note, log, "A", 0.3, weight=10)
        for text, weight in (("B", 1), ("C", 5), ("D", 1), ("E", 5)):
            assert hand_over(_note, log, text, 0.0, weight=weight)
    assert log.read_text(encoding="utf-8") == "ACEBD"
    assert not hand_over(_note, log, "F", 0.0)  # outside a block: the caller runs it
    with pytest.raises(FileNotFoundError):
        with in_background(1, []):
            hand_over(_note, tmp_path / "no" / "such.txt", "G", 0.0)
            hand_over(_note, log, "H", 0.0, weight=0.5)
    assert log.read_text(encoding="utf-8") == "ACEBDH"
