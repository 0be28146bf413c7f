"""What follows from a scenario before anything is simulated: its sources, the distinct
comparators and their classes, the regions of the named sensor designs, the size of the
design space and the memory of its evaluation run (``cyberfree scenario show`` / ``check``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from .memory import check_memory, rollout_bytes
from .scenario import Scenario, load_scenario
from .sensors import (
    NAMED_DESIGNS,
    SensorError,
    comparator_library,
    equivalence_classes,
    parse_sensors,
    sensed_regions,
)

__all__ = ["ScenarioFacts", "check_scenario", "design_space_size", "named_region_counts",
           "scenario_facts"]


@dataclass(frozen=True)
class ScenarioFacts:
    """The derived facts of one scenario; plain values, ready for JSON."""

    name: str
    fingerprint: str
    sources: tuple[tuple[float, float], ...]
    comparators: int  # library size: every pair i < j of sources
    distinct: tuple[str, ...]  # first member of each equivalence class
    classes: tuple[tuple[str, ...], ...]  # comparators that split the workspace alike
    regions: dict[str, int | None]  # named design -> regions; None: needs absent sources
    design_space: int  # (2^distinct - 1) sensor sets x (2^actuators - 1) actuator sets
    steps: int
    evaluation_bytes: int  # memory of one recorded evaluation run (montecarlo.n_eval)
    model: str = "point"  # the cell model's kind (docs/models.md)
    actuators: tuple[str, ...] = ()  # the cell's physical actuators (the paper's: sources)

    def to_dict(self) -> dict:
        return asdict(self)


def named_region_counts(scn: Scenario) -> dict[str, int | None]:
    """Region count of each named sensor design (None if its sources are absent): exact, or
    the codes read over the census states for a cell that reads more than its position."""
    regions: dict[str, int | None] = {}
    for name in NAMED_DESIGNS:
        try:
            regions[name] = sensed_regions(scn, parse_sensors(name, scn)).n_regions
        except SensorError:  # a named design that this scenario's sources cannot form
            regions[name] = None
    return regions


def design_space_size(scn: Scenario) -> int:
    """Designs that can be built: a non-empty set of distinct comparators times a non-empty
    set of the cell's actuators (the paper's cell: its sources)."""
    return ((2 ** len(equivalence_classes(scn)) - 1)
            * (2 ** len(scn.cell_model.actuator_labels(scn)) - 1))


def _evaluation_bytes(scn: Scenario) -> int:
    return rollout_bytes(scn.montecarlo.n_eval, scn.steps, record=True, dim=scn.cell_model.dim,
                         histogram=tuple(scn.montecarlo.kl_grid))


def scenario_facts(scn: Scenario) -> ScenarioFacts:
    """Everything ``cyberfree scenario show`` prints below the resolved scenario."""
    classes = equivalence_classes(scn)
    return ScenarioFacts(
        name=scn.name, fingerprint=scn.fingerprint,
        sources=tuple((float(x), float(y)) for x, y in scn.source_xy),
        comparators=len(comparator_library(scn)),
        distinct=tuple(cls[0].name for cls in classes),
        classes=tuple(tuple(c.name for c in cls) for cls in classes),
        regions=named_region_counts(scn),
        design_space=design_space_size(scn),
        steps=scn.steps, evaluation_bytes=_evaluation_bytes(scn),
        model=scn.cell_model.kind, actuators=tuple(scn.cell_model.actuator_labels(scn)))


def check_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario and refuse one whose evaluation run would not fit the
    memory cap; raises the project's one-line errors (``ScenarioError``, ``MemoryLimitError``)."""
    scn = load_scenario(name_or_path)
    check_memory(_evaluation_bytes(scn),
                 f"scenario {scn.name}: an evaluation of montecarlo.n_eval = "
                 f"{scn.montecarlo.n_eval} rollouts x {scn.steps} steps",
                 "montecarlo.n_eval, dynamics.tf / dynamics.dt or montecarlo.kl_grid")
    return scn
