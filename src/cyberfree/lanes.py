"""The floor every generated kernel stands on (docs/models.md §2): the lockstep block, the
fixed chunks, the counter-based normals and the few lane helpers the loops share.

Trajectories advance in lockstep blocks of ``BLOCK`` lanes over ``N_CHUNKS`` fixed chunks
of blocks; :func:`in_chunks` runs one contiguous range of chunks per thread through a compiled
loop that releases the GIL, so every result is independent of the thread count.
Noise comes from a counter-based generator: the normal pair ``p`` of trajectory ``i`` at step
``k`` is a pure function of (noise seed, i, k, p) (a splitmix64 hash of the counter, then
Box-Muller), so results never depend on the thread count, the block size, how starts are
batched, or which worker runs them (docs/method.md §1.1). The log, sine and cosine are
polynomials (no libm call), so the lane loops vectorise.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from .vmath import sqrt

__all__ = ["BLOCK", "N_CHUNKS", "PAIRS_PER_STEP", "bin_position", "block_codes",
           "block_receptor_noise", "fast_log", "goal_outcome", "in_chunks", "is_diagonal",
           "lane_key", "lookup_rows", "normal_pair", "normals", "rest_diagonal", "seed_key"]

BLOCK = 64  # lanes in lockstep (64 measured fastest: 16, 32, 128 and 256 are 1-20 % slower)
N_CHUNKS = 64  # fixed work partition: results never depend on the thread count
#: normal pairs reserved per (trajectory, step): pair 0 (a model's first two draws), then
#: the receptor noises of up to 32 sources, two per pair
PAIRS_PER_STEP = 17

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_SALT = np.uint64(0xD1B54A32D192ED03)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_ONE = np.uint64(0x3FF0000000000000)  # bits of 1.0
_MANT = np.uint64(0x000FFFFFFFFFFFFF)
_MAGIC = np.uint64(0x4330000000000000)  # bits of 2^52
_LO32 = np.uint64(0xFFFFFFFF)
_LN2 = math.log(2.0)
_SQRT2 = math.sqrt(2.0)
_HALF_PI = math.pi / 2.0


@intrinsic
def _as_double(typingctx, bits):
    """The float64 whose bit pattern is the uint64 ``bits`` (a register move)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.uint64), codegen


@intrinsic
def _as_bits(typingctx, x):
    """The bit pattern of the float64 ``x`` as a uint64."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.uint64(types.float64), codegen


@njit(cache=True, error_model="numpy")
def _mix(z):
    """splitmix64's finaliser: a bijection of uint64 that scrambles every bit."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, error_model="numpy")
def seed_key(seed):
    """The generator's key of a noise seed."""
    return _mix(np.uint64(seed) ^ _SALT)


@njit(cache=True, error_model="numpy")
def lane_key(skey, index):
    """The key of trajectory ``index`` (its global start index)."""
    return _mix(skey + np.uint64(index) * _GOLDEN)


@njit(cache=True, error_model="numpy")
def fast_log(v):
    """Natural log of a positive normal float64 (within 3e-8): exponent from the bits,
    mantissa by the atanh series around 1 (|s| < 0.172, four terms)."""
    b = _as_bits(v)
    m = _as_double((b & _MANT) | _ONE)
    big = np.float64(m > _SQRT2)  # arithmetic, not a branch: the loop vectorises
    m = m * (1.0 - 0.5 * big)
    e = _as_double((b >> np.uint64(52)) | _MAGIC) - (4503599627370496.0 + 1023.0) + big
    s = (m - 1.0) / (m + 1.0)
    s2 = s * s
    p = 2.0 + s2 * (2.0 / 3.0 + s2 * (2.0 / 5.0 + s2 * (2.0 / 7.0)))
    return e * _LN2 + s * p


@njit(cache=True, error_model="numpy")
def normal_pair(key, counter):
    """Two independent standard normals from one 64-bit hash of ``key + counter·φ``:
    32 bits for the radius (|ξ| < 6.7), 2 for the quadrant and 30 for the angle; the
    polynomials keep each ξ within 4e-7 of its exact Box-Muller value."""
    h = _mix(key + counter * _GOLDEN)
    hi = h >> np.uint64(32)
    lo = h & _LO32
    u = (_as_double((hi << np.uint64(20)) | _ONE) - 1.0) + 1.1641532182693481e-10  # (0, 1)
    r = sqrt(-2.0 * fast_log(u))
    f = _as_double(((lo & np.uint64(0x3FFFFFFF)) << np.uint64(22)) | _ONE) - 1.0
    t = (f - 0.5) * _HALF_PI  # [-π/4, π/4)
    t2 = t * t
    # Taylor to t^7 and t^8 on |t| <= π/4: errors below 4e-7 (a normal's relative error)
    sn = t * (1.0 + t2 * (-1.0 / 6.0 + t2 * (1.0 / 120.0 + t2 * (-1.0 / 5040.0))))
    cs = 1.0 + t2 * (-0.5 + t2 * (1.0 / 24.0 + t2 * (-1.0 / 720.0 + t2 * (1.0 / 40320.0))))
    q = lo >> np.uint64(30)  # rotate by q·π/2: swap and signs, by selects (exact)
    swap = (q & np.uint64(1)) == np.uint64(1)
    a = sn if swap else cs
    b = cs if swap else sn
    neg_a = (q == np.uint64(1)) | (q == np.uint64(2))
    neg_b = q >= np.uint64(2)
    return r * (-a if neg_a else a), r * (-b if neg_b else b)


@njit(cache=True, error_model="numpy")
def normals(seed, index, step, pair):
    """The normal pair ``pair`` of trajectory ``index`` at ``step`` (for tests and checks)."""
    key = lane_key(seed_key(seed), index)
    return normal_pair(key, np.uint64(step * PAIRS_PER_STEP + pair))


@njit(cache=True, inline="always")
def block_receptor_noise(ld, nsrc, keys, ctr, s):
    """The receptor noise of a block of lanes (docs/method.md §1.1): readings ``ld`` (rows
    padded to an even count, one column per lane) become ``log ld − s·ξ``, ξ from pairs
    ``ctr + 1, ctr + 2, …``, in vector loops."""
    for u in range(nsrc):
        for lane in range(BLOCK):
            ld[u, lane] = fast_log(ld[u, lane])
    for p in range((nsrc + 1) // 2):  # rows padded to even: no branch in the loop
        c = ctr + np.uint64(p + 1)
        for lane in range(BLOCK):
            z0, z1 = normal_pair(keys[lane], c)
            ld[2 * p, lane] -= s * z0
            ld[2 * p + 1, lane] -= s * z1


@njit(cache=True, inline="always")
def block_codes(ld, sens, out):
    """Region codes of a block from its readings ``ld`` (lower reads stronger;
    docs/method.md §7.1), by selects: the loop vectorises."""
    for lane in range(BLOCK):
        out[lane] = 0
    for q in range(sens.shape[0]):
        i = sens[q, 0]
        j = sens[q, 1]
        bit = np.int64(1) << q
        for lane in range(BLOCK):
            out[lane] |= bit if ld[i, lane] < ld[j, lane] else 0


@njit(cache=True, error_model="numpy")
def goal_outcome(live, done_at, d2, steps, dt, delta2, penalty):
    """Goal mode's (cost, steps taken) of a finished lane at squared goal distance d2: the
    time to the goal, or ``steps·dt + penalty·distance`` when never within δ
    (docs/method.md §8.1)."""
    if not live:
        return done_at * dt, done_at
    if d2 < delta2:
        return steps * dt, steps
    return steps * dt + penalty * np.sqrt(d2), done_at


@njit(cache=True, error_model="numpy")
def bin_position(hist, c, x, y, hbox):
    """Count position (x, y) in chunk c's occupancy histogram over ``hbox`` =
    (x0, y0, gx/(x1-x0), gy/(y1-y0)), positions outside clamped to the edge bins."""
    gx = hist.shape[1]
    gy = hist.shape[2]
    fx = min(max((x - hbox[0]) * hbox[2], 0.0), gx - 1.0)
    fy = min(max((y - hbox[1]) * hbox[3], 0.0), gy - 1.0)
    hist[c, int(fx), int(fy)] += 1


@njit(cache=True)
def is_diagonal(M):
    """Whether the square matrix M has zeros off its diagonal."""
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            if i != j and M[i, j] != 0.0:
                return False
    return True


@njit(cache=True)
def rest_diagonal(Q, goal):
    """Whether Q is diagonal and the goal is at rest (+0) past the position: then a stage
    cost needs neither the products by an off-diagonal zero nor the subtractions of a zero
    goal coordinate (the same sum, bit for bit)."""
    if not is_diagonal(Q):
        return False
    for q in range(2, goal.shape[0]):
        if goal[q] != 0.0 or math.copysign(1.0, goal[q]) < 0.0:
            return False
    return True


@njit(cache=True)
def lookup_rows(nx, ny, grid, prows):
    """Each lookup index's mode and applied row: the modes of ``grid`` (nx, ny) flattened
    as ``i·ny + j`` (a raster's cells, or a region table as one row of codes), and their rows
    of ``prows`` transposed (k, nx·ny), so a lane gathers its row in one step, not two."""
    lact = np.empty(nx * ny, np.int64)
    lrow = np.empty((prows.shape[1], nx * ny))
    for i in range(nx):
        for j in range(ny):
            a = grid[i, j]
            lact[i * ny + j] = a
            for q in range(prows.shape[1]):
                lrow[q, i * ny + j] = prows[a, q]
    return lact, lrow


_POOL: tuple[int, int, ThreadPoolExecutor] | None = None  # (process, size, pool)


def _pool(size: int) -> ThreadPoolExecutor:
    """This process's threads for :func:`in_chunks` (a forked child makes its own; another
    thread count replaces them, the old ones ending when idle)."""
    global _POOL
    if _POOL is None or _POOL[:2] != (os.getpid(), size):
        if _POOL is not None and _POOL[0] == os.getpid():
            _POOL[2].shutdown(wait=False)
        _POOL = (os.getpid(), size, ThreadPoolExecutor(size, thread_name_prefix="cyberfree"))
    return _POOL[2]


def in_chunks(loop: Callable[..., None], total: int, *args: object) -> None:
    """``loop(lo, hi, *args)`` over ``[0, total)`` in numba's thread count of contiguous
    ranges at once, the first in this thread. A generated loop releases the GIL and writes
    only the outputs of its own indices (chunks, tables or states), so the ranges run in
    parallel and no result depends on how many there are. The loop is compiled as it is,
    without a parallel wrapper: numba compiles a ``prange`` wrapper of a long loop about
    as long again (it optimises the loop a second time inside it)."""
    nt = min(numba.get_num_threads(), total)
    if nt <= 1:
        loop(0, total, *args)
        return
    cut = [total * j // nt for j in range(nt + 1)]
    pool = _pool(nt - 1)
    rest = [pool.submit(loop, cut[j], cut[j + 1], *args) for j in range(1, nt)]
    try:
        loop(0, cut[1], *args)
    finally:
        for f in rest:
            f.result()
