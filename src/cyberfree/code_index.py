"""Region codes as indices: how a generated table-scoring loop finds a code's region and
counts a design's transitions (docs/explore.md).

Nothing here is sized 2^(sensors): a code finds its region through a small open-addressing
table (or a direct one for few sensors), and transitions are counted in per-table
open-addressing slots keyed by the code pair ``from · 2^k + to``, so a design scored this
way may have up to :data:`MAX_PAIR_SENSORS` sensors.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: a code pair (from, to) is one int64 key of 2 · sensors bits
MAX_PAIR_SENSORS = 31
#: up to this many sensors a code finds its region by direct indexing (2^n entries)
DIRECT_SENSORS = 16
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing: spreads bit-mask keys


@njit(cache=True, error_model="numpy")
def _slot(key, shift):
    return np.int64((np.uint64(key) * _GOLDEN) >> np.uint64(shift))


@njit(cache=True, error_model="numpy")
def add_pairs(keys, counts, key, amount, shift):
    """Add ``amount`` to ``key``'s count in open-addressing slots; False when they are full."""
    cap = keys.shape[0]
    h = _slot(key, shift)
    for _ in range(cap):
        if keys[h] == key:
            counts[h] += amount
            return True
        if keys[h] < 0:
            keys[h] = key
            counts[h] = amount
            return True
        h = h + 1 if h + 1 < cap else 0
    return False


@njit(cache=True, error_model="numpy")
def node_of(code, direct, node_keys, node_vals, shift, n_nodes):
    """Region index of a code, or ``n_nodes`` for a code that is no region of D."""
    if direct.shape[0] > 0:
        return direct[code]
    h = _slot(code, shift)
    cap = node_keys.shape[0]
    for _ in range(cap):
        k = node_keys[h]
        if k == code:
            return node_vals[h]
        if k < 0:
            return n_nodes
        h = h + 1 if h + 1 < cap else 0
    return n_nodes


def region_index(codes: np.ndarray, n_sensors: int):
    """The code → region lookup the kernel reads: ``(direct, keys, values, shift)``.

    Direct (an array of 2^n entries) for up to :data:`DIRECT_SENSORS` sensors, else
    open-addressing slots at most half full.
    """
    codes = np.asarray(codes, dtype=np.int64)
    n = len(codes)
    if n_sensors <= DIRECT_SENSORS:
        direct = np.full(1 << n_sensors, n, np.int64)
        direct[codes] = np.arange(n)
        return direct, np.full(1, -1, np.int64), np.zeros(1, np.int64), 63
    bits = max(4, int(np.ceil(np.log2(2 * n + 1))))
    keys = np.full(1 << bits, -1, np.int64)
    vals = np.zeros(1 << bits, np.int64)
    shift = 64 - bits
    for k, c in enumerate(codes):
        h = ((int(c) * int(_GOLDEN)) & 0xFFFFFFFFFFFFFFFF) >> shift  # _slot, in Python ints
        while keys[h] >= 0:
            h = (h + 1) % len(keys)
        keys[h] = c
        vals[h] = k
    return np.zeros(0, np.int64), keys, vals, shift


def pair_slots(n_nodes: int) -> int:
    """Transition slots per table (a power of two): room for every region's self-transition
    and several neighbours, and for cells that leave D."""
    return 1 << max(10, int(np.ceil(np.log2(16 * (n_nodes + 1)))))
