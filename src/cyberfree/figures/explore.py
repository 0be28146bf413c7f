"""The design space at a glance: every design by complexity and embodiment, its front."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["front_figure"]

_NAMED_MARKERS = {"low": "v", "medium": "D", "high": "^"}


def front_figure(cols: Mapping[str, np.ndarray], front, named: Mapping[str, dict | None],
                 baselines: Mapping[str, Mapping]):
    """Two panels, h vs KL and h vs cost: every design grey, the front (over the sweep's
    objectives) coloured by mean cost, the paper's designs and the baselines marked."""
    h = np.asarray(cols["entropy_nats"], dtype=float)
    kl = np.asarray(cols["kl_nats"], dtype=float)
    cost = np.asarray(cols["mean_cost"], dtype=float)
    on = np.asarray(front.on_front, dtype=bool)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    for ax, y, label in ((axes[0], kl, "KL to the discrete MPC (nats)"),
                         (axes[1], cost, "mean cost J")):
        ax.scatter(h[~on], y[~on], s=2, c="0.78", lw=0, rasterized=True,
                   label=f"designs ({(~on).sum()})")
        sc = ax.scatter(h[on], y[on], s=14, c=cost[on], cmap="viridis", lw=0.3,
                        edgecolor="k", label=f"front ({on.sum()})", zorder=3)
        for name, rec in named.items():
            if rec is None:
                continue
            m = rec["metrics"]
            yv = m["kl_nats"] if y is kl else m["mean_cost"]
            ax.scatter([m["entropy_nats"]], [yv], marker=_NAMED_MARKERS.get(name, "o"), s=70,
                       facecolor="none", edgecolor="C3", lw=1.6, zorder=4,
                       label=f"paper: {name}")
        zero = baselines["sigma0"]
        mpc = baselines["mpc"]
        key = "kl_nats" if y is kl else "mean_cost"
        ax.axhline(zero[key], color="C1", ls="--", lw=1, label="σ0 (null policy)")
        ax.axhline(mpc[key], color="C0", ls=":", lw=1.2, label="discrete MPC")
        ax.set_xlabel("design complexity h (nats)")
        ax.set_ylabel(label)
    fig.colorbar(sc, ax=axes, label="mean cost J (front)", shrink=0.85)
    axes[0].legend(fontsize=7, loc="upper right", framealpha=0.9)
    fig.suptitle(f"{len(h)} designs, front over {', '.join(front.objectives)}", fontsize=10)
    return fig
