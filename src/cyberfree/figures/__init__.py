"""Pictures from result objects (never simulates). Every plot takes an ``ax`` (or makes a
figure), draws, and returns the figure; colours of modes are the same everywhere.

The package imports matplotlib only when a plot function is first asked for: the colours
and the writing of figures (:mod:`~cyberfree.figures.writer`) need none of it.
"""

from __future__ import annotations

import importlib
from typing import Any

from .palette import MODE_COLORS
from .writer import figure_formats, figures_in_background, save_figure, save_plot

#: the plot helpers of :mod:`~cyberfree.figures.common`, imported on first use
_DRAWING = ("mode_cmap", "plot_fsm", "plot_policy_map", "plot_trajectories", "tight_layout")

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


def __getattr__(name: str) -> Any:
    if name in _DRAWING:
        return getattr(importlib.import_module(".common", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
