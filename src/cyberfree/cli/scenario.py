"""``cyberfree scenario show`` and ``cyberfree scenario check``: a scenario file as resolved
on its base, what follows from it, and whether every run of it is allowed."""

from __future__ import annotations

import sys

import click

from ..memory import MemoryLimitError, format_bytes, max_memory
from ..scenario import ScenarioError, load_scenario
from ._common import dump, json_option, user_errors


@click.group("scenario")
def group() -> None:
    """Inspect scenario files: the resolved values and what follows from them."""


def _facts_lines(facts, cap: int) -> list[str]:
    """The derived facts as TOML comments, so that ``show`` output is itself a full file."""
    sources = ", ".join(f"{k}: ({x:g}, {y:g})" for k, (x, y) in enumerate(facts.sources, 1))
    regions = ", ".join(f"{name} {'n/a (needs absent sources)' if n is None else n}"
                        for name, n in facts.regions.items())
    n_sens, n_src, n_act = len(facts.distinct), len(facts.sources), len(facts.actuators)
    cell = ("" if facts.model == "point" else
            [f"# cell: {facts.model} (actuators: {', '.join(facts.actuators)})"])
    return [
        "",
        "# What follows from it",
        *cell,
        f"# sources: {n_src} ({sources})",
        f"# comparators: {facts.comparators}, distinct: {n_sens} ({', '.join(facts.distinct)})",
        "# classes (alike on the workspace): "
        + " | ".join(" = ".join(cls) for cls in facts.classes),
        f"# regions of the named sensor designs: {regions}",
        f"# design space: (2^{n_sens} - 1) sensor sets x (2^{n_act} - 1) actuator sets = "
        f"{facts.design_space} designs",
        f"# episode: {facts.steps} steps; a recorded evaluation (montecarlo.n_eval) needs "
        f"{format_bytes(facts.evaluation_bytes)} of the {format_bytes(cap)} memory cap",
    ]


@group.command("show")
@click.argument("file", metavar="FILE")
@json_option
@user_errors
def show(file, as_json) -> None:
    """Print the resolved scenario as TOML and, below it, what follows from it.

    FILE is a scenario TOML file (it may start with base = "paper") or a built-in name.
    """
    from ..describe import scenario_facts

    scn = load_scenario(file)
    facts = scenario_facts(scn)
    cap = max_memory()
    if as_json:
        dump({"scenario": scn.model_dump(), "facts": facts.to_dict(), "memory_cap": cap})
        return
    click.echo(f"# scenario '{scn.name}' resolved from {file} (fingerprint {scn.fingerprint})")
    click.echo(scn.to_toml(), nl=False)
    click.echo("\n".join(_facts_lines(facts, cap)))


@group.command("check")
@click.argument("file", metavar="FILE")
@json_option
def check(file, as_json) -> None:
    """Exit 0 and print "ok" if FILE is a valid scenario whose runs fit the memory cap,
    else exit 2 with the one-line reason.

    FILE is a scenario TOML file (it may start with base = "paper") or a built-in name.
    """
    from ..describe import check_scenario

    try:
        scn = check_scenario(file)
    except (ScenarioError, MemoryLimitError) as err:
        if as_json:
            dump({"ok": False, "error": str(err)})
        click.echo(f"error: {err}", err=True)
        sys.exit(2)
    if as_json:
        dump({"ok": True, "name": scn.name, "fingerprint": scn.fingerprint})
    else:
        click.echo("ok")
