"""Figures of the sensor library and the projected designs (paper Fig. 7, 9, 10, 11).

Every function takes result data (scenario, sensors, region maps, tables, evaluations,
already-drawn hardware pictures) and returns a ``Figure``; nothing here simulates.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.patches import Polygon

from ..policies import Policy
from ..scenario import Scenario
from ..sensors import Comparator, RegionMap, bisector
from .common import (
    MODE_COLORS,
    axes_title,
    decorate_workspace,
    plot_bars,
    plot_fsm,
    plot_policy_map,
    plot_trajectories,
    tight_layout,
)

__all__ = [
    "plot_comparator",
    "plot_bisectors",
    "plot_regions",
    "plot_image",
    "plot_decision_diagram",
    "plot_circuit",
    "sensor_library_figure",
    "design_figure",
    "designs_figure",
]

#: qualitative colours for regions that carry no mode (Fig. 7b, 7c)
_REGION_PALETTE = plt.get_cmap("tab20").colors + plt.get_cmap("Pastel1").colors


def _axes(ax, size=(4, 5.5)):
    if ax is None:
        fig, ax = plt.subplots(figsize=size)
        return fig, ax
    return ax.figure, ax


def _segment_in_box(n: np.ndarray, c: float, bounds: np.ndarray) -> np.ndarray | None:
    """End points of the line n·p = c inside the box, or None when it misses the box."""
    (x0, x1), (y0, y1) = bounds
    pts = []
    if abs(n[1]) > 1e-12:
        for x in (x0, x1):
            y = (c - n[0] * x) / n[1]
            if y0 - 1e-9 <= y <= y1 + 1e-9:
                pts.append((x, y))
    if abs(n[0]) > 1e-12:
        for y in (y0, y1):
            x = (c - n[1] * y) / n[0]
            if x0 - 1e-9 <= x <= x1 + 1e-9:
                pts.append((x, y))
    if len(pts) < 2:
        return None
    pts_arr = np.unique(np.round(np.array(pts), 12), axis=0)
    if len(pts_arr) < 2:
        return None
    d = pts_arr @ np.array([-n[1], n[0]])
    return pts_arr[[int(np.argmin(d)), int(np.argmax(d))]]


def _half_plane(n: np.ndarray, c: float, bounds: np.ndarray) -> np.ndarray:
    """Polygon of the part of D where n·p < c (the side where the comparator reads 1)."""
    (x0, x1), (y0, y1) = bounds
    poly = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    s = poly @ n - c
    out = []
    for k in range(4):
        p, q = poly[k], poly[(k + 1) % 4]
        sp, sq = s[k], s[(k + 1) % 4]
        if sp <= 0:
            out.append(p)
        if (sp < 0 < sq) or (sq < 0 < sp):
            out.append(p + sp / (sp - sq) * (q - p))
    return np.array(out).reshape(-1, 2)


def plot_comparator(scn: Scenario, comp: Comparator, ax=None, *, title: str | None = None,
                    color: str = "#1f77b4"):
    """One comparator: its bisector over D (dashed) and the side where it reads 1 (shaded)."""
    fig, ax = _axes(ax)
    n, c = bisector(comp, scn)
    side = _half_plane(n, c, scn.bounds) if np.any(n) else np.zeros((0, 2))
    if len(side) >= 3:
        ax.add_patch(Polygon(side, closed=True, fc=color, alpha=0.18, ec="none"))
    seg = _segment_in_box(n, c, scn.bounds) if np.any(n) else None
    if seg is not None:
        ax.plot(seg[:, 0], seg[:, 1], "--", color=color, lw=1.4)
    for k in comp.pair0:  # ring the two compared sources
        sx, sy = scn.source_xy[k]
        ax.plot(sx, sy, "o", ms=15, mfc="none", mec=color, mew=1.5, zorder=7)
    decorate_workspace(ax, scn, comp.name if title is None else title)
    return fig


def plot_bisectors(scn: Scenario, classes: Sequence[Sequence[Comparator]], ax=None, *,
                   title: str | None = None):
    """Every comparator's bisector, one colour per equivalence class (docs/method.md §7.1)."""
    fig, ax = _axes(ax)
    cmap = plt.get_cmap("tab10")
    for k, cls in enumerate(classes):
        n, c = bisector(cls[0], scn)
        seg = _segment_in_box(n, c, scn.bounds) if np.any(n) else None
        label = " = ".join(s.name for s in cls)
        if seg is not None:
            ax.plot(seg[:, 0], seg[:, 1], "-", color=cmap(k % 10), lw=1.3, label=label)
    ax.legend(fontsize=5, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2,
              frameon=False)
    decorate_workspace(ax, scn, title)
    return fig


def plot_regions(scn: Scenario, rmap: RegionMap, ax=None, *,
                 table: Mapping[int, int] | None = None, labels: bool = True,
                 title: str | None = None):
    """The exact regions of a sensor set (region_map polygons), optionally coloured by mode.

    Without ``table`` each region has its own colour and is labelled with its index; with a
    table, regions take the colour of their mode and are labelled ``σm``.
    """
    fig, ax = _axes(ax)
    if table is None:
        colors = [_REGION_PALETTE[k % len(_REGION_PALETTE)] for k in range(rmap.n_regions)]
    else:
        colors = [MODE_COLORS.get(int(table.get(int(c), 0)), "#7f7f7f") for c in rmap.codes]
    if rmap.polygons:
        ax.add_collection(PolyCollection([np.asarray(p) for p in rmap.polygons],
                                         facecolors=colors, edgecolors="k", linewidths=0.6))
    else:  # readings that depend on more than the position: no map of D, labels at means
        ax.text(0.5, 0.01, "regions depend on the whole state: labels at their mean position",
                transform=ax.transAxes, ha="center", va="bottom", fontsize=6)
    if labels:
        names = scn.cell_model.mode_names(scn)
        fs = 7 if rmap.n_regions <= 12 else 5
        for k, (code, (cx, cy)) in enumerate(zip(rmap.codes, rmap.centroids, strict=True)):
            text = names[table.get(int(code), 0)] if table is not None else str(k + 1)
            ax.text(cx, cy, text, ha="center", va="center", fontsize=fs, zorder=4)
    decorate_workspace(ax, scn, title, sources=True)
    return fig


def plot_image(path: str | Path | None, ax, *, title: str | None = None,
               missing: str = "not drawn"):
    """Show a raster picture (PNG) on ``ax``; a note in its place when there is none."""
    ax.set_xticks([])
    ax.set_yticks([])
    for side in ax.spines.values():
        side.set_visible(False)
    p = None if path is None else Path(path)
    if p is not None and p.is_file() and p.suffix.lower() == ".png":
        ax.imshow(plt.imread(str(p)))
        ax.set_aspect("equal")
    else:
        ax.text(0.5, 0.5, missing if p is None else f"see {p.name}", ha="center",
                va="center", fontsize=8, transform=ax.transAxes)
    if title:
        axes_title(ax, title, fontsize=9)
    return ax.figure


def sensor_library_figure(scn: Scenario, single: Sequence[Comparator], set_map: RegionMap,
                          all_map: RegionMap, classes: Sequence[Sequence[Comparator]], *,
                          set_name: str = "medium"):
    """Fig. 7: (a) each comparator of a set alone; (b) the set's regions; (c) all regions.

    A fourth panel in row 2 draws every library bisector coloured by equivalence class.
    """
    ncol = max(len(single), 3)
    fig = plt.figure(figsize=(2.0 * ncol, 6.4))
    gs = fig.add_gridspec(2, ncol, height_ratios=[1, 1.45])
    for k, comp in enumerate(single):
        ax = fig.add_subplot(gs[0, k])
        plot_comparator(scn, comp, ax, title=f"(a) {comp.name}" if k == 0 else comp.name)
    bottom = gs[1, :].subgridspec(1, 3)
    plot_regions(scn, set_map, fig.add_subplot(bottom[0, 0]),
                 title=f"(b) {set_name}: {set_map.n_regions} regions")
    plot_regions(scn, all_map, fig.add_subplot(bottom[0, 1]),
                 title=f"(c) all {len(all_map.sensors)} distinct: {all_map.n_regions} regions")
    plot_bisectors(scn, classes, fig.add_subplot(bottom[0, 2]),
                   title=f"library: {sum(len(c) for c in classes)} comparators, "
                         f"{len(classes)} distinct")
    tight_layout(fig)
    return fig


def _figure_image(fig, dpi: int = 160) -> np.ndarray:
    """A figure rendered to an RGBA array (to place a self-contained drawing in a panel).
    The PNG in between is stored uncompressed: the same pixels (PNG is lossless) without
    deflating and inflating them (a third of the call)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight",
                pil_kwargs={"compress_level": 0})
    buf.seek(0)
    return plt.imread(buf)


def plot_decision_diagram(logic, ax, *, title: str | None = None):
    """The hardware layer's reduced decision diagram of ``logic``, drawn into ``ax``."""
    from ..hardware import decision_diagram_figure

    ax.imshow(_figure_image(decision_diagram_figure(logic, colors=MODE_COLORS)))
    ax.set_axis_off()
    if title:
        axes_title(ax, title, fontsize=9)
    return ax.figure


def plot_circuit(logic, ax, *, title: str | None = None):
    """The hardware layer's schemdraw circuit of ``logic``, drawn onto ``ax``."""
    from ..hardware import circuit_drawing

    circuit_drawing(logic, colors=MODE_COLORS, canvas=ax).draw(show=False)
    ax.set_axis_off()
    ax.set_aspect("equal")
    if title:
        axes_title(ax, title, fontsize=9)
    return ax.figure


def design_figure(scn: Scenario, name: str, rmap: RegionMap, table: Mapping[int, int], *,
                  logic=None, diagram_png: str | Path | None = None,
                  circuit_png: str | Path | None = None, summary: str | None = None):
    """Fig. 9 / Fig. 10: (a) sensors, (b) projected policy, (c) decision diagram, (d) circuit.

    (c) and (d) are drawn from ``logic`` (a ``hardware.LogicDesign``) by the hardware layer's
    own drawing code, the same pictures as its SVG exports; without ``logic``, PNG files
    ``diagram_png`` / ``circuit_png`` are shown instead.
    """
    n_sens = len(rmap.sensors)
    fig = plt.figure(figsize=(15, 5.4) if n_sens > 4 else (13, 4.6))
    gs = fig.add_gridspec(1, 4, width_ratios=[1, 1, 1.5, 1.9])
    ax = fig.add_subplot(gs[0, 0])
    for k, comp in enumerate(rmap.sensors):
        n, c = bisector(comp, scn)
        seg = _segment_in_box(n, c, scn.bounds) if np.any(n) else None
        if seg is not None:
            ax.plot(seg[:, 0], seg[:, 1], "--", lw=1.0, color="#444444")
            at = seg[0] + (0.12 + 0.76 * k / max(n_sens - 1, 1)) * (seg[1] - seg[0])
            ax.text(at[0], at[1], comp.name, fontsize=6, color="#1f3f7f", zorder=7,
                    bbox={"fc": "w", "ec": "none", "pad": 0.5, "alpha": 0.8})
    decorate_workspace(ax, scn, f"(a) {n_sens} sensors")
    plot_regions(scn, rmap, fig.add_subplot(gs[0, 1]), table=table,
                 title=f"(b) projected policy, {rmap.n_regions} regions")
    ax_dd, ax_c = fig.add_subplot(gs[0, 2]), fig.add_subplot(gs[0, 3])
    if logic is not None:
        plot_decision_diagram(logic, ax_dd, title="(c) decision diagram")
        plot_circuit(logic, ax_c, title="(d) circuit")
    else:
        plot_image(diagram_png, ax_dd, title="(c) decision diagram")
        plot_image(circuit_png, ax_c, title="(d) circuit")
    fig.suptitle(f"{name} design" + (f" — {summary}" if summary else ""), fontsize=10)
    tight_layout(fig)
    return fig


def designs_figure(scn: Scenario, columns: Sequence[tuple[str, Policy, object]]):
    """Fig. 11: the reference policy beside the designs, rows as Fig. 5.

    ``columns`` holds ``(name, policy, evaluation)`` with an :class:`Evaluation` (states,
    entropy, kl_nats, mean_final_distance). Rows: (a) policy, (b) FSM, (d) trajectories;
    bottom: (c) h, (e) KL, (f) final distance per column.
    """
    k = len(columns)
    fig = plt.figure(figsize=(2.7 * k, 12))
    gs = fig.add_gridspec(4, k * 3, height_ratios=[1, 1, 1, 0.6])
    for c, (name, policy, ev) in enumerate(columns):
        sl = slice(3 * c, 3 * c + 3)
        h = ev.entropy_nats
        kl = ev.kl_nats
        plot_policy_map(scn, policy, fig.add_subplot(gs[0, sl]), resolution=160,
                        title=f"(a) {name}" if c == 0 else name)
        plot_fsm(scn, policy, ev.states, fig.add_subplot(gs[1, sl]),
                 title=("h = " + ("—" if h is None else f"{h:.3f} nats")))
        plot_trajectories(scn, ev.states, fig.add_subplot(gs[2, sl]),
                          title=(f"KL = {'—' if kl is None else f'{kl:.3f}'}, "
                                 f"dist = {ev.mean_final_distance:.3f}"))
    names = [c[0] for c in columns]
    evs = [c[2] for c in columns]
    third = k
    plot_bars(fig.add_subplot(gs[3, 0:third]), names, [e.entropy_nats for e in evs],
              "(c) graph entropy h (nats)", ".2f")
    plot_bars(fig.add_subplot(gs[3, third:2 * third]), names, [e.kl_nats for e in evs],
              "(e) K-L divergence (nats)", ".3f")
    plot_bars(fig.add_subplot(gs[3, 2 * third:3 * third]), names,
              [e.mean_final_distance for e in evs], "(f) mean final distance", ".3f")
    tight_layout(fig)
    return fig
