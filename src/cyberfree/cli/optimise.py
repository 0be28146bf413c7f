"""``cyberfree design optimise``: a design whose table is optimised, with its table front."""

from __future__ import annotations

from pathlib import Path

import click

from ..scenario import load_scenario
from ._common import InputError, check_out_dir, dump, json_option, scenario_option, user_errors


def table_objective_of(kind: str | None, weight: float | None):
    """The validated table objective of the command line (one line, exit 2, on a bad one)."""
    from ..synthesis.optimise import OptimiseError, table_objective

    try:
        return table_objective(kind, weight)
    except OptimiseError as err:
        raise InputError(str(err)) from None


table_objective_option = click.option(
    "--table-objective", "table_obj", default=None, metavar="cost|kl|cost+kl",
    help="What a table minimises over its closed-loop rollouts: mean cost J, KL to the "
         "ideal, or J + λ·KL (default cost).")
weight_option = click.option("--weight", type=float, default=None, metavar="λ",
                             help="λ ≥ 0 of --table-objective cost+kl.")
restarts_option = click.option(
    "--restarts", type=int, default=None, metavar="N",
    help="Random restarts of each table's local search, after its descent from the start "
         "table (default 3).")
n_optimise_option = click.option(
    "--n-optimise", "n_optimise", type=int, default=None, metavar="N",
    help="Optimisation starts the table optimiser scores on (default: the scenario's "
         "[montecarlo] n_optimise, 200).")

exact_limit_option = click.option(
    "--exact-limit", "exact_limit", type=int, default=None, metavar="N",
    help="Score every table of a design when they number at most N, else search locally "
         "(default 100000).")


def search_options(restarts: int | None, n_optimise: int | None) -> dict:
    """The table search's options given on the command line, as keyword arguments of
    ``optimise_design`` and ``explore`` (which validate them)."""
    return {k: v for k, v in (("restarts", restarts), ("n_optimise", n_optimise))
            if v is not None}


@click.command("optimise")
@click.option("--sensors", required=True, metavar="low|medium|high|LIST",
              help="A named design or comparators such as '1/2,3/6'.")
@click.option("--actuators", default=None, metavar="LIST",
              help="The design's actuators by id or name (default: all of the cell's).")
@table_objective_option
@weight_option
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the local search and of the table front's NSGA-II.")
@click.option("--exact", is_flag=True,
              help="Score every table (refused when there are more than the exact limit).")
@click.option("--reference", type=click.Path(dir_okay=False, path_type=Path), default=None,
              metavar="FILE", help="Reference policy of the starting projection (.npz).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              metavar="DIR", help="Write the design's files and tables.json here.")
@click.option("--memory-bits", "memory_bits", type=int, default=0, show_default=True,
              metavar="B", help="Memory bits the design keeps between steps (0..2): a Mealy "
                                "table over (region, memory state), optimised.")
@restarts_option
@n_optimise_option
@scenario_option
@json_option
@user_errors
def optimise_command(sensors, actuators, table_obj, weight, seed, exact, reference, out,
                     memory_bits, restarts, n_optimise, scenario, as_json) -> None:
    """Optimise a design's region → mode table over closed-loop rollouts and build it."""
    from ..explore.tables import optimise_design
    from ..sensors import parse_sensors
    from ..synthesis.memory_tables import check_memory_bits
    from ..synthesis.optimise import OptimiseError
    from .sensors import reference_or_none

    objective = table_objective_of(table_obj, weight)
    try:
        bits = check_memory_bits(memory_bits)
    except OptimiseError as err:
        raise InputError(str(err)) from None
    search = search_options(restarts, n_optimise)
    scn = load_scenario(scenario)
    parse_sensors(sensors, scn)
    if seed < 0:
        raise InputError(f"--seed must be ≥ 0; got {seed}")
    check_out_dir(out)
    ref = reference_or_none(reference)
    try:
        res = optimise_design(scn, sensors, actuators, objective=objective, seed=seed,
                              exact=True if exact else None, reference=ref, out=out,
                              memory_bits=bits, **search)
    except OptimiseError as err:
        raise InputError(str(err)) from None
    summary = res.summary()
    if as_json:
        dump(summary)
        return
    if bits:
        _echo_memory(summary, out)
        return
    opt, proj = summary["optimisation"], summary["projected"]
    click.echo(f"sensors {', '.join(summary['sensors'])}: {summary['regions']} regions, "
               f"{opt['tables']:,} tables, {opt['method']} ({opt['tables_scored']:,} scored)")
    click.echo(f"optimised ({opt['objective']}): h = {summary['entropy_nats']:.4f} nats, "
               f"KL = {summary['kl_nats']:.4f} nats, J = {summary['mean_cost']:.2f}, "
               f"gates = {summary['gates']}")
    click.echo(f"projected: h = {proj['entropy_nats']:.4f} nats, KL = {proj['kl_nats']:.4f} "
               f"nats, J = {proj['mean_cost']:.2f}; {summary['front_tables']} tables on the "
               "(cost, KL) front")
    if out is not None:
        click.echo(f"wrote {out}")


def _echo_memory(summary: dict, out: Path | None) -> None:
    """The human lines of a Mealy design: its search, its scores beside the memoryless
    optimum's, on the evaluation and the fresh starts."""
    opt, plain = summary["optimisation"], summary["memoryless"]
    click.echo(f"sensors {', '.join(summary['sensors'])}: {summary['regions']} regions x "
               f"{summary['memory_states']} memory states, {opt['tables']:,} tables, "
               f"{opt['method']} ({opt['tables_scored']:,} scored); "
               f"{summary['front_tables']} tables on the (cost, KL) front")
    for label, ev, fr in (
            (f"{summary['memory_bits']}-bit ({opt['objective']})",
             summary, summary["fresh"]),
            ("memoryless", plain["evaluation"], plain["fresh"])):
        click.echo(f"{label}: h = {ev['entropy_nats']:.4f} nats, KL = {ev['kl_nats']:.4f} "
                   f"nats, J = {ev['mean_cost']:.2f}; fresh starts: KL = "
                   f"{fr['kl_nats']:.4f} nats, J = {fr['mean_cost']:.2f}")
    if summary["gates"] is not None:
        click.echo(f"gates = {summary['gates']}, flip-flops = {summary['flip_flops']}")
    if out is not None:
        click.echo(f"wrote {out}")
