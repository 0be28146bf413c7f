"""``cyberfree sensors`` and ``cyberfree design project-sensors`` (paper Sec. VI)."""

from __future__ import annotations

from pathlib import Path

import click

from ..scenario import load_scenario
from ._common import (
    InputError,
    check_out_dir,
    dump,
    json_option,
    scenario_option,
    user_errors,
)


@click.command("sensors")
@scenario_option
@json_option
@user_errors
def sensors_command(scenario, as_json) -> None:
    """The comparator library: equivalence classes and exact region counts (docs/method.md §7)."""
    from ..stages.sensors import sensor_library_summary

    summary = sensor_library_summary(load_scenario(scenario))
    if as_json:
        dump(summary)
        return
    click.echo(f"{summary['comparators']} comparators, {summary['distinct']} distinct")
    for cls in summary["classes"]:
        click.echo("  " + " = ".join(cls))
    for name, n in summary["regions"].items():
        click.echo(f"{name:>7}: {n} regions")


def reference_or_none(path: Path | None):
    """The ``--reference`` policy, None when the option is not given."""
    if path is None:
        return None
    if not path.is_file():
        raise InputError(f"--reference {path}: no such file")
    return load_reference(path)


def load_reference(path: Path):
    import zipfile

    from ..policies import load_policy

    try:
        return load_policy(path)
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        raise InputError(f"--reference {path}: not a policy file (a .npz written by "
                         "cyberfree, e.g. policy.npz of 'design actuation-first --out')") from None


@click.command("project-sensors")
@click.option("--sensors", "sensors", required=True, metavar="low|medium|high|LIST",
              help="A named design or comparators such as '1/2,3/6'.")
@click.option("--reference", type=click.Path(dir_okay=False, path_type=Path), default=None,
              metavar="FILE", help="Reference policy (.npz); default: Algorithm 1's result.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              metavar="DIR", help="Write the hardware exports and the design figure here.")
@click.option("--iterate", is_flag=True,
              help="Repeat the projection with the projected policy outside until it settles "
                   "and build the best iterated table (default: the paper's single pass).")
@scenario_option
@json_option
@user_errors
def project_command(sensors, reference, out, iterate, scenario, as_json) -> None:
    """Project a policy onto a sensor set (Algorithm 2) and build its logic and circuit."""
    from ..sensors import parse_sensors
    from ..stages.sensors import project_design

    scn = load_scenario(scenario)
    parse_sensors(sensors, scn)  # reject a bad list before any work or output
    check_out_dir(out)
    ref = reference_or_none(reference)
    design = project_design(scn, sensors, ref, out=out, iterate=iterate,
                            design_table="iterated" if iterate else "one_pass",
                            reference_label=None if ref is None else str(reference))
    summary = design.summary()
    if as_json:
        dump(summary)
        return
    click.echo(f"sensors {', '.join(summary['sensors'])}: {summary['regions']} regions")
    n = len(summary["sensors"])
    click.echo(f"  region  bits ({','.join(summary['sensors'])})  mode")
    names = scn.cell_model.mode_names(scn)
    for code, mode in summary["table"].items():
        bits = "".join(str((int(code) >> k) & 1) for k in range(n))
        click.echo(f"  {int(code):>6d}  {bits}  {names[int(mode)]}")
    for out_name, expr in summary["logic"].items():
        click.echo(f"  {out_name} = {expr}")
    click.echo(f"h = {summary['entropy_nats']:.4f} nats, KL = {summary['kl_nats']:.4f} nats, "
               f"J = {summary['mean_cost']:.2f}, final distance = "
               f"{summary['mean_final_distance']:.4f}, gates = {summary['gates']}, NOR gates = "
               f"{summary['nor_gates']}, depth = {summary['logic_depth']}")
    if out is not None:
        click.echo(f"wrote {out}")
