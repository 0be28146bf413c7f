"""Figures of the actuation-first section: Fig. 3 (MIG line search along a line), Fig. 4
(the chattering policy) and Fig. 5 (the iterates of Algorithm 1). From result objects only.
Modes are labelled by the cell model's mode names.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch

from ..scenario import Scenario
from ..synthesis.chattering import ChatteringResult
from ..synthesis.line_search import ActuationFirstResult, MigProfile
from .common import (
    MODE_COLORS,
    axes_title,
    plot_fsm,
    plot_policy_map,
    plot_trajectories,
    tight_layout,
)

__all__ = ["plot_line_search_profile", "plot_chattering", "plot_iterates"]

_LEVELS = ("(a) minimum complexity", "(b) low complexity", "(c) high complexity")


def _mode_legend(fig, scn: Scenario) -> None:
    """A legend of the mode colours by name, for a cell whose modes are not the numbered
    sources the workspace shows (the point cell's σn attracts to source n)."""
    if scn.cell_model.modes_are_sources:
        return
    names = scn.cell_model.mode_names(scn)
    handles = [Patch(facecolor=MODE_COLORS.get(i, "#7f7f7f"), edgecolor="k", lw=0.5,
                     label=name) for i, name in enumerate(names)]
    fig.legend(handles=handles, ncol=len(names), fontsize=7, loc="lower center",
               frameon=False, title="modes", title_fontsize=7)


def _runs(values: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal runs (start, stop, value) of equal entries of a 1-D array."""
    cut = np.flatnonzero(np.diff(values)) + 1
    starts = np.concatenate([[0], cut])
    stops = np.concatenate([cut, [len(values)]])
    return [(int(a), int(b), int(values[a])) for a, b in zip(starts, stops, strict=True)]


def plot_line_search_profile(scn: Scenario, profile: MigProfile,
                             gammas: Sequence[float] | None = None):
    """Fig. 3: ``σ⁰ − γ·d⁰`` per mode along a line, for three step sizes γ.

    Each panel draws, for every mode i, ``[σ⁰ = i] − γ·d_i`` against the position on the
    line (symmetric-log scale: linear within ±1); the background is the mode the update
    rule assigns there (the largest curve, docs/method.md §6.1); where σ⁰ is σ0 its curve is the
    dashed level 1 that another mode must overtake.
    """
    gammas = tuple(profile.gammas if gammas is None else gammas)
    fig, axes = plt.subplots(len(gammas), 1, figsize=(7.0, 2.3 * len(gammas)), sharex=True)
    axes = np.atleast_1d(axes)
    s = profile.coordinate
    edges = np.concatenate([[s[0]], (s[1:] + s[:-1]) / 2, [s[-1]]])
    n_modes = profile.mig.shape[1]
    names = scn.cell_model.mode_names(scn)
    for j, (ax, g) in enumerate(zip(axes, gammas, strict=True)):
        vals = profile.values(g)
        assigned = profile.assigned(g)
        for a, b, m in _runs(assigned):
            ax.axvspan(edges[a], edges[b], color=MODE_COLORS.get(m, "#7f7f7f"), alpha=0.35,
                       lw=0)
        for i in range(n_modes):
            # σ0's own colour is the background grey; draw its curve dark and dashed
            ax.plot(s, vals[:, i], color=MODE_COLORS.get(i, "#7f7f7f") if i else "#333333",
                    ls="-" if i else "--", lw=1.6 if i else 1.0, label=names[i])
        ax.set_yscale("symlog", linthresh=1.0)
        n_used = len(np.unique(assigned))
        n_switch = int((np.diff(assigned) != 0).sum())
        label = _LEVELS[j] if j < len(_LEVELS) else f"γ #{j + 1}"
        axes_title(ax, f"{label}: γ = {g:.3g} — {n_used} mode{'s' * (n_used != 1)}, "
                       f"{n_switch} switch{'es' * (n_switch != 1)}",
                   fontsize=9)
        ax.set_ylabel("σ⁰ − γ d⁰")
    fixed = "x" if profile.axis == "y" else "y"
    fixed_at = profile.positions[0, 0 if fixed == "x" else 1]
    axes[-1].set_xlabel(f"{profile.axis} along the line {fixed} = {fixed_at:.3f}")
    axes[0].legend(ncol=n_modes, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, 1.45),
                   frameon=False)
    tight_layout(fig)
    return fig


def plot_chattering(scn: Scenario, chat: ChatteringResult, ax=None):
    """Fig. 4: the chattering policy map, its graph entropy in the title."""
    nx_cells = chat.policy.shape[0]
    title = (f"chattering policy: h = {chat.entropy_nats:.4f} nats, {chat.nodes} nodes"
             if np.isfinite(chat.entropy_nats) else "chattering policy")
    fig = plot_policy_map(scn, chat.policy, ax=ax, resolution=4 * nx_cells, title=title)
    if ax is None:
        _mode_legend(fig, scn)
        fig.subplots_adjust(bottom=0.12)
    return fig


def _value_panel(ax, text: str, colour: str = "k") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=11, color=colour,
            transform=ax.transAxes)
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def plot_iterates(scn: Scenario, result: ActuationFirstResult,
                  columns: Sequence[int] | None = None, *, max_lines: int = 1000):
    """Fig. 5: one column per iterate; rows (a) policy, (b) FSM, (c) h, (d) trajectories,
    (e) KL to the MPC, (f) mean final distance.

    Needs the iterates' evaluation trajectories (a fresh :func:`actuation_first` result,
    not one loaded from the disk cache).
    """
    if not result.has_trajectories:
        raise ValueError("these iterates carry no trajectories (loaded from the cache); "
                         "run actuation_first to draw Fig. 5")
    its = [result.iterates[k] for k in (columns if columns is not None
                                        else range(len(result.iterates)))]
    n = len(its)
    (x0, x1), (y0, y1) = scn.bounds
    w = 1.9
    hmap = w * (y1 - y0) / (x1 - x0)
    ratios = [hmap, hmap, 0.35, hmap, 0.35, 0.35]
    fig, axes = plt.subplots(6, n, figsize=(w * n + 0.6, sum(ratios) + 0.6),
                             gridspec_kw={"height_ratios": ratios}, squeeze=False)
    for c, it in enumerate(its):
        head = f"k = {it.k}" + ("" if it.gamma is None else f", γ = {it.gamma:.3g}")
        plot_policy_map(scn, it.policy, ax=axes[0, c], title=head)
        plot_fsm(scn, it.policy, it.positions, ax=axes[1, c],
                 title=f"{it.nodes} node{'s' * (it.nodes != 1)}")
        axes[1, c].set_xticks([])
        axes[1, c].set_yticks([])
        _value_panel(axes[2, c], f"h = {it.entropy_nats:.3f}")
        plot_trajectories(scn, it.positions, ax=axes[3, c], max_lines=max_lines)
        for artist in (*axes[3, c].lines, *axes[3, c].collections):
            artist.set_rasterized(True)  # keeps the SVG small
        _value_panel(axes[4, c], f"KL = {it.kl_nats:.3f}")
        _value_panel(axes[5, c], f"d = {it.mean_final_distance:.3f}")
    for r, label in enumerate("abcdef"):
        axes[r, 0].annotate(f"({label})", xy=(-0.12, 0.5), xycoords="axes fraction",
                            ha="right", va="center", fontsize=11, fontweight="bold")
    fig.suptitle(f"Algorithm 1 iterates — stopped: {result.stop_reason.value}",
                 fontsize=10)
    _mode_legend(fig, scn)
    bottom = 0.01 if scn.cell_model.modes_are_sources else 0.5 / fig.get_figheight()
    # fixed margins: tight_layout over 6·n axes costs more than the drawing
    fig.subplots_adjust(left=0.6 / fig.get_figwidth(), right=0.99, bottom=bottom,
                        top=1 - 0.55 / fig.get_figheight(), wspace=0.08, hspace=0.2)
    return fig
