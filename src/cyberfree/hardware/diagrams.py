"""Decision diagram (reduced, ordered, don't-care aware) and circuit diagram as SVG (Fig. 9-10).

Both figures are drawn without global state: the decision diagram on a bare matplotlib
``Figure`` (no pyplot, so no backend switch), the circuit with schemdraw's own SVG canvas.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
import schemdraw
import schemdraw.elements as elm
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse, FancyBboxPatch
from schemdraw import logic

from ._files import write_bytes_atomic
from .logic import ActuatorLogic, LogicDesign, NextStateLogic, Product, TruthTable

# --------------------------------------------------------------------------- decision diagram


@dataclass(frozen=True)
class DDNode:
    """A decision node on ``sensor`` (0-edge ``low``, 1-edge ``high``) or a leaf with ``mode``."""

    sensor: int | None
    low: int = -1
    high: int = -1
    mode: int | None = None
    next_state: int | None = None  # a leaf's next memory state (designs with memory)

    @property
    def is_leaf(self) -> bool:
        """True for a terminal node."""
        return self.sensor is None


@dataclass(frozen=True)
class DecisionDiagram:
    """Reduced ordered decision diagram over the input bits (sensors, then memory bits);
    leaves carry modes (and, with memory, the next memory state)."""

    nodes: tuple[DDNode, ...]
    root: int
    order: tuple[int, ...]

    @property
    def n_decisions(self) -> int:
        """Number of decision (non-leaf) nodes."""
        return sum(not n.is_leaf for n in self.nodes)

    def evaluate(self, codes: np.ndarray) -> np.ndarray:
        """Mode reached for each code by following the diagram."""
        codes = np.asarray(codes, dtype=np.int64)
        flat = codes.ravel()
        out = np.empty(flat.shape, dtype=np.int64)
        for i, c in enumerate(flat):
            node = self.nodes[self.root]
            while not node.is_leaf:
                assert node.sensor is not None
                node = self.nodes[node.high if (int(c) >> node.sensor) & 1 else node.low]
            assert node.mode is not None
            out[i] = node.mode
        return out.reshape(codes.shape)


class _Builder:
    """Hash-consing construction of a reduced ordered diagram from the occurring codes."""

    def __init__(self, truth: TruthTable, order: Sequence[int]) -> None:
        self.truth = truth
        self.order = tuple(order)
        self.nodes: list[DDNode] = []
        self.unique: dict[tuple[int | None, int, int, int | None, int | None], int] = {}

    def node(self, n: DDNode) -> int:
        key = (n.sensor, n.low, n.high, n.mode, n.next_state)
        if key not in self.unique:
            self.unique[key] = len(self.nodes)
            self.nodes.append(n)
        return self.unique[key]

    def build(self, codes: tuple[int, ...], pos: int) -> int:
        nxt = self.truth.next_state
        leaves = {(self.truth.table[c], nxt.get(c)) for c in codes}
        if len(leaves) == 1:
            mode, state = leaves.pop()
            return self.node(DDNode(None, mode=mode, next_state=state))
        s = self.order[pos]
        low = tuple(c for c in codes if not (c >> s) & 1)
        high = tuple(c for c in codes if (c >> s) & 1)
        # A branch holding no occurring code is all don't-cares: skip the test entirely.
        if not low:
            return self.build(high, pos + 1)
        if not high:
            return self.build(low, pos + 1)
        lo, hi = self.build(low, pos + 1), self.build(high, pos + 1)
        if lo == hi:
            return lo
        return self.node(DDNode(s, lo, hi))

    def diagram(self) -> DecisionDiagram:
        root = self.build(self.truth.codes, 0)
        return DecisionDiagram(tuple(self.nodes), root, self.order)


def _size(truth: TruthTable, order: Sequence[int]) -> int:
    """Number of decision nodes for an order."""
    return _Builder(truth, order).diagram().n_decisions


def decision_diagram(
    design: LogicDesign | TruthTable, order: Sequence[int] | None = None
) -> DecisionDiagram:
    """Reduced ordered decision diagram of the table, don't-care branches removed.

    ``order`` is the sensor test order (root first). By default it is chosen greedily:
    position by position, the sensor that gives the fewest decision nodes (ties keep
    the given sensor order). Memory bits are inputs like the sensors (docs/method.md §9.6).
    """
    truth = design.truth if isinstance(design, LogicDesign) else design
    n = truth.n_inputs
    if order is None:
        chosen: list[int] = []
        rest = list(range(n))
        while rest:
            best = min(
                rest,
                key=lambda v: (
                    _size(truth, [*chosen, v, *[r for r in rest if r != v]]),
                    rest.index(v),
                ),
            )
            chosen.append(best)
            rest.remove(best)
        order = chosen
    order = tuple(int(v) for v in order)
    if sorted(order) != list(range(n)):
        raise ValueError(f"order must be a permutation of 0..{n - 1}: {order}")
    return _Builder(truth, order).diagram()


def _default_color(mode: int) -> str:
    """Fallback leaf colour: light grey for mode 0, the tab10 cycle otherwise."""
    if mode == 0:
        return "#d9d9d9"
    return matplotlib.colors.to_hex(matplotlib.colormaps["tab10"]((mode - 1) % 10))


def _text_color(face: str) -> str:
    """Black or white, whichever reads better on ``face``."""
    r, g, b = matplotlib.colors.to_rgb(face)
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "white"


@dataclass
class _Layered:
    """Drawing graph of a diagram: rows, x positions, and edges as polylines via dummy points."""

    row: dict[tuple, int]
    x: dict[tuple, float]
    edges: list[tuple[list[tuple], int]]  # (chain of item keys, edge value 0/1)
    label: dict[tuple, int]  # item key -> dd node index (decision nodes and leaves)


def _layered(dd: DecisionDiagram, shared_leaves: bool) -> _Layered:
    """Layered layout: a row per tested sensor, dummies on long edges, barycentre ordering."""
    reach: list[int] = []
    seen: set[int] = set()
    stack = [dd.root]
    while stack:  # depth-first, low before high, for a stable left-to-right order
        i = stack.pop()
        if i not in seen:
            seen.add(i)
            reach.append(i)
            nd = dd.nodes[i]
            if not nd.is_leaf:
                stack += [nd.high, nd.low]
    rank = {s: p for p, s in enumerate(dd.order)}
    rows_used = sorted({rank[dd.nodes[i].sensor] for i in reach if not dd.nodes[i].is_leaf})
    row_of_pos = {p: r for r, p in enumerate(rows_used)}
    leaf_row = len(rows_used)
    row: dict[tuple, int] = {}
    label: dict[tuple, int] = {}
    for i in reach:
        nd = dd.nodes[i]
        if not nd.is_leaf:
            row[("n", i)] = row_of_pos[rank[nd.sensor]]
            label[("n", i)] = i
        elif shared_leaves or i == dd.root:
            row[("n", i)] = leaf_row
            label[("n", i)] = i
    edges: list[tuple[list[tuple], int]] = []
    for i in reach:
        nd = dd.nodes[i]
        if nd.is_leaf:
            continue
        for child, value in ((nd.low, 0), (nd.high, 1)):
            src = ("n", i)
            if dd.nodes[child].is_leaf and not shared_leaves:
                dst = ("leaf", i, value)  # its own copy right below the parent
                row[dst] = row[src] + 1
                label[dst] = child
            else:
                dst = ("n", child)
            chain = [src]
            for r in range(row[src] + 1, row[dst]):
                dummy = ("d", i, value, r)
                row[dummy] = r
                chain.append(dummy)
            chain.append(dst)
            edges.append((chain, value))
    up: dict[tuple, list[tuple[tuple, float]]] = {k: [] for k in row}
    down: dict[tuple, list[tuple[tuple, float]]] = {k: [] for k in row}
    for chain, value in edges:
        for k, (a, b) in enumerate(zip(chain, chain[1:], strict=False)):
            side = (value - 0.5) * 0.5 if k == 0 else 0.0  # low child left, high right
            up[b].append((a, side))
            down[a].append((b, -side))
    n_rows = max(row.values()) + 1
    members = [[k for k in row if row[k] == r] for r in range(n_rows)]
    first = {k: n for n, k in enumerate(row)}
    order_x: dict[tuple, float] = {}
    for r in range(n_rows):  # initial top-down barycentre ordering
        members[r].sort(
            key=lambda k: (
                float(np.mean([order_x[a] + s for a, s in up[k]])) if up[k] else 0.0,
                first[k],
            )
        )
        order_x.update({k: float(j) for j, k in enumerate(members[r])})
    for _ in range(3):  # a few down/up sweeps reduce crossings
        for rows, nbrs in ((range(n_rows - 2, -1, -1), down), (range(1, n_rows), up)):
            for r in rows:
                members[r].sort(
                    key=lambda k, nb=nbrs: (
                        float(np.mean([order_x[a] + s for a, s in nb[k]])) if nb[k] else order_x[k],
                        order_x[k],
                    )
                )
                order_x.update({k: float(j) for j, k in enumerate(members[r])})
    # Coordinates: each item near its parents' mean, at least one unit apart in its row.
    x: dict[tuple, float] = {}
    for r in range(n_rows):
        want = [
            float(np.mean([x[a] + 2 * s for a, s in up[k]])) if up[k] else 0.0 for k in members[r]
        ]
        pos = list(want)
        for j in range(1, len(pos)):
            pos[j] = max(pos[j], pos[j - 1] + 1.0)
        shift = float(np.mean(want) - np.mean(pos))
        x.update({k: p + shift for k, p in zip(members[r], pos, strict=True)})
    return _Layered(row, x, edges, label)


def decision_diagram_figure(
    design: LogicDesign,
    *,
    colors: Mapping[int, str] | None = None,
    order: Sequence[int] | None = None,
    title: str | None = None,
    shared_leaves: bool | None = None,
) -> Figure:
    """Matplotlib figure of the decision diagram (solid edge = sensor reads 1, dashed = 0);
    with memory, memory bits ``m0``, ``m1`` are tested like sensors and each leaf also
    shows the next memory state (``m→1``).

    ``shared_leaves``: draw one box per mode (the BDD's terminals) instead of a copy
    below each parent; by default copies, unless that would exceed 60 boxes.
    """
    dd = decision_diagram(design, order)
    if shared_leaves is None:
        shared_leaves = 2 * dd.n_decisions > 60
    lay = _layered(dd, shared_leaves)
    sensors = design.truth.inputs
    n_rows = max(lay.row.values()) + 1
    xs = list(lay.x.values())
    span = max(xs) - min(xs) + 1
    small = len(lay.label) <= 30
    fig = Figure(figsize=(min(60.0, max(3.5, 0.95 * span + 1.0)), max(2.5, 0.9 * n_rows + 0.8)))
    ax = fig.add_axes((0.01, 0.01, 0.98, 0.9 if title else 0.98))
    ax.set_axis_off()
    fs = 10 if small else 7

    def xy(k: tuple) -> tuple[float, float]:
        return lay.x[k], -float(lay.row[k])

    for chain, value in lay.edges:
        pts = np.array([xy(k) for k in chain])
        ax.plot(
            pts[:, 0],
            pts[:, 1],
            "-" if value else "--",
            color="#333333" if value else "#888888",
            lw=1.2,
            zorder=1,
        )
        if small:
            (x0, y0), (x1, y1) = pts[0], pts[1]
            ax.text(
                x0 + 0.38 * (x1 - x0),
                y0 + 0.38 * (y1 - y0),
                str(value),
                fontsize=fs - 2,
                ha="center",
                va="center",
                color="#333333",
                zorder=3,
                bbox={"boxstyle": "circle,pad=0.1", "fc": "white", "ec": "none"},
            )
    for key, i in lay.label.items():
        x0, y0 = xy(key)
        nd = dd.nodes[i]
        if nd.is_leaf:
            assert nd.mode is not None
            face = (colors or {}).get(nd.mode) or _default_color(nd.mode)
            ax.add_patch(
                FancyBboxPatch(
                    (x0 - 0.3, y0 - 0.2),
                    0.6,
                    0.4,
                    boxstyle="round,pad=0.02",
                    fc=face,
                    ec="black",
                    lw=1.0,
                    zorder=2,
                )
            )
            ax.text(
                x0,
                y0,
                f"σ{nd.mode}" if nd.next_state is None else f"σ{nd.mode}\nm→{nd.next_state}",
                ha="center",
                va="center",
                fontsize=fs,
                color=_text_color(face),
                zorder=4,
            )
        else:
            assert nd.sensor is not None
            ax.add_patch(Ellipse((x0, y0), 0.8, 0.5, fc="white", ec="black", lw=1.0, zorder=2))
            ax.text(x0, y0, sensors[nd.sensor], ha="center", va="center", fontsize=fs, zorder=4)
    ax.set_xlim(min(xs) - 0.6, max(xs) + 0.6)
    ax.set_ylim(-(n_rows - 1) - 0.45, 0.45)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def _save_figure_svg(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Render a matplotlib figure to SVG (text kept as text, stable ids) and write it atomically."""
    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "cyberfree"}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    return write_bytes_atomic(path, buf.getvalue())


def decision_diagram_svg(
    design: LogicDesign,
    path: str | os.PathLike[str],
    *,
    colors: Mapping[int, str] | None = None,
    order: Sequence[int] | None = None,
    title: str | None = None,
    shared_leaves: bool | None = None,
) -> Path:
    """Draw the reduced ordered decision diagram to an SVG file; leaves coloured by mode."""
    fig = decision_diagram_figure(
        design, colors=colors, order=order, title=title, shared_leaves=shared_leaves
    )
    return _save_figure_svg(fig, path)


# --------------------------------------------------------------------------- circuit diagram

_PITCH = 0.8  # horizontal distance between input rails
_TAP = 0.4  # vertical spacing of gate inputs schemdraw uses for > 3 inputs


def _gate_height(k: int) -> float:
    """Vertical room a k-input AND gate takes, including a gap."""
    return max(1.0, _TAP * k + 0.2) + 0.5


def circuit_drawing(
    design: LogicDesign,
    *,
    colors: Mapping[int, str] | None = None,
    canvas: str = "svg",
) -> schemdraw.Drawing:
    """Schemdraw drawing: comparator rails (and NOT-ed rails) -> AND per term -> OR -> enables."""
    d = schemdraw.Drawing(canvas=canvas, show=False)
    d.config(fontsize=11, lw=1.1)
    # Opening our drawing puts it on top of schemdraw's drawing stack, so a caller's own
    # open ``with Drawing()`` block does not collect our elements; every add is explicit.
    with d:
        if design.functions:
            _draw_circuit(d, design, colors or {})
        else:
            d.add(elm.Label().at((0, 0)).label("no actuator is ever enabled (every region: σ0)"))
    return d


def _draw_circuit(d: schemdraw.Drawing, design: LogicDesign, colors: Mapping[int, str]) -> None:
    """Add rails, NOT, AND and OR gates and the labelled enables of ``design`` to ``d``;
    with memory also the next-state outputs, each into the register bit whose output is
    the memory rail of the same name (``m0_next`` → register → ``m0``)."""
    truth = design.truth
    outputs = design.functions
    used = sorted({lit.sensor for a in outputs for t in a.terms for lit in t.literals})
    negated = {
        lit.sensor
        for a in outputs
        for t in a.terms
        for lit in t.literals
        if not lit.positive
    }
    positive = {
        lit.sensor for a in outputs for t in a.terms for lit in t.literals if lit.positive
    }

    # Rail x positions: true rail, then (if needed) its complement.
    rail_x: dict[tuple[int, bool], float] = {}
    x = 0.0
    for s in used:
        rail_x[(s, True)] = x
        x += _PITCH
        if s in negated:
            rail_x[(s, False)] = x
            x += _PITCH
        x += 0.3
    x_and = x + 0.6

    # Vertical plan: groups of terms per actuator, top to bottom.
    y_top = 0.0
    y = y_top - 2.6  # below the input labels and NOT gates
    plan: list[tuple[ActuatorLogic, list[tuple[Product | None, float]]]] = []
    for a in outputs:
        rows: list[tuple[Product | None, float]] = []
        for t in a.terms:
            h = _gate_height(len(t.literals))
            rows.append((t, y - h / 2))
            y -= h
        if not rows:  # an output that is never on (a state bit that stays 0): constant 0
            rows.append((None, y - 0.5))
            y -= 1.0
        plan.append((a, rows))
        y -= 0.6
    y_bottom = y + 0.6

    # Inputs, NOT gates and rails.
    for s in used:
        xt = rail_x[(s, True)]
        name = truth.inputs[s]
        label = name if s < truth.n_sensors else f"{name} (register)"
        d.add(elm.Dot(open=True).at((xt, y_top)).label(label, loc="top"))
        d.add(elm.Line().at((xt, y_top)).to((xt, y_bottom if s in positive else y_top - 0.5)))
        if s in negated:
            xc = rail_x[(s, False)]
            if s in positive:
                d.add(elm.Dot().at((xt, y_top - 0.5)))
            d.add(elm.Line().at((xt, y_top - 0.5)).to((xc, y_top - 0.5)))
            d.add(logic.Not().at((xc, y_top - 0.5)).down().length(1.6))
            d.add(elm.Line().at((xc, y_top - 2.1)).to((xc, y_bottom)))

    x_term_out = x_and + 2.0  # where every term's signal is available
    or_in_x = x_term_out + 0.5
    x_out = or_in_x + 3.6
    for func, rows in plan:
        outs: list[float] = []
        for t, yc in rows:
            if t is None:
                d.add(elm.Line().at((x_and, yc)).to((x_term_out, yc)).label("0", loc="left"))
                outs.append(yc)
                continue
            k = len(t.literals)
            if k == 0:
                d.add(elm.Line().at((x_and, yc)).to((x_term_out, yc)).label("1", loc="left"))
            elif k == 1:
                lit = t.literals[0]
                xr = rail_x[(lit.sensor, lit.positive)]
                d.add(elm.Dot().at((xr, yc)))
                d.add(elm.Line().at((xr, yc)).to((x_term_out, yc)))
            else:
                gate = d.add(logic.And(inputs=k).right().anchor("out").at((x_term_out, yc)))
                # in1 is the top input; feed inputs left to right by rail position.
                lits = sorted(t.literals, key=lambda li: rail_x[(li.sensor, li.positive)])
                for j, lit in enumerate(lits):
                    xr = rail_x[(lit.sensor, lit.positive)]
                    pin = gate.absanchors[f"in{j + 1}"]
                    d.add(elm.Dot().at((xr, pin[1])))
                    d.add(elm.Line().at((xr, pin[1])).to(pin))
            outs.append(yc)
        label = func.output
        color = None if isinstance(func, NextStateLogic) else colors.get(func.mode)
        if len(outs) == 1:
            end = d.add(elm.Line().at((x_term_out, outs[0])).to((x_out, outs[0])))
        else:
            k = len(outs)
            yc = (outs[0] + outs[-1]) / 2
            orgate = d.add(logic.Or(inputs=k).right().anchor("out").at((x_out - 0.6, yc)))
            for j, yo in enumerate(outs):
                pin = orgate.absanchors[f"in{j + 1}"]
                # Nested vertical jogs (outermost term furthest right) so wires never cross.
                jog = or_in_x + 0.15 + 0.22 * abs(j - (k - 1) / 2)
                jog = min(jog, pin[0] - 0.1)
                d.add(elm.Line().at((x_term_out, yo)).to((jog, yo)))
                d.add(elm.Line().at((jog, yo)).to((jog, pin[1])))
                d.add(elm.Line().at((jog, pin[1])).to(pin))
            end = d.add(elm.Line().at(orgate.absanchors["out"]).to((x_out, yc)))
        tail = end.absanchors["end"]
        if isinstance(func, NextStateLogic):
            _draw_register(d, tail, func, rail_x.get((truth.n_sensors + func.mode, True)),
                           y_top)
            continue
        dot = elm.Dot(open=True).at(tail).label(label, loc="right")
        if color:
            dot = dot.color(color)
        d.add(dot)


def _draw_register(d: schemdraw.Drawing, tail: tuple[float, float], func: NextStateLogic,
                   rail: float | None, y_top: float) -> None:
    """A D flip-flop (clocked at the sampling period, reset to 0) taking ``func``'s output;
    its Q output runs back over the top to the memory rail it feeds (if the logic reads it)."""
    name = func.output.removesuffix("_next")
    ff = d.add(elm.Ic(pins=[elm.IcPin(name="D", side="left"),
                            elm.IcPin(name=">", side="left"),
                            elm.IcPin(name="Q", side="right"),
                            elm.IcPin(name="R", side="bot")],
                      size=(1.8, 1.6)).label(f"{name} register", loc="top").anchor("D")
               .at(tail))
    d.add(elm.Line().at(ff.absanchors[">"]).left().length(0.5).label("clk", loc="left"))
    d.add(elm.Line().at(ff.absanchors["R"]).down().length(0.5).label("rst", loc="bottom"))
    q = ff.absanchors["Q"]
    if rail is None:  # the logic never reads this bit: the register output just ends
        d.add(elm.Dot(open=True).at(q).label(name, loc="right"))
        return
    top = y_top + 0.9
    d.add(elm.Line().at(q).to((q[0] + 0.5, q[1])))
    d.add(elm.Line().at((q[0] + 0.5, q[1])).to((q[0] + 0.5, top)))
    d.add(elm.Line().at((q[0] + 0.5, top)).to((rail, top)))
    d.add(elm.Line().at((rail, top)).to((rail, y_top)))


def circuit_svg(
    design: LogicDesign,
    path: str | os.PathLike[str],
    *,
    colors: Mapping[int, str] | None = None,
) -> Path:
    """Draw the circuit (comparators -> NOT/AND/OR -> actuator enables) to an SVG file."""
    d = circuit_drawing(design, colors=colors, canvas="svg")
    d.draw(show=False)
    return write_bytes_atomic(path, d.get_imagedata("svg"))
