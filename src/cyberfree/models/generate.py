"""The kernel generator (docs/models.md §2): compiled lockstep loops written for one cell model.

A model gives scalar functions over tuples (its ``step``, and optionally ``noise``,
``reading``, ``jacobian`` and an exact ``adjoint`` with its ``insertion``); this module
writes, for the model's state dimension d, mode row width k and draw count, the source text
of every call shape the package runs — one rollout per policy kind (raster, region, Mealy
table, MPC over held modes, SAC-style MPC) and world (quiet, noisy), the mode insertion
gradient, the sweep's table scoring, the region codes of states and one step of N lanes —
binds the model's functions into it, and compiles it with numba. Every cell runs through
it, the paper's included. The state of a block lives as d arrays of
``BLOCK`` lanes (structure of arrays) and every per-coordinate statement is unrolled in the
text, so the lane loops hold no calls and no branches: LLVM vectorises them.

The text is written once per (generator, model source, d, k) into the kernel cache and never
rewritten (numba keys its on-disk cache by the file), so a warm process or an explore
worker loads the compiled loops from disk.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import py_compile
import re
import sys
from functools import cache
from pathlib import Path
from types import ModuleType

import numpy as np

from ..lanes import PAIRS_PER_STEP
from .base import CellModel, ModelError

__all__ = ["MAX_DRAWS", "MIN_SOURCES", "kernels_for", "pad_sources", "pair_stride",
           "source_text"]

#: most normal draws a model's noise may read per step
MAX_DRAWS = 8
#: fewest sources a generated module reads: a cell with fewer runs the module of this many,
#: its source positions padded by :func:`pad_sources`, so every small cell shares the
#: compiled loops of a six-source one (the paper's cell) instead of compiling its own
MIN_SOURCES = 6
#: a compiled loop: a range of chunks (tables, states) of a call, run by
#: :func:`cyberfree.lanes.in_chunks` in threads at once (it releases the GIL)
_LOOP = "@njit(cache=True, nogil=True, error_model='numpy')"
#: what a loop derives from its arguments before its first block (once per range of chunks):
#: the noise key and whether the stage cost takes its diagonal form
_DERIVED = ("    skey = seed_key(nseed)", "    diag = rest_diagonal(Q, goal)")
#: a loop's chunks c0..c1 and, in each, its blocks of lanes from lane i0
_CHUNK_BLOCKS = (
    "    for c in range(c0, c1):",
    "        for b in range((c * nblocks) // N_CHUNKS, ((c + 1) * nblocks) // N_CHUNKS):",
    "            i0 = b * BLOCK")
_BOUND: dict[str, tuple] = {}


def pad_sources(src: np.ndarray, n: int) -> np.ndarray:
    """The source positions ``src`` (m, 2) as a module of ``n`` ≥ m sources reads them: the
    last source repeated in the rows past m. No comparator reads a repeat (they name the
    cell's own sources), and the receptor noise of source u is pair u // 2 + 1 whatever
    follows it, so the cell's numbers are those of a module of its own count."""
    m = src.shape[0]
    if m >= n:
        return src
    return np.ascontiguousarray(np.concatenate([src, np.repeat(src[m - 1:], n - m, axis=0)]))


def pair_stride(n_noise: int) -> int:
    """Normal pairs per (trajectory, step): the model's first two draws take pair 0 (the
    point cell's diffusion pair), the receptor noises pairs 1..16, further draws follow."""
    return PAIRS_PER_STEP + max(0, (n_noise + 1) // 2 - 1)


def _binding(key: str) -> tuple:
    """The model's (step, noise, reading, jacobian) a generated module binds."""
    return _BOUND[key]


# --- the text ------------------------------------------------------------------------------

def _tuple(items: list[str]) -> str:
    return "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"


def _par_tuple(array: str, npar: int) -> str:
    """The step parameters as a tuple: the model reads them as scalars in registers (an
    array read inside a lane loop may alias the loop's stores, which keeps it scalar)."""
    return _tuple([f"{array}[{i}]" for i in range(npar)])


def _quad(M: str, e: list[str], diag: bool) -> str:
    """(s − goal)ᵀ M (s − goal), unrolled row by row; ``diag`` (Q diagonal, the goal at
    rest past the position: :func:`cyberfree.lanes.rest_diagonal`) drops the products by an
    off-diagonal zero and the subtractions of a +0 goal coordinate (the same sum for finite
    e, bit for bit)."""
    if diag:
        e = [e[i] if i < 2 else _plain(e[i]) for i in range(len(e))]
        return " + ".join(f"{e[i]} * ({M}d{i} * {e[i]})" for i in range(len(e)))
    rows = []
    for i in range(len(e)):
        inner = " + ".join(f"{M}[{i}, {j}] * {e[j]}" for j in range(len(e)))
        rows.append(f"{e[i]} * ({inner})")
    return " + ".join(rows)


def _plain(e: str) -> str:
    """``(x - g)`` as ``x``: a coordinate whose goal is +0 (x − (+0) is x, bit for bit)."""
    m = re.fullmatch(r"\((\S+) - g\d+\)", e)
    return m.group(1) if m else e


class _Text:
    """Source lines with indentation."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def __call__(self, indent: int, *lines: str) -> None:
        for line in lines:
            self.lines.append("    " * indent + line if line else "")

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"

    def deeper(self, start: int, levels: int) -> None:
        """Indent the lines from ``start`` on ``levels`` deeper (a body written at the depth
        of a function, moved into its loops)."""
        pad = "    " * levels
        self.lines[start:] = [pad + line if line else line for line in self.lines[start:]]


def _reading_expr(has_reading: bool, st: list[str], u: str = "u", sx: str = "",
                  sy: str = "") -> str:
    """Source u's reading at the state with coordinates ``st`` (lower reads stronger): the
    model's, or ``max(r², ε²)`` at the position; the source at (sx, sy), ``src[u]`` unless
    given."""
    sx = sx or f"src[{u}, 0]"
    sy = sy or f"src[{u}, 1]"
    if has_reading:
        return f"model_reading({_tuple(st)}, {sx}, {sy}, par, eps2)"
    return f"max(({st[0]} - {sx}) ** 2 + ({st[1]} - {sy}) ** 2, eps2)"


def _read_all(t: _Text, indent: int, has_reading: bool, st: list[str], nsrc: int,
              lanes: str = "BLOCK") -> None:
    """Every source's reading of every lane into ``ld``: one lane loop with the sources
    unrolled, so what a model's reading computes from the state alone (the Janus cap's
    sine and cosine of the heading) is computed once per lane, not once per source. The
    source positions are scalars first and the lane's state is read once, before the
    stores (an array read after a store to another array may alias it, so the compiler
    would read it again and recompute what depends on it)."""
    t(indent, *[f"sx{u}, sy{u} = src[{u}, 0], src[{u}, 1]" for u in range(nsrc)])
    mine = [f"sl{i}" for i in range(len(st))]
    t(indent, f"for lane in range({lanes}):",
      f"    {', '.join(mine)}, = {', '.join(st)},",
      *[f"    rl{u} = {_reading_expr(has_reading, mine, str(u), f'sx{u}', f'sy{u}')}"
        for u in range(nsrc)],
      *[f"    ld[{u}, lane] = rl{u}" for u in range(nsrc)])


#: a block's scratch arrays and how each starts: the lanes' state, rows and draws (d, k
#: and the draw count nz of the model), costs, keys, modes, readings, codes and records
_SCRATCH = {
    "S": "np.empty(({d}, BLOCK))", "R": "np.empty(({k}, BLOCK))",
    "Z": "np.zeros(({nz}, BLOCK))", "Js": "np.zeros(BLOCK)",
    "keys": "np.empty(BLOCK, np.uint64)", "ctrs": "np.empty(BLOCK, np.uint64)",
    "acc": "np.zeros(BLOCK, np.int64)", "hl": "np.full(BLOCK, -1, np.int64)",
    "live": "np.empty(BLOCK, np.bool_)", "done_at": "np.empty(BLOCK, np.int64)",
    "ocodes": "np.full(BLOCK, -1, np.int64)", "oacts": "np.zeros(BLOCK, np.int64)",
    "ld": "np.zeros((npad, BLOCK))", "ln": "np.zeros((npad, BLOCK))",
    "cb": "np.zeros(BLOCK, np.int64)", "co": "np.zeros(BLOCK, np.int64)",
    "mem": "np.zeros(BLOCK, np.int64)", "cell": "np.zeros(BLOCK, np.int32)",
    "s0": "np.empty({d})", "dscr": "np.empty(cands.shape[0])",
    "rd": "np.zeros(BLOCK, np.int64)", "prev": "np.zeros(BLOCK, np.int64)",
    "run": "np.zeros(BLOCK, np.int64)", "hb": "np.zeros(BLOCK, np.int64)",
    "P": "np.empty(({d}, BLOCK))", "Jp": "np.zeros(BLOCK)", "bJ": "np.empty(BLOCK)",
    "bA": "np.zeros(BLOCK, np.int64)", "OR": "np.zeros(({k}, BLOCK))",
}


def _scratch(t: _Text, indent: int, names: str, d: int, k: int, nz: int) -> None:
    """Allocate a block's scratch ``names`` in the function that uses it: arrays it owns,
    which the compiler knows alias nothing, so its lane loops vectorise (an array passed
    in may alias another, which keeps a loop with a store scalar)."""
    t(indent, "npad = 2 * ((src.shape[0] + 1) // 2)",
      *[f"{name} = {_SCRATCH[name].format(d=d, k=k, nz=max(nz, 1))}"
        for name in names.split(", ")])


def _draw_lines(t: _Text, indent: int, nz: int, ctr0: str) -> None:
    """A lane's ``nz`` normal draws of a step into ``Z``: pair 0 at counter ``ctr0``, the
    third and later draws past the receptor noises' pairs."""
    for p in range((nz + 1) // 2):
        ctr = ctr0 if p == 0 else f"{ctr0} + np.uint64({PAIRS_PER_STEP + p - 1})"
        a, b = 2 * p, 2 * p + 1
        if b < nz:
            t(indent, f"Z[{a}, lane], Z[{b}, lane] = normal_pair(keys[lane], {ctr})")
        else:
            t(indent, f"Z[{a}, lane] = normal_pair(keys[lane], {ctr})[0]")


def _rows_and_draws(t: _Text, indent: int, k: int, nz: int, drawn: bool,
                    gather: bool = True) -> None:
    """Gather every lane's applied row into ``R`` (the step loop is then arithmetic) and,
    when ``drawn``, its step's normal draws into ``Z``."""
    if gather:
        t(indent, "for lane in range(BLOCK):  # gather the applied rows",
          "    a = np.uint32(acc[lane])",
          *[f"    R[{j}, lane] = prows[a, {j}]" for j in range(k)])
    if drawn:
        t(indent, "if draws:",
          "    for lane in range(BLOCK):")
        _draw_lines(t, indent + 2, nz, "ctr")


#: the lookup grid of a policy kind (:func:`cyberfree.lanes.lookup_rows`): a raster's
#: cells, a region table's codes, or none
_LOOKUP = {"raster": "raster.shape[0], raster.shape[1], raster",
           "region": "1, table.shape[0], table.reshape(1, -1)",
           "none": "1, 1, np.zeros((1, 1), np.int64)"}


def _rollout(t: _Text, d: int, k: int, nz: int, nsrc: int, npar: int, policy: str,
             noisy: bool, has_noise: bool, has_reading: bool) -> None:
    """One rollout: policy ``raster`` | ``region`` | ``memory`` | ``mpc`` | ``mig``, quiet or
    noisy world."""
    name = f"rollout_{policy}_{'noisy' if noisy else 'quiet'}"
    st = [f"S[{q}, lane]" for q in range(d)]
    args = ("starts, nidx, nseed, sensor, draws, stride, steps, goalmode, delta2, penalty, "
            "nhold, H, dt, eps2, par, raster, rbox, sens, table, src, osens, oinside, rows, "
            "prows, cands, hold, goal, Q, P1, hbox, hist, traj, traj_act, cost, "
            "final, taken, mnext, nmem, mems, nominal, vbits, visits, lact, lrow")
    scratch = ("S, R, Z, Js, keys, acc, hl, live, done_at, ocodes, oacts, ld, cb, co, mem, "
               "cell, s0, dscr" + (", P, Jp, bJ, bA" if policy == "mpc" else "")
               + (", OR" if policy in ("raster", "region") else ""))
    t(0, f"def {name}(starts, nidx, nseed, sensor, draws, stride, steps, goalmode, delta2,",
      "        penalty, nhold, H, dt, eps2, par, raster, rbox, sens, table, src, osens, oinside,",
      "        rows, prows, cands, hold, goal, Q, P1, hbox, hist, traj, traj_act, mnext,",
      "        nmem, mems, nominal, vbits, visits):",
      f'    """{policy} policy in the {"noisy" if noisy else "quiet"} world (see '
      ':func:`cyberfree.simulate.rollout`): blocks of lanes over fixed chunks."""',
      "    n = starts.shape[0]",
      f"    src = pad_sources(src, {nsrc})",
      f"    pt = {_par_tuple('par', npar)}",
      "    cost = np.zeros(n)",
      f"    final = np.empty((n, {d}))",
      "    taken = np.zeros(n, np.int64)",
      "    nblocks = (n + BLOCK - 1) // BLOCK",
      f"    lact, lrow = lookup_rows({_LOOKUP.get(policy, _LOOKUP['none'])}, prows)",
      f"    in_chunks(_block_{name}, N_CHUNKS, nblocks, {args.replace(' par,', ' pt,')})",
      "    return cost, final, taken", "", "")
    t(0, _LOOP, f"def _block_{name}(c0, c1, nblocks, {args}):",
      '    """Chunks c0..c1 of the blocks of lanes, each block from its starts to its costs."""',
      *_DERIVED, *_CHUNK_BLOCKS)
    _scratch(t, 3, scratch, d, k, nz)
    t(3, "n = starts.shape[0]",
      "nsrc = src.shape[0]",
      "per_traj = oinside.shape[0] > 0",
      "do_hist = hist.shape[0] > 0",
      "do_traj = traj.shape[0] > 0",
      f"reads = {'True' if policy in ('region', 'memory') else 'per_traj'}",
      "osame = " + ("per_traj and np.array_equal(osens, sens)"
                    if policy in ("region", "memory") else "False"),
      "do_mems = mems.shape[0] > 0",
      "do_visits = visits.shape[0] > 0",
      "nxm1 = raster.shape[0] - 1.0",
      "nym1 = raster.shape[1] - 1.0",
      "ny = np.int32(raster.shape[1])",
      "direct = nhold == 0  # the looked-up rows (or a lane's inside row) are applied",
      *[f"g{q} = goal[{q}]" for q in range(d)],
      *[f"Qd{q} = Q[{q}, {q}]" for q in range(d)])
    t(0, "            m = min(BLOCK, n - i0)",
      "            for lane in range(BLOCK):  # lanes past m copy the first start; dropped",
      "                i = i0 + lane if lane < m else i0",
      *[f"                S[{q}, lane] = starts[i, {q}]" for q in range(d)],
      "                Js[lane] = 0.0",
      "                live[lane] = lane < m",
      "                done_at[lane] = steps",
      "                keys[lane] = lane_key(skey, nidx[i])",
      "                mem[lane] = 0",
      "                hl[lane] = hold[i]",
      "                if per_traj:",
      "                    ocodes[lane] = oinside[i, 0]",
      "                    oacts[lane] = oinside[i, 1]",
      *([f"                    OR[{j}, lane] = prows[np.uint32(oacts[lane]), {j}]"
         for j in range(k)] if policy in ("raster", "region") else []),
      "            if do_traj:",
      "                for lane in range(m):",
      *[f"                    traj[i0 + lane, 0, {q}] = S[{q}, lane]" for q in range(d)],
      "            if do_hist:",
      "                for lane in range(m):",
      "                    bin_position(hist, c, S[0, lane], S[1, lane], hbox)",
      "            nlive = m",
      "            for k in range(steps):",
      "                if goalmode:",
      "                    for lane in range(BLOCK):  # selects: the loop vectorises",
      "                        now = live[lane] and ((S[0, lane] - g0) ** 2",
      "                                              + (S[1, lane] - g1) ** 2 < delta2)",
      "                        live[lane] = live[lane] and not now",
      "                        done_at[lane] = k if now else done_at[lane]",
      "                        nlive -= 1 if now else 0",
      "                    if nlive == 0:",
      "                        break",
      "                ctr = np.uint64(k * stride)")
    # readings and codes
    t(4, "if reads:")
    _read_all(t, 5, has_reading, st, nsrc)
    if noisy:
        t(5, "if sensor > 0.0:",
          "    block_receptor_noise(ld, nsrc, keys, ctr, sensor)")
    lookup = policy in ("raster", "region")  # a lookup index per lane: cell or code
    index = "cell" if policy == "raster" else "cb"
    if policy == "region":  # and the regions each live lane reads, as bits (vbits)
        t(4, "block_codes(ld, sens, cb)",
          "if do_visits:",
          "    for lane in range(m):",
          "        visits[i0 + lane] |= vbits[np.uint32(cb[lane])] if live[lane] else 0")
    elif policy == "memory":  # (code, memory state) -> mode, and the next memory state
        t(4, "block_codes(ld, sens, cb)",
          "if do_mems:",
          "    for lane in range(m):",
          "        if live[lane]:",
          "            mems[i0 + lane, k] = mem[lane]",
          "for lane in range(BLOCK):",
          "    j = np.uint32(cb[lane] * nmem + mem[lane])",
          "    acc[lane] = table[j]",
          "    mem[lane] = mnext[j]")
    elif policy == "raster":  # int32 cells: a vector convert
        t(4, "for lane in range(BLOCK):",
          "    fx = min(max((S[0, lane] - rbox[0]) * rbox[2], 0.0), nxm1)",
          "    fy = min(max((S[1, lane] - rbox[1]) * rbox[3], 0.0), nym1)",
          "    cell[lane] = np.int32(fx) * ny + np.int32(fy)")
    elif policy == "mpc":  # over held modes: every lane's search in lockstep, noiseless
        _mpc(t, 4, d, k)
    elif policy == "mig":  # SAC-style: the most negative insertion gradient, noiseless
        t(4, "for lane in range(m):",
          "    if live[lane]:",
          *[f"        s0[{q}] = S[{q}, lane]" for q in range(d)],
          "        acc[lane] = mig_choose(s0, H, dt, eps2, par, raster, rbox, sens, table, src,",
          "                               rows, cands, goal, Q, P1, nominal, dscr)")
    ind = 4
    if lookup:  # the rows of the looked-up index in one gather, unless held; an inside
        # override is a select against the lane's own row, loaded at its start
        t(4, "if direct:",
          "    if per_traj:")
        _inside_codes(t, 6)
        t(6, "for lane in range(BLOCK):",
          f"    li = np.uint32({index}[lane])",
          "    ov = oc[lane] == ocodes[lane]",
          *[f"    R[{j}, lane] = OR[{j}, lane] if ov else lrow[{j}, li]" for j in range(k)],
          "if do_traj:",
          "    for lane in range(m):",
          "        acc[lane] = (oacts[lane] if oc[lane] == ocodes[lane]",
          f"                     else lact[np.uint32({index}[lane])])")
        t(5, "else:",
          "    for lane in range(BLOCK):",
          f"        li = np.uint32({index}[lane])",
          *[f"        R[{j}, lane] = lrow[{j}, li]" for j in range(k)],
          "    if do_traj:",
          "        for lane in range(m):",
          f"            acc[lane] = lact[np.uint32({index}[lane])]")
        t(4, "else:",
          "    for lane in range(BLOCK):",
          f"        acc[lane] = lact[np.uint32({index}[lane])]")
        ind = 5
    t(ind, "if per_traj:")
    _inside_codes(t, ind + 1)
    t(ind, "    for lane in range(BLOCK):",
      "        acc[lane] = oacts[lane] if oc[lane] == ocodes[lane] else acc[lane]",
      "if k < nhold:",
      "    for lane in range(BLOCK):",
      "        acc[lane] = hl[lane] if hl[lane] >= 0 else acc[lane]")
    _rows_and_draws(t, ind, k, nz, False)
    if noisy and has_noise:
        _rows_and_draws(t, 4, k, nz, True, gather=False)
    _steps(t, 4, d, nz, noisy and has_noise, _tuple([f"R[{j}, lane]" for j in range(k)]))
    t(4, "if do_traj:",
      "    for lane in range(m):",
      *[f"        traj[i0 + lane, k + 1, {q}] = S[{q}, lane]" for q in range(d)],
      "        traj_act[i0 + lane, k] = acc[lane]",
      "if do_hist:",
      "    for lane in range(m):",
      "        if live[lane]:",
      "            bin_position(hist, c, S[0, lane], S[1, lane], hbox)")
    # finish
    ef = [f"(S[{q}, lane] - g{q})" for q in range(d)]
    t(3, "for lane in range(m):",
      "    i = i0 + lane",
      *[f"    final[i, {q}] = S[{q}, lane]" for q in range(d)],
      "    if goalmode:",
      "        d2 = (S[0, lane] - g0) ** 2 + (S[1, lane] - g1) ** 2",
      "        cost[i], done_at[lane] = goal_outcome(live[lane], done_at[lane], d2, steps,",
      "                                              dt, delta2, penalty)",
      "        taken[i] = done_at[lane]",
      "    else:",
      f"        cost[i] = Js[lane] + ({_quad('P1', ef, False)})",
      "        taken[i] = steps")
    t(0, f"{name}.loop = _block_{name}", "", "")


def _inside_codes(t: _Text, indent: int) -> None:
    """``oc``: every lane's code under the inside override's sensors (``osens``); the
    policy's own codes when they are the policy's sensors (``osame``)."""
    t(indent, "if not osame:",
      "    block_codes(ld, osens, co)",
      "oc = cb if osame else co")


def _steps(t: _Text, indent: int, d: int, nz: int, drawn: bool, row: str) -> None:
    """The step of every lane to its row ``row``, noise added when ``drawn``: three variants
    chosen outside the lane loop, goal mode (the cost is the time taken, docs/method.md §8.1:
    no stage cost) and a fixed horizon with a diagonal or a full Q."""
    st = [f"S[{q}, lane]" for q in range(d)]
    nx = [f"x{q}" for q in range(d)]
    e = [f"(x{q} - g{q})" for q in range(d)]
    for goal_v, diag_v in ((True, False), (False, True), (False, False)):
        cond = "goalmode" if goal_v else f"not goalmode and {'' if diag_v else 'not '}diag"
        t(indent, f"if {cond}:")
        t(indent + 1, "for lane in range(BLOCK):",
          f"    {', '.join(nx)}, = model_step({_tuple(st)}, {row}, par)")
        if drawn:
            zs = _tuple([f"Z[{j}, lane]" for j in range(nz)])
            t(indent + 2, f"w = model_noise({_tuple(st)}, par, {zs})",
              *[f"x{q} = x{q} + w[{q}]" for q in range(d)])
        if goal_v:
            t(indent + 2, "keep = not live[lane]",
              *[f"S[{q}, lane] = S[{q}, lane] if keep else x{q}" for q in range(d)])
        else:
            t(indent + 2, *[f"S[{q}, lane] = x{q}" for q in range(d)])
            t(indent + 2, f"Js[lane] += dt * ({_quad('Q', e, diag_v)})")


def _mpc(t: _Text, indent: int, d: int, k: int) -> None:
    """Exhaustive MPC over held modes (docs/method.md §2) for every lane of the block at
    once: each candidate held for H steps from every lane's state, predicted without noise,
    ``acc`` of a live lane the candidate that costs least (ties go to the first). The lanes
    are the inner loop, so the predictions vectorise."""
    cur = [f"c{q}" for q in range(d)]
    e = [f"(c{q} - g{q})" for q in range(d)]
    pl = _tuple([f"P[{q}, lane]" for q in range(d)])
    t(indent, "for lane in range(BLOCK):",
      "    bJ[lane] = np.inf",
      "    bA[lane] = cands[0]",
      "for ci in range(cands.shape[0]):",
      "    a = cands[ci]",
      *[f"    r{j} = rows[a, {j}]" for j in range(k)],
      "    for lane in range(BLOCK):",
      *[f"        P[{q}, lane] = S[{q}, lane]" for q in range(d)],
      "        Jp[lane] = 0.0")
    for diag_v in (True, False):  # the stage cost's two forms: the same sum for finite e
        t(indent + 1, f"if {'' if diag_v else 'not '}diag:",
          "    for _ in range(H):",
          "        for lane in range(BLOCK):",
          f"            {', '.join(cur)}, = model_step({pl}, "
          f"{_tuple([f'r{j}' for j in range(k)])}, par)",
          *[f"            P[{q}, lane] = c{q}" for q in range(d)],
          f"            Jp[lane] += dt * ({_quad('Q', e, diag_v)})")
    t(indent + 1, "for lane in range(BLOCK):",
      *[f"    c{q} = P[{q}, lane]" for q in range(d)],
      f"    J = Jp[lane] + ({_quad('P1', e, False)})",
      "    better = J < bJ[lane]",
      "    bJ[lane] = J if better else bJ[lane]",
      "    bA[lane] = a if better else bA[lane]")
    t(indent, "for lane in range(m):",
      "    if live[lane]:",
      "        acc[lane] = bA[lane]")


def _lookup_one(t: _Text, indent: int, st: list[str], has_reading: bool) -> None:
    """``a``: the lookup policy's mode at the state ``st`` (raster or region), noiseless."""
    t(indent, "if region:",
      "    code = 0",
      "    for q in range(sens.shape[0]):",
      "        u = sens[q, 0]",
      f"        ri = {_reading_expr(has_reading, st)}",
      "        u = sens[q, 1]",
      f"        rj = {_reading_expr(has_reading, st)}",
      "        code |= (1 << q) if ri < rj else 0",
      "    a = table[code]",
      "else:",
      f"    fx = min(max(({st[0]} - rbox[0]) * rbox[2], 0.0), raster.shape[0] - 1.0)",
      f"    fy = min(max(({st[1]} - rbox[1]) * rbox[3], 0.0), raster.shape[1] - 1.0)",
      "    a = raster[int(fx), int(fy)]")


def _mig(t: _Text, d: int, k: int, npar: int, has_reading: bool, variant: str) -> None:
    """The mode insertion gradient at a state (``_mig_{variant}``, ``mig_batch_{variant}``):
    the nominal predicted without noise for H steps, λ = ∂J/∂s back through each step, the
    stage cost's gradient added; ``adjoint``: the model's exact adjoint and insertion
    (docs/method.md §3), ``jacobian``: λ through the model's Jacobian and
    ``d_i = λᵀ(f(s₀, i) − f(s₀, nominal))/dt`` (docs/models.md §4)."""
    row = _tuple([f"rows[a, {j}]" for j in range(k)])
    xl = [f"xs[kk, {q}]" for q in range(d)]
    xs = _tuple(xl)
    nxt = _tuple([f"xs[kk + 1, {q}]" for q in range(d)])
    lam = _tuple([f"lam[{q}]" for q in range(d)])
    t(0, "@njit(cache=True, error_model='numpy')",
      f"def _mig_{variant}(s0, H, dt, eps2, terminal, region, par, raster, rbox, sens, table,",
      "         src, rows, modes, goal, Q, P1, nominal_fixed, out):",
      '    """Insertion gradients at s0 of every row of ``modes`` into ``out``."""',
      f"    xs = np.empty((H + 1, {d}))",
      "    aa = np.empty(H, np.int64)",
      f"    for q in range({d}):",
      "        xs[0, q] = s0[q]",
      "    for kk in range(H):",
      "        if nominal_fixed >= 0:",
      "            a = nominal_fixed",
      "        else:")
    _lookup_one(t, 3, xl, has_reading)
    t(2, "aa[kk] = a",
      f"{', '.join(f'xs[kk + 1, {q}]' for q in range(d))} = model_step({xs}, {row}, par)")
    t(1, "Qs = Q + Q.T",
      "e = xs[H] - goal",
      "lam = dt * (Qs @ e)  # λ = ∂J/∂s_H",
      "if terminal:",
      "    lam += (P1 + P1.T) @ e",
      "for kk in range(H - 1, 0, -1):",
      "    a = aa[kk]")
    if variant == "adjoint":
        t(2, f"adj = model_adjoint({xs}, {nxt}, {row}, par, {lam})")
    else:
        vjp = [" + ".join(f"jt[{i}][{j}] * lam[{i}]" for i in range(d)) for j in range(d)]
        t(2, f"jt = model_jacobian({xs}, {row}, par)", f"adj = {_tuple(vjp)}")
    t(2, "gl = dt * (Qs @ (xs[kk] - goal))",
      *[f"lam[{q}] = adj[{q}] + gl[{q}]" for q in range(d)])
    s0 = _tuple([f"s0[{q}]" for q in range(d)])
    s1 = _tuple([f"xs[1, {q}]" for q in range(d)])
    t(1, "a = aa[0]",
      f"nom = {row}",
      "for mi in range(modes.shape[0]):",
      "    a = modes[mi]")
    if variant == "adjoint":
        t(2, f"out[mi] = model_insertion({s0}, {s1}, {row}, nom, par, {lam})")
    else:
        t(2, f"nx = model_step({s0}, {row}, par)",
          f"out[mi] = ({' + '.join(f'lam[{q}] * (nx[{q}] - xs[1, {q}])' for q in range(d))}) / dt")
    t(0, "", "")
    t(0, f"def mig_batch_{variant}(states, H, dt, eps2, terminal, region, par_array, raster, rbox,",
      "                sens, table, src, rows, modes, goal, Q, P1, nominal_fixed):",
      f'    """:func:`_mig_{variant}` for many states at once, shape (n, len(modes))."""',
      f"    par = {_par_tuple('par_array', npar)}",
      "    n = states.shape[0]",
      "    out = np.empty((n, modes.shape[0]))",
      f"    in_chunks(_mig_batch_{variant}, n, states, H, dt, eps2, terminal, region, par, raster,",
      "              rbox, sens, table, src, rows, modes, goal, Q, P1, nominal_fixed, out)",
      "    return out", "", "")
    t(0, _LOOP,
      f"def _mig_batch_{variant}(i0, i1, states, H, dt, eps2, terminal, region, par, raster, rbox,",
      "                sens, table, src, rows, modes, goal, Q, P1, nominal_fixed, out):",
      '    """States i0..i1."""',
      "    for i in range(i0, i1):",
      f"        _mig_{variant}(states[i], H, dt, eps2, terminal, region, par, raster, rbox, sens,",
      "                 table, src, rows, modes, goal, Q, P1, nominal_fixed, out[i])",
      f"mig_batch_{variant}.loop = _mig_batch_{variant}", "", "")


def _mig_choose(t: _Text, variant: str) -> None:
    t(0, "@njit(cache=True, error_model='numpy')",
      "def mig_choose(s0, H, dt, eps2, par, raster, rbox, sens, table, src, rows, cands, goal,",
      "               Q, P1, nominal, out):",
      '    """The SAC-style MPC\'s mode at s0 (docs/method.md §2): the candidate with the most',
      '    negative insertion gradient against the nominal held, else the nominal."""',
      f"    _mig_{variant}(s0, H, dt, eps2, False, False, par, raster, rbox, sens, table, src,",
      "             rows, cands, goal, Q, P1, nominal, out)",
      "    besta = nominal",
      "    best = 0.0",
      "    for c in range(cands.shape[0]):",
      "        if out[c] < best:",
      "            best = out[c]",
      "            besta = cands[c]",
      "    return besta", "", "")


def _state_codes(t: _Text, d: int, nsrc: int, npar: int, has_reading: bool) -> None:
    st = [f"states[i0 + lane, {q}]" for q in range(d)]
    t(0, "def state_codes(states, par_array, src, eps2, sens):",
      '    """Region code of every state (n, d) under comparators ``sens``, noiseless: each',
      '    source read once per state, a block of states at a time."""',
      f"    src = pad_sources(src, {nsrc})",
      f"    par = {_par_tuple('par_array', npar)}",
      "    n = states.shape[0]",
      "    out = np.empty(n, np.int64)",
      "    nblocks = (n + BLOCK - 1) // BLOCK",
      "    in_chunks(_state_codes, N_CHUNKS, nblocks, states, par, src, eps2, sens, out)",
      "    return out", "", "")
    t(0, _LOOP, "def _state_codes(c0, c1, nblocks, states, par, src, eps2, sens, out):",
      '    """Chunks c0..c1."""',
      "    n = states.shape[0]",
      "    nsrc = src.shape[0]",
      "    for c in range(c0, c1):",
      "        ld = np.empty((nsrc, BLOCK))",
      "        cb = np.empty(BLOCK, np.int64)",
      "        for b in range((c * nblocks) // N_CHUNKS, ((c + 1) * nblocks) // N_CHUNKS):",
      "            i0 = b * BLOCK",
      "            m = min(BLOCK, n - i0)")
    _read_all(t, 3, has_reading, st, nsrc, "m")
    t(3, "block_codes(ld, sens, cb)",
      "for lane in range(m):",
      "    out[i0 + lane] = cb[lane]")
    t(0, "state_codes.loop = _state_codes", "", "")

def _bins(t: _Text, indent: int) -> None:
    """Count every real lane's position in the flat occupancy histogram: the bins in a
    vector loop, then the scatter (the clamp of every histogram)."""
    t(indent, "for lane in range(BLOCK):",
      "    fx = min(max((S[0, lane] - hx) * hsx, 0.0), gxm1)",
      "    fy = min(max((S[1, lane] - hy) * hsy, 0.0), gym1)",
      "    hb[lane] = np.int64(fx) * gy + np.int64(fy)",
      "for lane in range(m):",
      "    hist[hb[lane]] += 1")


def _score(t: _Text, d: int, k: int, nz: int, nsrc: int, npar: int, noisy: bool,
           has_noise: bool, has_reading: bool, memory: bool = False) -> None:
    """Table scoring (the explore sweep's inner loop): every region table of one sensor set
    from the same starts, each table's cost, final state, occupancy histogram and region
    transitions (hashed code pairs), tables in parallel. With ``memory``, Mealy tables
    (``score_memory_*``): (region, memory state) → mode and next state, memory 0 at every
    start, the transitions those of (region, memory) nodes (:func:`cyberfree.metrics.fsm_nodes`)."""
    world = "noisy" if noisy else "quiet"
    name = f"score_{'memory' if memory else 'tables'}_{world}"
    block = f"_score_{'memory_' if memory else ''}block_{world}"
    mtab = ", mnext, nmem" if memory else ""  # a Mealy table's next states and their count
    st = [f"S[{q}, lane]" for q in range(d)]
    s_lane = _tuple(st)
    row = _tuple([f"R[{j}, lane]" for j in range(k)])
    e = [f"(x{q} - g{q})" for q in range(d)]
    nx = [f"x{q}" for q in range(d)]
    t(0, f"def {name}(starts, nidx, nseed, sensor, draws, stride, steps, dt, eps2, par_array,",
      f"        sens, modes{mtab}, {'mbits, ' if memory else ''}direct, node_keys, node_vals, "
      "node_shift, n_slots, src, prows,",
      "        goal, Q, P1, hbox, gx, gy):",
      '    """Fixed-horizon rollouts of every table of ``modes`` (T, R + 1: the mode of each'
      if not memory else
      '    """Fixed-horizon rollouts of every table of ``modes`` and ``mnext`` (T, (R + 1) M:',
      "    region of D, column R for codes that are no region of D) from ``starts``; the cell"
      if not memory else
      "    index region · M + memory, region R for codes no region of D) from ``starts``; the cell",
      "    acts on the code it reads (noisy with receptor noise), the records are the",
      "    noiseless codes and positions of the states it visits (docs/explore.md).\"\"\"",
      f"    src = pad_sources(src, {nsrc})",
      f"    pt = {_par_tuple('par_array', npar)}",
      "    n = starts.shape[0]",
      "    n_tab = modes.shape[0]",
      "    n_nodes = modes.shape[1] // nmem - 1" if memory else "    n_nodes = modes.shape[1] - 1",
      "    k_bits = sens.shape[0] + mbits" if memory else "    k_bits = sens.shape[0]",
      "    pair_shift = 64 - int(np.log2(n_slots))",
      "    cost = np.empty((n_tab, n))",
      f"    final = np.empty((n_tab, n, {d}))",
      "    hist = np.zeros((n_tab, gx, gy), np.int64)",
      "    pair_keys = np.full((n_tab, n_slots), -1, np.int64)",
      "    pair_counts = np.zeros((n_tab, n_slots), np.int64)",
      "    full = np.zeros(n_tab, np.bool_)",
      "    nblocks = (n + BLOCK - 1) // BLOCK",
      f"    in_chunks({block}, n_tab, nblocks, starts, nidx, nseed, sensor, draws, stride, steps,",
      f"              dt, eps2, pt, sens, modes{mtab}, direct, node_keys, node_vals, node_shift,",
      "              n_nodes, k_bits, pair_shift, src, prows, goal, Q, P1, hbox, hist, gy,",
      "              pair_keys, pair_counts, cost, final, full)",
      "    return cost, final, hist, pair_keys, pair_counts, full", "", "")
    t(0, _LOOP,
      f"def {block}(t0, t1, nblocks, starts, nidx, nseed, sensor, draws, stride, steps, dt,",
      f"        eps2, par, sens, modes{', mnexts, nmem' if memory else ''}, direct, node_keys,",
      "        node_vals, node_shift, n_nodes, k_bits, pair_shift, src, prows, goal, Q, P1,",
      "        hbox, hists, gy, pair_keys, pair_counts, costs, finals, fulls):",
      '    """Tables t0..t1, block by block; ``fulls[tb]`` True when its transition slots ran',
      '    out."""', *_DERIVED,
      "    for tb in range(t0, t1):",
      "        table = modes[tb]",
      *(["        mnext = mnexts[tb]"] if memory else []),
      "        tdir = np.zeros(BLOCK, np.int64)" if memory else
      "        tdir = table[direct]  # code → mode in one gather where codes index directly",
      "        hist = hists[tb].reshape(-1)",
      "        pkeys = pair_keys[tb]",
      "        pcounts = pair_counts[tb]",
      "        cost = costs[tb]",
      "        final = finals[tb]",
      "        for b in range(nblocks):",
      "            i0 = b * BLOCK")
    start = len(t.lines)
    _scratch(t, 1, "S, R, Z, Js, keys, ld, ln, cb, rd, prev, run, acc, hb"
             + (", mem" if memory else ""), d, k, nz)
    t(0, "    n = starts.shape[0]",
      "    nsrc = src.shape[0]",
      "    full = False",
      "    is_direct = direct.shape[0] > 0",
      "    hx, hy, hsx, hsy = hbox[0], hbox[1], hbox[2], hbox[3]",
      "    gxm1 = hist.shape[0] // gy - 1.0",
      "    gym1 = gy - 1.0",
      *[f"    g{q} = goal[{q}]" for q in range(d)],
      *[f"    Qd{q} = Q[{q}, {q}]" for q in range(d)],
      "    m = min(BLOCK, n - i0)",
      "    for lane in range(BLOCK):  # lanes past m copy the first start; never recorded",
      "        i = i0 + lane if lane < m else i0",
      *[f"        S[{q}, lane] = starts[i, {q}]" for q in range(d)],
      "        Js[lane] = 0.0",
      *(["        mem[lane] = 0"] if memory else []),
      "        keys[lane] = lane_key(skey, nidx[i])")
    _read_all(t, 1, has_reading, st, nsrc)
    t(1, "block_codes(ld, sens, cb)",
      "for lane in range(m):",
      "    prev[lane] = cb[lane] * nmem" if memory else "    prev[lane] = cb[lane]",
      "    run[lane] = 0")
    _bins(t, 1)
    t(1,
      "for k in range(steps):",
      "    ctr = np.uint64(k * stride)")
    if noisy:
        # the cell acts on what it reads: the state's readings (in ld since the step that
        # reached it) with the receptor noise of this step
        t(2, "if sensor > 0.0:",
          "    for u in range(ld.shape[0]):",
          "        for lane in range(BLOCK):",
          "            ln[u, lane] = ld[u, lane]",
          "    block_receptor_noise(ln, nsrc, keys, ctr, sensor)",
          "    block_codes(ln, sens, rd)")
        t(2, "else:",
          "    for lane in range(BLOCK):",
          "        rd[lane] = cb[lane]")
    else:
        t(2, "for lane in range(BLOCK):",
          "    rd[lane] = cb[lane]")
    if memory:  # tdir: the region of the code read; (region, memory) → mode, next state
        t(2, "if is_direct:",
          "    for lane in range(BLOCK):",
          "        tdir[lane] = direct[rd[lane]]",
          "else:",
          "    for lane in range(BLOCK):",
          "        tdir[lane] = node_of(rd[lane], direct, node_keys, node_vals, node_shift,",
          "                             n_nodes)",
          "for lane in range(BLOCK):",
          "    acc[lane] = table[tdir[lane] * nmem + mem[lane]]")
        if noisy:  # the final state's memory as fsm_nodes reads it: at the noiseless code
            t(2, "if k == steps - 1 and sensor > 0.0:",
              "    for lane in range(BLOCK):",
              "        tdir[lane] = node_of(cb[lane], direct, node_keys, node_vals, node_shift,",
              "                             n_nodes)")
        t(2, "for lane in range(BLOCK):",
          "    mem[lane] = mnext[tdir[lane] * nmem + mem[lane]]")
    else:
        t(2, "if is_direct:",
          "    for lane in range(BLOCK):",
          "        acc[lane] = tdir[rd[lane]]",
          "else:",
          "    for lane in range(BLOCK):",
          "        acc[lane] = table[node_of(rd[lane], direct, node_keys, node_vals, node_shift,",
          "                                  n_nodes)]")
    _rows_and_draws(t, 2, k, nz, noisy and has_noise)
    for diag_v in (True, False):
        t(2, f"if {'' if diag_v else 'not '}diag:",
          "    for lane in range(BLOCK):",
          f"        {', '.join(nx)}, = model_step({s_lane}, {row}, par)")
        if noisy and has_noise:
            zs = _tuple([f"Z[{j}, lane]" for j in range(nz)])
            t(4, f"w = model_noise({s_lane}, par, {zs})",
              *[f"x{q} = x{q} + w[{q}]" for q in range(d)])
        t(4, *[f"S[{q}, lane] = x{q}" for q in range(d)],
          f"Js[lane] += dt * ({_quad('Q', e, diag_v)})")
    _read_all(t, 2, has_reading, st, nsrc)
    node = "lb" if memory else "cb[lane]"  # the FSM node: the code, or (code, memory)
    t(2, "block_codes(ld, sens, cb)",
      "for lane in range(m):  # records: a run of one code is counted once, when it ends",
      *(["    lb = cb[lane] * nmem + mem[lane]"] if memory else []),
      f"    if {node} == prev[lane]:",
      "        run[lane] += 1",
      "    else:",
      "        p = prev[lane]",
      "        if run[lane] > 0:",
      "            full |= not count_pairs(pkeys, pcounts, (p << k_bits) | p, run[lane],",
      "                                    pair_shift)",
      f"        full |= not count_pairs(pkeys, pcounts, (p << k_bits) | {node}, 1, pair_shift)",
      f"        prev[lane] = {node}",
      "        run[lane] = 0")
    _bins(t, 2)
    ef = [f"(S[{q}, lane] - g{q})" for q in range(d)]
    t(1, "for lane in range(m):",
      "    p = prev[lane]",
      "    if run[lane] > 0:",
      "        full |= not count_pairs(pkeys, pcounts, (p << k_bits) | p, run[lane], pair_shift)",
      f"    cost[i0 + lane] = Js[lane] + ({_quad('P1', ef, False)})",
      *[f"    final[i0 + lane, {q}] = S[{q}, lane]" for q in range(d)])
    t.deeper(start, 2)  # the body of one block, inside the table and block loops
    t(3, "fulls[tb] |= full")
    t(0, f"{name}.loop = {block}", "", "")


_HEADER = '''"""Kernels generated for {model} (d = {d}, row width {k}, {nz} draws per step,
{nsrc} sources, {npar} parameters) by
:mod:`cyberfree.models.generate`. Do not edit: the generator rewrites nothing and numba
caches the compiled loops beside this file."""

import numpy as np
from numba import njit

from cyberfree.lanes import BLOCK, N_CHUNKS, bin_position, block_codes, block_receptor_noise
from cyberfree.lanes import fast_log, goal_outcome, in_chunks, lane_key, lookup_rows, normal_pair
from cyberfree.lanes import rest_diagonal, seed_key
from cyberfree.models.generate import _binding, pad_sources
from cyberfree.code_index import add_pairs as count_pairs, node_of

(model_step, model_noise, model_reading, model_jacobian, model_adjoint,
 model_insertion) = _binding({key!r})


'''


def source_text(cls: type[CellModel], key: str, d: int, k: int, nsrc: int, npar: int) -> str:
    """The generated module of model ``cls`` for state dimension d, mode row width k, nsrc
    sources and npar step parameters."""
    nz = cls.n_noise
    has_noise = getattr(cls, "noise", None) is not None
    has_reading = cls.reading is not None
    variants = [v for v in ("adjoint", "jacobian") if getattr(cls, v) is not None]
    t = _Text()
    t.lines.append(_HEADER.format(model=f"{cls.__module__}:{cls.__qualname__}", d=d, k=k,
                                  nz=nz, nsrc=nsrc, npar=npar, key=key))
    for variant in variants:
        _mig(t, d, k, npar, has_reading, variant)
    policies = ["raster", "region", "memory", "mpc"]
    if variants:  # the SAC-style MPC, through the exact adjoint where the model has one
        _mig_choose(t, variants[0])
        policies.append("mig")
    for policy in policies:
        for noisy in (False, True):
            _rollout(t, d, k, nz, nsrc, npar, policy, noisy, has_noise, has_reading)
    _state_codes(t, d, nsrc, npar, has_reading)
    for memory in (False, True):
        for noisy in (False, True):
            _score(t, d, k, nz, nsrc, npar, noisy, has_noise, has_reading, memory)
    return t.text() + _lanes_text(cls, d, k, nsrc, npar)


# --- the model's functions --------------------------------------------------------------

def _source_of(fn: object) -> str:
    py = getattr(fn, "py_func", fn)
    try:
        return inspect.getsource(py)  # type: ignore[arg-type]
    except (OSError, TypeError):
        code = py.__code__  # type: ignore[attr-defined]
        return repr((code.co_code, code.co_consts, code.co_names))


def _params(fn: object) -> tuple[str, ...]:
    py = getattr(fn, "py_func", fn)
    return tuple(inspect.signature(py).parameters)  # type: ignore[arg-type]


#: what the generated loops call: (name, parameters) of each of a model's functions
PROTOCOL = {"step": ("s", "row", "par"), "noise": ("s", "par", "z"),
            "reading": ("s", "sx", "sy", "par", "eps2"), "jacobian": ("s", "row", "par"),
            "adjoint": ("s", "s1", "row", "par", "lam"),
            "insertion": ("s", "s1", "row", "nominal", "par", "lam")}


def check_protocol(cls: type[CellModel]) -> None:
    """ModelError naming the change when a model's functions do not take the generator's
    arguments (docs/models.md §2), e.g. a step written as ``step(s, row, par, z, out)``."""
    for name, want in PROTOCOL.items():
        fn = getattr(cls, name, None)
        if fn is None:
            if name == "step":
                raise ModelError(f"{cls.__name__} has no step")
            continue
        got = _params(fn)
        if len(got) != len(want):
            old = " (the protocol before scalar steps, which wrote into out)" \
                if got and got[-1] == "out" else ""
            raise ModelError(
                f"{cls.__name__}.{name} takes ({', '.join(got)}){old}; the kernel generator "
                f"calls {name}({', '.join(want)}) with s and row as tuples and uses what it "
                "returns (docs/models.md §2)")
    if (getattr(cls, "adjoint", None) is None) != (getattr(cls, "insertion", None) is None):
        raise ModelError(f"{cls.__name__} gives one of adjoint and insertion; the exact "
                         "insertion gradient needs both (docs/models.md §4)")


#: the modules whose functions the generated text calls (inlined, so compiled into it)
_FLOOR = ("cyberfree.models.generate", "cyberfree.lanes",
          "cyberfree.code_index", "cyberfree.vmath")


def _module_text(name: str) -> str:
    """A module's source file, read (not imported), or its name where there is none."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):  # a module without a spec (``__main__`` of a notebook)
        spec = None
    origin = spec.origin if spec is not None else None
    if origin is None or not origin.endswith(".py"):
        return name
    return Path(origin).read_text(encoding="utf-8")


def _cache_root() -> Path:
    from ..cache import cache_dir

    return cache_dir() / "kernels"


def kernels_for(cls: type[CellModel], d: int, k: int, nsrc: int, npar: int) -> ModuleType:
    """The compiled kernels of model class ``cls`` for state dimension ``d``, mode row
    width ``k``, ``nsrc`` sources and ``npar`` step parameters (the generated module of
    :func:`source_text`). A cell of fewer than :data:`MIN_SOURCES` sources gets the module
    of that many, which reads its sources through :func:`pad_sources`."""
    return _kernels(cls, d, k, max(nsrc, MIN_SOURCES), npar)


@cache
def _kernels(cls: type[CellModel], d: int, k: int, nsrc: int, npar: int) -> ModuleType:
    """:func:`kernels_for` of a module's own source count: generated, written and loaded
    once per process."""
    check_protocol(cls)
    if not 0 <= cls.n_noise <= MAX_DRAWS:
        raise ModelError(f"{cls.__name__}.n_noise must be in 0..{MAX_DRAWS} normal "
                         f"draws per step; got {cls.n_noise}")
    fns = {name: getattr(cls, name, None) for name in PROTOCOL}
    # numba's cache of a file does not see a change in what it inlines from elsewhere: the
    # name covers the generator, the kernel modules it imports, and the model's own module
    blob = "\n".join([*(_module_text(m) for m in _FLOOR), _module_text(cls.__module__),
                      cls.__module__, cls.__qualname__, str(d), str(k), str(nsrc), str(npar),
                      str(cls.n_noise)]
                     + [_source_of(f) if f is not None else "-" for f in fns.values()])
    digest = hashlib.sha256(blob.encode()).hexdigest()[:16]
    safe = re.sub(r"[^A-Za-z0-9_]", "_", cls.kind)
    key = f"{safe}_{d}_{k}_{nsrc}_{npar}_{digest}"
    _BOUND[key] = tuple(fns.values())  # an absent one (None) is never called
    text = source_text(cls, key, d, k, nsrc, npar)
    root = _cache_root()
    root.mkdir(parents=True, exist_ok=True)
    path = root / f"cell_{key}.py"
    written = not path.exists() or path.read_text(encoding="utf-8") != text
    if written:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)  # never rewritten afterwards: numba's cache keys on the file
    if written or not os.path.exists(importlib.util.cache_from_source(str(path))):
        # its bytecode too, even where Python writes none (PYTHONDONTWRITEBYTECODE): a
        # process loads the long module without parsing it (written atomically)
        py_compile.compile(str(path), doraise=True)
    name = f"cyberfree_cell_kernels_{key}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


# --- one step of N independent lanes (the Gymnasium environments, docs/rl.md) ------------

def _advance(t: _Text, d: int, k: int, nz: int, nsrc: int, npar: int, has_noise: bool,
             has_reading: bool) -> None:
    """``advance`` (and ``advance_serial``, one thread for a few lanes): every lane one step
    under its given mode, its stage cost (the terminal cost added on its last step) and the
    code it then reads; with ``move`` false, only the code each lane reads where it is.

    Lane i is at step ``kstep[i]`` of an episode drawing noise as ``nidx[i]``; its draws
    and readings use the counters the rollout uses at that step, so an episode replayed
    here is the rollout's, number for number (docs/rl.md). One loop serves the quiet world
    too (no draws: what the noise adds is exactly 0.0), so a model compiles one function."""
    st = [f"S[{q}, lane]" for q in range(d)]
    s_lane = _tuple(st)
    args = ("states, nidx, kstep, move, nseed, sensor, draws, stride, steps, dt, eps2, par, "
            "sens, src, prows, goal, Q, P1, modes, cost, codes")
    head = [f"    src = pad_sources(src, {nsrc})", f"    pt = {_par_tuple('par', npar)}",
            "    n = states.shape[0]",
            "    cost = np.zeros(n)", "    codes = np.empty(n, np.int64)",
            "    nblocks = (n + BLOCK - 1) // BLOCK"]
    sig = ("(states, nidx, kstep, move, nseed, sensor, draws, stride, steps, dt, eps2, par, "
           "sens, src, prows, goal, Q, P1, modes)")
    call = f"N_CHUNKS, nblocks, {args.replace(' par,', ' pt,')})"
    t(0, f"def advance{sig}:",
      '    """Lanes (n, d) one step each, in place; returns (stage costs, codes): blocks of',
      '    lanes over fixed chunks."""', *head,
      f"    in_chunks(_block_advance, {call}", "    return cost, codes", "", "")
    t(0, f"def advance_serial{sig}:",
      '    """:func:`advance` in this thread (a few lanes: no hand-over to others)."""', *head,
      f"    _block_advance(0, {call}", "    return cost, codes", "", "")
    t(0, _LOOP, f"def _block_advance(c0, c1, nblocks, {args}):",
      '    """Chunks c0..c1 of the blocks of lanes one step (or, not moving, their readings)."""',
      *_DERIVED, *_CHUNK_BLOCKS)
    start = len(t.lines)
    _scratch(t, 1, "S, R, Z, Js, ld, cb, keys, ctrs", d, k, nz)
    t(0, "    n = states.shape[0]", "    nsrc = src.shape[0]",
      *[f"    g{q} = goal[{q}]" for q in range(d)],
      *[f"    Qd{q} = Q[{q}, {q}]" for q in range(d)],
      "    m = min(BLOCK, n - i0)",
      "    for lane in range(BLOCK):  # lanes past m copy the first lane; dropped",
      "        i = i0 + lane if lane < m else i0",
      *[f"        S[{q}, lane] = states[i, {q}]" for q in range(d)],
      "        keys[lane] = lane_key(skey, nidx[i])",
      "        ctrs[lane] = np.uint64(kstep[i] * stride)",
      "        a = np.uint32(modes[i])",
      *[f"        R[{j}, lane] = prows[a, {j}]" for j in range(k)])
    t(1, "if move:")
    if has_noise:
        t(2, "if draws:", "    for lane in range(BLOCK):")
        _draw_lines(t, 4, nz, "ctrs[lane]")
    nx = [f"x{q}" for q in range(d)]
    row = _tuple([f"R[{j}, lane]" for j in range(k)])
    e = [f"(x{q} - g{q})" for q in range(d)]
    for diag_v in (True, False):
        t(2, f"if {'' if diag_v else 'not '}diag:", "    for lane in range(BLOCK):",
          f"        {', '.join(nx)}, = model_step({s_lane}, {row}, par)")
        if has_noise:
            zs = _tuple([f"Z[{j}, lane]" for j in range(nz)])
            t(4, f"w = model_noise({s_lane}, par, {zs})",
              *[f"x{q} = x{q} + w[{q}]" for q in range(d)])
        t(4, *[f"S[{q}, lane] = x{q}" for q in range(d)],
          f"Js[lane] = dt * ({_quad('Q', e, diag_v)})")
    ef = [f"(S[{q}, lane] - g{q})" for q in range(d)]
    t(2, "for lane in range(m):  # the terminal cost on the last step, as the rollout adds it",
      "    i = i0 + lane",
      *[f"    states[i, {q}] = S[{q}, lane]" for q in range(d)],
      "    last = kstep[i] + 1 == steps",
      f"    cost[i] = Js[lane] + ({_quad('P1', ef, False)}) if last else Js[lane]",
      "for lane in range(BLOCK):  # the reading after the step is the next step's",
      "    ctrs[lane] += np.uint64(stride)")
    _read_all(t, 1, has_reading, st, nsrc)
    # block_receptor_noise with a counter per lane (lanes at different steps)
    t(1, "if sensor > 0.0:",
      "    for u in range(nsrc):",
      "        for lane in range(BLOCK):",
      "            ld[u, lane] = fast_log(ld[u, lane])",
      "    for p in range((nsrc + 1) // 2):",
      "        for lane in range(BLOCK):",
      "            z0, z1 = normal_pair(keys[lane], ctrs[lane] + np.uint64(p + 1))",
      "            ld[2 * p, lane] -= sensor * z0",
      "            ld[2 * p + 1, lane] -= sensor * z1",
      "block_codes(ld, sens, cb)", "for lane in range(m):", "    codes[i0 + lane] = cb[lane]")
    t.deeper(start, 2)
    t(0, "advance.loop = advance_serial.loop = _block_advance", "", "")


def _lanes_text(cls: type[CellModel], d: int, k: int, nsrc: int, npar: int) -> str:
    """The step-N-lanes shape (:func:`_advance`), appended to a model's generated module."""
    t = _Text()
    _advance(t, d, k, cls.n_noise, nsrc, npar, getattr(cls, "noise", None) is not None,
             cls.reading is not None)
    return t.text()
