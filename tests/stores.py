"""Helpers of the store tests: the console command, and a kill -9 at a chosen moment."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

CLI = str(Path(sys.executable).parent / "cyberfree")


def kill_when_stored(args: list, store: Path, sets: int, timeout: float = 300) -> None:
    """Start ``cyberfree ARGS`` in its own process group; once ``store`` has marked ``sets``
    sensor sets, kill the whole group with SIGKILL."""
    proc = subprocess.Popen([CLI, *map(str, args)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        try:
            with sqlite3.connect(store / "designs.sqlite") as conn:
                if conn.execute("SELECT COUNT(*) FROM sets").fetchone()[0] >= sets:
                    break
        except sqlite3.Error:
            pass  # not created yet
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def run_cli(args: list, timeout: float = 600) -> int:
    return subprocess.run([CLI, *map(str, args)], capture_output=True,
                          timeout=timeout).returncode
