"""Stage: sensing first (paper Sec. VII-VIII) — continuous actuation per sensed region, its
projection onto actuator subsets, the hardware of each design, Fig. 12, 13, 14.

:func:`compute` runs the synthesis and the projections; :func:`write_figures` draws the
figures; :func:`metrics_of` is ``metrics.json["sensing_first"]``; :func:`run_stage` does all
of it for ``reproduce``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ..io import relative_path
from ..metrics import Evaluation, evaluate, ideal_reference
from ..policies import RegionPolicy
from ..scenario import Scenario
from ..sensors import Comparator
from ..synthesis.sensing_first import (
    ActuatorError,
    SensingFirstSynthesis,
    continuous_region_policy,
    default_actuator_subsets,
    parse_actuators,
    subset_name,
)
from .sensors import SensorDesign, project_design

__all__ = ["FIGURES", "SensingFirstProjection", "SensingFirstResult", "sensing_first",
           "ActuatorError", "compute", "write_figures", "metrics_of", "occupancy", "comparison",
           "run_stage"]

#: figure key -> file stem
FIGURES = {"fig12": "fig12_sensing_first_regions", "fig13": "fig13_source_locations",
           "fig14": "fig14_sensing_first_designs"}


# ----------------------------------------------------------------------------------------
# Sensing first end to end: the continuous policy, then each actuator projection as a design
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SensingFirstProjection:
    """One projected design (docs/method.md §10.2): an actuator subset and the design it became.

    ``design`` is the same :class:`~cyberfree.stages.sensors.SensorDesign` the sensors
    stage builds (Algorithm 2 against the continuous region policy with modes
    ``{0} ∪ subset``, evaluation against the continuous-actuation MPC, minimised logic,
    gate count, bench verdict, closed-loop re-check, hardware export).
    """

    subset: tuple[int, ...]
    design: SensorDesign = field(repr=False)

    @property
    def name(self) -> str:
        return subset_name(self.subset)

    @property
    def projection(self):
        return self.design.projection

    @property
    def evaluation(self) -> Evaluation:
        return self.design.evaluation

    @property
    def logic(self):
        return self.design.logic

    @property
    def gates(self) -> int | None:
        return self.design.gates

    @property
    def bench_passed(self) -> bool | None:
        return self.design.bench_passed

    @property
    def files(self) -> Mapping[str, Path]:
        return self.design.files

    @property
    def table(self) -> Mapping[int, int]:
        return self.design.table

    @property
    def policy(self) -> RegionPolicy:
        return self.design.policy

    def to_dict(self) -> dict:
        """The CLI's per-projection record (table, h, KL, cost, final distance, gates)."""
        proj = self.projection
        return {"actuators": list(self.subset), "modes": list(proj.modes),
                "table": {str(c): int(m) for c, m in sorted(self.table.items())},
                **self.design.scores(),
                "used_modes": sorted(set(self.table.values())),
                **self.design.hardware_record(),
                "projection": {"rounds": proj.rounds, "converged": proj.converged,
                               "iterate": proj.iterate,
                               "one_pass_table": {str(c): int(m) for c, m in
                                                  sorted(proj.one_pass.items())},
                               "table_costs": list(proj.table_costs)},
                "files": {k: str(v) for k, v in self.files.items()}}


@dataclass(frozen=True, eq=False)
class SensingFirstResult:
    """The continuous region policy, its evaluation, and every projection (docs/method.md §10)."""

    synthesis: SensingFirstSynthesis
    evaluation: Evaluation = field(repr=False)
    projections: Mapping[str, SensingFirstProjection]
    reference: str = "mpc-continuous"

    @property
    def n_regions(self) -> int:
        return self.synthesis.n_regions

    def to_dict(self) -> dict:
        """The CLI's JSON document: the policy, its evaluation and every projection."""
        ev = self.evaluation
        syn = self.synthesis
        return {
            "regions": self.n_regions,
            "sensors": [s.name for s in syn.sensors],
            "continuous": {
                "locations": {str(c): [x, y] for c, (x, y) in sorted(syn.locations.items())},
                "mean_cost": ev.mean_cost, "entropy_nats": ev.entropy_nats,
                "kl_nats": ev.kl_nats, "mean_final_distance": ev.mean_final_distance,
                "nodes": None if ev.entropy is None else ev.entropy.nodes,
                "edges": None if ev.entropy is None else ev.entropy.edges,
                "sweeps": syn.sweeps, "converged": syn.converged,
                "history": list(syn.history), "n_per_region": syn.n_per_region,
                "seed": syn.seed},
            "projections": {name: p.to_dict() for name, p in self.projections.items()},
            "reference": self.reference,
        }


def sensing_first(
    scn: Scenario,
    actuators: str | Sequence[str | Sequence[int]] | None = None,
    *,
    synthesis: SensingFirstSynthesis | None = None,
    sensors: Sequence[Comparator] | None = None,
    n_per_region: int | None = None,
    seed: int | None = None,
    projection_seed: int | None = None,
    iterate: bool = False,
    hardware_dir: str | Path | None = None,
    reference: str = "mpc-continuous",
    bench: bool = True,
    progress: Callable[[str], None] | None = None,
    **search: Any,
) -> SensingFirstResult:
    """Sensing first, end to end (paper Sec. VII-VIII; docs/method.md §10).

    1. the continuous region policy (:func:`continuous_region_policy`, or ``synthesis``);
    2. per actuator subset (``"1,2,3;1,4"`` or a sequence; default the paper's three,
       generalised to the scenario's sources), the design pipeline of the sensors stage
       (:func:`~cyberfree.stages.sensors.project_design`) with the continuous policy as
       reference C, the same sensors and modes ``{0} ∪ subset``: Algorithm 2 (``iterate``
       repeats it against the projected policy and the iterated table becomes the
       design), evaluation against ``reference`` (the continuous-actuation MPC), minimised
       logic, gate count, bench verdict, closed-loop re-check and, with ``hardware_dir``,
       the hardware export into ``hardware_dir/actuators-<ids>``.

    Raises :class:`ActuatorError` for a malformed or unknown actuator subset, before any
    simulation.
    """
    subsets = parse_actuators(default_actuator_subsets(scn) if actuators is None else actuators,
                              scn)
    say = progress or (lambda _msg: None)
    syn = synthesis or continuous_region_policy(scn, sensors, n_per_region=n_per_region,
                                                seed=seed, progress=progress, **search)
    cont = syn.policy
    ev = evaluate(scn, cont, name="continuous", reference=reference)
    say(f"continuous policy: J = {ev.mean_cost:.2f}, h = {ev.entropy_nats:.3f} nats, "
        f"KL = {ev.kl_nats:.3f} nats, final distance {ev.mean_final_distance:.3f}")
    out: dict[str, SensingFirstProjection] = {}
    for subset in subsets:
        name = subset_name(subset)
        design = project_design(
            scn, syn.sensors, cont, modes=(0, *subset), name=f"actuators {name}",
            n_per_region=n_per_region, seed=projection_seed, iterate=iterate,
            design_table="iterated" if iterate else "one_pass", eval_reference=reference,
            figures=False, bench=bench, reference_label="sensing first (continuous)",
            out=None if hardware_dir is None else Path(hardware_dir) / _dir_name(subset))
        pev = design.evaluation
        out[name] = SensingFirstProjection(subset=subset, design=design)
        say(f"actuators {{{name}}}: J = {pev.mean_cost:.2f}, h = {pev.entropy_nats:.3f} nats, "
            f"KL = {pev.kl_nats:.3f} nats, final distance {pev.mean_final_distance:.3f}, "
            f"gates {design.gates}")
    return SensingFirstResult(synthesis=syn, evaluation=ev, projections=MappingProxyType(out),
                              reference=reference)


def _dir_name(subset: Sequence[int]) -> str:
    """Directory name of a subset's hardware export, e.g. ``actuators-1-4``."""
    return "actuators-" + "-".join(str(a) for a in subset)


def compute(scn: Scenario, actuators: str | Sequence | None = None, *,
            hw_dir: str | Path | None = None, iterate: bool = False,
            progress: Callable[[str], None] | None = None, **options: Any
            ) -> SensingFirstResult:
    """The continuous region policy and its projections, hardware exported into ``hw_dir``.

    ``options`` go to :func:`~cyberfree.synthesis.sensing_first.sensing_first` (and from
    there to the location search).
    """
    return sensing_first(scn, actuators, hardware_dir=hw_dir, iterate=iterate,
                         progress=progress, **options)


def _label(subset: Sequence[int], n_sources: int) -> str:
    if tuple(subset) == tuple(range(1, n_sources + 1)):
        return f"{{1..{n_sources}}}"
    return "{" + ",".join(str(a) for a in subset) + "}"


def write_figures(scn: Scenario, result: SensingFirstResult, fig_dir: str | Path
                  ) -> dict[str, list[Path]]:
    """Fig. 12, 13 and 14 as PNG + SVG in ``fig_dir``; file stem -> written paths."""
    from ..figures.writer import save_plot

    fig_dir = Path(fig_dir)
    syn = result.synthesis
    projections = list(result.projections.values())
    first = projections[0] if projections else None
    out: dict[str, list[Path]] = {}
    out[FIGURES["fig12"]] = save_plot(
        fig_dir / FIGURES["fig12"], "sensing.sensing_regions_figure", scn, syn.regions,
        dict(syn.locations), None if first is None else dict(first.table),
        projection_name="" if first is None else _label(first.subset, scn.n_sources))
    out[FIGURES["fig13"]] = save_plot(fig_dir / FIGURES["fig13"],
                                      "sensing.source_locations_figure", scn,
                                      [p.subset for p in projections])
    designs = [(_label(p.subset, scn.n_sources), p.policy, p.table, p.evaluation)
               for p in projections]
    out[FIGURES["fig14"]] = save_plot(fig_dir / FIGURES["fig14"],
                                      "sensing.sensing_designs_figure", scn, syn.regions,
                                      syn.policy, result.evaluation, designs, weight=3.5)
    return out


def _trend(result: SensingFirstResult) -> dict:
    """Numbers along the subsets from most to fewest actuators, and whether each rises."""
    order = sorted(result.projections.values(), key=lambda p: -len(p.subset))
    out: dict[str, Any] = {"order": [p.name for p in order]}
    for key in ("mean_cost", "mean_final_distance", "kl_nats", "entropy_nats"):
        vals = [getattr(p.evaluation, key) for p in order]
        out[key] = vals
        out[f"{key}_rises_as_actuators_removed"] = bool(
            all(v is not None for v in vals)
            and all(b > a for a, b in zip(vals, vals[1:], strict=False)))
    ev = result.evaluation
    out["continuous_cheaper_than_every_projection"] = bool(
        all(ev.mean_cost < p.evaluation.mean_cost for p in order))
    out["continuous_closer_than_every_projection"] = bool(
        all(ev.mean_final_distance < p.evaluation.mean_final_distance for p in order))
    return out


def occupancy(scn: Scenario, histogram: np.ndarray, reference: np.ndarray,
              radius: float = 0.3) -> dict:
    """What makes up KL(P‖Q) (paper Eq. 6): the divergence split by where P's mass lies.

    ``kl_unvisited``: the terms of the bins the design never visits (P mass the design
    misses entirely; the pseudo-count makes these large); ``kl_near_goal``: visited bins
    within ``radius`` of the goal (how well the design hovers where the ideal does);
    ``kl_rest``: the other visited bins. The three sum to the design's KL. Also the share
    of P in unvisited bins, the spread (entropy) of Q, and Q's and P's share near the goal.
    """
    alpha = scn.montecarlo.kl_alpha
    h = np.asarray(histogram, dtype=float)
    p = np.asarray(reference, dtype=float) + alpha
    q = h + alpha
    p, q = p / p.sum(), q / q.sum()
    terms = p * np.log(p / q)
    (x0, x1), (y0, y1) = scn.bounds
    gx, gy = h.shape
    xs = x0 + (np.arange(gx) + 0.5) * (x1 - x0) / gx
    ys = y0 + (np.arange(gy) + 0.5) * (y1 - y0) / gy
    bx, by = np.meshgrid(xs, ys, indexing="ij")
    near = np.hypot(bx - scn.goal_state[0], by - scn.goal_state[1]) < radius
    unvisited = h == 0
    qn = h / h.sum()
    pn = np.asarray(reference, dtype=float) / np.sum(reference)
    return {"kl_unvisited": float(terms[unvisited].sum()),
            "kl_near_goal": float(terms[near & ~unvisited].sum()),
            "kl_rest": float(terms[~near & ~unvisited].sum()),
            "p_mass_unvisited": float(pn[unvisited].sum()),
            "entropy_nats": float(-(qn[~unvisited] * np.log(qn[~unvisited])).sum()),
            "near_goal": float(qn[near].sum()), "reference_near_goal": float(pn[near].sum()),
            "radius": radius}


def metrics_of(scn: Scenario, result: SensingFirstResult, *, root: Path | None = None,
               recheck: bool = True) -> dict:
    """``metrics.json["sensing_first"]``: the CLI document plus the trend and re-checks.

    With ``recheck`` each projected design is re-run with its modes taken from the
    minimised logic (not the table), as the sensors stage does, so what was scored is
    what is built.
    """
    doc = result.to_dict()
    doc["continuous"]["search"] = {"lattice": result.synthesis.lattice,
                                   "tol": result.synthesis.tol,
                                   "moves": list(result.synthesis.moves),
                                   "region_costs": {str(c): v for c, v in sorted(
                                       result.synthesis.region_costs.items())}}
    ref = ideal_reference(scn, result.reference, n=result.evaluation.n,
                          seed=result.evaluation.seed).histogram
    doc["continuous"]["occupancy"] = occupancy(scn, result.evaluation.histogram, ref)
    for name, p in result.projections.items():
        entry = doc["projections"][name]
        entry["files"] = {k: relative_path(v, root) for k, v in p.files.items()}
        entry["occupancy"] = occupancy(scn, p.evaluation.histogram, ref)
        if recheck:
            entry["closed_loop_recheck"] = dict(p.design.recheck)
    doc["trend"] = _trend(result)
    doc["trend"]["kl_reading"] = _kl_reading(doc)
    return doc


def _kl_reading(doc: Mapping[str, Any]) -> str:
    """What drives the KL ordering, from the measured split of the divergence."""
    recs = [("continuous", doc["continuous"])] + [
        (f"{{{name}}}", rec) for name, rec in doc["projections"].items()]
    parts = "; ".join(
        f"{name} {rec['kl_nats']:.2f} = {rec['occupancy']['kl_unvisited']:.2f} unvisited + "
        f"{rec['occupancy']['kl_near_goal']:.2f} near goal + "
        f"{rec['occupancy']['kl_rest']:.2f} elsewhere" for name, rec in recs)
    return ("KL(P‖Q) in nats, split by where the continuous MPC's occupancy P lies: " + parts
            + ". The near-goal term measures how well a design hovers where the ideal does; "
            "the unvisited term, how much of the ideal's paths it never covers.")


def comparison(sensing: Mapping[str, Any], actuation: Mapping[str, Any] | None) -> dict:
    """Sensing-first designs against actuation-first ones (paper Sec. IX): h, KL, J, nodes.

    ``actuation`` is ``metrics["projections"]`` of the sensors stage (design name -> record
    with ``entropy_nats`` …) or ``metrics["actuation_first"]`` (its last iteration is used).
    """
    rows = [{"approach": "sensing_first", "design": name, "regions": sensing["regions"],
             **{k: rec.get(k) for k in ("entropy_nats", "kl_nats", "mean_cost",
                                        "mean_final_distance", "nodes")}}
            for name, rec in sensing["projections"].items()]
    af_rows = []
    if actuation:
        if "iterations" in actuation:
            it = actuation["iterations"][-1]
            af_rows.append({"approach": "actuation_first", "design": "Algorithm 1 final",
                            "regions": it.get("nodes"),
                            **{k: it.get(k) for k in ("entropy_nats", "kl_nats", "mean_cost",
                                                      "mean_final_distance", "nodes")}})
        else:
            for name, rec in actuation.items():
                if isinstance(rec, Mapping) and "entropy_nats" in rec:
                    af_rows.append({"approach": "actuation_first", "design": name,
                                    "regions": rec.get("regions"),
                                    **{k: rec.get(k) for k in (
                                        "entropy_nats", "kl_nats", "mean_cost",
                                        "mean_final_distance", "nodes")}})
    out: dict[str, Any] = {"rows": rows + af_rows}

    def mean(rs, key):
        vals = [r[key] for r in rs if r.get(key) is not None]
        return sum(vals) / len(vals) if vals else None

    sf_h, af_h = mean(rows, "entropy_nats"), mean(af_rows, "entropy_nats")
    out["continuous_entropy_nats"] = sensing["continuous"].get("entropy_nats")
    out["sensing_first_mean_entropy_nats"] = sf_h
    out["actuation_first_mean_entropy_nats"] = af_h
    out["sensing_first_more_complex"] = None if af_h is None else bool(sf_h > af_h)
    if af_h is not None:
        out["summary"] = (
            f"sensing-first designs keep all {sensing['regions']} sensor regions, mean h = "
            f"{sf_h:.3f} nats, against {af_h:.3f} nats for the actuation-first designs "
            f"(which drop sensors): {'more' if sf_h > af_h else 'not more'} complex, as the "
            "paper finds; complexity follows the number of sensed regions.")
    return out


def run_stage(scn: Scenario, fig_dir: Path, hw_dir: Path, echo: Callable[[str], None] = print,
              actuation_first_metrics: Mapping[str, Any] | None = None, **options: Any
              ) -> tuple[dict, dict[str, list[Path]]]:
    """Sensing first for ``reproduce``: (``metrics["sensing_first"]``, figures).

    Hardware of each projected design goes to ``hw_dir/actuators-<ids>/``; paths in the
    metrics are relative to ``hw_dir.parent``. ``actuation_first_metrics`` (the sensors
    stage's ``metrics["projections"]`` or ``metrics["actuation_first"]``) adds the
    comparison of the two approaches. ``options`` go to :func:`compute`.
    """
    fig_dir, hw_dir = Path(fig_dir), Path(hw_dir)
    t0 = time.perf_counter()
    result = compute(scn, hw_dir=hw_dir, progress=lambda m: echo(f"  {m}"), **options)
    t1 = time.perf_counter()
    figures = write_figures(scn, result, fig_dir)
    t2 = time.perf_counter()
    metrics = metrics_of(scn, result, root=hw_dir.parent)
    metrics["comparison"] = comparison(metrics, actuation_first_metrics)
    metrics["seconds"] = {"compute": t1 - t0, "figures": t2 - t1}
    ev = result.evaluation
    parts = ", ".join(f"{{{p.name}}} J = {p.evaluation.mean_cost:.1f}"
                      for p in result.projections.values())
    echo(f"sensing first: {result.n_regions} regions, {result.synthesis.sweeps} sweeps; "
         f"continuous J = {ev.mean_cost:.1f}, h = {ev.entropy_nats:.3f}, KL = "
         f"{ev.kl_nats:.3f}; {parts} [{t1 - t0:.1f} s compute, {t2 - t1:.1f} s figures]")
    return metrics, figures

