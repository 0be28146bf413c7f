"""Noise options of the command line, and ``cyberfree score DESIGN.json``."""

from __future__ import annotations

from pathlib import Path

import click

from ..scenario import Scenario, load_scenario
from ._common import InputError, check_out_dir, dump, json_option, scenario_option, user_errors


def noise_options(fn):
    """``--diffusion``, ``--sensor-noise``, ``--fail`` and ``--noise-seed``: override the
    scenario's ``[noise]`` table for this command."""
    for opt in reversed([
        click.option("--diffusion", type=float, default=None, metavar="D",
                     help="Brownian diffusion coefficient D (>= 0): after each step the "
                          "position gains sqrt(2·D·dt)·ξ."),
        click.option("--sensor-noise", "sensor_noise", type=float, default=None, metavar="S",
                     help="Receptor log-noise s (>= 0): each source's concentration reads "
                          "c·exp(s·ξ)."),
        click.option("--fail", default=None, metavar="I[,J...]",
                     help="Broken actuators (1-based ids of the cell's actuators; the "
                          "paper's cell: source ids): they exert no force."),
        click.option("--noise-seed", "noise_seed", type=int, default=None,
                     help="Seed of the noise (default: the scenario's seeds.noise, else 0)."),
    ]):
        fn = opt(fn)
    return fn


def apply_noise(scn: Scenario, diffusion, sensor_noise, fail, noise_seed) -> Scenario:
    """The scenario with the command's noise options on top (InputError on bad values)."""
    from ..noise import check_level, parse_fail, with_noise

    try:
        d = None if diffusion is None else check_level(diffusion, "--diffusion")
        s = None if sensor_noise is None else check_level(sensor_noise, "--sensor-noise")
        f = None if fail is None else parse_fail(fail, scn)
    except ValueError as err:
        raise InputError(str(err)) from None
    if noise_seed is not None and not 0 <= noise_seed < 2**63:
        raise InputError(f"--noise-seed must be in 0..2^63-1; got {noise_seed}")
    return with_noise(scn, diffusion=d, sensor=s, fail=f, seed=noise_seed)


@click.command("score")
@click.argument("design", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--n", "n", type=int, default=None, help="Rollouts (default: scenario n_eval).")
@click.option("--seed", type=int, default=None, help="Seed of the starts (default: scenario).")
@click.option("--sweep", default=None, metavar="KIND=L1,L2,...",
              help="Robustness curve over noise levels: diffusion=... or sensor=... (the "
                   "other noise options stay as given).")
@click.option("--failures", is_flag=True, help="Also score the design with each single "
                                               "actuator broken.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write score.json (and robustness.png/svg with --sweep) here.")
@noise_options
@scenario_option
@json_option
@user_errors
def score_command(design, n, seed, sweep, failures, out, diffusion, sensor_noise, fail,
                  noise_seed, scenario, as_json) -> None:
    """Score a saved design (design.json) as built, in the scenario's world or a noisy one."""
    from ..figures import save_figure
    from ..io import write_json
    from ..robust import (
        DesignFileError,
        failure_scores,
        load_design_file,
        noise_notes,
        parse_sweep,
        robustness_curve,
        robustness_figure,
        score_policy,
    )

    base = load_scenario(scenario)
    if n is not None and n <= 0:
        raise InputError(f"--n must be a positive count; got {n}")
    if seed is not None and seed < 0:
        raise InputError(f"--seed must be >= 0; got {seed}")
    scn = apply_noise(base, diffusion, sensor_noise, fail, noise_seed)
    try:
        kind_levels = None if sweep is None else parse_sweep(sweep)
    except ValueError as err:
        raise InputError(str(err)) from None
    check_out_dir(out)
    if not design.is_file():
        raise InputError(f"DESIGN {design}: no such file (a design.json of 'design "
                         "project-sensors --out' or 'export')")
    try:
        saved = load_design_file(design, base)
    except DesignFileError as err:
        raise InputError(str(err)) from None
    result = {"design": saved.name, "file": str(design), "scenario": scn.name,
              "scenario_fingerprint": scn.fingerprint, "made_with": saved.reference,
              "hardware": saved.hardware,
              **score_policy(scn, saved.policy, name=saved.name, n=n, seed=seed)}
    result["notes"] = noise_notes(scn, ideal=False)
    if failures:
        result["failures"] = failure_scores(scn, saved.policy, name=saved.name, n=n,
                                            seed=seed)
    curve = None
    if kind_levels is not None:
        kind, levels = kind_levels
        curve = robustness_curve(scn, {saved.name: saved.policy, "discrete MPC": "mpc",
                                       "null policy σ0": _null()}, kind, levels, n=n,
                                 seed=seed)
        result["robustness"] = curve
    if out is not None:
        write_json(out / "score.json", result)
        if curve is not None:
            save_figure(robustness_figure(curve, saved.name), out / "robustness")
    if as_json:
        dump(result)
        return
    _print(result)


def _null():
    from ..policies import FixedMode

    return FixedMode(0)


def _print(result: dict) -> None:
    noise = result["noise"]
    click.echo(f"{result['design']} ({result['hardware']})")
    rotation = f", rotation {noise['rotation']:g}" if noise.get("rotation") else ""
    click.echo(f"noise: diffusion {noise['diffusion']:g}{rotation}, sensor {noise['sensor']:g}, "
               f"broken {noise['fail'] or 'none'}, seed {noise['seed']}")
    click.echo(f"mean cost {result['mean_cost']:.4g}, final distance "
               f"{result['mean_final_distance']:.4g}, KL {result['kl_nats']:.4g} nats, h "
               f"{result['entropy_nats']:.4g} nats (discrete MPC under the same noise: cost "
               f"{result['ideal_mean_cost']:.4g})")
    for note in result["notes"]:
        click.echo(f"note: {note}")
    if "failures" in result:
        for row in result["failures"]["rows"]:
            click.echo(f"  actuator {row['fail']} broken: cost {row['mean_cost']:.4g}, final "
                       f"distance {row['mean_final_distance']:.4g}")
    if "robustness" in result:
        curve = result["robustness"]
        click.echo(f"{curve['kind']:>10}  {'policy':<22} {'cost':>8} {'distance':>9} {'KL':>7}")
        for r in curve["rows"]:
            click.echo(f"{r['level']:10.4g}  {r['name']:<22} {r['mean_cost']:8.4g} "
                       f"{r['mean_final_distance']:9.4g} {r['kl_nats']:7.3g}")
