"""Stage: actuation first (paper Sec. V) — Algorithm 1, the chattering policy, Fig. 3–5."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from ..figures.writer import save_plot
from ..scenario import Scenario
from ..synthesis.chattering import ChatteringResult, chattering_policy
from ..synthesis.line_search import ActuationFirstResult, actuation_first, store_cached

__all__ = ["FIGURES", "run_stage", "compute", "write_figures"]

#: figure name -> file stem
FIGURES = {"fig3_line_search": "fig3_line_search", "fig4_chattering": "fig4_chattering",
           "fig5_actuation_first": "fig5_actuation_first"}


def compute(scn: Scenario, *, eps_h: float = 1.25, eps_j: float = 10.0,
            resolution: tuple[int, int] = (40, 60),
            chattering_resolution: tuple[int, int] = (80, 120), n_rest: int = 8,
            progress: Callable[[str], None] | None = None
            ) -> tuple[ActuationFirstResult, ChatteringResult]:
    """Algorithm 1 from the null policy, then the chattering policy following its result.

    The Algorithm 1 result is remembered (:func:`store_cached`) so later stages reuse it
    through ``actuation_first_cached``. ``n_rest``: the rest samples a cell's MIG is
    averaged over (a model with coordinates past the position, docs/models.md §4).
    """
    result = actuation_first(scn, resolution=resolution, eps_h=eps_h, eps_j=eps_j,
                             n_rest=n_rest, progress=progress)
    store_cached(scn, result, resolution=resolution, eps_h=eps_h, eps_j=eps_j, n_rest=n_rest)
    if progress:
        progress(f"chattering policy on {chattering_resolution[0]}x{chattering_resolution[1]}")
    chat = chattering_policy(scn, result.final, resolution=chattering_resolution)
    return result, chat


def write_figures(scn: Scenario, result: ActuationFirstResult, chat: ChatteringResult,
                  fig_dir: Path) -> dict[str, list[Path]]:
    """Fig. 3, 4 and 5 as PNG + SVG in ``fig_dir``; figure name -> written paths."""
    fig_dir = Path(fig_dir)
    out: dict[str, list[Path]] = {}
    if result.profile is not None:
        out["fig3_line_search"] = save_plot(fig_dir / FIGURES["fig3_line_search"],
                                            "actuation.plot_line_search_profile", scn,
                                            result.profile, weight=2.0)
    out["fig4_chattering"] = save_plot(fig_dir / FIGURES["fig4_chattering"],
                                       "actuation.plot_chattering", scn, chat)
    out["fig5_actuation_first"] = save_plot(fig_dir / FIGURES["fig5_actuation_first"],
                                            "actuation.plot_iterates", scn, result,
                                            weight=4.5)
    return out


def metrics_of(result: ActuationFirstResult, chat: ChatteringResult) -> dict:
    """``metrics.json["actuation_first"]``: iterations, stop reason, chattering, details."""
    return result.to_dict(detail=True) | {"chattering": chat.to_dict(detail=True)}


def run_stage(scn: Scenario, fig_dir: Path, echo: Callable[[str], None] = print, **options
              ) -> tuple[dict, dict[str, list[Path]], ActuationFirstResult]:
    """Compute the section, write its figures; (metrics, figures, Algorithm 1 result).

    ``options`` go to :func:`compute` (``eps_h``, ``eps_j``, ``resolution``,
    ``chattering_resolution``, ``n_rest``, ``progress``).
    """
    t0 = time.perf_counter()
    result, chat = compute(scn, **options)
    t1 = time.perf_counter()
    figures = write_figures(scn, result, chat, fig_dir)
    t2 = time.perf_counter()
    fin = result.final_iterate
    echo(f"actuation first: {len(result.iterates) - 1} accepted iterations, final J = "
         f"{fin.mean_cost:.1f}, h = {fin.entropy_nats:.3f} nats, {fin.nodes} nodes, "
         f"KL = {fin.kl_nats:.3f} ({result.stop_reason.value}); chattering h = "
         f"{chat.entropy_nats:.3f} nats, {chat.nodes} nodes "
         f"[{t1 - t0:.1f} s compute, {t2 - t1:.1f} s figures]")
    return metrics_of(result, chat), figures, result
