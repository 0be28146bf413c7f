"""Tables against each other: one design's (cost, KL) table front, two sweeps' fronts."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["table_front_figure", "compare_figure"]


def table_front_figure(cost: Sequence[float], kl: Sequence[float],
                       marks: Mapping[str, tuple[float, float]], title: str):
    """The Pareto set of a design's tables over (cost, KL) as a staircase, with the projected
    and optimised tables (``marks``: label → (cost, KL)) marked."""
    cost, kl = np.asarray(cost, dtype=float), np.asarray(kl, dtype=float)
    fig, ax = plt.subplots(figsize=(6.2, 4.4), constrained_layout=True)
    order = np.argsort(cost)
    ax.step(cost[order], kl[order], where="post", color="0.6", lw=1, zorder=1)
    ax.scatter(cost, kl, s=22, c="C0", edgecolor="k", lw=0.3, zorder=2,
               label=f"Pareto tables ({len(cost)})")
    for (label, (c, k)), marker, color in zip(marks.items(), "os^D", ("C3", "C2", "C1", "C4"),
                                              strict=False):
        ax.scatter([c], [k], marker=marker, s=90, facecolor="none", edgecolor=color, lw=1.8,
                   zorder=3, label=label)
    ax.set_xlabel("mean cost J (evaluation starts)")
    ax.set_ylabel("KL to the discrete MPC (nats)")
    ax.legend(fontsize=8, framealpha=0.9)
    ax.set_title(title, fontsize=10)
    return fig


def compare_figure(fronts: Mapping[str, np.ndarray], objectives: Sequence[str],
                   labels: Sequence[str]):
    """Two (or more) sweeps' front members, objective pairs side by side (label → (n, k))."""
    k = len(objectives)
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)][:3]
    fig, axes = plt.subplots(1, len(pairs), figsize=(5.2 * len(pairs), 4.2),
                             constrained_layout=True, squeeze=False)
    for ax, (i, j) in zip(axes[0], pairs, strict=True):
        for (name, vals), marker, color in zip(fronts.items(), "ox^", ("C0", "C3", "C2"),
                                               strict=False):
            ax.scatter(vals[:, i], vals[:, j], s=16, marker=marker, c=color, lw=0.8,
                       label=f"{name} ({len(vals)})", alpha=0.8)
        ax.set_xlabel(labels[i])
        ax.set_ylabel(labels[j])
    axes[0][0].legend(fontsize=8, framealpha=0.9)
    fig.suptitle("fronts compared", fontsize=10)
    return fig
