"""Mealy tables as the table optimiser's vectors (docs/method.md §17.1).

A design with b memory bits has M = 2^b states and a table over (region, memory state):
position ``r·M + m`` of its vector holds ``mode·M + next``, the mode the cell applies in
region r with memory m and the memory it keeps. So the memoryless optimiser
(:mod:`.optimise`: exact enumeration, seeded local search, ties, objectives) searches Mealy
tables unchanged, over R·M positions of |modes|·M values each. A memoryless table lifts to
the Mealy table that applies its mode in every memory state and always keeps state 0, which
drives every trajectory exactly as the memoryless table does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..policies import MAX_MEMORY_BITS
from .optimise import OptimiseError

__all__ = ["check_memory_bits", "memory_choices", "lift", "split", "mealy_table", "mealy_vector",
           "table_json", "table_from_json"]


def check_memory_bits(bits: object) -> int:
    """The validated bit count; :class:`OptimiseError` names ``--memory-bits`` and its rule."""
    if isinstance(bits, bool) or not isinstance(bits, int | np.integer) \
            or not 0 <= int(bits) <= MAX_MEMORY_BITS:
        raise OptimiseError(f"--memory-bits must be an integer in 0..{MAX_MEMORY_BITS}; "
                            f"got {bits!r}")
    return int(bits)


def memory_choices(choices: Sequence[Sequence[int]], bits: int) -> list[list[int]]:
    """Per (region, memory) position the values ``mode·M + next``: every candidate mode of
    the region with every next state."""
    m = 1 << bits
    return [[int(mode) * m + nxt for mode in sorted(set(c)) for nxt in range(m)]
            for c in choices for _ in range(m)]


def lift(vector: np.ndarray, bits: int) -> np.ndarray:
    """The Mealy vector of a memoryless one: region r's mode in every memory state, next
    state 0 (memory never leaves 0, so every trajectory is the memoryless table's)."""
    m = 1 << bits
    return np.repeat(np.asarray(vector, dtype=np.int64) * m, m)


def split(vectors: np.ndarray, bits: int) -> tuple[np.ndarray, np.ndarray]:
    """(modes, next states) of Mealy vectors, both indexed ``region·M + memory``."""
    v = np.asarray(vectors, dtype=np.int64)
    return v >> bits, v & ((1 << bits) - 1)


def mealy_table(codes: np.ndarray, vector: np.ndarray, bits: int
                ) -> dict[tuple[int, int], tuple[int, int]]:
    """The :class:`~cyberfree.policies.MemoryPolicy` table of a Mealy vector over the
    region ``codes``: (code, memory) → (mode, next memory)."""
    m = 1 << bits
    modes, nexts = split(vector, bits)
    return {(int(c), s): (int(modes[r * m + s]), int(nexts[r * m + s]))
            for r, c in enumerate(codes) for s in range(m)}


def mealy_vector(codes: np.ndarray, table: dict[tuple[int, int], tuple[int, int]], bits: int
                 ) -> np.ndarray:
    """The Mealy vector of a (code, memory) → (mode, next memory) table over ``codes``: the
    inverse of :func:`mealy_table`."""
    m = 1 << bits
    return np.array([table[(int(c), s)][0] * m + table[(int(c), s)][1]
                     for c in codes for s in range(m)], dtype=np.int64)


def table_json(table: dict[tuple[int, int], tuple[int, int]], bits: int
               ) -> dict[str, list[list[int]]]:
    """code → [[mode, next] per memory state 0..M−1]: a Mealy table as design files and the
    explore store write it."""
    codes = sorted({c for c, _ in table})
    return {str(c): [list(table[(c, s)]) for s in range(1 << bits)] for c in codes}


def table_from_json(doc: dict, bits: int) -> dict[tuple[int, int], tuple[int, int]]:
    """The (code, memory) → (mode, next memory) table of its :func:`table_json` form."""
    return {(int(c), s): (int(v[s][0]), int(v[s][1]))
            for c, v in doc.items() for s in range(1 << bits)}
