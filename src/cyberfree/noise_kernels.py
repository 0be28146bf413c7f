"""Compiled rollouts in the noisy world (docs/method.md §1.1), and their random numbers.

A separate code path from :mod:`cyberfree.kernels`: a noiseless call never comes here, so
its loops and numbers are untouched. Noise comes from a counter-based generator: the normal
pair number ``p`` of trajectory ``i`` at step ``k`` is a pure function of (noise seed, i, k, p)
(a splitmix64 hash of the counter, then Box-Muller), so results never depend on the thread
count, the block size, how starts are batched, or which worker runs them.

Per step k, from state s_k: pair 0 is the diffusion displacement (ξx, ξy) added after the
deterministic step; pairs 1, 2, … are the receptor noises ξ_u of sources 0, 1, … (two
per pair). A comparator (i, j) reads bit 1 when ``c_i·exp(s·ξ_i) > c_j·exp(s·ξ_j)``,
``c = 1/max(r, ε)²``; compared as ``log d²_i − s·ξ_i < log d²_j − s·ξ_j``. The log, sine and
cosine are polynomials here (no libm call), so the lane loops vectorise.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.extending import intrinsic

from .kernels import (
    BASE_REGION,
    BLOCK,
    F_DELTA,
    F_DT,
    F_EPS,
    F_VMAX,
    I_BASE,
    I_GOALMODE,
    I_NHOLD,
    I_OVERRIDE,
    I_STEPS,
    N_CHUNKS,
    _accel,
    _bin,
    _choose,
    _finish_lanes,
    _is_diagonal,
    _lane_step,
    _quad,
    _quad_diag,
    _record_step,
    _retire_arrived,
    _step,
)
from .vmath import sqrt

#: normal pairs reserved per (trajectory, step): diffusion, then ceil(MAX_SOURCES / 2)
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
# noise parameter vector
N_SIGMA, N_SENSOR = range(2)

__all__ = ["PAIRS_PER_STEP", "block_codes", "block_diffuse", "block_logd",
           "block_receptor_noise", "lane_key",
           "normal_pair", "normals", "rollout_noisy", "seed_key"]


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


@njit(cache=True, inline="always")
def _mix(z):
    """splitmix64's finaliser: a bijection of uint64 that scrambles every bit."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, inline="always")
def seed_key(seed):
    """The generator's key of a noise seed."""
    return _mix(np.uint64(seed) ^ _SALT)


@njit(cache=True, inline="always")
def lane_key(skey, index):
    """The key of trajectory ``index`` (its global start index)."""
    return _mix(skey + np.uint64(index) * _GOLDEN)


@njit(cache=True, inline="always")
def _log(v):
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


@njit(cache=True, inline="always")
def normal_pair(key, counter):
    """Two independent standard normals from one 64-bit hash of ``key + counter·φ``:
    32 bits for the radius (|ξ| < 6.7), 2 for the quadrant and 30 for the angle; the
    polynomials keep each ξ within 4e-7 of its exact Box-Muller value."""
    h = _mix(key + counter * _GOLDEN)
    hi = h >> np.uint64(32)
    lo = h & _LO32
    u = (_as_double((hi << np.uint64(20)) | _ONE) - 1.0) + 1.1641532182693481e-10  # (0, 1)
    r = sqrt(-2.0 * _log(u))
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
def receptor_noise(nsrc, key, ctr, s, out):
    """One lane's readings ``out`` (one per source, lower reads stronger) become
    ``log out_u − s·ξ_u``, ξ_u from pairs ``ctr + 1, ctr + 2, …`` (``out`` padded to an
    even length)."""
    for u in range(nsrc):
        out[u] = _log(out[u])
    for p in range((nsrc + 1) // 2):
        z0, z1 = normal_pair(key, ctr + np.uint64(p + 1))
        out[2 * p] -= s * z0
        out[2 * p + 1] -= s * z1


@njit(cache=True, inline="always")
def _noisy_logd(x, y, src, eps2, key, ctr, s, out):
    """One lane: ``log max(r², ε²) − s·ξ_u`` of every source u; with ``s = 0`` the squared
    distances themselves (no draws, no log: the noiseless readings exactly)."""
    nsrc = src.shape[0]
    for u in range(nsrc):
        out[u] = max((x - src[u, 0]) ** 2 + (y - src[u, 1]) ** 2, eps2)
    if s > 0.0:
        receptor_noise(nsrc, key, ctr, s, out)


@njit(cache=True, inline="always")
def code_of(ld, sens):
    """The region code of one lane's readings: bit q where sensor q's first source reads
    lower (stronger) than its second."""
    code = 0
    for q in range(sens.shape[0]):
        if ld[sens[q, 0]] < ld[sens[q, 1]]:
            code |= 1 << q
    return code


@njit(cache=True, inline="always")
def _noisy_lookup(x, y, ipar, raster, rbox, sens, table, src, osens, ocode, oact, eps2,
                  key, ctr, s, ld):
    """:func:`cyberfree.kernels._lookup` with noisy comparator readings."""
    region = ipar[I_BASE] == BASE_REGION
    override = ipar[I_OVERRIDE] != 0
    if region or override:
        _noisy_logd(x, y, src, eps2, key, ctr, s, ld)
    if override and code_of(ld, osens) == ocode:
        return oact
    if region:
        return table[code_of(ld, sens)]
    nx = raster.shape[0]
    ny = raster.shape[1]
    fx = min(max((x - rbox[0]) * rbox[2], 0.0), nx - 1.0)
    fy = min(max((y - rbox[1]) * rbox[3], 0.0), ny - 1.0)
    return raster[int(fx), int(fy)]


@njit(cache=True, inline="always")
def padded_rows(nsrc):
    """Rows of the readings: the sources, padded to an even count (two per normal pair)."""
    return 2 * ((nsrc + 1) // 2)


@njit(cache=True, inline="always")
def block_logd(xs, ys, src, eps2, keys, ctr, s, ld):
    """:func:`_noisy_logd` of a block of lanes in vector loops; ``ld`` has
    ``padded_rows(n_sources)`` rows of BLOCK (the last, padding, is never read)."""
    nsrc = src.shape[0]
    for u in range(nsrc):
        sx = src[u, 0]
        sy = src[u, 1]
        for lane in range(BLOCK):
            ld[u, lane] = max((xs[lane] - sx) ** 2 + (ys[lane] - sy) ** 2, eps2)
    if s > 0.0:
        block_receptor_noise(ld, nsrc, keys, ctr, s)


@njit(cache=True, inline="always")
def block_receptor_noise(ld, nsrc, keys, ctr, s):
    """:func:`receptor_noise` of a block of lanes: readings ``ld`` (rows padded to an even
    count, one column per lane) become ``log ld − s·ξ``, in vector loops."""
    for u in range(nsrc):
        for lane in range(BLOCK):
            ld[u, lane] = _log(ld[u, lane])
    for p in range((nsrc + 1) // 2):  # rows padded to even: no branch in the loop
        c = ctr + np.uint64(p + 1)
        for lane in range(BLOCK):
            z0, z1 = normal_pair(keys[lane], c)
            ld[2 * p, lane] -= s * z0
            ld[2 * p + 1, lane] -= s * z1


@njit(cache=True, inline="always")
def block_codes(ld, sens, out):
    """Codes of a block from :func:`block_logd`'s readings (selects: the loop vectorises)."""
    for lane in range(BLOCK):
        out[lane] = 0
    for q in range(sens.shape[0]):
        i = sens[q, 0]
        j = sens[q, 1]
        bit = np.int64(1) << q
        for lane in range(BLOCK):
            out[lane] |= bit if ld[i, lane] < ld[j, lane] else 0


@njit(cache=True, inline="always")
def block_diffuse(xs, ys, keys, ctr, sigma):
    """Add the step's Brownian displacement σ·(ξx, ξy) to every lane's position."""
    for lane in range(BLOCK):
        z0, z1 = normal_pair(keys[lane], ctr)
        xs[lane] += sigma * z0
        ys[lane] += sigma * z1


@njit(cache=True, inline="always")
def _fixed_noisy_block(xs, ys, vxs, vys, Js, keys, steps, ipar, fpar, npar, raster, rbox,
                       sens, table, src, osens, ocodes, oacts, pacts, goal, Q, ld, cb, co,
                       acc):
    """A full block of lanes for ``steps`` steps under a lookup policy, in the noisy world."""
    dt = fpar[F_DT]
    vmax = fpar[F_VMAX]
    eps2 = fpar[F_EPS] ** 2
    sigma = npar[N_SIGMA]
    s = npar[N_SENSOR]
    g0, g1, g2, g3 = goal[0], goal[1], goal[2], goal[3]
    region = ipar[I_BASE] == BASE_REGION
    override = ipar[I_OVERRIDE] != 0
    diag = _is_diagonal(Q)  # chosen once per block: the same sums bit for bit
    q0, q1, q2, q3 = Q[0, 0], Q[1, 1], Q[2, 2], Q[3, 3]
    tx = np.empty(BLOCK)
    ty = np.empty(BLOCK)
    tw = np.empty(BLOCK)
    zx = np.empty(BLOCK)
    zy = np.empty(BLOCK)
    for k in range(steps):
        ctr = np.uint64(k) * np.uint64(PAIRS_PER_STEP)
        if region or override:
            block_logd(xs, ys, src, eps2, keys, ctr, s, ld)
        if region:
            block_codes(ld, sens, cb)
            for lane in range(BLOCK):
                acc[lane] = table[cb[lane]]
        else:
            nx = raster.shape[0]
            ny = raster.shape[1]
            for lane in range(BLOCK):
                fx = min(max((xs[lane] - rbox[0]) * rbox[2], 0.0), nx - 1.0)
                fy = min(max((ys[lane] - rbox[1]) * rbox[3], 0.0), ny - 1.0)
                acc[lane] = raster[np.uint32(np.int32(fx)), np.uint32(np.int32(fy))]
        if override:
            block_codes(ld, osens, co)
            for lane in range(BLOCK):
                acc[lane] = oacts[lane] if co[lane] == ocodes[lane] else acc[lane]
        for lane in range(BLOCK):
            a = np.uint32(acc[lane])
            tx[lane] = pacts[a, 0]
            ty[lane] = pacts[a, 1]
            tw[lane] = pacts[a, 2]
        if sigma > 0.0:  # the draws in a loop of their own, then step, displacement, cost
            for lane in range(BLOCK):
                zx[lane], zy[lane] = normal_pair(keys[lane], ctr)
        if sigma > 0.0 and diag:  # a diagonal Q: the stage cost without its zero products
            for lane in range(BLOCK):
                x, y, vx, vy = _lane_step(xs[lane], ys[lane], vxs[lane], vys[lane],
                                          tx[lane], ty[lane], tw[lane], dt, vmax, eps2)
                x += sigma * zx[lane]
                y += sigma * zy[lane]
                xs[lane] = x
                ys[lane] = y
                vxs[lane] = vx
                vys[lane] = vy
                Js[lane] += dt * _quad_diag(q0, q1, q2, q3, x - g0, y - g1, vx - g2, vy - g3)
        elif sigma > 0.0:
            for lane in range(BLOCK):
                x, y, vx, vy = _lane_step(xs[lane], ys[lane], vxs[lane], vys[lane],
                                          tx[lane], ty[lane], tw[lane], dt, vmax, eps2)
                x += sigma * zx[lane]
                y += sigma * zy[lane]
                xs[lane] = x
                ys[lane] = y
                vxs[lane] = vx
                vys[lane] = vy
                Js[lane] += dt * _quad(Q, x - g0, y - g1, vx - g2, vy - g3)
        else:
            for lane in range(BLOCK):
                x, y, vx, vy = _lane_step(xs[lane], ys[lane], vxs[lane], vys[lane],
                                          tx[lane], ty[lane], tw[lane], dt, vmax, eps2)
                xs[lane] = x
                ys[lane] = y
                vxs[lane] = vx
                vys[lane] = vy
                Js[lane] += dt * _quad(Q, x - g0, y - g1, vx - g2, vy - g3)


@njit(cache=True, parallel=True, error_model="numpy")
def rollout_noisy(starts, nidx, nseed, npar, ipar, fpar, raster, rbox, sens, table, src,
                  osens, oinside, acts, pacts, cands, hold, goal, Q, P1, hbox, hist, traj,
                  traj_act):
    """:func:`cyberfree.kernels.rollout` in the noisy world (same arguments and results).

    ``nidx`` (n,): the index trajectory i draws its noise as (its global start index);
    ``nseed`` the noise seed; ``npar`` = (σ = sqrt(2·D·dt), s); ``pacts`` the actuators as
    the world applies them (broken ones with weight 0) while the policy and any MPC
    prediction use ``acts``. Lookup policies read noisy sensors; MPC controllers read the
    state (sensor noise does not reach them). Diffusion moves every trajectory.
    """
    n = starts.shape[0]
    steps = ipar[I_STEPS]
    goalmode = ipar[I_GOALMODE] != 0
    nhold = ipar[I_NHOLD]
    dt = fpar[F_DT]
    vmax = fpar[F_VMAX]
    eps2 = fpar[F_EPS] ** 2
    delta2 = fpar[F_DELTA] ** 2
    sigma = npar[N_SIGMA]
    s = npar[N_SENSOR]
    do_hist = hist.shape[0] > 0
    do_traj = traj.shape[0] > 0
    cost = np.zeros(n)
    final = np.empty((n, 4))
    taken = np.zeros(n, np.int64)
    per_traj = ipar[I_OVERRIDE] != 0
    lookup = ipar[I_BASE] <= BASE_REGION
    fast = (not do_hist and not do_traj and lookup and nhold == 0 and not goalmode)
    skey = seed_key(nseed)
    nblocks = (n + BLOCK - 1) // BLOCK
    for c in prange(N_CHUNKS):
        xs = np.empty(BLOCK)
        ys = np.empty(BLOCK)
        vxs = np.empty(BLOCK)
        vys = np.empty(BLOCK)
        Js = np.empty(BLOCK)
        keys = np.empty(BLOCK, np.uint64)
        acc = np.empty(BLOCK, np.int64)
        live = np.empty(BLOCK, np.bool_)
        done_at = np.empty(BLOCK, np.int64)
        scratch_s = np.empty(4)
        scratch_d = np.empty(cands.shape[0])
        scratch_c = np.empty((5, cands.shape[0]))
        cand_xyw = np.empty((3, cands.shape[0]))
        for q in range(cands.shape[0]):
            for r in range(3):
                cand_xyw[r, q] = acts[cands[q], r]
        ocodes = np.full(BLOCK, -1, np.int64)
        oacts = np.full(BLOCK, -1, np.int64)
        ld = np.zeros((padded_rows(src.shape[0]), BLOCK))
        ld1 = np.zeros(padded_rows(src.shape[0]))
        cb = np.empty(BLOCK, np.int64)
        co = np.empty(BLOCK, np.int64)
        for b in range((c * nblocks) // N_CHUNKS, ((c + 1) * nblocks) // N_CHUNKS):
            i0 = b * BLOCK
            m = min(BLOCK, n - i0)
            for lane in range(BLOCK):  # lanes past m copy the first start; dropped below
                s0 = i0 + lane if lane < m else i0
                xs[lane] = starts[s0, 0]
                ys[lane] = starts[s0, 1]
                vxs[lane] = starts[s0, 2]
                vys[lane] = starts[s0, 3]
                Js[lane] = 0.0
                live[lane] = True
                done_at[lane] = steps
                keys[lane] = lane_key(skey, nidx[s0])
                if per_traj:
                    ocodes[lane] = oinside[s0, 0]
                    oacts[lane] = oinside[s0, 1]
            if do_traj:
                for lane in range(m):
                    for q in range(4):
                        traj[i0 + lane, 0, q] = starts[i0 + lane, q]
            if do_hist:
                for lane in range(m):
                    _bin(hist, c, xs[lane], ys[lane], hbox)
            if fast:
                _fixed_noisy_block(xs, ys, vxs, vys, Js, keys, steps, ipar, fpar, npar,
                                   raster, rbox, sens, table, src, osens, ocodes, oacts,
                                   pacts, goal, Q, ld, cb, co, acc)
            nlive = m
            for k in range(0 if fast else steps):
                ctr = np.uint64(k) * np.uint64(PAIRS_PER_STEP)
                if goalmode:
                    nlive -= _retire_arrived(xs, ys, live, done_at, m, k, goal, delta2)
                    if nlive == 0:
                        break
                for lane in range(m):
                    if not live[lane]:
                        continue
                    h = hold[i0 + lane]
                    if k < nhold and h >= 0:
                        acc[lane] = h
                    elif lookup:
                        acc[lane] = _noisy_lookup(xs[lane], ys[lane], ipar, raster, rbox,
                                                  sens, table, src, osens, ocodes[lane],
                                                  oacts[lane], eps2, keys[lane], ctr, s, ld1)
                    else:  # ideal controllers read the state: no sensor noise
                        acc[lane] = _choose(xs[lane], ys[lane], vxs[lane], vys[lane], ipar,
                                            fpar, raster, rbox, sens, table, src, osens,
                                            ocodes[lane], oacts[lane], acts, cands,
                                            cand_xyw, goal, Q, P1, scratch_s, scratch_d,
                                            scratch_c)
                for lane in range(m):
                    if live[lane]:
                        ax, ay = _accel(xs[lane], ys[lane], pacts, acc[lane], eps2)
                        xs[lane], ys[lane], vxs[lane], vys[lane] = _step(
                            xs[lane], ys[lane], vxs[lane], vys[lane], ax, ay, dt, vmax)
                        if sigma > 0.0:
                            z0, z1 = normal_pair(keys[lane], ctr)
                            xs[lane] += sigma * z0
                            ys[lane] += sigma * z1
                        Js[lane] += dt * _quad(Q, xs[lane] - goal[0], ys[lane] - goal[1],
                                               vxs[lane] - goal[2], vys[lane] - goal[3])
                _record_step(traj, traj_act, hist, c, hbox, i0, m, k, xs, ys, vxs, vys, acc,
                             live, do_traj, do_hist)
            _finish_lanes(cost, final, taken, i0, m, xs, ys, vxs, vys, Js, live, done_at,
                          goalmode, steps, fpar, goal, P1)
    return cost, final, taken
