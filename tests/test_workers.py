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
