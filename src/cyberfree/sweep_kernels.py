"""Compiled inner loop of the design-space sweep: many region tables over the same starts.

A sensor set's designs differ only in their code → mode table, so one call advances every
table's trajectories from the same seeded starts and records what the scores need: the
cost and final position of every trajectory, the occupancy histogram (for KL) and the
region-to-region transition counts (for the graph entropy) of every table. Arithmetic is
that of :func:`cyberfree.kernels.rollout` step for step, so every number equals the one
:func:`cyberfree.metrics.evaluate` gives for the same design, bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .kernels import BLOCK, _quad, _sign, _step

#: slots per table for transitions that touch a code outside D's regions (open addressing)
OFF_SLOTS = 4096


@njit(cache=True, inline="always")
def _count_off(keys, counts, key):
    """Add one to ``key``'s count in an open-addressing table; False when it is full."""
    cap = keys.shape[0]
    h = key % cap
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
        for lane in range(BLOCK):
            if d2[i, lane] < d2[j, lane]:
                codes[lane] |= 1 << q


@njit(cache=True, parallel=True)
def score_tables(starts, sens, tables, node_of, n_nodes, src, acts, steps, dt, eps, vmax,
                 goal, Q, P1, hbox, gx, gy):
    """Fixed-horizon rollouts of every table in ``tables`` (T, 2^k) from ``starts`` (n, 4).

    ``node_of[code]`` is the FSM node of a code (its region index), or ``n_nodes`` for a code
    that is no region of D (a cell that left D). Transitions between regions are counted on
    an ``n_nodes²`` matrix; one that touches another code is counted under the key
    ``from_code · 2^k + to_code`` in the table's ``off_keys``/``off_counts`` slots
    (``off_full[t]`` is set if they run out). Returns ``cost`` (T, n), ``final`` (T, n, 2)
    positions, ``hist`` (T, gx, gy) occupancy counts of every visited position (starts
    included), ``trans`` (T, n_nodes, n_nodes) and the off-region slots. Tables run in
    parallel; each table's lanes in lockstep blocks, so results do not depend on the thread
    count.
    """
    n = starts.shape[0]
    n_tab = tables.shape[0]
    eps2 = eps * eps
    g0, g1, g2, g3 = goal[0], goal[1], goal[2], goal[3]
    cost = np.empty((n_tab, n))
    final = np.empty((n_tab, n, 2))
    hist = np.zeros((n_tab, gx, gy), np.int64)
    trans = np.zeros((n_tab, n_nodes, n_nodes), np.int64)
    off_keys = np.full((n_tab, OFF_SLOTS), -1, np.int64)
    off_counts = np.zeros((n_tab, OFF_SLOTS), np.int64)
    off_full = np.zeros(n_tab, np.bool_)
    shift = sens.shape[0]
    nblocks = (n + BLOCK - 1) // BLOCK
    for t in prange(n_tab):
        table = tables[t]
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
        prev_code = np.empty(BLOCK, np.int64)
        d2 = np.empty((src.shape[0], BLOCK))
        for b in range(nblocks):
            i0 = b * BLOCK
            m = min(BLOCK, n - i0)
            for lane in range(BLOCK):  # lanes past m copy the first start; never recorded
                s = i0 + lane if lane < m else i0
                xs[lane] = starts[s, 0]
                ys[lane] = starts[s, 1]
                vxs[lane] = starts[s, 2]
                vys[lane] = starts[s, 3]
                Js[lane] = 0.0
            _block_codes(xs, ys, src, sens, eps2, d2, codes)
            for lane in range(m):
                prev[lane] = node_of[codes[lane]]
                prev_code[lane] = codes[lane]
                fx = min(max((xs[lane] - hbox[0]) * hbox[2], 0.0), gx - 1.0)
                fy = min(max((ys[lane] - hbox[1]) * hbox[3], 0.0), gy - 1.0)
                hist[t, int(fx), int(fy)] += 1
            for _ in range(steps):
                for lane in range(BLOCK):  # gather first, so the step below is arithmetic
                    a = table[codes[lane]]
                    tx[lane] = acts[a, 0]
                    ty[lane] = acts[a, 1]
                    tw[lane] = acts[a, 2]
                for lane in range(BLOCK):
                    x = xs[lane]
                    y = ys[lane]
                    dx = tx[lane] - x
                    dy = ty[lane] - y
                    inv = tw[lane] / max(dx * dx + dy * dy, eps2)
                    x, y, vx, vy = _step(x, y, vxs[lane], vys[lane], inv * _sign(dx),
                                         inv * _sign(dy), dt, vmax)
                    xs[lane] = x
                    ys[lane] = y
                    vxs[lane] = vx
                    vys[lane] = vy
                    Js[lane] += dt * _quad(Q, x - g0, y - g1, vx - g2, vy - g3)
                _block_codes(xs, ys, src, sens, eps2, d2, codes)
                for lane in range(m):  # records: scatter updates, real lanes only
                    node = node_of[codes[lane]]
                    if node < n_nodes and prev[lane] < n_nodes:
                        trans[t, prev[lane], node] += 1
                    elif not _count_off(off_keys[t], off_counts[t],
                                        (prev_code[lane] << shift) | codes[lane]):
                        off_full[t] = True
                    prev[lane] = node
                    prev_code[lane] = codes[lane]
                    fx = min(max((xs[lane] - hbox[0]) * hbox[2], 0.0), gx - 1.0)
                    fy = min(max((ys[lane] - hbox[1]) * hbox[3], 0.0), gy - 1.0)
                    hist[t, int(fx), int(fy)] += 1
            for lane in range(m):
                cost[t, i0 + lane] = Js[lane] + _quad(P1, xs[lane] - g0, ys[lane] - g1,
                                                      vxs[lane] - g2, vys[lane] - g3)
                final[t, i0 + lane, 0] = xs[lane]
                final[t, i0 + lane, 1] = ys[lane]
    return cost, final, hist, trans, off_keys, off_counts, off_full
