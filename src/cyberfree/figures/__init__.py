"""Pictures from result objects (never simulates). Every plot takes an ``ax`` (or makes a
figure), draws, and returns the figure; colours of modes are the same everywhere.
"""

from .common import (
    MODE_COLORS,
    figure_formats,
    figures_in_background,
    mode_cmap,
    plot_fsm,
    plot_policy_map,
    plot_trajectories,
    save_figure,
    save_plot,
    tight_layout,
)

__all__ = [
    "MODE_COLORS",
    "figure_formats",
    "figures_in_background",
    "mode_cmap",
    "plot_fsm",
    "plot_policy_map",
    "plot_trajectories",
    "save_figure",
    "save_plot",
    "tight_layout",
]
