"""``cyberfree design learn``: a design's table learned on the vector environment (docs/rl.md)."""

from __future__ import annotations

from pathlib import Path

import click

from ..scenario import load_scenario
from ._common import InputError, check_out_dir, dump, json_option, scenario_option, user_errors


@click.command("learn")
@click.option("--sensors", "sensors", required=True, metavar="low|medium|high|LIST",
              help="A named design or comparators such as '1/2,3/6'.")
@click.option("--actuators", default=None, metavar="LIST",
              help="Actuators by id or name, e.g. '1,2,4' (default: all of the cell's).")
@click.option("--memory-bits", "memory_bits", type=int, default=0, show_default=True,
              help="Memory bits of the design (only 0 for now).")
@click.option("--episodes", type=click.IntRange(min=1), default=2000, show_default=True,
              help="Episodes (tf/dt steps each) to learn from.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the starts and of the exploration.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              metavar="DIR", help="Write the design files (design.json, Verilog, ...) here.")
@scenario_option
@json_option
@user_errors
def command(sensors, actuators, memory_bits, episodes, seed, out, scenario, as_json) -> None:
    """Learn a design's table by tabular Q-learning and build its logic and circuit."""
    from ..gym import GymInputError, cell_world
    from ..stages.learn import learn_design

    scn = load_scenario(scenario)
    try:  # every rule checked before any work or output
        cell_world(scn, sensors, actuators, memory_bits=memory_bits)
    except GymInputError as err:
        raise InputError(f"--{str(err).replace('_', '-')}") from None
    check_out_dir(out)
    design = learn_design(scn, sensors, actuators, memory_bits=memory_bits, episodes=episodes,
                          seed=seed, out=out)
    summary = design.summary() | {"episodes": design.projection.episodes,
                                  "rollouts": design.projection.rollouts, "seed": seed,
                                  "modes": list(design.projection.modes)}
    if as_json:
        dump(summary)
        return
    names = scn.cell_model.mode_names(scn)
    click.echo(f"sensors {', '.join(summary['sensors'])}: {summary['regions']} regions, "
               f"learned from {summary['episodes']} episodes")
    for code, mode in summary["table"].items():
        click.echo(f"  {int(code):>6d}  {names[int(mode)]}")
    click.echo(f"h = {summary['entropy_nats']:.4f} nats, KL = {summary['kl_nats']:.4f} nats, "
               f"J = {summary['mean_cost']:.2f}, final distance = "
               f"{summary['mean_final_distance']:.4f}, gates = {summary['gates']}")
    if out is not None:
        click.echo(f"wrote {out}")
