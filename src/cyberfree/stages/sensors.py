"""Stage: sensors and projection (paper Sec. VI) — the comparator library, Algorithm 2 onto the
low / medium / high sensor sets, the hardware each design becomes, Fig. 7, 9, 10, 11.

:func:`project_design` is one design end to end (projection, evaluation, logic, closed-loop
re-check, exports); :func:`run_stage` runs the three named designs for ``reproduce``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..describe import named_region_counts
from ..io import relative_path
from ..metrics import Evaluation, evaluate, ideal_reference
from ..policies import MemoryPolicy, Policy, RegionPolicy
from ..scenario import Scenario, quiet_fingerprint
from ..sensors import (
    NAMED_DESIGNS,
    Comparator,
    RegionMap,
    comparator_library,
    distinct_comparators,
    equivalence_classes,
    parse_sensors,
    region_map,
    sensed_codes,
    sensed_regions,
)
from ..simulate import initial_conditions, rollout
from ..synthesis.projection import ProjectionResult, project

__all__ = [
    "PAPER_REGION_COUNTS",
    "SensorDesign",
    "closed_loop_recheck",
    "default_reference",
    "logic_policy",
    "project_design",
    "recorded_steps",
    "table_design",
    "run_stage",
    "sensor_library_summary",
]

#: what the paper reports (Sec. VI, Fig. 7 and 12); our exact counts are for the scenario's D
PAPER_REGION_COUNTS = {"medium": 9, "high": 32}

#: file stems of the stage's figures
FIGURES = {"fig7": "fig7_sensor_library", "fig9": "fig9_low_design",
           "fig10": "fig10_high_design", "medium": "design_medium", "fig11": "fig11_designs"}


# ----------------------------------------------------------------------------------------
# Library summary (``cyberfree sensors``)
# ----------------------------------------------------------------------------------------
def sensor_library_summary(scn: Scenario) -> dict:
    """Library size, distinct comparators, equivalence classes and exact region counts."""
    classes = equivalence_classes(scn)
    return {"comparators": len(comparator_library(scn)),
            "distinct": len(distinct_comparators(scn)),
            "classes": [[c.name for c in cls] for cls in classes],
            "regions": named_region_counts(scn)}


# ----------------------------------------------------------------------------------------
# One design
# ----------------------------------------------------------------------------------------
def default_reference(scn: Scenario) -> Policy:
    """The final policy of Algorithm 1 for ``scn`` (computed once, then cached on disk)."""
    from ..synthesis.line_search import actuation_first_cached

    return actuation_first_cached(scn).final


def logic_policy(sensors: tuple[Comparator, ...], logic) -> RegionPolicy | MemoryPolicy:
    """Region policy whose mode for *every* code (2^n) comes from the minimised logic; with
    memory a :class:`MemoryPolicy` whose mode and next state for every (code, memory) pair
    come from it (docs/method.md §9.6).

    Codes on which several enables are on (only possible off the care set) have no mode;
    they get σ0 here, and :func:`closed_loop_recheck` counts any visit to a don't-care.
    """
    from ..hardware import evaluate_logic, next_states

    n, b = len(sensors), logic.memory_bits
    all_codes = np.arange(1 << (n + b), dtype=np.int64)
    modes = np.maximum(evaluate_logic(logic, all_codes), 0)
    if not b:
        return RegionPolicy(sensors, {int(c): int(m) for c, m
                                      in zip(all_codes, modes, strict=True) if m > 0})
    nxt = next_states(logic, all_codes)
    mask = (1 << n) - 1
    return MemoryPolicy(sensors, {(int(c) & mask, int(c) >> n): (int(m), int(x))
                                  for c, m, x in zip(all_codes, modes, nxt, strict=True)}, b)


def closed_loop_recheck(scn: Scenario, sensors: tuple[Comparator, ...], logic,
                        evaluation: Evaluation, care_codes: np.ndarray) -> dict:
    """Re-run the evaluation with modes from the minimised logic (not the table); compare.

    Same starts as ``evaluation``; ``equal`` means costs and whole trajectories agree bit
    for bit, so what was scored is what is built. Also counts steps spent on codes outside
    the care set (don't-cares, where the logic is free) — 0 unless a cell leaves D.
    """
    starts = initial_conditions(scn, evaluation.n, evaluation.seed)
    res = rollout(scn, logic_policy(sensors, logic), starts, record=True)
    equal = bool(np.array_equal(res.cost, evaluation.costs)
                 and np.array_equal(res.states, evaluation.states))
    codes = sensed_codes(res.states, scn, sensors)
    off = ~np.isin(codes, np.asarray(care_codes))
    return {"equal": equal, "n": int(evaluation.n), "seed": int(evaluation.seed),
            "max_cost_difference": float(np.max(np.abs(res.cost - evaluation.costs))),
            "dont_care_steps": int(off.sum())}


@dataclass(frozen=True, eq=False)
class SensorDesign:
    """A projected design with its scores and its hardware (docs/method.md §8, §9).

    ``table`` is the design (code → mode over the regions of D): the one-pass projection
    (the paper's) unless ``design_table == "iterated"``. ``projection`` is the full
    Algorithm 2 record (every round when iterated), ``evaluation`` scores ``table``, and
    ``iterated_evaluation`` the iterated table when the projection was iterated. A learned
    table (``design_table == "learned"``) carries its
    :class:`~cyberfree.synthesis.learning.LearningResult` as ``projection`` instead.
    """

    name: str
    scenario: Scenario = field(repr=False)
    projection: Any  # ProjectionResult, or the LearningResult of a learned table
    table: Mapping[int, int]
    design_table: str
    region_map: RegionMap = field(repr=False)
    evaluation: Evaluation = field(repr=False)
    logic: Any = field(repr=False)  # hardware.LogicDesign
    gates: int | None
    recheck: Mapping[str, Any]
    iterated_evaluation: Evaluation | None = field(default=None, repr=False)
    bench_passed: bool | None = None
    files: Mapping[str, Path] = field(default_factory=dict)
    reference: str = "actuation_first"
    seconds: float = 0.0
    hardware: Any = field(default=None, repr=False)  # hardware.HardwareCheck
    optimisation: Mapping[str, Any] | None = None  # how an optimised table was found
    memory_bits: int = 0  # > 0: ``table`` is {(code, memory): (mode, next memory)}

    @property
    def sensors(self) -> tuple[Comparator, ...]:
        return self.projection.sensors

    @property
    def policy(self) -> RegionPolicy | MemoryPolicy:
        """The design as a region policy, or with memory a Mealy policy (what was
        evaluated)."""
        if self.memory_bits:
            return MemoryPolicy(self.sensors, dict(self.table), self.memory_bits)
        return RegionPolicy(self.sensors, dict(self.table))

    @property
    def region_modes(self) -> dict[int, int]:
        """Code → mode of the design at memory state 0 (the whole table without memory):
        what the design figure colours its regions by."""
        if not self.memory_bits:
            return dict(self.table)
        return {int(c): int(v[0]) for (c, m), v in self.table.items() if m == 0}

    def _table_record(self) -> dict:
        """The table as JSON: code → mode, or with memory code → [[mode, next], ...] per
        memory state (the ``design.json`` shape, docs/method.md §9.6)."""
        codes = [int(c) for c in self.projection.codes]
        if not self.memory_bits:
            return {str(c): int(self.table[c]) for c in codes}
        return {str(c): [list(self.table[(c, m)]) for m in range(1 << self.memory_bits)]
                for c in codes}

    @property
    def nor_gates(self) -> int | None:
        """Gates of the logic mapped onto NOR and NOT only (None without the pinned yosys)."""
        return None if self.hardware is None else self.hardware.nor_gates

    @property
    def logic_depth(self) -> int | None:
        """NOR/NOT gates on the logic's longest input → output path."""
        return None if self.hardware is None else self.hardware.logic_depth

    @property
    def record_kind(self) -> str:
        """What made the table: ``projection`` or ``learning`` (its record's JSON file)."""
        return "projection" if isinstance(self.projection, ProjectionResult) else "learning"

    @property
    def time_to_goal_cost(self) -> float | None:
        """Closed-loop time-to-goal cost of the design over the projection's starts (None
        for a table that no projection made, or an optimised one: the projection did not
        run it)."""
        if self.design_table == "optimised":
            return None
        p = self.projection
        if not isinstance(p, ProjectionResult):
            return None
        return p.table_costs[p.chosen_round - 1 if self.design_table == "iterated" else 0]

    def summary(self) -> dict:
        """The ``design project-sensors --json`` contract."""
        ev = self.evaluation
        memory = {"memory_bits": self.memory_bits} if self.memory_bits else {}
        return {"sensors": list(self.projection.sensor_names),
                "regions": self.projection.n_regions,
                "table": self._table_record(), **memory,
                "logic": self.logic.expression_strings("variables"),
                "entropy_nats": ev.entropy_nats, "kl_nats": ev.kl_nats,
                "mean_cost": ev.mean_cost, "mean_final_distance": ev.mean_final_distance,
                "gates": self.gates, "nor_gates": self.nor_gates,
                "logic_depth": self.logic_depth}

    def scores(self) -> dict:
        """The design's evaluation: h (nats, bits, nodes, edges), KL, cost, final distance."""
        ev = self.evaluation
        ent = ev.entropy
        return {"entropy_nats": ev.entropy_nats, "kl_nats": ev.kl_nats,
                "mean_cost": ev.mean_cost, "mean_final_distance": ev.mean_final_distance,
                "entropy_bits": None if ent is None else ent.bits,
                "nodes": None if ent is None else ent.nodes,
                "edges": None if ent is None else ent.edges}

    def hardware_record(self) -> dict:
        """What the design became: gate counts, genetic fit, minimised logic, its size, the
        bench verdict."""
        from ..hardware import fabrication_record

        fit = fabrication_record(self.logic, None if self.hardware is None
                                 else self.hardware.stats)["genetic_fit"]
        memory = {} if not self.memory_bits else {
            "flip_flops": None if self.hardware is None else self.hardware.flip_flops}
        return {"inputs": self.logic.truth.n_sensors, "outputs": len(self.logic.actuators),
                "gates": self.gates, "nor_gates": self.nor_gates,
                "logic_depth": self.logic_depth, "genetic_fit": fit["fits"],
                "genetic_exceeds": fit["exceeds"],
                "logic": self.logic.expression_strings("variables"),
                "logic_by_sensor": self.logic.expression_strings("sensors"),
                "literals": self.logic.n_literals, "terms": self.logic.n_terms,
                "testbench_passed": self.bench_passed, **memory}

    def metrics(self, root: Path | None = None) -> dict:
        """Everything measured about the design, JSON-ready (``metrics.json["projections"]``)."""
        p = self.projection
        out = self.summary() | self.scores() | self.hardware_record() | {
            "name": self.name,
            "reference": self.reference,
            "design_table": self.design_table,
            "time_to_goal_cost": self.time_to_goal_cost,
            "closed_loop_recheck": dict(self.recheck),
            "seconds": self.seconds,
            self.record_kind: p.to_dict(),
        }
        if self.iterated_evaluation is not None:
            it = self.iterated_evaluation
            one = p.history[0]
            out["iterated"] = {
                "table": {str(int(c)): int(p.table[int(c)]) for c in p.codes},
                "rounds": p.rounds, "converged": p.converged, "chosen_round": p.chosen_round,
                "time_to_goal_cost": p.table_costs[p.chosen_round - 1],
                "one_pass_time_to_goal_cost": p.table_costs[0],
                "changed_regions": sum(int(one[int(c)] != p.table[int(c)]) for c in p.codes),
                "entropy_nats": it.entropy_nats, "kl_nats": it.kl_nats,
                "mean_cost": it.mean_cost, "mean_final_distance": it.mean_final_distance}
        if self.optimisation is not None:
            out["optimisation"] = dict(self.optimisation)
        if self.files:
            out["files"] = {k: relative_path(v, root) for k, v in self.files.items()}
        return out


def project_design(scn: Scenario, sensors_spec, reference: Policy | None = None, *,
                   modes: Sequence[int] | None = None,
                   out: str | Path | None = None, name: str | None = None,
                   n_per_region: int | None = None, seed: int | None = None,
                   iterate: bool = False, max_rounds: int = 10, design_table: str = "one_pass",
                   eval_reference: str | None = "mpc", figures: bool = True, bench: bool = True,
                   reference_label: str | None = None,
                   choose_table: Callable[[ProjectionResult], tuple[Mapping, Mapping]]
                   | None = None, memory_bits: int = 0) -> SensorDesign:
    """Project ``reference`` onto ``sensors_spec`` and turn the result into hardware.

    Paper Alg. 2; docs/method.md §8, §9. ``reference`` defaults to Algorithm 1's final policy;
    ``modes`` are the candidate actuators (default σ0 and every source; σ0 always joins).
    Projection (``n_per_region``, ``seed``; ``iterate`` also runs the iterated projection
    and evaluates its table), evaluation against the ideal ``eval_reference`` (h, KL, cost,
    final distance), truth table over the codes occurring in D (others are don't-cares),
    minimised logic (verified on every occurring code), gate counts from the pinned yosys
    (generic, NOR/NOT, depth), bench verdict on both Verilog forms (None without iverilog)
    and the closed-loop re-check. ``design_table`` picks the table
    that becomes hardware when iterating: ``"one_pass"`` (the paper's) or ``"iterated"``.
    With ``out``, writes the hardware exports (design.json, both Verilog forms + bench,
    fabrication.json, design.nt, decision diagram and circuit SVGs), projection.json and
    the design figure there. Sensors are validated first, so a
    bad specification computes and writes nothing. ``choose_table(projection)`` (with
    ``design_table="optimised"``) gives the table to build instead, and the record of how
    it was found (the table optimiser, docs/method.md §17); with ``memory_bits`` > 0 (only
    with ``choose_table``) that table is a memory table, as :func:`table_design` takes.
    """
    t0 = time.perf_counter()
    sensors = parse_sensors(sensors_spec, scn) if isinstance(sensors_spec, str) else \
        parse_sensors(list(sensors_spec), scn)
    if design_table not in ("one_pass", "iterated", "optimised"):
        raise ValueError("design_table must be 'one_pass', 'iterated' or 'optimised'; got "
                         f"{design_table!r}")
    if (design_table == "optimised") != (choose_table is not None):
        raise ValueError("design_table='optimised' goes with choose_table, and only it")
    if design_table == "iterated" and not iterate:
        raise ValueError("design_table='iterated' needs iterate=True")
    if memory_bits and choose_table is None:
        raise ValueError("memory_bits > 0 needs choose_table: a projection makes no memory "
                         "table")
    label = reference_label or ("actuation_first" if reference is None
                                else type(reference).__name__)
    if reference is None:
        reference = default_reference(scn)
    if name is None:
        key = sensors_spec.strip().lower() if isinstance(sensors_spec, str) else ""
        name = key if key in NAMED_DESIGNS else ",".join(s.name for s in sensors)
    res = project(scn, reference, sensors, modes, n_per_region=n_per_region, seed=seed,
                  iterate=iterate, max_rounds=max_rounds)
    ref = ideal_reference(scn, eval_reference) if eval_reference else None
    table = dict(res.table) if design_table == "iterated" else dict(res.history[0])
    optimisation = None
    if choose_table is not None:
        chosen, optimisation = choose_table(res)
        table = dict(chosen) if memory_bits else {int(c): int(m) for c, m in chosen.items()}
    ev_it = None
    if iterate and design_table != "iterated":
        ev_it = evaluate(scn, res.policy, name=f"{name} (iterated)", reference=ref)
    return table_design(scn, res, table, name=name, design_table=design_table, reference=ref,
                        reference_label=label, out=out, figures=figures, bench=bench, t0=t0,
                        iterated_evaluation=ev_it, iterated_is_design=iterate
                        and design_table == "iterated", optimisation=optimisation,
                        memory_bits=memory_bits)


#: recorded runs, and most steps of each, that a memory design's bench replays
REPLAY_RUNS, REPLAY_STEPS = 3, 200


def recorded_steps(scn: Scenario, policy: MemoryPolicy, starts: np.ndarray,
                   care_codes: Sequence[int], max_steps: int = REPLAY_STEPS
                   ) -> list[list[tuple[int, int, int, int]]]:
    """(code, memory read, mode, next memory) at each step of recorded quiet-sensor runs of
    ``policy`` from ``starts``, each cut where the cell stops or leaves the care codes: the
    sequences the bench of a design with memory replays (docs/method.md §9.6)."""
    from ..noise import noise_of, with_noise

    world = with_noise(scn, sensor=0.0) if noise_of(scn).sensor > 0 else scn
    res = rollout(world, policy, starts, record=True)
    codes = sensed_codes(res.states[:, :-1], world, policy.sensors)
    care = {int(c) for c in care_codes}
    runs = []
    for i in range(len(starts)):  # formatting recorded arrays, not simulating
        steps = []
        for t in range(min(int(res.steps_taken[i]), max_steps)):
            code, mem = int(codes[i, t]), int(res.memory[i, t])
            if code not in care:
                break
            mode, nxt = policy.table[(code, mem)]
            steps.append((code, mem, mode, nxt))
        runs.append(steps)
    return runs


def _memory_table(table: Mapping, codes: np.ndarray, bits: int
                  ) -> dict[tuple[int, int], tuple[int, int]]:
    """A memory table checked to cover exactly every region code × memory state."""
    want = {(int(c), m) for c in codes for m in range(1 << bits)}
    got = {(int(c), int(m)): (int(v[0]), int(v[1])) for (c, m), v in table.items()}
    if set(got) != want:
        missing, extra = sorted(want - set(got)), sorted(set(got) - want)
        raise ValueError(f"a memory table with memory_bits {bits} maps every (region code, "
                         f"memory state) pair, 0..{(1 << bits) - 1}; missing {missing[:5]}, "
                         f"extra {extra[:5]}")
    return got


def table_design(scn: Scenario, record, table: Mapping, *, name: str,
                 design_table: str, reference, reference_label: str,
                 out: str | Path | None = None, figures: bool = True, bench: bool = True,
                 t0: float | None = None, iterated_evaluation: Evaluation | None = None,
                 iterated_is_design: bool = False, optimisation: Mapping | None = None,
                 memory_bits: int = 0) -> SensorDesign:
    """A table over the regions of ``record.sensors`` (``record``: the projection or the
    learning that made it, with its ``sensors`` and candidate ``modes``) turned into a
    scored, built design: evaluation against ``reference`` (h, KL, cost, final distance),
    minimised logic, gate counts, bench, closed-loop re-check, exports into ``out``;
    ``optimisation`` the table optimiser's record when it chose the table.

    With ``memory_bits`` b > 0, ``table`` is {(code, m): (mode, next m)} over every region
    code of ``sensed_regions(scn, record.sensors).codes`` × m in 0..2^b-1 (ValueError
    otherwise); it is scored as a :class:`MemoryPolicy`, built with the state register
    (docs/method.md §9.6), and its bench also replays :data:`REPLAY_RUNS` recorded runs."""
    from ..hardware import check_hardware, design_from_policy, mealy_design

    t0 = time.perf_counter() if t0 is None else t0
    sensors = record.sensors
    rmap = sensed_regions(scn, sensors)
    codes = np.asarray(rmap.codes, dtype=np.int64)
    modes = [m for m in record.modes if m != 0]
    names = [s.name for s in sensors]
    replay = None
    if memory_bits:
        MemoryPolicy(sensors, {}, memory_bits)  # the bit count is checked before any work
        table = _memory_table(table, codes, memory_bits)
        policy: Policy = MemoryPolicy(sensors, table, memory_bits)
        ev = evaluate(scn, policy, name=name, reference=reference)
        logic = mealy_design(names, codes, table, modes, memory_bits)
        starts = initial_conditions(scn, ev.n, ev.seed)[:REPLAY_RUNS]
        replay = recorded_steps(scn, policy, starts, codes)
    else:
        table = dict(table)
        ev = evaluate(scn, RegionPolicy(sensors, table), name=name, reference=reference)
        logic = design_from_policy(names, codes, {int(c): int(table[int(c)]) for c in codes},
                                   modes)
    recheck = closed_loop_recheck(scn, sensors, logic, ev, codes)
    hw = check_hardware(logic, bench=bench, replay=replay)
    design = SensorDesign(name=name, scenario=scn, projection=record, table=table,
                          design_table=design_table, region_map=rmap, evaluation=ev,
                          logic=logic, gates=hw.gates, recheck=recheck,
                          iterated_evaluation=ev if iterated_is_design else iterated_evaluation,
                          bench_passed=hw.bench_passed, reference=reference_label,
                          seconds=time.perf_counter() - t0, hardware=hw,
                          optimisation=optimisation, memory_bits=int(memory_bits))
    if out is not None:
        design = replace(design, files=write_design(design, out, figures=figures,
                                                    replay=replay))
    return design


def write_design(design: SensorDesign, out: str | Path, *, figures: bool = True,
                 replay=None) -> dict[str, Path]:
    """Write the hardware exports, projection record and design figure into ``out`` (the
    bench of a design with memory replays ``replay``, see :func:`recorded_steps`).

    Returns key → written path (``design.json`` is written last: it marks a complete set).
    """
    from ..figures.palette import MODE_COLORS
    from ..figures.writer import save_plot
    from ..hardware import export_design
    from ..io import write_json

    out = Path(out)
    metrics = design.metrics(root=out)
    kind = design.record_kind
    record = metrics.pop(kind)
    # where the design was made: ``cyberfree score`` refuses another cell
    metrics |= {"scenario": design.scenario.name,
                "scenario_fingerprint": design.scenario.fingerprint,
                "cell_fingerprint": quiet_fingerprint(design.scenario)}
    for key in ("sensors", "regions", "table", "logic", "logic_by_sensor", "literals", "terms",
                "inputs", "outputs", "gates", "nor_gates", "logic_depth", "genetic_fit",
                "genetic_exceeds", "memory_bits", "flip_flops"):
        # design.json and fabrication.json state these themselves
        metrics.pop(key, None)
    paths: dict[str, Path] = {}
    paths[kind] = write_json(out / f"{kind}.json", record)
    if figures:
        for p in save_plot(out / "design", "sensors.design_figure", design.scenario, design.name,
                           design.region_map, design.region_modes, logic=design.logic,
                           summary=_caption(design)):
            paths[f"figure_{p.suffix[1:]}"] = p
    paths |= export_design(design.logic, out, metrics, colors=MODE_COLORS,
                           check=design.hardware, replay=replay)  # design.json last
    return paths


def _caption(design: SensorDesign) -> str:
    ev = design.evaluation
    kl = "—" if ev.kl_nats is None else f"{ev.kl_nats:.3f}"
    h = "—" if ev.entropy_nats is None else f"{ev.entropy_nats:.3f}"
    memory = "" if not design.memory_bits else (
        f", {design.memory_bits} memory bit(s): regions coloured by the mode at memory 0")
    return (f"{design.projection.n_regions} regions, h = {h} nats, KL = {kl} nats, "
            f"gates = {design.gates} ({design.nor_gates} NOR/NOT, depth {design.logic_depth})"
            + memory)


# ----------------------------------------------------------------------------------------
# The stage of ``reproduce``
# ----------------------------------------------------------------------------------------
def _trend(designs: Mapping[str, SensorDesign]) -> dict:
    """The numbers along high → medium → low (sensors removed): rises, falls or mixed."""
    order = [n for n in ("high", "medium", "low") if n in designs]
    out: dict[str, Any] = {"order": order}
    for key in ("kl_nats", "entropy_nats", "mean_cost", "mean_final_distance"):
        vals = [getattr(designs[n].evaluation, key) for n in order]
        out[key] = vals
        steps = [b - a for a, b in zip(vals, vals[1:], strict=False)] if None not in vals else []
        out[f"{key}_as_sensors_removed"] = (
            "rises" if steps and all(d > 0 for d in steps) else
            "falls" if steps and all(d < 0 for d in steps) else "mixed")
    if "low" in designs and "high" in designs:
        lo, hi = designs["low"].evaluation, designs["high"].evaluation
        out["low_worse_than_high"] = {
            key: None if getattr(lo, key) is None or getattr(hi, key) is None
            else bool(getattr(lo, key) > getattr(hi, key))
            for key in ("kl_nats", "mean_cost", "mean_final_distance")}
        out["low_simpler_than_high"] = bool(lo.entropy_nats < hi.entropy_nats)
    return out


def run_stage(scn: Scenario, reference_policy: Policy | None, fig_dir: Path, hw_dir: Path,
              echo: Callable[[str], None] = print, *, iterate: bool = True,
              max_rounds: int = 10) -> tuple[dict, dict, dict[str, list[Path]]]:
    """The comparator library and the low / medium / high designs (paper Sec. VI).

    Projects ``reference_policy`` (Algorithm 1's result; None: the cached one) onto each
    named sensor set, one pass (the paper's design) and, with ``iterate``, the iterated
    projection too; exports each design's hardware into ``hw_dir/<name>/``; draws Fig. 7,
    9, 10, 11 into ``fig_dir``. Returns ``(metrics["sensors"], metrics["projections"],
    figures)``; paths inside the metrics are relative to ``hw_dir.parent``.
    """
    from ..figures.writer import save_plot

    fig_dir, hw_dir = Path(fig_dir), Path(hw_dir)
    root = hw_dir.parent
    t0 = time.perf_counter()
    label = "actuation_first" if reference_policy is None else "actuation_first (given)"
    if reference_policy is None:
        reference_policy = default_reference(scn)
    summary = sensor_library_summary(scn)
    summary["paper_regions"] = dict(PAPER_REGION_COUNTS)
    echo(f"sensors: {summary['comparators']} comparators, {summary['distinct']} distinct; "
         f"regions low/medium/high = {summary['regions']['low']}/"
         f"{summary['regions']['medium']}/{summary['regions']['high']} "
         f"(paper scenario in the paper: medium 9, high 32)")
    designs: dict[str, SensorDesign] = {}
    fitting = [n for n in ("low", "medium", "high") if summary["regions"][n] is not None]
    summary["skipped_designs"] = [n for n in ("low", "medium", "high") if n not in fitting]
    for name in summary["skipped_designs"]:
        echo(f"  {name}: skipped, its comparators name sources this scenario does not have")
    for name in fitting:
        d = project_design(scn, name, reference_policy, out=hw_dir / name, name=name,
                           iterate=iterate, max_rounds=max_rounds, figures=False,
                           reference_label=label)
        designs[name] = d
        ev = d.evaluation
        it = d.iterated_evaluation
        extra = "" if it is None else (
            f"; iterated ({d.projection.rounds} rounds, "
            f"{'converged' if d.projection.converged else 'not converged'}): "
            f"KL = {it.kl_nats:.3f}, dist = {it.mean_final_distance:.3f}")
        echo(f"  {name}: {d.projection.n_regions} regions, h = {ev.entropy_nats:.3f} nats, "
             f"KL = {ev.kl_nats:.3f}, J = {ev.mean_cost:.1f}, dist = "
             f"{ev.mean_final_distance:.3f}, gates = {d.gates}, re-check "
             f"{'equal' if d.recheck['equal'] else 'DIFFERS'}{extra} [{d.seconds:.1f} s]")
    projections = {n: d.metrics(root=root) for n, d in designs.items()}
    ref_ev = evaluate(scn, reference_policy, name="reference", reference="mpc")
    summary["reference_policy"] = ref_ev.to_dict() | {"source": label}
    summary["trend"] = _trend(designs)

    t1 = time.perf_counter()
    figures: dict[str, list[Path]] = {}
    med, high = parse_sensors("medium", scn), parse_sensors("high", scn)
    figures[FIGURES["fig7"]] = save_plot(
        fig_dir / FIGURES["fig7"], "sensors.sensor_library_figure", scn, med,
        region_map(scn, med), region_map(scn, high), equivalence_classes(scn))
    for key, name in (("fig9", "low"), ("fig10", "high"), ("medium", "medium")):
        if name not in designs:
            continue
        d = designs[name]
        stem = FIGURES[key]
        figures[stem] = save_plot(fig_dir / stem, "sensors.design_figure", scn, name,
                                  d.region_map, d.table, logic=d.logic, summary=_caption(d),
                                  weight=1 + d.projection.n_regions / 16)  # circuit grows
    cols = [("reference", reference_policy, ref_ev)] + [
        (n, designs[n].policy, designs[n].evaluation) for n in ("high", "medium", "low")
        if n in designs]
    figures[FIGURES["fig11"]] = save_plot(fig_dir / FIGURES["fig11"], "sensors.designs_figure",
                                          scn, cols, weight=3.0)
    summary["seconds"] = {"designs": t1 - t0, "figures": time.perf_counter() - t1}
    return summary, projections, figures
