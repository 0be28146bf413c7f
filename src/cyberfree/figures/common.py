"""Shared drawing: mode colours, policy maps, FSM graphs, Monte-Carlo trajectories.

Pattern for every plot here: take result data and an optional ``ax``; draw; label; return
the ``Figure``. Nothing simulates. Saving goes through :func:`~cyberfree.figures.writer.save_figure`
(atomic).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import matplotlib

if "inline" not in matplotlib.get_backend():  # a notebook keeps showing its figures
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.layout_engine import TightLayoutEngine  # noqa: E402

from ..metrics import fsm_nodes, transition_counts  # noqa: E402
from ..policies import Policy  # noqa: E402
from ..scenario import Scenario  # noqa: E402
from .palette import MODE_COLORS  # noqa: E402


def mode_cmap(n_modes: int) -> ListedColormap:
    """Colour map whose integer k is mode k's colour."""
    return ListedColormap([MODE_COLORS.get(k, "#7f7f7f") for k in range(n_modes)])


def _axes(ax):
    if ax is None:
        fig, ax = plt.subplots(figsize=(4, 5.5))
        return fig, ax
    return ax.figure, ax


def decorate_workspace(ax, scn: Scenario, title: str | None, sources: bool = True) -> None:
    """Frame ``ax`` on the workspace: sources (numbered, in their mode colours), goal, title."""
    (x0, x1), (y0, y1) = scn.bounds
    if sources:
        for k, (sx, sy) in enumerate(scn.source_xy, start=1):
            ax.plot(sx, sy, "o", ms=9, mfc=MODE_COLORS.get(k, "k"), mec="k", zorder=5)
            ax.annotate(str(k), (sx, sy), ha="center", va="center", fontsize=6, color="w",
                        zorder=6)
    g = scn.goal_state
    ax.plot(g[0], g[1], "*", ms=12, color="gold", mec="k", zorder=6)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        axes_title(ax, title, fontsize=9)


def plot_policy_map(scn: Scenario, policy: Policy, ax=None, *, resolution: int = 200,
                    title: str | None = None):
    """Row (a) of Fig. 5: the mode applied at every position of the workspace (at rest)."""
    fig, ax = _axes(ax)
    (x0, x1), (y0, y1) = scn.bounds
    ny = int(resolution * (y1 - y0) / (x1 - x0))
    xs = np.linspace(x0, x1, resolution)
    ys = np.linspace(y0, y1, ny)
    grid = np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1)
    modes = policy.actuators(scn, grid)
    n = scn.n_modes
    ax.imshow(modes, origin="lower", extent=(x0, x1, y0, y1), cmap=mode_cmap(n),
              vmin=-0.5, vmax=n - 0.5, interpolation="nearest")
    decorate_workspace(ax, scn, title)
    return fig


def plot_trajectories(scn: Scenario, states: np.ndarray, ax=None, *, title: str | None = None,
                      max_lines: int = 1000, color: str = "k", alpha: float = 0.15):
    """Row (d) of Fig. 5: Monte-Carlo trajectories (positions of ``states`` (n, T, ≥2))."""
    fig, ax = _axes(ax)
    pos = np.asarray(states)[:max_lines, :, :2]
    segs = np.full((pos.shape[0], pos.shape[1] + 1, 2), np.nan)
    segs[:, :-1] = pos
    flat = segs.reshape(-1, 2)
    ax.plot(flat[:, 0], flat[:, 1], "-", color=color, lw=0.4, alpha=alpha)
    ax.plot(pos[:, -1, 0], pos[:, -1, 1], ".", color="tab:red", ms=1.5, alpha=0.5)
    decorate_workspace(ax, scn, title)
    return fig


def plot_fsm(scn: Scenario, policy: Policy, states: np.ndarray, ax=None, *,
             title: str | None = None, max_nodes: int = 400):
    """Row (b) of Fig. 5: the FSM, nodes at their mean visited position, edges observed."""
    fig, ax = _axes(ax)
    pos = np.asarray(states)[:, :, :2]
    labels, _ = fsm_nodes(policy, scn, pos)
    modes = policy.actuators(scn, pos)
    flat_l = labels.ravel()
    uniq, inv, counts = np.unique(flat_l, return_inverse=True, return_counts=True)
    keep = np.argsort(-counts)[:max_nodes]
    g = nx.DiGraph()
    cx = np.bincount(inv, pos[..., 0].ravel()) / counts
    cy = np.bincount(inv, pos[..., 1].ravel()) / counts
    node_mode = np.zeros(len(uniq), np.int64)
    node_mode[inv] = modes.ravel()
    for k in keep:
        g.add_node(int(k))
    src_nodes, dst_nodes, _ = transition_counts(inv.reshape(labels.shape))
    for u, v in zip(src_nodes, dst_nodes, strict=True):
        if u != v and u in g and v in g:
            g.add_edge(int(u), int(v))
    layout = {k: (cx[k], cy[k]) for k in g.nodes}
    sizes = 30 + 200 * (counts[list(g.nodes)] / counts.max())
    draw_fsm_edges(g, layout, ax)
    nx.draw_networkx_nodes(g, layout, ax=ax, node_size=sizes, edgecolors="k", linewidths=0.5,
                           node_color=[MODE_COLORS.get(int(node_mode[k]), "#7f7f7f")
                                       for k in g.nodes])
    decorate_workspace(ax, scn, title, sources=False)
    ax.set_axis_on()
    return fig


def draw_fsm_edges(g: nx.DiGraph, layout: dict, ax) -> None:
    """The FSM's transitions as networkx arrows on ``ax``, whose limits the caller sets
    (:func:`decorate_workspace`). networkx adds each arrow with ``ax.add_patch``, which
    widens the data limits by the arrow's path: shrunk to its nodes by bisection in
    display space, a third of building an FSM panel, for limits no panel uses. The axes'
    limits update is switched off for the call (an instance attribute shadowing
    matplotlib's ``Axes._update_patch_limits``; were it renamed, only the time would
    change). The same figures, to the byte."""
    ax._update_patch_limits = _no_limits
    try:
        nx.draw_networkx_edges(g, layout, ax=ax, width=0.6, alpha=0.5, arrowsize=6,
                               edge_color="#444444")
    finally:
        del ax._update_patch_limits


def _no_limits(_patch) -> None:
    """What an added patch does to the data limits within :func:`draw_fsm_edges`."""


def plot_bars(ax, names: Sequence[str], values: Sequence[float | None], title: str,
              fmt: str, *, highlight_first: bool = False) -> None:
    """One bar per design with its value printed on top (rows c, e, f of the design figures);
    ``highlight_first`` marks the first bar as the reference."""
    vals = [np.nan if v is None else float(v) for v in values]
    colors = ["#7f9fbf"] * len(vals)
    if highlight_first and colors:
        colors[0] = "#c9a35b"
    bars = ax.bar(range(len(names)), vals, color=colors, edgecolor="k", lw=0.5)
    for b, v in zip(bars, vals, strict=True):
        if np.isfinite(v):
            ax.text(b.get_x() + b.get_width() / 2, b.get_height(), format(v, fmt),
                    ha="center", va="bottom", fontsize=7)
    ax.set_xticks(range(len(names)), names, fontsize=7)
    ax.tick_params(axis="y", labelsize=7)
    axes_title(ax, title, fontsize=9)
    ax.margins(y=0.18)


def axes_title(ax, text: str, **kwargs: Any) -> None:
    """``ax.set_title(text, **kwargs)`` at the top of the axes (y = 1), where matplotlib's
    automatic placement puts it when no tick label or axis label is above the axes: the
    automatic placement measures the axes' y tick labels again at every draw (a few percent
    of drawing the reproduction's figures; the same PNGs)."""
    ax.set_title(text, y=1.0, **kwargs)


def tight_layout(fig: Figure) -> Figure:
    """``fig.tight_layout()`` that leaves no layout engine on ``fig``: the figure's
    ``tight_layout`` leaves a placeholder engine, and ``savefig`` draws a figure with any
    engine once, unrendered, before each format it writes (about a fifth of writing one)."""
    TightLayoutEngine().execute(fig)
    return fig


