"""``cyberfree explore`` (every design of a cell) and ``cyberfree export`` (one stored design)."""

from __future__ import annotations

from pathlib import Path

import click

from ..scenario import load_scenario
from ._common import InputError, PhaseBar, dump, json_option, scenario_option, user_errors
from .optimise import (
    exact_limit_option,
    n_optimise_option,
    restarts_option,
    search_options,
    table_objective_of,
    table_objective_option,
    weight_option,
)


@click.command("explore")
@click.option("--out", type=click.Path(path_type=Path), required=True, metavar="DIR",
              help="Store directory (designs.sqlite, front.json, explorer.html); reused to "
                   "resume the same sweep.")
@scenario_option
@click.option("--sensors", default=None, metavar="LIST",
              help="Sensor library to draw subsets from (default: every distinct comparator).")
@click.option("--actuators", default=None, metavar="LIST",
              help="Actuator library to draw subsets from: the cell's actuators by id or "
                   "name, like 1,2,4 or propulsion,torque (default: all).")
@click.option("--max-sensors", type=int, default=None, help="At most N sensors per design.")
@click.option("--max-actuators", type=int, default=None, help="At most M actuators per design.")
@click.option("--objectives", default="entropy,kl,cost", show_default=True,
              help="Objectives of the front, all minimised: entropy, kl, cost, final_distance, "
                   "sensors, actuators, regions, parts, memory_bits, worst_failure.")
@click.option("--workers", type=int, default=None,
              help="Local worker processes (default: one per core).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run on an existing Dask cluster: tcp://host:port or a scheduler file.")
@click.option("--reference", type=click.Path(dir_okay=False, path_type=Path), default=None,
              metavar="FILE", help="Reference policy (.npz); default: Algorithm 1's result.")
@click.option("--search", type=click.Choice(["nsga2", "nsga3"]), default=None,
              help="Search sensor sets (multi-objective evolution) instead of enumerating.")
@click.option("--budget", type=int, default=None, metavar="N",
              help="With --search: designs to store (each sensor set brings all of its "
                   "actuator subsets).")
@click.option("--search-seed", type=int, default=0, show_default=True,
              help="Seed of the search (the scores' seeds come from the scenario).")
@click.option("--max-exhaustive", type=int, default=200_000, show_default=True,
              help="Without --search, refuse spaces with more designs than this.")
@click.option("--tables", "tables", default="projected", show_default=True,
              metavar="projected|optimised",
              help="Each design's table: Algorithm 2's projection, or the table optimiser's "
                   "for --table-objective.")
@click.option("--memory-bits", "memory_bits", default="0", show_default=True, metavar="LIST",
              help="Memory bit counts, like 0,1,2: every design once per count; b > 0 are "
                   "Mealy designs with optimised tables.")
@table_objective_option
@weight_option
@restarts_option
@n_optimise_option
@exact_limit_option
@json_option
@user_errors
def explore_command(out, scenario, sensors, actuators, max_sensors, max_actuators, objectives,
                    workers, scheduler, reference, search, budget, search_seed, max_exhaustive,
                    tables, memory_bits, table_obj, weight, restarts, n_optimise, exact_limit,
                    as_json) -> None:
    """Score every sensor x actuator design of a cell, store it, and rank its Pareto front."""
    from ..explore.engine import EngineError, EngineLost
    from ..explore.space import parse_memory_bits
    from ..explore.store import StoreError
    from ..explore.sweep import explore
    from .sensors import reference_or_none

    if tables not in ("projected", "optimised"):
        raise InputError(f"--tables must be projected or optimised; got {tables!r}")
    bits = parse_memory_bits(memory_bits)
    objective = None
    if table_obj is not None or weight is not None:
        if tables != "optimised" and not any(bits):
            raise InputError("--table-objective and --weight are for --tables optimised or "
                             "--memory-bits > 0")
        objective = table_objective_of(table_obj, weight)
    if (restarts, n_optimise, exact_limit) != (None, None, None) and tables != "optimised" \
            and not any(bits):
        raise InputError("--restarts, --n-optimise and --exact-limit are for --tables "
                         "optimised or --memory-bits > 0")
    search_opts = search_options(restarts, n_optimise)
    scn = load_scenario(scenario)
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be at least 1; got {workers}")
    if budget is not None and search is None:
        raise InputError("--budget is for --search; an exhaustive sweep scores every design")
    ref = reference_or_none(reference)
    try:
        with PhaseBar(rated=("designs", "generations")) as bar:
            result = explore(scn, out, sensors=sensors, actuators=actuators,
                             max_sensors=max_sensors, max_actuators=max_actuators,
                             objectives=objectives, workers=workers, scheduler=scheduler,
                             reference=ref, progress=bar, search=search, budget=budget,
                             search_seed=search_seed, max_exhaustive=max_exhaustive,
                             tables=tables, table_objective=objective, memory_bits=bits,
                             exact_limit=exact_limit, **search_opts)
    except (StoreError, EngineError, EngineLost) as err:  # also a second writer, a lost engine
        raise InputError(str(err)) from None
    if as_json:
        dump(result.summary())
        return
    click.echo(f"{result.designs} designs ({result.evaluated} scored now) in "
               f"{result.seconds:.1f} s; front: {int(result.front.on_front.sum())} designs in "
               f"{len(result.groups)} score groups, hypervolume {result.hypervolume:.4f}")
    for name, rec in result.named.items():
        if rec is None:
            click.echo(f"  paper {name}: not in this design space")
        elif rec["on_front"]:
            click.echo(f"  paper {name} ({rec['design']}): on the front")
        else:
            click.echo(f"  paper {name} ({rec['design']}): dominated by {rec['dominated_by']} "
                       f"designs, additive epsilon {rec['epsilon_additive']:.3f}")
    click.echo(f"explorer: {result.files.get('page', '-')}")


@click.command("export")
@click.argument("store_dir", type=click.Path(path_type=Path))
@click.option("--design", "design", required=True, metavar="SENSORS:ACTUATORS[:BITS]",
              help="A stored design, like '1/2,1/5:1,2,4', or with 1 memory bit "
                   "'1/2,1/5:1,2,4:1'.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              metavar="DIR", help="Write the design's hardware exports here.")
@json_option
@user_errors
def export_command(store_dir, design, out, as_json) -> None:
    """Write the hardware (logic, Verilog + bench, diagrams, JSON, SBOL3) of a stored design."""
    from ..explore.export import export_stored
    from ..explore.store import StoreError

    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a directory")
    try:
        summary = export_stored(store_dir, design, out)
    except StoreError as err:
        raise InputError(str(err)) from None
    if as_json:
        dump(summary)
        return
    click.echo(f"{summary['design']}: {summary['regions']} regions, gates = {summary['gates']} "
               f"({summary['nor_gates']} NOR, depth {summary['logic_depth']}), "
               f"h = {summary['entropy_nats']:.4f} nats, KL = {summary['kl_nats']:.4f} nats, "
               f"J = {summary['mean_cost']:.2f}")
    click.echo(f"wrote {out}")


@click.command("compare")
@click.argument("first", type=click.Path(path_type=Path), metavar="STORE")
@click.argument("second", type=click.Path(path_type=Path), metavar="STORE")
@click.option("--objectives", default=None,
              help="Objectives to rank both on (default: those the stores were ranked on).")
@click.option("--figure", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("compare.png"), show_default=True, metavar="FILE",
              help="Where to draw both fronts (PNG).")
@json_option
@user_errors
def compare_command(first, second, objectives, figure, as_json) -> None:
    """Compare two sweeps' fronts: hypervolumes on one normalisation, mutual dominance."""
    from ..explore.compare import compare_stores
    from ..explore.store import StoreError

    try:
        res = compare_stores(first, second, objectives=objectives, figure=figure)
    except StoreError as err:
        raise InputError(str(err)) from None
    if as_json:
        dump(res)
        return
    click.echo(f"objectives {','.join(res['objectives'])}; normalised on the union's ideal "
               "and nadir, reference point 1.1")
    for rec, other in zip(res["stores"], res["stores"][::-1], strict=True):
        bits = rec.get("memory_bits", [0])
        axis = "" if bits == [0] else f", memory bits {','.join(map(str, bits))}"
        click.echo(f"  {rec['store']} ({rec['tables']} tables{axis}): hypervolume "
                   f"{rec['hypervolume']:.4f}, {rec['front_designs']} front designs, "
                   f"{rec['dominated_by_other']} dominated by {other['store']}")
    click.echo(f"figure: {res['figure']}")
