"""``cyberfree design actuation-first``: Algorithm 1, the chattering policy, Fig. 3–5."""

from __future__ import annotations

import math
import re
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

MAX_CELLS = 1_000_000  # a raster larger than this is a typo, not a design


def parse_resolution(text: str, option: str = "--resolution") -> tuple[int, int]:
    """``"40x60"`` → (40, 60); one-line :class:`InputError` otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text or "")
    if not m:
        raise InputError(f"{option} must be NXxNY with positive integers, e.g. 40x60; "
                         f"got {text!r}")
    nx, ny = int(m[1]), int(m[2])
    if nx < 1 or ny < 1:
        raise InputError(f"{option} needs at least one cell per side; got {text!r}")
    if nx * ny > MAX_CELLS:
        raise InputError(f"{option} {nx}x{ny} has more than {MAX_CELLS} cells")
    return nx, ny


def parse_positive(text: str, option: str) -> float:
    """A finite number > 0, or a one-line :class:`InputError`."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{option} must be a positive number; got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"{option} must be a positive finite number; got {text!r}")
    return value


def parse_count(text: str, option: str) -> int:
    """An integer >= 1, or a one-line :class:`InputError`."""
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise InputError(f"{option} must be an integer >= 1; got {text!r}") from None
    if value < 1:
        raise InputError(f"{option} must be an integer >= 1; got {text!r}")
    return value


@click.command("actuation-first")
@scenario_option
@click.option("--eps-h", "eps_h", default="1.25", show_default=True, metavar="FLOAT",
              help="Complexity tolerance ε_h (nats): stop when h would rise by this much.")
@click.option("--eps-j", "eps_j", default="10", show_default=True, metavar="FLOAT",
              help="Sufficient decrease ε_J of the mean episode cost per iteration.")
@click.option("--resolution", default="40x60", show_default=True, metavar="NXxNY",
              help="Raster of Algorithm 1, NXxNY cells.")
@click.option("--chattering-resolution", "chattering_resolution", default="80x120",
              show_default=True, metavar="NXxNY",
              help="Raster of the chattering policy (Fig. 4), NXxNY.")
@click.option("--rest-samples", "rest_samples", default="8", show_default=True, metavar="K",
              help="Values of the coordinates past the position (the Janus heading) a "
                   "cell's MIG is averaged over; the paper's cell is at rest (one state).")
@click.option("--out", type=click.Path(path_type=Path), default=None, metavar="DIR",
              help="Write Fig. 3-5, policy.npz and result.json into this directory.")
@json_option
@user_errors
def command(scenario, eps_h, eps_j, resolution, chattering_resolution, rest_samples, out,
            as_json) -> None:
    """Actuation first (paper Sec. V): Algorithm 1 from the null policy, chattering policy."""
    eps_h_v = parse_positive(eps_h, "--eps-h")
    eps_j_v = parse_positive(eps_j, "--eps-j")
    res = parse_resolution(resolution)
    chat_res = parse_resolution(chattering_resolution, "--chattering-resolution")
    n_rest = parse_count(rest_samples, "--rest-samples")
    check_out_dir(out)
    scn = load_scenario(scenario)

    from ..io import write_json
    from ..stages.actuation_first import compute, metrics_of, write_figures

    progress = None if as_json else (lambda line: click.echo(line, err=True))
    result, chat = compute(scn, eps_h=eps_h_v, eps_j=eps_j_v, resolution=res,
                           chattering_resolution=chat_res, n_rest=n_rest, progress=progress)
    written: list[Path] = []
    if out is not None:
        figures = write_figures(scn, result, chat, out)
        written += [p for paths in figures.values() for p in paths]
        result.final.save(out / "policy.npz")
        chat.policy.save(out / "chattering_policy.npz")
        details = {"scenario": scn.name, "fingerprint": scn.fingerprint,
                   **metrics_of(result, chat)}
        write_json(out / "result.json", details)
        written += [out / "policy.npz", out / "chattering_policy.npz", out / "result.json"]
    if as_json:
        dump(result.to_dict() | {"chattering": chat.to_dict()})
        return
    click.echo(f"{'k':>3} {'gamma':>9} {'J':>9} {'h [nats]':>9} {'nodes':>6} {'KL':>8} "
               f"{'final d':>8}")
    for it in result.iterates:
        g = "-" if it.gamma is None else f"{it.gamma:.4g}"
        click.echo(f"{it.k:3d} {g:>9} {it.mean_cost:9.2f} {it.entropy_nats:9.4f} "
                   f"{it.nodes:6d} {it.kl_nats:8.3f} {it.mean_final_distance:8.3f}")
    click.echo(f"stopped: {result.stop_reason.value}")
    click.echo(f"chattering ({chat_res[0]}x{chat_res[1]}): h = {chat.entropy_nats:.4f} nats, "
               f"{chat.nodes} nodes, KL = {chat.kl_nats:.3f}, "
               f"final distance = {chat.mean_final_distance:.3f}")
    for path in written:
        click.echo(f"wrote {path}")
