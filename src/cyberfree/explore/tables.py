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
from ..synthesis.memory_tables import check_memory_bits, lift, mealy_table, memory_choices
from ..synthesis.memory_tables import table_json as _memory_json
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
from .score import SweepInputs, score_vectors, table_scorer
from .space import design_space

__all__ = ["OptimisedDesign", "MemoryDesign", "optimise_design", "optimise_memory_design",
           "TABLES_FILE"]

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
                    restarts: int = RESTARTS, figures: bool = True, bench: bool = True,
                    memory_bits: int = 0, n_optimise: int | None = None
                    ) -> OptimisedDesign | MemoryDesign:
    """The design (``sensors``, ``actuators``; default all of the cell's) with its table
    optimised for ``objective`` (default cost); with ``out`` the files of
    ``design project-sensors`` plus ``tables.json`` and ``tables.png``.

    ``exact``: None picks exact enumeration up to ``limit`` tables, else the seeded local
    search; True insists on enumeration (refused beyond ``limit``, before any work).
    ``memory_bits`` b > 0 optimises a Mealy table with 2^b memory states instead
    (:func:`optimise_memory_design`); 0 is the memoryless design. ``n_optimise``: how many
    optimisation starts (default the scenario's ``[montecarlo] n_optimise``; the scenario,
    and so the design file's fingerprint, stays as given).
    """
    from ..stages.sensors import project_design, write_design

    bits = check_memory_bits(memory_bits)
    if bits:
        return optimise_memory_design(scn, sensors, actuators, memory_bits=bits,
                                      objective=objective, seed=seed, exact=exact,
                                      reference=reference, out=out, limit=limit,
                                      restarts=restarts, figures=figures, bench=bench,
                                      n_optimise=n_optimise)
    objective = TableObjective() if objective is None else objective
    setup = _Setup.of(scn, sensors, actuators, reference, exact, limit,
                      n_optimise=n_optimise, restarts=restarts)
    comps, space, modes, codes = setup.comps, setup.space, setup.modes, setup.codes
    choices, n_tables, ref, inputs = setup.choices, setup.n_tables, setup.ref, setup.inputs
    opt_starts = inputs.optimise_starts
    on_opt, on_eval = setup.scorers()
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
        files = _write(Path(out), tables, {
            "projected (Alg. 2)": (tables["projected"]["mean_cost"],
                                   tables["projected"]["kl_nats"]),
            f"optimised ({tables['objective']})": (tables["optimised"]["mean_cost"],
                                                   tables["optimised"]["kl_nats"])},
            figures=figures)
        design = replace(design, files=write_design(design, out, figures=figures))
        files |= dict(design.files)
    return OptimisedDesign(design, tables, files)


@dataclass(frozen=True, eq=False)
class _Setup:
    """What a table optimisation of one design works on: its sensors, space, candidate
    modes, region codes, the reference and the sweep inputs on the evaluation starts."""

    comps: tuple
    space: Any
    modes: tuple
    codes: np.ndarray
    ref: Policy
    inputs: SweepInputs

    @property
    def choices(self) -> list:
        return [self.modes] * len(self.codes)

    @property
    def n_tables(self) -> int:
        return table_count(self.choices)

    @staticmethod
    def of(scn: Scenario, sensors, actuators, reference: Policy | None, exact: bool | None,
           limit: int, memory_bits: int = 0, n_optimise: int | None = None,
           restarts: int = RESTARTS) -> _Setup:
        """Validated first: ``exact`` beyond ``limit``, fewer than one optimisation start and
        a negative restart count are refused before any work."""
        if n_optimise is not None and (isinstance(n_optimise, bool) or int(n_optimise) < 1):
            raise OptimiseError(f"--n-optimise must be an integer ≥ 1; got {n_optimise!r}")
        if int(restarts) < 0:
            raise OptimiseError(f"--restarts must be an integer ≥ 0; got {restarts}")
        from ..stages.sensors import default_reference

        comps = tuple(parse_sensors(sensors if isinstance(sensors, str) else list(sensors),
                                    scn))
        space = design_space(scn, sensors=[c.name for c in comps], actuators=actuators)
        modes = space.modes_of((1 << len(space.actuators)) - 1)
        codes = np.asarray(sensed_regions(scn, comps).codes, dtype=np.int64)
        positions = len(codes) << memory_bits
        n_tables = table_count(memory_choices([modes] * len(codes), memory_bits))
        if exact and n_tables > limit:
            raise OptimiseError(f"--exact: this design has {len(modes) << memory_bits}^"
                                f"{positions} = {n_tables:,} tables, more than the exact "
                                f"optimiser's limit of {limit:,}; leave --exact out to search")
        ref = default_reference(scn) if reference is None else reference
        inputs = SweepInputs(scn, space, ref, ideal_reference(scn, "mpc"),
                             scn.montecarlo.n_eval, scn.seeds.eval,
                             n_optimise=None if n_optimise is None else int(n_optimise))
        return _Setup(comps, space, modes, codes, ref, inputs)

    def scorers(self, memory_bits: int = 0):
        """The table scorers on the optimisation starts and on the evaluation starts."""
        scn, inputs = self.inputs.scenario, self.inputs
        opt_starts = inputs.optimise_starts
        opt_ideal = ideal_reference(scn, "mpc", n=len(opt_starts),
                                    seed=scn.seeds.optimise_seed)
        return (table_scorer(inputs, self.comps, self.codes, opt_starts, opt_ideal,
                             memory_bits),
                table_scorer(inputs, self.comps, self.codes, inputs.starts, inputs.ideal,
                             memory_bits))


def _write(out: Path, tables: dict, marks: dict[str, tuple[float, float]], *,
           figures: bool) -> dict[str, Path]:
    """tables.json and its figure, the front with ``marks`` (label → (cost, KL)) on it;
    before design.json, which marks a complete set."""
    from ..figures.tables import table_front_figure
    from ..figures.writer import save_figure
    from ..io import write_json

    files = {"tables": write_json(out / TABLES_FILE, tables)}
    if figures:
        states = tables.get("memory_bits", 0)
        fig = table_front_figure(
            [e["mean_cost"] for e in tables["front"]], [e["kl_nats"] for e in tables["front"]],
            marks,
            f"{','.join(tables['sensors'])} : {','.join(map(str, tables['actuators']))} — "
            f"{tables['tables']:,} tables, {tables['regions']} regions"
            + (f" × {1 << states} memory states" if states else ""))
        for p in save_figure(fig, out / "tables", formats=("png",)):
            files["tables_figure"] = p
    return files


@dataclass(frozen=True, eq=False)
class MemoryDesign:
    """A design whose table keeps ``memory_bits`` bits between steps (a Mealy table over
    (code, memory state)), optimised from the lifted memoryless optimum: the chosen table,
    its scores on the evaluation and fresh starts, and the record (``tables.json``)."""

    memory_bits: int
    sensors: tuple  # the comparators
    table: dict  # (code, memory) → (mode, next memory)
    tables: dict = field(repr=False)
    design: Any = field(default=None, repr=False)  # the built design, with ``out``
    files: dict = field(default_factory=dict)

    @property
    def policy(self):
        """The design as a :class:`~cyberfree.policies.MemoryPolicy` (what was scored)."""
        from ..policies import MemoryPolicy

        return MemoryPolicy(self.sensors, self.table, self.memory_bits)

    def summary(self) -> dict:
        """The ``design optimise --memory-bits B --json`` contract: the memoryless command's
        keys (``table``, ``logic`` and the gate counts null unless the design was built; the
        design is ``memory_table``), plus the memory, the memoryless optimum it started
        from and fresh scores."""
        t = self.tables
        ev = t["optimised"]["evaluation"]
        built = {} if self.design is None else {
            **self.design.summary(),
            "flip_flops": self.design.hardware_record().get("flip_flops")}
        return {"sensors": t["sensors"], "regions": t["regions"], "table": None,
                "logic": None, "gates": None, "nor_gates": None, "logic_depth": None,
                "flip_flops": None,
                **{k: ev[k] for k in ("entropy_nats", "kl_nats", "mean_cost",
                                      "mean_final_distance")},
                **built,
                "memory_bits": self.memory_bits, "memory_states": 1 << self.memory_bits,
                "memory_table": t["optimised"]["memory_table"],
                "optimisation": t["optimised"]["optimisation"],
                "evaluation_value": t["optimised"]["evaluation_value"],
                "fresh": t["optimised"]["fresh"], "fresh_value": t["optimised"]["fresh_value"],
                "memoryless": t["memoryless"], "projected": t["projected"],
                "front_tables": len(t["front"]),
                "files": {k: str(v) for k, v in self.files.items()}}


def _scores(s) -> dict:
    return {"mean_cost": s.mean_cost, "mean_cost_se": s.mean_cost_se, "kl_nats": s.kl_nats,
            "entropy_nats": s.entropy_nats, "mean_final_distance": s.mean_final_distance}


def optimise_memory_design(scn: Scenario, sensors: str | Sequence[str],
                           actuators: str | Sequence[int | str] | None = None, *,
                           memory_bits: int = 1, objective: TableObjective | None = None,
                           seed: int = 0, exact: bool | None = None,
                           reference: Policy | None = None, out: str | Path | None = None,
                           limit: int = EXACT_LIMIT, restarts: int = RESTARTS,
                           figures: bool = True, bench: bool = True,
                           n_optimise: int | None = None) -> MemoryDesign:
    """The design with a ``memory_bits``-bit Mealy table optimised for ``objective``
    (docs/method.md §17.1): the memoryless optimum (what ``memory_bits=0`` finds, from the
    projected table) lifted so memory stays 0 is the search's start, seeded random tables
    its restarts; exact where the Mealy tables number at most ``limit``. Among the local
    optima reached and the lifted memoryless optimum, the design is the one with the
    lowest value of the objective on the evaluation starts; fresh-start scores beside it."""
    from ..synthesis.projection import project
    from .sweep import FRESH_SEED_OFFSET

    bits = check_memory_bits(memory_bits)
    if bits == 0:
        raise OptimiseError("--memory-bits 0 is the memoryless design: use optimise_design")
    objective = TableObjective() if objective is None else objective
    setup = _Setup.of(scn, sensors, actuators, reference, exact, limit, bits, n_optimise,
                      restarts)
    comps, codes, inputs = setup.comps, setup.codes, setup.inputs
    on_opt0, on_eval0 = setup.scorers()
    on_opt, on_eval = setup.scorers(bits)
    # the memoryless optimum, as optimise_design finds it
    projection = project(scn, setup.ref, comps, setup.modes)
    projected = np.array([projection.history[0][int(c)] for c in codes], dtype=np.int64)
    plain = optimise_table(on_opt0, setup.choices, projected, objective, seed=seed,
                           exact=exact, limit=limit, restarts=restarts)
    choices = memory_choices(setup.choices, bits)
    start = lift(plain.vector, bits)
    res = optimise_table(on_opt, choices, start, objective, seed=seed, exact=exact,
                         limit=limit, restarts=restarts)
    if not res.value <= plain.value:  # the lifted start is scored first: never worse
        raise RuntimeError(f"memory optimum {res.value} above the memoryless {plain.value}")
    # the candidates on the evaluation and the fresh starts
    cands: list[np.ndarray] = []
    for v in (*res.candidates, start):
        if not any(np.array_equal(v, c) for c in cands):
            cands.append(np.asarray(v, dtype=np.int64))
    fresh_seed = scn.seeds.eval + FRESH_SEED_OFFSET
    fresh = replace(inputs, ideal=ideal_reference(scn, "mpc", seed=fresh_seed), seed=fresh_seed)
    on_e = score_vectors(inputs, comps, codes, cands, memory_bits=bits)
    on_f = score_vectors(fresh, comps, codes, cands, memory_bits=bits)
    values = objective.value([s.mean_cost for s in on_e], [s.kl_nats for s in on_e])
    best = min(range(len(cands)), key=lambda k: (values[k], int((cands[k] != start).sum()), k))
    opt_s = on_opt(np.stack(cands))
    fvals = objective.value([s.mean_cost for s in on_f], [s.kl_nats for s in on_f])
    marks = on_eval0(projected[None, :])
    record = {**res.record(), "tables": table_count(choices), "positions": len(choices),
              "optimisation_starts": {"n": len(inputs.optimise_starts),
                                      "seed": scn.seeds.optimise_seed},
              "candidates": len(cands), "chosen_candidate": best,
              "chosen_optimisation_value": float(objective.value(opt_s.cost[best],
                                                                 opt_s.kl[best])),
              "chosen_by": "evaluation-start value of the table objective"}
    k0 = next(k for k, c in enumerate(cands) if np.array_equal(c, start))
    # the (cost, KL) Pareto set of the Mealy tables on the evaluation starts (NSGA-II above
    # the limit), the lifted start and the local optima in its first population
    front = table_front(on_eval, choices, start, seed=seed, limit=limit, seeds=cands)

    def mealy_entry(vector: np.ndarray, k: int) -> dict:
        return {"memory_table": _memory_json(mealy_table(codes, vector, bits), bits),
                "mean_cost": float(front.scores.cost[k]), "kl_nats": float(front.scores.kl[k]),
                "entropy_nats": float(front.scores.entropy[k])}

    fc, fk = front.scores.cost, front.scores.kl
    tables = {
        "sensors": [c.name for c in comps],
        "actuators": list(setup.space.actuators), "modes": list(setup.modes),
        "regions": int(len(codes)), "memory_bits": bits, "tables": table_count(choices),
        "objective": objective.kind, "weight": objective.weight,
        "evaluation_starts": {"n": int(inputs.n_eval), "seed": int(inputs.seed)},
        "fresh_starts": {"n": int(inputs.n_eval), "seed": int(fresh_seed)},
        "optimisation_starts": record["optimisation_starts"],
        "projected": _entry(codes, projected, marks, 0),
        "front_method": "exact" if front.exact else "nsga2",
        "tables_scored": front.tables_scored, **({"nsga2": front.extra} if front.extra else {}),
        "front": [mealy_entry(front.tables[k], k) for k in range(len(front.tables))],
        "memoryless": {"table": {str(c): m for c, m in _as_table(codes, plain.vector).items()},
                       "optimisation": plain.record(),
                       **_place((on_e[k0].mean_cost, on_e[k0].kl_nats), fc, fk),
                       "evaluation": _scores(on_e[k0]), "fresh": _scores(on_f[k0]),
                       "evaluation_value": float(values[k0]), "fresh_value": float(fvals[k0])},
        "candidates": [{"memory_table": _memory_json(on_e[k].table, bits),
                        "optimisation_value": float(objective.value(opt_s.cost[k],
                                                                    opt_s.kl[k])),
                        "evaluation_value": float(values[k]), "fresh_value": float(fvals[k])}
                       for k in range(len(cands))],
        "optimised": {"memory_table": _memory_json(on_e[best].table, bits),
                      **_place((on_e[best].mean_cost, on_e[best].kl_nats), fc, fk),
                      "optimisation": record, "evaluation": _scores(on_e[best]),
                      "evaluation_value": float(values[best]), "fresh": _scores(on_f[best]),
                      "fresh_value": float(fvals[best])},
    }
    table = dict(on_e[best].table)
    if out is None:
        return MemoryDesign(bits, comps, table, tables)
    return _build_memory(scn, projection, table, bits, tables, out, setup, reference,
                         figures=figures, bench=bench)


def _build_memory(scn: Scenario, projection, table: dict, bits: int, tables: dict,
                  out: str | Path, setup: _Setup, reference: Policy | None, *,
                  figures: bool, bench: bool) -> MemoryDesign:
    """The Mealy design built and written (the design builder's files, ``tables.json``
    first: design.json marks a complete set)."""
    from ..stages.sensors import table_design

    out = Path(out)
    files = _write(out, tables, {
        f"memoryless optimum ({tables['objective']})": tuple(
            tables["memoryless"]["evaluation"][k] for k in ("mean_cost", "kl_nats")),
        f"{bits}-bit optimum ({tables['objective']})": tuple(
            tables["optimised"]["evaluation"][k] for k in ("mean_cost", "kl_nats"))},
        figures=figures)
    name = ",".join(tables["sensors"]) + f" ({bits}-bit memory)"
    design = table_design(scn, projection, table, name=name, design_table="optimised",
                          reference=ideal_reference(scn, "mpc"),
                          reference_label="actuation_first" if reference is None
                          else type(reference).__name__, out=out, figures=figures,
                          bench=bench, optimisation=tables["optimised"]["optimisation"],
                          memory_bits=bits)
    files |= dict(getattr(design, "files", {}) or {})
    return MemoryDesign(bits, setup.comps, table, tables, design, files)
