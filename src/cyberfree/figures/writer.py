"""Writing figures: where (formats, resolution), when (now, or by background writers while
the caller computes) and how (atomically, laid out once for every format).

Nothing here imports matplotlib until a figure is drawn in this process: a caller that
hands its figures to the writers, naming their plot functions (``"sensors.design_figure"``),
never loads it.
"""

from __future__ import annotations

import importlib
import os
import signal
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from contextvars import ContextVar
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..io import atomic_path
from ..workers import hand_over, in_background

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.transforms import Bbox

__all__ = ["figure_formats", "figures_in_background", "save_figure", "save_plot"]

#: a plot function, or its name under ``cyberfree.figures`` ("sensors.design_figure")
Plot = Callable[..., "Figure"] | str

_SETTINGS: ContextVar[tuple[tuple[str, ...], int]] = ContextVar(
    "figure_settings", default=(("png", "svg"), 130))


@contextmanager
def figure_formats(formats: Sequence[str], dpi: int = 130) -> Iterator[None]:
    """Within the block, :func:`save_figure` writes ``formats`` at ``dpi`` unless told
    otherwise (a smoke-test reproduction writes small PNGs only); with no formats,
    :func:`save_plot` builds nothing and :func:`save_figure` only closes the figure."""
    token = _SETTINGS.set((tuple(formats), int(dpi)))
    try:
        yield
    finally:
        _SETTINGS.reset(token)


def _start_writer() -> None:
    """The writer leaves Ctrl-C to the process that started it (which then stops it), and
    runs at the lowest priority: it draws in the cycles the stages leave idle. At the same
    priority it would take a core from a parallel kernel's threads, each of which then
    waits for the descheduled one (the sensing-first search ran 2x slower so)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with suppress(OSError, AttributeError):
        os.nice(19)


@contextmanager
def figures_in_background(workers: int = 2, *,
                          preload: Sequence[str] = ("cyberfree.figures.common",)
                          ) -> Iterator[None]:
    """Within the block, :func:`save_figure` and :func:`save_plot` hand each figure to
    ``workers`` processes, which draw and write it while the caller computes on; on leaving,
    every figure is written (a failed write raises here). Drawing is most of a figure's
    cost, and it is serial: with two workers the figures left when the caller is done are
    drawn two at a time. ``preload``: the modules the plot functions live in, imported once
    by the fork server the writers start from (:func:`~cyberfree.workers.ready_context`).
    The writers import the caller's main module, as spawned processes do: a script calling
    this needs ``if __name__ == "__main__":``."""
    with in_background(workers, preload, _start_writer):
        yield


def plot_function(plot: Plot) -> Callable[..., Figure]:
    """``plot`` itself, or the function it names under ``cyberfree.figures``
    (``"sensors.design_figure"``; ValueError for a name that is none)."""
    if not isinstance(plot, str):
        return plot
    module, _, name = plot.rpartition(".")
    try:
        return getattr(importlib.import_module(f"{__package__}.{module}"), name)
    except (ImportError, AttributeError, ValueError):
        raise ValueError(f"no plot function {plot!r} under cyberfree.figures "
                         "(give 'module.function', e.g. 'sensors.design_figure')") from None


def _tight_box(fig: Figure, dpi: float) -> Bbox:
    """The box ``fig.savefig(..., dpi=dpi, bbox_inches="tight")`` crops to (padded, in
    inches), laid out once: saved with it, a raster is the same file to the byte, and every
    further format skips the layout pass savefig would run again for it. The extents are
    measured without drawing (savefig draws first, without rendering, to the same box)
    unless a layout engine has to place the axes first (``fig.tight_layout()`` leaves only
    a placeholder, which places nothing)."""
    import matplotlib
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    old = fig.dpi
    fig.dpi = dpi
    try:
        if not isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine | None):
            fig.draw_without_rendering()
        box = fig.get_tightbbox()
    finally:
        fig.dpi = old
    pad = matplotlib.rcParams["savefig.pad_inches"]
    return box.padded(pad, pad)


def _write(fig: Figure, base: Path, formats: Sequence[str], dpi: int) -> list[Path]:
    import matplotlib.pyplot as plt

    out = []
    box = _tight_box(fig, dpi)
    for fmt in formats:
        target = base.with_suffix(f".{fmt}")
        with atomic_path(target) as tmp:
            fig.savefig(tmp, format=fmt, dpi=dpi, bbox_inches=box)
        out.append(target)
    plt.close(fig)
    return out


def _plot_and_write(plot: Plot, args: tuple, kwargs: dict, base: Path,
                    formats: Sequence[str], dpi: int) -> list[Path]:
    """Build the figure, write it (a writer's job for :func:`save_plot`)."""
    return _write(plot_function(plot)(*args, **kwargs), base, formats, dpi)


def _targets(path: str | Path, formats: Sequence[str] | None, dpi: int | None
             ) -> tuple[Path, tuple[str, ...], int]:
    base = Path(path)
    default_formats, default_dpi = _SETTINGS.get()
    return (base, tuple(default_formats if formats is None else formats),
            default_dpi if dpi is None else int(dpi))


def save_figure(fig: Figure, path: str | Path, formats: Sequence[str] | None = None,
                dpi: int | None = None, *, weight: float = 1.0) -> list[Path]:
    """Write ``fig`` as ``path.<fmt>`` for each format (default PNG and SVG), atomically;
    close it. Within :func:`figures_in_background` the files are there once the block ends;
    ``weight``, about the seconds it takes to draw: the writers draw the heaviest waiting
    figure first (:func:`~cyberfree.workers.hand_over`)."""
    import matplotlib.pyplot as plt

    base, formats, dpi = _targets(path, formats, dpi)
    if not formats:
        plt.close(fig)
        return []
    if hand_over(_write, fig, base, formats, dpi, weight=weight):
        plt.close(fig)
        return [base.with_suffix(f".{fmt}") for fmt in formats]
    return _write(fig, base, formats, dpi)


def save_plot(path: str | Path, plot: Plot, /, *args: Any,
              formats: Sequence[str] | None = None, dpi: int | None = None,
              weight: float = 1.0, **kwargs: Any) -> list[Path]:
    """:func:`save_figure` of ``plot(*args, **kwargs)``; ``plot`` is a module-level function
    or its name under ``cyberfree.figures`` (``"sensors.design_figure"``, imported where the
    figure is drawn). Within :func:`figures_in_background` the writer builds the figure as
    well as drawing it: only ``plot`` and its inputs cross, so the caller computes on (and,
    naming ``plot``, never imports matplotlib)."""
    base, formats, dpi = _targets(path, formats, dpi)
    if not formats:
        return []
    if hand_over(_plot_and_write, plot, args, kwargs, base, formats, dpi, weight=weight):
        return [base.with_suffix(f".{fmt}") for fmt in formats]
    return _plot_and_write(plot, args, kwargs, base, formats, dpi)
