"""Compiled inner loop of the design-space sweep: many region tables over the same starts.

A sensor set's designs differ only in their region → mode table, so one call advances every
table's trajectories from the same seeded starts and records what the scores need: the
cost and final position of every trajectory, the occupancy histogram (for KL) and the
counts of consecutive (code, code) pairs (for the graph entropy) of every table. Arithmetic
is that of :func:`cyberfree.kernels.rollout` step for step, so every number equals the one
:func:`cyberfree.metrics.evaluate` gives for the same design, bit for bit.

Nothing here is sized 2^(sensors): a code finds its region through a small open-addressing
table (or a direct one for few sensors), and transitions are counted in per-table
open-addressing slots keyed by the code pair, so a design may have up to
:data:`MAX_SENSORS` sensors.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .kernels import BLOCK, _block_step, _load_block, _quad

#: a code pair (from, to) is one int64 key: 2 · sensors bits
MAX_SENSORS = 31
#: up to this many sensors a code finds its region by direct indexing (2^n entries)
DIRECT_SENSORS = 16
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing: spreads bit-mask keys


@njit(cache=True, inline="always")
def _slot(key, shift):
    return np.int64((np.uint64(key) * _GOLDEN) >> np.uint64(shift))


@njit(cache=True, inline="always")
def _count_pair(keys, counts, key, shift):
    """Add one to ``key``'s count in open-addressing slots; False when they are full."""
    cap = keys.shape[0]
    h = _slot(key, shift)
    for _ in range(cap):
        if keys[h] == key:
            counts[h] += 1
            return True
        if keys[h] < 0:
            keys[h] = key
            counts[h] = 1
            return True
        h = h + 1 if h + 1 < cap else 0
    return False


@njit(cache=True, inline="always")
def _node(code, direct, node_keys, node_vals, shift, n_nodes):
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


@njit(cache=True, inline="always")
def _block_codes(xs, ys, src, sens, eps2, d2, codes):
    """Region code of each lane: squared source distances once, then every comparator."""
    for u in range(src.shape[0]):
        sx = src[u, 0]
        sy = src[u, 1]
        for lane in range(BLOCK):
            d2[u, lane] = max((xs[lane] - sx) ** 2 + (ys[lane] - sy) ** 2, eps2)
    for lane in range(BLOCK):
        codes[lane] = 0
    for q in range(sens.shape[0]):
        i = sens[q, 0]
        j = sens[q, 1]
        bit = np.int64(1) << q
        for lane in range(BLOCK):  # a select, not a branch: the loop vectorises
            codes[lane] |= bit if d2[i, lane] < d2[j, lane] else 0


@njit(cache=True, parallel=True)
def score_tables(starts, sens, modes, direct, node_keys, node_vals, node_shift, n_slots, src,
                 acts, steps, dt, eps, vmax, goal, Q, P1, hbox, gx, gy):
    """Fixed-horizon rollouts of every region table from ``starts`` (n, 4).

    ``modes`` (T, R + 1): the mode of each region of D per table, column R (codes that are
    no region of D, visited by cells that left D) σ0. Codes find their region through
    ``direct`` or ``node_keys``/``node_vals`` (see :func:`region_index`). Returns ``cost``
    (T, n), ``final`` (T, n, 2) positions, ``hist`` (T, gx, gy) occupancy counts of every
    visited position (starts included), and per table ``n_slots`` transition slots:
    ``pair_keys`` (``from_code · 2^k + to_code``, -1 for empty), ``pair_counts`` and
    ``full`` (slots ran out: the caller falls back to the slow path). Tables run in
    parallel; each table's lanes in lockstep blocks, so results do not depend on the
    thread count.
    """
    n = starts.shape[0]
    n_tab = modes.shape[0]
    n_nodes = modes.shape[1] - 1
    eps2 = eps * eps
    g0, g1, g2, g3 = goal[0], goal[1], goal[2], goal[3]
    k_bits = sens.shape[0]
    pair_shift = 64 - int(np.log2(n_slots))
    cost = np.empty((n_tab, n))
    final = np.empty((n_tab, n, 2))
    hist = np.zeros((n_tab, gx, gy), np.int64)
    pair_keys = np.full((n_tab, n_slots), -1, np.int64)
    pair_counts = np.zeros((n_tab, n_slots), np.int64)
    full = np.zeros(n_tab, np.bool_)
    nblocks = (n + BLOCK - 1) // BLOCK
    for t in prange(n_tab):
        table = modes[t]
        keys_t = pair_keys[t]
        counts_t = pair_counts[t]
        xs = np.empty(BLOCK)
        ys = np.empty(BLOCK)
        vxs = np.empty(BLOCK)
        vys = np.empty(BLOCK)
        Js = np.empty(BLOCK)
        tx = np.empty(BLOCK)
        ty = np.empty(BLOCK)
        tw = np.empty(BLOCK)
        codes = np.empty(BLOCK, np.int64)
        prev = np.empty(BLOCK, np.int64)
        act = np.empty(BLOCK, np.int64)
        d2 = np.empty((src.shape[0], BLOCK))
        for b in range(nblocks):
            i0 = b * BLOCK
            m = min(BLOCK, n - i0)
            _load_block(starts, i0, m, xs, ys, vxs, vys, Js)  # lanes past m: never recorded
            _block_codes(xs, ys, src, sens, eps2, d2, codes)
            for lane in range(m):
                prev[lane] = codes[lane]
                fx = min(max((xs[lane] - hbox[0]) * hbox[2], 0.0), gx - 1.0)
                fy = min(max((ys[lane] - hbox[1]) * hbox[3], 0.0), gy - 1.0)
                hist[t, int(fx), int(fy)] += 1
            for _ in range(steps):
                for lane in range(BLOCK):
                    act[lane] = table[_node(codes[lane], direct, node_keys, node_vals,
                                            node_shift, n_nodes)]
                _block_step(xs, ys, vxs, vys, Js, act, acts, tx, ty, tw, dt, vmax, eps2, Q,
                            goal)
                _block_codes(xs, ys, src, sens, eps2, d2, codes)
                for lane in range(m):  # records: scatter updates, real lanes only
                    if not _count_pair(keys_t, counts_t, (prev[lane] << k_bits) | codes[lane],
                                       pair_shift):
                        full[t] = True
                    prev[lane] = codes[lane]
                    fx = min(max((xs[lane] - hbox[0]) * hbox[2], 0.0), gx - 1.0)
                    fy = min(max((ys[lane] - hbox[1]) * hbox[3], 0.0), gy - 1.0)
                    hist[t, int(fx), int(fy)] += 1
            for lane in range(m):
                cost[t, i0 + lane] = Js[lane] + _quad(P1, xs[lane] - g0, ys[lane] - g1,
                                                      vxs[lane] - g2, vys[lane] - g3)
                final[t, i0 + lane, 0] = xs[lane]
                final[t, i0 + lane, 1] = ys[lane]
    return cost, final, hist, pair_keys, pair_counts, full
