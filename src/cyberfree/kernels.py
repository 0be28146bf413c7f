"""Compiled inner loops (numba): batched rollouts and mode insertion gradients.

Nothing here knows about Python objects. A policy reaches the kernels as plain arrays with
an integer tag (see :mod:`cyberfree.simulate`); the common shapes (a raster, a region table,
goal mode) take loops of their own, the rest the general loop. Trajectories advance in
lockstep blocks of ``BLOCK`` lanes; ``prange`` runs over a fixed number of chunks of
blocks, so every result is independent of the thread count. These are the paper cell's
hand-tuned loops; every other cell runs through :mod:`cyberfree.models.generate`.

Conventions (paper Sec. III; docs/method.md §1): state ``(x, y, vx, vy)``; an *actuator* is
a row ``(x, y, w)`` of ``acts``: attraction ``w · (sign(x_s − x), sign(y_s − y)) / max(r, ε)²``
towards ``(x, y)``; ``w = 0`` is σ0 (no actuation). Semi-implicit Euler:
``v ← clip(v + dt·a)``, ``p ← p + dt·v``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

BLOCK = 64  # lanes in lockstep (64 measured fastest: 16, 32, 128 and 256 are 1-20 % slower)
N_CHUNKS = 64  # fixed work partition: results never depend on the thread count

# Policy tags (``ipar[I_BASE]``)
BASE_RASTER = 0  # cell of a raster over the workspace -> actuator
BASE_REGION = 1  # sensor code -> actuator
BASE_MPC = 2  # exhaustive MPC over candidate actuators held for the horizon
BASE_MPC_MIG = 3  # SAC-style: most negative mode insertion gradient against the nominal
BASE_MEMORY = 4  # (sensor code, memory state) -> (actuator, next memory state)

# Indices into the integer parameter vector ``ipar``
I_STEPS, I_H, I_BASE, I_OVERRIDE, I_NHOLD, I_GOALMODE, I_NOMINAL, I_TERMINAL_ADJ = range(8)
N_IPAR = 8
# Indices into the float parameter vector ``fpar``
F_DT, F_EPS, F_VMAX, F_DELTA, F_PENALTY = range(5)
N_FPAR = 5


@njit(cache=True, inline="always")
def _sign(v):
    return (v > 0.0) - (v < 0.0)


@njit(cache=True, inline="always")
def _fsign(v):
    """:func:`_sign` as a float: the same -1.0, 0.0 or 1.0, from two compare-and-masks, with
    no integer round trip (which costs the vectorised loop two packs and a convert)."""
    return (1.0 if v > 0.0 else 0.0) - (1.0 if v < 0.0 else 0.0)


@njit(cache=True, inline="always")
def _code(x, y, sens, src, eps2):
    """Sensor code at (x, y): bit k is 1 when comparator k's i is nearer (docs/method.md §7.1)."""
    code = 0
    for k in range(sens.shape[0]):
        i = sens[k, 0]
        j = sens[k, 1]
        di = max((x - src[i, 0]) ** 2 + (y - src[i, 1]) ** 2, eps2)
        dj = max((x - src[j, 0]) ** 2 + (y - src[j, 1]) ** 2, eps2)
        if di < dj:
            code |= 1 << k
    return code


@njit(cache=True, inline="always")
def _override(x, y, ipar, src, osens, ocode, oact, eps2):
    """Actuator forced by a region override at (x, y), or -1 (Algorithm 2's inner policy).

    With ``ipar[I_OVERRIDE] != 0`` each trajectory carries its own (code, actuator): the
    actuator applies while the region code under ``osens`` equals the code.
    """
    if ipar[I_OVERRIDE] == 0:
        return -1
    return oact if _code(x, y, osens, src, eps2) == ocode else -1


@njit(cache=True, inline="always")
def _lookup(x, y, ipar, raster, rbox, sens, table, src, osens, ocode, oact, eps2):
    """Actuator index of a lookup policy (raster or region), after any region override."""
    a = _override(x, y, ipar, src, osens, ocode, oact, eps2)
    if a >= 0:
        return a
    if ipar[I_BASE] == BASE_REGION:
        return table[_code(x, y, sens, src, eps2)]
    nx = raster.shape[0]
    ny = raster.shape[1]
    fx = min(max((x - rbox[0]) * rbox[2], 0.0), nx - 1.0)
    fy = min(max((y - rbox[1]) * rbox[3], 0.0), ny - 1.0)
    return raster[int(fx), int(fy)]


@njit(cache=True, inline="always")
def _accel(x, y, acts, a, eps2):
    dx = acts[a, 0] - x
    dy = acts[a, 1] - y
    inv = acts[a, 2] / max(dx * dx + dy * dy, eps2)
    return inv * _sign(dx), inv * _sign(dy)


@njit(cache=True, inline="always")
def _quad(M, e0, e1, e2, e3):
    return (e0 * (M[0, 0] * e0 + M[0, 1] * e1 + M[0, 2] * e2 + M[0, 3] * e3)
            + e1 * (M[1, 0] * e0 + M[1, 1] * e1 + M[1, 2] * e2 + M[1, 3] * e3)
            + e2 * (M[2, 0] * e0 + M[2, 1] * e1 + M[2, 2] * e2 + M[2, 3] * e3)
            + e3 * (M[3, 0] * e0 + M[3, 1] * e1 + M[3, 2] * e2 + M[3, 3] * e3))


@njit(cache=True, inline="always")
def _quad_diag(q0, q1, q2, q3, e0, e1, e2, e3):
    """:func:`_quad` of a diagonal matrix: the same products in the same order, without the
    12 that multiply a zero (for finite e they add only zeros, so the sum is bit-identical)."""
    return e0 * (q0 * e0) + e1 * (q1 * e1) + e2 * (q2 * e2) + e3 * (q3 * e3)


@njit(cache=True)
def _is_diagonal(M):
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            if i != j and M[i, j] != 0.0:
                return False
    return True


@njit(cache=True, inline="always")
def _step(x, y, vx, vy, ax, ay, dt, vmax):
    vx = min(max(vx + dt * ax, -vmax), vmax)
    vy = min(max(vy + dt * ay, -vmax), vmax)
    return x + dt * vx, y + dt * vy, vx, vy


@njit(cache=True, inline="always")
def _bin(hist, c, x, y, hbox):
    gx = hist.shape[1]
    gy = hist.shape[2]
    fx = min(max((x - hbox[0]) * hbox[2], 0.0), gx - 1.0)
    fy = min(max((y - hbox[1]) * hbox[3], 0.0), gy - 1.0)
    hist[c, int(fx), int(fy)] += 1


@njit(cache=True)
def _mig(s0, ipar, fpar, raster, rbox, sens, table, src, osens, acts, modes,
         goal, Q, P1, nominal_fixed, out):
    """Mode insertion gradient d_i(s0) for every actuator in ``modes`` (paper Eq. 8-9).

    The nominal is the lookup policy (or the fixed actuator ``nominal_fixed`` when >= 0),
    simulated for H steps; the adjoint is the exact discrete adjoint of the integrator, so
    d_i is the derivative of the simulated horizon cost with respect to the duration of
    mode i inserted at the start. ``ipar[I_TERMINAL_ADJ]`` selects ρ(T) = ∂m/∂x over 0.
    """
    H = ipar[I_H]
    dt = fpar[F_DT]
    vmax = fpar[F_VMAX]
    eps2 = fpar[F_EPS] ** 2
    xs = np.empty((H + 1, 4))
    aa = np.empty(H, np.int64)
    xs[0, 0] = s0[0]
    xs[0, 1] = s0[1]
    xs[0, 2] = s0[2]
    xs[0, 3] = s0[3]
    for k in range(H):
        x, y, vx, vy = xs[k, 0], xs[k, 1], xs[k, 2], xs[k, 3]
        if nominal_fixed >= 0:
            a = nominal_fixed
        else:
            a = _lookup(x, y, ipar, raster, rbox, sens, table, src, osens, -1, -1,
                        eps2)
        aa[k] = a
        ax, ay = _accel(x, y, acts, a, eps2)
        xs[k + 1, 0], xs[k + 1, 1], xs[k + 1, 2], xs[k + 1, 3] = _step(
            x, y, vx, vy, ax, ay, dt, vmax)
    Qs = Q + Q.T
    Ps = P1 + P1.T
    # λ = ∂J/∂s_H
    e = xs[H] - goal
    lam = dt * (Qs @ e)
    if ipar[I_TERMINAL_ADJ] != 0:
        lam += Ps @ e
    gu0 = 0.0
    gu1 = 0.0
    for k in range(H - 1, -1, -1):
        # s_{k+1} from s_k: u = v_k + dt a(p_k); v' = clip(u); p' = p_k + dt v'
        gvx = lam[2] + dt * lam[0]
        gvy = lam[3] + dt * lam[1]
        gu0 = gvx if abs(xs[k + 1, 2]) < vmax else 0.0
        gu1 = gvy if abs(xs[k + 1, 3]) < vmax else 0.0
        if k == 0:
            break
        x, y = xs[k, 0], xs[k, 1]
        a = aa[k]
        # ∂a/∂p of w·sign(d)/max(r², ε²): sign terms have zero derivative; 1/r² does not
        dx = acts[a, 0] - x
        dy = acts[a, 1] - y
        r2 = dx * dx + dy * dy
        dpx = 0.0
        dpy = 0.0
        if r2 > eps2 and acts[a, 2] != 0.0:
            c = 2.0 * acts[a, 2] / (r2 * r2)  # ∂(w/r²)/∂x = 2w·dx/r⁴ (dx = xs − x)
            g = _sign(dx) * gu0 + _sign(dy) * gu1
            dpx = c * dx * g
            dpy = c * dy * g
        ek = xs[k] - goal
        gl = dt * (Qs @ ek)
        nl0 = lam[0] + dt * dpx + gl[0]
        nl1 = lam[1] + dt * dpy + gl[1]
        lam[2] = gu0 + gl[2]
        lam[3] = gu1 + gl[3]
        lam[0] = nl0
        lam[1] = nl1
    a0 = aa[0]
    bx, by = _accel(s0[0], s0[1], acts, a0, eps2)
    for m in range(modes.shape[0]):
        mx, my = _accel(s0[0], s0[1], acts, modes[m], eps2)
        out[m] = gu0 * (mx - bx) + gu1 * (my - by)


@njit(cache=True, parallel=True)
def mig_batch(states, ipar, fpar, raster, rbox, sens, table, src, osens, acts, modes,
              goal, Q, P1, nominal_fixed):
    """Mode insertion gradients for many states at once, shape (n, len(modes))."""
    n = states.shape[0]
    out = np.empty((n, modes.shape[0]))
    for i in prange(n):
        _mig(states[i], ipar, fpar, raster, rbox, sens, table, src, osens, acts, modes,
             goal, Q, P1, nominal_fixed, out[i])
    return out


@njit(cache=True)
def _mpc_choose(x, y, vx, vy, H, fpar, cand_xyw, cands, goal, Q, P1, scratch_c):
    """Exhaustive MPC (docs/method.md §2): the candidate whose hold for H steps costs least.

    All candidates advance together (structure of arrays, candidate loop innermost) so the
    compiler vectorises across them; ties go to the first candidate.
    """
    dt = fpar[F_DT]
    vmax = fpar[F_VMAX]
    eps2 = fpar[F_EPS] ** 2
    nc = cands.shape[0]
    px = scratch_c[0]
    py = scratch_c[1]
    qx = scratch_c[2]
    qy = scratch_c[3]
    J = scratch_c[4]
    cx = cand_xyw[0]
    cy = cand_xyw[1]
    cw = cand_xyw[2]
    for c in range(nc):
        px[c] = x
        py[c] = y
        qx[c] = vx
        qy[c] = vy
        J[c] = 0.0
    for _ in range(H):
        for c in range(nc):
            dx = cx[c] - px[c]
            dy = cy[c] - py[c]
            inv = cw[c] / max(dx * dx + dy * dy, eps2)
            nvx = min(max(qx[c] + dt * inv * _sign(dx), -vmax), vmax)
            nvy = min(max(qy[c] + dt * inv * _sign(dy), -vmax), vmax)
            npx = px[c] + dt * nvx
            npy = py[c] + dt * nvy
            px[c] = npx
            py[c] = npy
            qx[c] = nvx
            qy[c] = nvy
            J[c] += dt * _quad(Q, npx - goal[0], npy - goal[1], nvx - goal[2], nvy - goal[3])
    best = np.inf
    besta = cands[0]
    for c in range(nc):
        Jc = J[c] + _quad(P1, px[c] - goal[0], py[c] - goal[1], qx[c] - goal[2],
                          qy[c] - goal[3])
        if Jc < best:
            best = Jc
            besta = cands[c]
    return besta


@njit(cache=True)
def _choose(x, y, vx, vy, ipar, fpar, raster, rbox, sens, table, src, osens, ocode,
            oact, acts, cands, cand_xyw, goal, Q, P1, scratch_s, scratch_d, scratch_c):
    """Actuator the policy applies at a state: lookup, or MPC over ``cands``."""
    eps2 = fpar[F_EPS] ** 2
    base = ipar[I_BASE]
    if base <= BASE_REGION:
        return _lookup(x, y, ipar, raster, rbox, sens, table, src, osens, ocode, oact,
                       eps2)
    a = _override(x, y, ipar, src, osens, ocode, oact, eps2)
    if a >= 0:
        return a
    if base == BASE_MPC:
        return _mpc_choose(x, y, vx, vy, ipar[I_H], fpar, cand_xyw, cands, goal, Q, P1,
                           scratch_c)
    # SAC-style: most negative MIG relative to the nominal actuator, else the nominal
    scratch_s[0] = x
    scratch_s[1] = y
    scratch_s[2] = vx
    scratch_s[3] = vy
    _mig(scratch_s, ipar, fpar, raster, rbox, sens, table, src, osens, acts, cands,
         goal, Q, P1, ipar[I_NOMINAL], scratch_d)
    besta = ipar[I_NOMINAL]
    best = 0.0
    for c in range(cands.shape[0]):
        if scratch_d[c] < best:
            best = scratch_d[c]
            besta = cands[c]
    return besta


@njit(cache=True, inline="always")
def _codes_from(d2, sens, n, out):
    """Region codes of n lanes from their squared source distances ``d2`` (docs/method.md §7.1)."""
    for lane in range(n):
        out[lane] = 0
    for q in range(sens.shape[0]):
        i = sens[q, 0]
        j = sens[q, 1]
        bit = 1 << q
        for lane in range(n):  # a select, not a branch: the loop vectorises
            out[lane] |= bit if d2[i, lane] < d2[j, lane] else 0


@njit(cache=True, inline="always")
def _block_actuators(xs, ys, n, ipar, raster, rbox, sens, table, src, osens, ocodes,
                     oacts, eps2, d2, cb, co, acc, same):
    """Actuator of each of n lanes under a lookup policy, computed a block at a time.

    Same result as :func:`_lookup` lane by lane, but the squared distance to every source is
    computed once per lane and shared by all comparators (and by base and override codes),
    in loops over lanes the compiler vectorises.
    """
    override = ipar[I_OVERRIDE]
    region = ipar[I_BASE] == BASE_REGION
    if region or override != 0:
        for u in range(src.shape[0]):
            sx = src[u, 0]
            sy = src[u, 1]
            for lane in range(n):
                d2[u, lane] = max((xs[lane] - sx) ** 2 + (ys[lane] - sy) ** 2, eps2)
    if region:
        _codes_from(d2, sens, n, cb)
        for lane in range(n):
            acc[lane] = table[cb[lane]]
    else:
        nx = raster.shape[0]
        ny = raster.shape[1]
        for lane in range(n):  # int32 cells (a vector convert) and unsigned indices
            fx = min(max((xs[lane] - rbox[0]) * rbox[2], 0.0), nx - 1.0)
            fy = min(max((ys[lane] - rbox[1]) * rbox[3], 0.0), ny - 1.0)
            acc[lane] = raster[np.uint32(np.int32(fx)), np.uint32(np.int32(fy))]
    if override != 0:
        if same:  # the override reads the same sensors as the policy: same codes
            for lane in range(n):
                co[lane] = cb[lane]
        else:
            _codes_from(d2, osens, n, co)
        for lane in range(n):
            acc[lane] = oacts[lane] if co[lane] == ocodes[lane] else acc[lane]


@njit(cache=True, inline="always")
def _block_step(xs, ys, vxs, vys, Js, acc, acts, tx, ty, tw, dt, vmax, eps2, Q, goal):
    """One step of a full block of lanes towards their actuators ``acc``, stage cost added.

    The actuator rows are gathered first, so the step loop is pure arithmetic the compiler
    vectorises; σ0 (w = 0) gives ±0 acceleration, no branch.
    """
    g0, g1, g2, g3 = goal[0], goal[1], goal[2], goal[3]
    for lane in range(BLOCK):
        tx[lane] = acts[acc[lane], 0]
        ty[lane] = acts[acc[lane], 1]
        tw[lane] = acts[acc[lane], 2]
    for lane in range(BLOCK):
        x = xs[lane]
        y = ys[lane]
        dx = tx[lane] - x
        dy = ty[lane] - y
        inv = tw[lane] / max(dx * dx + dy * dy, eps2)
        x, y, vx, vy = _step(x, y, vxs[lane], vys[lane], inv * _fsign(dx), inv * _fsign(dy),
                             dt, vmax)
        xs[lane] = x
        ys[lane] = y
        vxs[lane] = vx
        vys[lane] = vy
        Js[lane] += dt * _quad(Q, x - g0, y - g1, vx - g2, vy - g3)


@njit(cache=True, inline="always")
def _load_block(starts, i0, m, xs, ys, vxs, vys, Js):
    """Lanes of the block at ``i0`` from ``starts``; lanes past ``m`` copy the first start
    (their results are dropped), so every loop runs the full block."""
    for lane in range(BLOCK):
        s = i0 + lane if lane < m else i0
        xs[lane] = starts[s, 0]
        ys[lane] = starts[s, 1]
        vxs[lane] = starts[s, 2]
        vys[lane] = starts[s, 3]
        Js[lane] = 0.0


@njit(cache=True, inline="always")
def _fixed_lookup_block(xs, ys, vxs, vys, Js, steps, ipar, fpar, raster, rbox, sens, table,
                        src, osens, ocodes, oacts, acts, goal, Q, dsrc, cb, co, acc,
                        same):
    """Advance one full block of lanes for ``steps`` steps under a lookup policy."""
    dt = fpar[F_DT]
    vmax = fpar[F_VMAX]
    eps2 = fpar[F_EPS] ** 2
    tx = np.empty(BLOCK)
    ty = np.empty(BLOCK)
    tw = np.empty(BLOCK)
    for _ in range(steps):
        _block_actuators(xs, ys, BLOCK, ipar, raster, rbox, sens, table, src, osens,
                         ocodes, oacts, eps2, dsrc, cb, co, acc, same)
        _block_step(xs, ys, vxs, vys, Js, acc, acts, tx, ty, tw, dt, vmax, eps2, Q, goal)


@njit(cache=True)
def _raster_cells(raster, acts):
    """The raster's actuator rows per cell, flattened (cell ``i·ny + j``): one gather per
    lane and coordinate instead of two (cell → actuator → row)."""
    nx = raster.shape[0]
    ny = raster.shape[1]
    cx = np.empty(nx * ny)
    cy = np.empty(nx * ny)
    cw = np.empty(nx * ny)
    for i in range(nx):
        for j in range(ny):
            a = raster[i, j]
            cx[i * ny + j] = acts[a, 0]
            cy[i * ny + j] = acts[a, 1]
            cw[i * ny + j] = acts[a, 2]
    return cx, cy, cw


@njit(cache=True, inline="always")
def _raster_cell_index(xs, ys, cell, ny, rbox, nxm1, nym1):
    """Flat raster cell of every lane, as :func:`_lookup` clamps it, in one vector loop
    (int32: AVX2 converts doubles to int32 four at a time, but not to int64)."""
    for lane in range(BLOCK):
        fx = min(max((xs[lane] - rbox[0]) * rbox[2], 0.0), nxm1)
        fy = min(max((ys[lane] - rbox[1]) * rbox[3], 0.0), nym1)
        cell[lane] = np.int32(fx) * ny + np.int32(fy)


@njit(cache=True, inline="always")
def _lane_step(x, y, vx, vy, tx, ty, tw, dt, vmax, eps2):
    """One step of one lane towards actuator row (tx, ty, tw): the arithmetic of
    :func:`_accel` then :func:`_step`. σ0 (w = 0) gives ±0 acceleration: no branch."""
    dx = tx - x
    dy = ty - y
    inv = tw / max(dx * dx + dy * dy, eps2)
    return _step(x, y, vx, vy, inv * _fsign(dx), inv * _fsign(dy), dt, vmax)


@njit(cache=True, inline="always")
def _raster_block(xs, ys, vxs, vys, Js, steps, cx, cy, cw, ny, rbox, nxm1, nym1, fpar, goal,
                  Q, diag, cell):
    """Advance one full block of lanes for ``steps`` steps under a raster policy (the same
    numbers as :func:`_fixed_lookup_block`).

    Per step, two loops the compiler vectorises (4 lanes per AVX2 instruction): the cells
    of all lanes, then gather and arithmetic together. The state stays in the block's
    L1-resident arrays. ``diag`` (a diagonal Q, goal at rest) selects a loop whose stage
    cost skips the products by zero, once per block rather than per step.
    """
    dt = fpar[F_DT]
    vmax = fpar[F_VMAX]
    eps2 = fpar[F_EPS] ** 2
    g0, g1, g2, g3 = goal[0], goal[1], goal[2], goal[3]
    q0, q1, q2, q3 = Q[0, 0], Q[1, 1], Q[2, 2], Q[3, 3]
    if diag:
        for _ in range(steps):
            _raster_cell_index(xs, ys, cell, ny, rbox, nxm1, nym1)
            for lane in range(BLOCK):
                c = np.uint32(cell[lane])  # unsigned: no negative-index wraparound code
                x, y, vx, vy = _lane_step(xs[lane], ys[lane], vxs[lane], vys[lane], cx[c],
                                          cy[c], cw[c], dt, vmax, eps2)
                xs[lane] = x
                ys[lane] = y
                vxs[lane] = vx
                vys[lane] = vy
                # goal at rest (+0): v - 0 is v bit for bit, so the subtraction goes too
                Js[lane] += dt * _quad_diag(q0, q1, q2, q3, x - g0, y - g1, vx, vy)
    else:
        for _ in range(steps):
            _raster_cell_index(xs, ys, cell, ny, rbox, nxm1, nym1)
            for lane in range(BLOCK):
                c = np.uint32(cell[lane])
                x, y, vx, vy = _lane_step(xs[lane], ys[lane], vxs[lane], vys[lane], cx[c],
                                          cy[c], cw[c], dt, vmax, eps2)
                xs[lane] = x
                ys[lane] = y
                vxs[lane] = vx
                vys[lane] = vy
                Js[lane] += dt * _quad(Q, x - g0, y - g1, vx - g2, vy - g3)


@njit(cache=True, inline="always")
def _retire_arrived(xs, ys, live, done_at, m, k, goal, delta2):
    """Mark live lanes within δ of the goal as done at step k; return how many arrived."""
    arrived = 0
    for lane in range(m):  # selects, not branches: the loop vectorises
        now = live[lane] and (xs[lane] - goal[0]) ** 2 + (ys[lane] - goal[1]) ** 2 < delta2
        live[lane] = live[lane] and not now
        done_at[lane] = k if now else done_at[lane]
        arrived += 1 if now else 0
    return arrived


@njit(cache=True, inline="always")
def _goal_lookup_block(xs, ys, vxs, vys, live, done_at, m, steps, ipar, fpar, raster, rbox,
                       sens, table, src, osens, ocodes, oacts, acts, goal, dsrc, cb, co,
                       acc, same):
    """Goal mode (paper Alg. 2) under a lookup policy: advance lanes until within δ of the goal."""
    dt = fpar[F_DT]
    vmax = fpar[F_VMAX]
    eps2 = fpar[F_EPS] ** 2
    delta2 = fpar[F_DELTA] ** 2
    tx = np.empty(BLOCK)
    ty = np.empty(BLOCK)
    tw = np.empty(BLOCK)
    nlive = m
    for k in range(steps):
        nlive -= _retire_arrived(xs, ys, live, done_at, m, k, goal, delta2)
        if nlive == 0:
            return
        _block_actuators(xs, ys, m, ipar, raster, rbox, sens, table, src, osens,
                         ocodes, oacts, eps2, dsrc, cb, co, acc, same)
        for lane in range(m):  # gather first, so the step below is pure arithmetic
            a = np.uint32(acc[lane])  # unsigned: no negative-index wraparound code
            tx[lane] = acts[a, 0]
            ty[lane] = acts[a, 1]
            tw[lane] = acts[a, 2]
        for lane in range(m):  # every lane steps; arrived ones keep their state (a select)
            x, y, vx, vy = _lane_step(xs[lane], ys[lane], vxs[lane], vys[lane], tx[lane],
                                      ty[lane], tw[lane], dt, vmax, eps2)
            keep = not live[lane]
            xs[lane] = xs[lane] if keep else x
            ys[lane] = ys[lane] if keep else y
            vxs[lane] = vxs[lane] if keep else vx
            vys[lane] = vys[lane] if keep else vy


@njit(cache=True, parallel=True)
def _rollout_raster(starts, steps, fpar, raster, rbox, acts, goal, Q, P1):
    """:func:`rollout`'s common case, fixed horizon under a raster with nothing recorded:
    the same numbers through :func:`_raster_block` (same chunks, blocks and padding)."""
    n = starts.shape[0]
    cx, cy, cw = _raster_cells(raster, acts)
    # chosen once per call: a diagonal Q and a goal at rest (+0 velocities), the usual cell
    diag = (_is_diagonal(Q) and goal[2] == 0.0 and goal[3] == 0.0
            and math.copysign(1.0, goal[2]) > 0.0 and math.copysign(1.0, goal[3]) > 0.0)
    ny = np.int32(raster.shape[1])
    nxm1 = raster.shape[0] - 1.0
    nym1 = raster.shape[1] - 1.0
    cost = np.empty(n)
    final = np.empty((n, 4))
    taken = np.full(n, steps, np.int64)
    nblocks = (n + BLOCK - 1) // BLOCK
    for c in prange(N_CHUNKS):
        xs = np.empty(BLOCK)
        ys = np.empty(BLOCK)
        vxs = np.empty(BLOCK)
        vys = np.empty(BLOCK)
        Js = np.empty(BLOCK)
        cell = np.empty(BLOCK, np.int32)
        for b in range((c * nblocks) // N_CHUNKS, ((c + 1) * nblocks) // N_CHUNKS):
            i0 = b * BLOCK
            m = min(BLOCK, n - i0)
            _load_block(starts, i0, m, xs, ys, vxs, vys, Js)
            _raster_block(xs, ys, vxs, vys, Js, steps, cx, cy, cw, ny, rbox, nxm1, nym1, fpar,
                          goal, Q, diag, cell)
            for lane in range(m):
                i = i0 + lane
                final[i, 0] = xs[lane]
                final[i, 1] = ys[lane]
                final[i, 2] = vxs[lane]
                final[i, 3] = vys[lane]
                cost[i] = Js[lane] + _quad(P1, xs[lane] - goal[0], ys[lane] - goal[1],
                                           vxs[lane] - goal[2], vys[lane] - goal[3])
    return cost, final, taken


@njit(cache=True, inline="always")
def _record_step(traj, traj_act, hist, c, hbox, i0, m, k, xs, ys, vxs, vys, acc, live,
                 do_traj, do_hist):
    """What a recording rollout keeps of step k: states and actuators, occupancy counts."""
    if do_traj:
        for lane in range(m):
            traj[i0 + lane, k + 1, 0] = xs[lane]
            traj[i0 + lane, k + 1, 1] = ys[lane]
            traj[i0 + lane, k + 1, 2] = vxs[lane]
            traj[i0 + lane, k + 1, 3] = vys[lane]
            traj_act[i0 + lane, k] = acc[lane]
    if do_hist:
        for lane in range(m):
            if live[lane]:
                _bin(hist, c, xs[lane], ys[lane], hbox)


@njit(cache=True, inline="always")
def goal_outcome(live, done_at, d2, steps, dt, delta2, penalty):
    """Goal mode's (cost, steps taken) of a finished lane at squared goal distance d2: the
    time to the goal, or ``steps·dt + penalty·distance`` when never within δ
    (docs/method.md §8.1)."""
    if not live:
        return done_at * dt, done_at
    if d2 < delta2:
        return steps * dt, steps
    return steps * dt + penalty * np.sqrt(d2), done_at


@njit(cache=True, inline="always")
def _finish_lanes(cost, final, taken, i0, m, xs, ys, vxs, vys, Js, live, done_at, goalmode,
                  steps, fpar, goal, P1):
    """Final states, costs and steps taken of a block's m lanes: episode cost with the
    terminal term, or in goal mode the time to the goal (docs/method.md §8.1)."""
    dt = fpar[F_DT]
    delta2 = fpar[F_DELTA] ** 2
    for lane in range(m):
        i = i0 + lane
        final[i, 0] = xs[lane]
        final[i, 1] = ys[lane]
        final[i, 2] = vxs[lane]
        final[i, 3] = vys[lane]
        if goalmode:
            d2 = (xs[lane] - goal[0]) ** 2 + (ys[lane] - goal[1]) ** 2
            cost[i], done_at[lane] = goal_outcome(live[lane], done_at[lane], d2, steps, dt,
                                                  delta2, fpar[F_PENALTY])
            taken[i] = done_at[lane]
        else:
            cost[i] = Js[lane] + _quad(P1, xs[lane] - goal[0], ys[lane] - goal[1],
                                       vxs[lane] - goal[2], vys[lane] - goal[3])
            taken[i] = steps


@njit(cache=True, parallel=True)
def rollout(starts, ipar, fpar, raster, rbox, sens, table, src, osens, oinside, acts,
            cands, hold, goal, Q, P1, hbox, hist, traj, traj_act):
    """Advance every trajectory from ``starts`` (n, 4); dynamics and cost of docs/method.md §1.

    Fixed-horizon mode (``ipar[I_GOALMODE] == 0``): ``ipar[I_STEPS]`` steps, cost
    ``Σ dt·ℓ(s_{k+1}) + m(s_N)``. Goal mode: stop on reaching within δ of the goal
    position; cost is the time taken, or ``steps·dt + penalty·distance`` if never reached
    (paper Alg. 2). ``hold[i] >= 0`` forces actuator ``hold[i]`` for the first ``ipar[I_NHOLD]``
    steps. ``oinside`` (n, 2) holds the per-trajectory override (code, actuator) when
    ``ipar[I_OVERRIDE] != 0``, else (0, 2). Optional records (pass arrays of size 0 to
    skip): occupancy counts per chunk ``hist`` (N_CHUNKS, gx, gy) over ``hbox`` =
    (x0, y0, gx/(x1-x0), gy/(y1-y0)), and full trajectories ``traj`` (n, steps+1, 4)
    with applied actuators ``traj_act`` (n, steps).

    Returns ``(cost, final_state, steps_taken)``.
    """
    n = starts.shape[0]
    steps = ipar[I_STEPS]
    goalmode = ipar[I_GOALMODE] != 0
    nhold = ipar[I_NHOLD]
    dt = fpar[F_DT]
    vmax = fpar[F_VMAX]
    eps2 = fpar[F_EPS] ** 2
    delta2 = fpar[F_DELTA] ** 2
    do_hist = hist.shape[0] > 0
    do_traj = traj.shape[0] > 0
    cost = np.zeros(n)
    final = np.empty((n, 4))
    taken = np.zeros(n, np.int64)
    per_traj = ipar[I_OVERRIDE] != 0
    # an override on the policy's own sensors reuses the policy's region codes
    same = (ipar[I_BASE] == BASE_REGION and sens.shape[0] == osens.shape[0]
            and np.all(sens == osens))
    nblocks = (n + BLOCK - 1) // BLOCK
    # common case: fixed horizon, lookup policy, nothing recorded per step
    lookup_only = (not do_hist and not do_traj and ipar[I_BASE] <= BASE_REGION
                   and nhold == 0)
    fast = lookup_only and not goalmode
    fast_goal = lookup_only and goalmode
    if fast and ipar[I_BASE] == BASE_RASTER and not per_traj:
        return _rollout_raster(starts, steps, fpar, raster, rbox, acts, goal, Q, P1)
    for c in prange(N_CHUNKS):
        b_lo = (c * nblocks) // N_CHUNKS
        b_hi = ((c + 1) * nblocks) // N_CHUNKS
        xs = np.empty(BLOCK)
        ys = np.empty(BLOCK)
        vxs = np.empty(BLOCK)
        vys = np.empty(BLOCK)
        Js = np.empty(BLOCK)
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
        dsrc = np.empty((src.shape[0], BLOCK))  # squared distance of each lane to each source
        cb = np.empty(BLOCK, np.int64)
        co = np.empty(BLOCK, np.int64)
        for b in range(b_lo, b_hi):
            i0 = b * BLOCK
            m = min(BLOCK, n - i0)
            for lane in range(m):
                xs[lane] = starts[i0 + lane, 0]
                ys[lane] = starts[i0 + lane, 1]
                vxs[lane] = starts[i0 + lane, 2]
                vys[lane] = starts[i0 + lane, 3]
                Js[lane] = 0.0
                live[lane] = True
                done_at[lane] = steps
                if per_traj:
                    ocodes[lane] = oinside[i0 + lane, 0]
                    oacts[lane] = oinside[i0 + lane, 1]
            if do_traj:
                for lane in range(m):
                    for q in range(4):
                        traj[i0 + lane, 0, q] = starts[i0 + lane, q]
            if do_hist:
                for lane in range(m):
                    _bin(hist, c, xs[lane], ys[lane], hbox)
            if fast:
                for lane in range(m, BLOCK):  # pad with copies; their results are dropped
                    xs[lane] = xs[0]
                    ys[lane] = ys[0]
                    vxs[lane] = vxs[0]
                    vys[lane] = vys[0]
                    Js[lane] = 0.0
                    ocodes[lane] = ocodes[0]
                    oacts[lane] = oacts[0]
                _fixed_lookup_block(xs, ys, vxs, vys, Js, steps, ipar, fpar, raster, rbox,
                                    sens, table, src, osens, ocodes, oacts, acts, goal,
                                    Q, dsrc, cb, co, acc, same)
            if fast_goal:
                _goal_lookup_block(xs, ys, vxs, vys, live, done_at, m, steps, ipar, fpar,
                                   raster, rbox, sens, table, src, osens, ocodes,
                                   oacts, acts, goal, dsrc, cb, co, acc, same)
            nlive = m
            for k in range(0 if (fast or fast_goal) else steps):
                if goalmode:
                    nlive -= _retire_arrived(xs, ys, live, done_at, m, k, goal, delta2)
                    if nlive == 0:
                        break
                for lane in range(m):
                    if not live[lane]:
                        continue  # finished in goal mode: nothing to choose
                    h = hold[i0 + lane]
                    if k < nhold and h >= 0:
                        acc[lane] = h
                    else:
                        acc[lane] = _choose(xs[lane], ys[lane], vxs[lane], vys[lane], ipar,
                                            fpar, raster, rbox, sens, table, src, osens,
                                            ocodes[lane], oacts[lane], acts, cands,
                                            cand_xyw, goal, Q, P1, scratch_s, scratch_d,
                                            scratch_c)
                for lane in range(m):
                    if live[lane]:
                        ax, ay = _accel(xs[lane], ys[lane], acts, acc[lane], eps2)
                        xs[lane], ys[lane], vxs[lane], vys[lane] = _step(
                            xs[lane], ys[lane], vxs[lane], vys[lane], ax, ay, dt, vmax)
                        Js[lane] += dt * _quad(Q, xs[lane] - goal[0], ys[lane] - goal[1],
                                               vxs[lane] - goal[2], vys[lane] - goal[3])
                _record_step(traj, traj_act, hist, c, hbox, i0, m, k, xs, ys, vxs, vys, acc,
                             live, do_traj, do_hist)
            _finish_lanes(cost, final, taken, i0, m, xs, ys, vxs, vys, Js, live, done_at,
                          goalmode, steps, fpar, goal, P1)
    return cost, final, taken
