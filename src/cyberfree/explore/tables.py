"""One design with an optimised table: ``cyberfree design optimise`` (docs/method.md
§17).

The projection of Algorithm 2 gives the starting table; the table optimiser
(:mod:`cyberfree.synthesis.optimise`) finds the table that minimises the table objective on
the optimisation starts, scored by the sweep's kernels (:func:`~.score.table_scorer`); the
design is then built and evaluated as ``design project-sensors`` builds and evaluates a
projected one (the same functions), on the evaluation starts. Beside it, ``tables.json``
holds the Pareto set of the design's tables over (cost, KL) on the evaluation starts and
where the projected and optimised tables stand, and ``tables.png`` draws it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..metrics import ideal_reference
from ..policies import Policy
from ..scenario import Scenario
from ..sensors import parse_sensors, sensed_regions
from ..synthesis.optimise import (
    EXACT_LIMIT,
    RESTARTS,
    OptimiseError,
    TableObjective,
    TableScores,
    optimise_table,
    table_count,
    table_front,
)
from .score import SweepInputs, table_scorer
from .space import design_space

__all__ = ["OptimisedDesign", "optimise_design", "TABLES_FILE"]

TABLES_FILE = "tables.json"


@dataclass(frozen=True, eq=False)
class OptimisedDesign:
    """The built design (a :class:`~cyberfree.stages.sensors.SensorDesign` whose table is
    the optimised one) and the record of its tables (``tables.json``)."""

    design: Any = field(repr=False)  # stages.sensors.SensorDesign
    tables: dict = field(repr=False)
    files: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The ``design optimise --json`` contract: project-sensors' keys, plus the
        optimisation and the projected table's scores."""
        return {**self.design.summary(), "optimisation": dict(self.design.optimisation),
                "projected": self.tables["projected"],
                "front_tables": len(self.tables["front"]),
                "files": {k: str(v) for k, v in self.files.items()}}


def _as_table(codes: np.ndarray, vector: np.ndarray) -> dict[int, int]:
    return {int(c): int(m) for c, m in zip(codes, vector, strict=True)}


def _entry(codes: np.ndarray, vector: np.ndarray, s: TableScores, k: int) -> dict:
    return {"table": {str(c): m for c, m in _as_table(codes, vector).items()},
            "mean_cost": float(s.cost[k]), "kl_nats": float(s.kl[k]),
            "entropy_nats": float(s.entropy[k])}


def _place(point: tuple[float, float], cost: np.ndarray, kl: np.ndarray) -> dict:
    """How many front tables dominate a (cost, KL) point (0: on the front)."""
    c, k = point
    dom = int(np.sum((cost <= c) & (kl <= k) & ((cost < c) | (kl < k))))
    return {"on_front": dom == 0, "dominated_by": dom}


def optimise_design(scn: Scenario, sensors: str | Sequence[str],
                    actuators: str | Sequence[int | str] | None = None, *,
                    objective: TableObjective | None = None, seed: int = 0,
                    exact: bool | None = None, reference: Policy | None = None,
                    out: str | Path | None = None, limit: int = EXACT_LIMIT,
                    restarts: int = RESTARTS, figures: bool = True, bench: bool = True
                    ) -> OptimisedDesign:
    """The design (``sensors``, ``actuators``; default all of the cell's) with its table
    optimised for ``objective`` (default cost); with ``out`` the files of
    ``design project-sensors`` plus ``tables.json`` and ``tables.png``.

    ``exact``: None picks exact enumeration up to ``limit`` tables, else the seeded local
    search; True insists on enumeration (refused beyond ``limit``, before any work).
    """
    from ..stages.sensors import default_reference, project_design, write_design

    objective = TableObjective() if objective is None else objective
    comps = parse_sensors(sensors if isinstance(sensors, str) else list(sensors), scn)
    space = design_space(scn, sensors=[c.name for c in comps], actuators=actuators)
    modes = space.modes_of((1 << len(space.actuators)) - 1)
    codes = np.asarray(sensed_regions(scn, comps).codes, dtype=np.int64)
    choices = [modes] * len(codes)
    n_tables = table_count(choices)
    if exact and n_tables > limit:
        raise OptimiseError(f"--exact: this design has {len(modes)}^{len(codes)} = "
                            f"{n_tables:,} tables, more than the exact optimiser's limit of "
                            f"{limit:,}; leave --exact out to search")
    ref = default_reference(scn) if reference is None else reference
    inputs = SweepInputs(scn, space, ref, ideal_reference(scn, "mpc"), scn.montecarlo.n_eval,
                         scn.seeds.eval)
    opt_starts = inputs.optimise_starts
    opt_ideal = ideal_reference(scn, "mpc", n=len(opt_starts), seed=scn.seeds.optimise_seed)
    on_opt = table_scorer(inputs, comps, codes, opt_starts, opt_ideal)
    on_eval = table_scorer(inputs, comps, codes, inputs.starts, inputs.ideal)
    found: dict[str, Any] = {}

    def choose(projection) -> tuple[dict[int, int], dict]:
        projected = np.array([projection.history[0][int(c)] for c in codes], dtype=np.int64)
        res = optimise_table(on_opt, choices, projected, objective, seed=seed, exact=exact,
                             limit=limit, restarts=restarts)
        found.update(projected=projected, result=res)
        record = {**res.record(), "tables": n_tables,
                  "optimisation_starts": {"n": len(opt_starts),
                                          "seed": scn.seeds.optimise_seed}}
        return _as_table(codes, res.vector), record

    spec = sensors if isinstance(sensors, str) else [c.name for c in comps]
    design = project_design(scn, spec, ref, modes=modes, bench=bench,
                            design_table="optimised", choose_table=choose,
                            reference_label=None if reference is None else
                            type(reference).__name__)
    projected, res = found["projected"], found["result"]
    front = table_front(on_eval, choices, projected, seed=seed, limit=limit,
                        seeds=[res.vector])
    marks = on_eval(np.stack([projected, res.vector]))
    fc, fk = front.scores.cost, front.scores.kl
    tables = {
        "sensors": [c.name for c in comps], "actuators": list(space.actuators),
        "modes": list(modes), "regions": int(len(codes)), "tables": n_tables,
        "objective": objective.kind, "weight": objective.weight,
        "evaluation_starts": {"n": int(inputs.n_eval), "seed": int(inputs.seed)},
        "optimisation_starts": {"n": len(opt_starts), "seed": scn.seeds.optimise_seed},
        "front_method": "exact" if front.exact else "nsga2", "tables_scored": front.tables_scored,
        **({"nsga2": front.extra} if front.extra else {}),
        "front": [_entry(codes, front.tables[k], front.scores, k)
                  for k in range(len(front.tables))],
        "projected": {**_entry(codes, projected, marks, 0),
                      **_place((marks.cost[0], marks.kl[0]), fc, fk)},
        "optimised": {**_entry(codes, res.vector, marks, 1),
                      **_place((marks.cost[1], marks.kl[1]), fc, fk),
                      "optimisation": res.record()},
    }
    files: dict[str, Path] = {}
    if out is not None:
        files = _write(Path(out), design, tables, figures=figures)
        design = replace(design, files=write_design(design, out, figures=figures))
        files |= dict(design.files)
    return OptimisedDesign(design, tables, files)


def _write(out: Path, design, tables: dict, *, figures: bool) -> dict[str, Path]:
    """tables.json and its figure (before design.json, which marks a complete set)."""
    from ..figures.common import save_figure
    from ..figures.tables import table_front_figure
    from ..io import write_json

    files = {"tables": write_json(out / TABLES_FILE, tables)}
    if figures:
        fig = table_front_figure(
            [e["mean_cost"] for e in tables["front"]], [e["kl_nats"] for e in tables["front"]],
            {"projected (Alg. 2)": (tables["projected"]["mean_cost"],
                                    tables["projected"]["kl_nats"]),
             f"optimised ({tables['objective']})": (tables["optimised"]["mean_cost"],
                                                    tables["optimised"]["kl_nats"])},
            f"{','.join(tables['sensors'])} : {','.join(map(str, tables['actuators']))} — "
            f"{tables['tables']:,} tables, {design.projection.n_regions} regions")
        for p in save_figure(fig, out / "tables", formats=("png",)):
            files["tables_figure"] = p
    return files
