"""A small cell's first run after the paper's: a fresh kernel cache, the paper's quick
reproduction, then the quick reproduction of a four-source cell, timed.

A cell of fewer than six sources runs the six-source loops the paper's cell compiled
(docs/method.md §12), so its first run compiles nothing; before, it compiled a module of
its own count. Prints the second run's wall and CPU time (this process).

    python benchmarks/bench_small_cell.py
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    work = Path(tempfile.mkdtemp(prefix="cyberfree-small-cell-"))
    os.environ["CYBERFREE_CACHE"] = str(work / "cache")  # before any kernel is generated

    from cyberfree import paper_scenario
    from cyberfree.reproduce import run_reproduction

    run_reproduction(paper_scenario(), work / "paper", quick=True, echo=lambda _m: None)
    square = paper_scenario().with_changes(
        name="square4", workspace={"x": [0.0, 5.0], "y": [0.0, 5.0]},
        sources={"positions": [[1.0, 1.0], [4.0, 1.0], [1.0, 4.0], [4.0, 4.0]]},
        goal={"state": [2.5, 3.0, 0.0, 0.0]})
    t0, c0 = time.perf_counter(), time.process_time()
    run_reproduction(square, work / "square4", quick=True, echo=lambda _m: None)
    print(f"four-source quick reproduction after the paper's: wall "
          f"{time.perf_counter() - t0:.1f} s, CPU {time.process_time() - c0:.1f} s")


if __name__ == "__main__":
    main()
