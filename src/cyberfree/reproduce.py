"""The paper pipeline: every stage once, its figures, ``metrics.json`` and the report."""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .api import controller_policy
from .figures import plot_policy_map, plot_trajectories, save_figure
from .io import write_json
from .metrics import evaluate, ideal_reference
from .scenario import Scenario

__all__ = ["OutputDirError", "Reproduction", "run_reproduction", "MARKER"]

MARKER = ".cyberfree-reproduction"


class OutputDirError(ValueError):
    """The output directory holds something that is not a previous reproduction."""


@dataclass
class Reproduction:
    """Where a reproduction wrote its outputs, and what it measured."""

    out: Path
    metrics: dict
    figures: dict[str, list[Path]] = field(default_factory=dict)

    @property
    def report(self) -> Path:
        return self.out / "report.html"


def _check_out(out: Path) -> None:
    if out.exists() and (not out.is_dir() or (any(out.iterdir()) and not (out / MARKER).exists())):
        raise OutputDirError(
            f"--out {out}: exists and is not a previous reproduction (no {MARKER}); "
            "choose a new directory"
        )


def _seeded(scn: Scenario, offset: int | None, quick: bool) -> Scenario:
    changes: dict = {}
    if offset:
        changes["seeds"] = {k: v + offset for k, v in scn.seeds.model_dump().items()}
    if quick:
        changes["montecarlo"] = {"n_eval": min(scn.montecarlo.n_eval, 200),
                                 "n_line_search": min(scn.montecarlo.n_line_search, 50),
                                 "n_projection": min(scn.montecarlo.n_projection, 40)}
    return scn.with_changes(**changes) if changes else scn


def run_reproduction(scn: Scenario, out: str | Path, *, seed: int | None = None,
                     quick: bool = False, echo: Callable[[str], None] = print) -> Reproduction:
    """Run every stage on ``scn`` and write figures, ``metrics.json`` and the report.

    The outputs are assembled in a temporary directory beside ``out`` and moved into place
    at the end, so an interrupted run leaves no half-written report.
    """
    out = Path(out)
    _check_out(out)
    scn = _seeded(scn, seed, quick)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    try:
        rep = _run_stages(scn, work, echo)
        (work / MARKER).write_text("cyberfree reproduction\n")
        if out.exists():
            shutil.rmtree(out)  # only ever a previous reproduction (checked above)
        work.rename(out)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    rep.out = out
    return rep


def _run_stages(scn: Scenario, work: Path, echo: Callable[[str], None]) -> Reproduction:
    from .report import write_report

    timing: dict[str, float] = {}
    metrics: dict = {"scenario": scn.name, "fingerprint": scn.fingerprint}
    figures: dict[str, list[Path]] = {}
    fig_dir = work / "figures"

    t0 = time.perf_counter()
    echo("[1/1] ideal and null controllers")
    ideal = {}
    for name in ("mpc", "mpc-continuous"):
        ref = ideal_reference(scn, name)
        ev = evaluate(scn, controller_policy(name), name=name, reference=ref)
        ideal[name] = ev
    null = evaluate(scn, controller_policy("zero"), name="zero", reference="mpc")
    metrics["controllers"] = {ev.name: ev.to_dict() for ev in (*ideal.values(), null)}
    for ev in (*ideal.values(), null):
        figures[f"trajectories_{ev.name}"] = save_figure(
            plot_trajectories(scn, ev.states, title=f"{ev.name}: {ev.n} trajectories"),
            fig_dir / f"trajectories_{ev.name}")
    figures["policy_zero"] = save_figure(
        plot_policy_map(scn, controller_policy("zero"), title="null policy σ0"),
        fig_dir / "policy_zero")
    timing["controllers"] = time.perf_counter() - t0

    metrics["timing"] = timing
    write_json(work / "metrics.json", metrics)
    rep = Reproduction(out=work, metrics=metrics, figures=figures)
    write_report(rep, scn)
    echo(f"done in {sum(timing.values()):.1f} s")
    return rep


def load_metrics(out: str | Path) -> dict:
    return json.loads((Path(out) / "metrics.json").read_text())
