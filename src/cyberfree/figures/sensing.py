"""Figures of sensing first (paper Fig. 12, 13, 14): continuous actuation per sensed region,
the colour code of source locations, the actuator subsets, and the projected designs.

A source location (x, y) is drawn in the colour RGB = ((x − x0)/(x1 − x0), 0.5,
(y − y0)/(y1 − y0)) — the paper's (x/4, 0.5, y/6) for D = [0, 4] × [0, 6] (docs/method.md §10.2).
Every function takes result data and returns a ``Figure``; nothing here simulates.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import networkx as nx
import numpy as np
from matplotlib.collections import PolyCollection

from ..metrics import fsm_nodes
from ..policies import ContinuousRegionPolicy, Policy
from ..scenario import Scenario
from ..sensors import RegionMap
from .common import (
    MODE_COLORS,
    axes_title,
    decorate_workspace,
    draw_fsm_edges,
    plot_bars,
    plot_fsm,
    plot_trajectories,
    tight_layout,
)
from .sensors import plot_regions

__all__ = [
    "location_rgb",
    "plot_location_colormap",
    "plot_continuous_policy",
    "plot_continuous_fsm",
    "plot_actuator_subset",
    "sensing_regions_figure",
    "source_locations_figure",
    "sensing_designs_figure",
]

_GREEN = 0.5  # the constant green of the paper's colour code


def _axes(ax, size=(4, 5.5)):
    if ax is None:
        fig, ax = plt.subplots(figsize=size)
        return fig, ax
    return ax.figure, ax


def location_rgb(scn: Scenario, xy: np.ndarray) -> np.ndarray:
    """Colour of source locations ``xy`` (..., 2): RGB = (x̂, 0.5, ŷ), x̂, ŷ ∈ [0, 1] over D."""
    (x0, x1), (y0, y1) = scn.bounds
    p = np.asarray(xy, dtype=float)
    r = np.clip((p[..., 0] - x0) / (x1 - x0), 0.0, 1.0)
    b = np.clip((p[..., 1] - y0) / (y1 - y0), 0.0, 1.0)
    return np.stack([r, np.full_like(r, _GREEN), b], axis=-1)


def plot_location_colormap(scn: Scenario, ax=None, *, resolution: int = 200,
                           title: str | None = None, alpha: float = 1.0, sources: bool = True,
                           corners: bool = True):
    """Fig. 13 left: every possible source location in its colour."""
    fig, ax = _axes(ax)
    (x0, x1), (y0, y1) = scn.bounds
    ny = max(2, int(resolution * (y1 - y0) / (x1 - x0)))
    xs = np.linspace(x0, x1, resolution)
    ys = np.linspace(y0, y1, ny)
    grid = np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1)
    ax.imshow(location_rgb(scn, grid), origin="lower", extent=(x0, x1, y0, y1),
              interpolation="bilinear", alpha=alpha)
    decorate_workspace(ax, scn, title, sources=sources)
    if corners:
        for lx, ly, text, ha, va in ((x0, y0, f"({x0:g}, {y0:g})", "left", "bottom"),
                                     (x1, y1, f"({x1:g}, {y1:g})", "right", "top")):
            ax.text(lx, ly, text, fontsize=6, ha=ha, va=va, color="w")
    return fig


def plot_continuous_policy(scn: Scenario, rmap: RegionMap,
                           locations: Mapping[int, tuple[float, float]], ax=None, *,
                           title: str | None = None, show_locations: bool = True):
    """Fig. 12 (b): each sensed region in the colour of its source location.

    With ``show_locations`` each location is marked (a dot in its colour) and tied to its
    region's centroid by a thin line, so where the source sits can be read off directly.
    """
    fig, ax = _axes(ax)
    goal = scn.goal_state[:2]
    loc = np.array([locations.get(int(c), goal) for c in rmap.codes], dtype=float)
    colors = location_rgb(scn, loc)
    ax.add_collection(PolyCollection([np.asarray(p) for p in rmap.polygons],
                                     facecolors=colors, edgecolors="k", linewidths=0.5))
    decorate_workspace(ax, scn, title, sources=False)
    if show_locations:
        for (cx, cy), (lx, ly), col in zip(rmap.centroids, loc, colors, strict=True):
            ax.plot([cx, lx], [cy, ly], "-", color="k", lw=0.4, alpha=0.6, zorder=3)
            ax.plot(lx, ly, "o", ms=4, mfc=col, mec="k", mew=0.5, zorder=4)
            ax.plot(cx, cy, ".", ms=2, color="k", zorder=4)
    for sx, sy in scn.source_xy:  # library sources, faint: they play no role here
        ax.plot(sx, sy, "o", ms=7, mfc="none", mec="w", mew=0.8, zorder=5)
    return fig


def plot_continuous_fsm(scn: Scenario, policy: ContinuousRegionPolicy, states: np.ndarray,
                        ax=None, *, title: str | None = None):
    """Row (b) of Fig. 14 for the continuous policy: FSM nodes in their location's colour."""
    fig, ax = _axes(ax)
    pos = np.asarray(states)[:, :, :2]
    labels, _ = fsm_nodes(policy, scn, pos)
    uniq, inv, counts = np.unique(labels.ravel(), return_inverse=True, return_counts=True)
    cx = np.bincount(inv, pos[..., 0].ravel()) / counts
    cy = np.bincount(inv, pos[..., 1].ravel()) / counts
    a = inv.reshape(labels.shape)
    pairs = np.unique(np.stack([a[:, :-1].ravel(), a[:, 1:].ravel()]), axis=1)
    g = nx.DiGraph()
    g.add_nodes_from(range(len(uniq)))
    g.add_edges_from((int(u), int(v)) for u, v in pairs.T if u != v)
    goal = scn.goal_state[:2]
    loc = np.array([policy.locations.get(int(c), goal) for c in uniq], dtype=float)
    layout = {k: (cx[k], cy[k]) for k in g.nodes}
    draw_fsm_edges(g, layout, ax)
    nx.draw_networkx_nodes(g, layout, ax=ax, node_size=30 + 200 * counts / counts.max(),
                           node_color=location_rgb(scn, loc), edgecolors="k", linewidths=0.5)
    decorate_workspace(ax, scn, title, sources=False)
    ax.set_axis_on()
    return fig


def plot_actuator_subset(scn: Scenario, subset: Sequence[int], ax=None, *,
                         title: str | None = None):
    """Fig. 13 right: the library sources, the subset's filled (in their location colour)."""
    fig, ax = _axes(ax)
    plot_location_colormap(scn, ax, alpha=0.35, sources=False, resolution=80,
                           corners=False)
    chosen = {int(a) for a in subset}
    rgb = location_rgb(scn, scn.source_xy)
    for k, (sx, sy) in enumerate(scn.source_xy, start=1):
        if k in chosen:
            ax.plot(sx, sy, "o", ms=13, mfc=rgb[k - 1], mec=MODE_COLORS.get(k, "k"), mew=2.2,
                    zorder=6)
            ax.annotate(str(k), (sx, sy), ha="center", va="center", fontsize=7,
                        color="w", weight="bold", zorder=7)
        else:
            ax.plot(sx, sy, "o", ms=9, mfc="none", mec="#888888", mew=0.8, ls="none",
                    zorder=6)
    axes_title(ax, title or f"{{{', '.join(str(a) for a in sorted(chosen))}}}", fontsize=9)
    return fig


# ----------------------------------------------------------------------------------------
# Paper figures
# ----------------------------------------------------------------------------------------
def sensing_regions_figure(scn: Scenario, rmap: RegionMap,
                           locations: Mapping[int, tuple[float, float]],
                           table: Mapping[int, int] | None = None, *,
                           projection_name: str = "{1..6}"):
    """Fig. 12: (a) the sensed regions; (b) the continuous policy; (c) its projection."""
    ncol = 3 if table is not None else 2
    fig, axes = plt.subplots(1, ncol, figsize=(3.6 * ncol, 5.2))
    plot_regions(scn, rmap, axes[0],
                 title=f"(a) {len(rmap.sensors)} sensors: {rmap.n_regions} regions")
    plot_continuous_policy(scn, rmap, locations, axes[1],
                           title="(b) continuous actuation (colour = source location)")
    if table is not None:
        plot_regions(scn, rmap, axes[2], table=table,
                     title=f"(c) projected onto {projection_name}")
    tight_layout(fig)
    return fig


def source_locations_figure(scn: Scenario, subsets: Sequence[Sequence[int]]):
    """Fig. 13: left, the colour of every source location; right, the actuator subsets."""
    k = len(subsets)
    fig = plt.figure(figsize=(3.4 + 2.2 * max(k, 1), 4.8))
    gs = fig.add_gridspec(1, k + 1, width_ratios=[1.6] + [1] * k)
    plot_location_colormap(scn, fig.add_subplot(gs[0, 0]),
                           title="source location → RGB = (x̂, 0.5, ŷ)")
    for c, subset in enumerate(subsets):
        plot_actuator_subset(scn, subset, fig.add_subplot(gs[0, c + 1]),
                             title=f"{len(subset)} actuators: "
                                   f"{{{', '.join(str(a) for a in subset)}}}")
    tight_layout(fig)
    return fig


def sensing_designs_figure(scn: Scenario, rmap: RegionMap, continuous: ContinuousRegionPolicy,
                           continuous_eval,
                           designs: Sequence[tuple[str, Policy, Mapping[int, int], object]]):
    """Fig. 14: the continuous policy beside the projected designs, rows as Fig. 5.

    ``continuous_eval`` and each design's evaluation are :class:`~cyberfree.metrics.Evaluation`
    records (states, entropy, kl_nats, mean_final_distance, mean_cost); ``designs`` holds
    ``(name, policy, table, evaluation)``. Rows: (a) policy, (b) FSM with h, (d) trajectories
    with KL and final distance; bottom: (c) h, (e) KL, (f) final distance and the mean cost.
    """
    cols = [("continuous", continuous, None, continuous_eval), *designs]
    k = len(cols)
    fig = plt.figure(figsize=(2.8 * k, 12.5))
    gs = fig.add_gridspec(4, 4 * k, height_ratios=[1, 1, 1, 0.62])
    for c, (name, policy, table, ev) in enumerate(cols):
        sl = slice(4 * c, 4 * c + 4)
        h = ev.entropy_nats
        kl = ev.kl_nats
        ax = fig.add_subplot(gs[0, sl])
        if table is None:
            plot_continuous_policy(scn, rmap, policy.locations, ax, show_locations=False,
                                   title="(a) continuous actuation")
        else:
            plot_regions(scn, rmap, ax, table=table, title=name)
        ax = fig.add_subplot(gs[1, sl])
        h_text = "(b) h = " if c == 0 else "h = "
        h_text += "—" if h is None else f"{h:.3f} nats"
        if table is None:
            plot_continuous_fsm(scn, policy, ev.states, ax, title=h_text)
        else:
            plot_fsm(scn, policy, ev.states, ax, title=h_text)
        plot_trajectories(scn, ev.states, fig.add_subplot(gs[2, sl]),
                          title=(f"{'(d) ' if c == 0 else ''}KL = "
                                 f"{'—' if kl is None else f'{kl:.3f}'}, "
                                 f"dist = {ev.mean_final_distance:.3f}"))
    names = [c[0] for c in cols]
    evs = [c[3] for c in cols]
    plot_bars(fig.add_subplot(gs[3, 0:k]), names, [e.entropy_nats for e in evs],
              "(c) graph entropy h (nats)", ".2f", highlight_first=True)
    plot_bars(fig.add_subplot(gs[3, k:2 * k]), names, [e.kl_nats for e in evs],
              "(e) K-L divergence to continuous MPC", ".3f", highlight_first=True)
    plot_bars(fig.add_subplot(gs[3, 2 * k:3 * k]), names, [e.mean_final_distance for e in evs],
              "(f) mean final distance", ".3f", highlight_first=True)
    plot_bars(fig.add_subplot(gs[3, 3 * k:4 * k]), names, [e.mean_cost for e in evs],
              "mean episode cost J", ".1f", highlight_first=True)
    tight_layout(fig)
    return fig
