"""Command line: parse, validate, call the library, print. No logic of its own."""

from __future__ import annotations

import os
from pathlib import Path

import click
import numpy as np

from ..memory import ENV_MAX_MEMORY, parse_bytes
from ..scenario import load_scenario
from ._common import (
    InputError,
    OneLineErrors,
    PhaseBar,
    check_out_dir,
    dump,
    scenario_option,
    user_errors,
)
from .noise import apply_noise, noise_options

CONTROLLERS = ("zero", "mpc", "mpc-continuous")


@click.group(cls=OneLineErrors, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="cyberfree")
@click.option("--max-memory", "max_memory", default=None, metavar="SIZE",
              help=f"Memory cap of a run, e.g. 8GiB (default: ${ENV_MAX_MEMORY} or 4GiB); "
                   "a run that needs more is refused before it starts.")
@user_errors
def main(max_memory) -> None:
    """cyberfree: algorithmic design of embodied intelligence (Pervan & Murphey 2020)."""
    if max_memory is not None:  # the environment carries the cap to every layer and worker
        os.environ[ENV_MAX_MEMORY] = str(parse_bytes(max_memory, "--max-memory"))


def _parse_start(text: str, scn) -> np.ndarray:
    names = scn.cell_model.state_names
    form = f"X,Y[,{','.join(n.upper() for n in names[2:])}]"
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"--start must be {form} numbers; got {text!r}") from None
    if len(values) not in (2, len(names)) or not np.all(np.isfinite(values)):
        raise InputError(f"--start must be 2 or {len(names)} finite numbers {form}; "
                         f"got {text!r}")
    (x0, x1), (y0, y1) = scn.bounds
    if not (x0 <= values[0] <= x1 and y0 <= values[1] <= y1):
        raise InputError(f"--start position must lie inside the workspace [{x0:g}, {x1:g}] x "
                         f"[{y0:g}, {y1:g}]; got {text!r}")
    return np.array(values + [0.0] * (len(names) - 2) if len(values) == 2 else values)


@main.command()
@click.option("--start", required=True, metavar="X,Y[,...]",
              help="Initial state: the cell's state coordinates, position first (the point "
                   "cell's are x,y,vx,vy, the janus cell's x,y,theta); given only X,Y, the "
                   "rest start at 0.")
@click.option("--mode", type=int, default=None, help="Hold this mode (0 = no actuation).")
@click.option("--controller", type=click.Choice(["mpc", "mpc-mig", "mpc-continuous"]),
              default=None, help="Use an ideal controller instead of a fixed mode.")
@click.option("--steps", type=int, default=None, help="Steps to simulate (default tf/dt).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@scenario_option
@user_errors
def simulate(start, mode, controller, steps, as_json, scenario) -> None:
    """Simulate one trajectory and print it."""
    from ..api import simulate_one

    scn = load_scenario(scenario)
    if (mode is None) == (controller is None):
        raise InputError("give exactly one of --mode N or --controller NAME")
    if mode is not None and not 0 <= mode < scn.n_modes:
        raise InputError(f"--mode must be in 0..{scn.n_modes - 1}; got {mode}")
    if steps is not None and steps <= 0:
        raise InputError(f"--steps must be a positive count; got {steps}")
    traj = simulate_one(scn, _parse_start(start, scn), mode=mode, controller=controller,
                        steps=steps)
    if as_json:
        dump(traj)
        return
    names = traj.get("state_names", ["x", "y", "vx", "vy"])
    click.echo(f"{'step':>5} {'x':>9} {'y':>9} " + " ".join(f"{n:>8}" for n in names[2:])
               + " mode")
    modes = traj["modes"] + [None]
    rest = traj.get("velocities", traj.get("rest"))
    for k, ((x, y), r, m) in enumerate(zip(traj["positions"], rest, modes, strict=True)):
        click.echo(f"{k:5d} {x:9.4f} {y:9.4f} " + " ".join(f"{v:8.4f}" for v in r)
                   + f" {'' if m is None else m}")
    click.echo(f"cost J = {traj['cost']:.6g}")


@main.command()
@click.option("--controller", type=click.Choice(CONTROLLERS), required=True)
@click.option("--n", "n", type=int, default=None, help="Rollouts (default: scenario n_eval).")
@click.option("--seed", type=int, default=None, help="Seed of the starts (default: scenario).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write evaluation.json and figures into this directory.")
@noise_options
@scenario_option
@user_errors
def evaluate(controller, n, seed, as_json, out, diffusion, sensor_noise, fail, noise_seed,
             scenario) -> None:
    """Evaluate a controller over seeded Monte-Carlo rollouts (docs/method.md §5.3)."""
    from ..api import evaluate_controller

    scn = apply_noise(load_scenario(scenario), diffusion, sensor_noise, fail, noise_seed)
    if n is not None and n <= 0:
        raise InputError(f"--n must be a positive count; got {n}")
    if seed is not None and seed < 0:
        raise InputError(f"--seed must be >= 0; got {seed}")
    check_out_dir(out)
    summary = evaluate_controller(scn, controller, n=n, seed=seed, out=out)
    if as_json:
        dump(summary)
    else:
        for key, value in summary.items():
            click.echo(f"{key:>20}: {value}")


@main.command()
@click.option("--n", "n", type=int, default=1_000_000, show_default=True,
              help="Trajectories of the throughput workload.")
@click.option("--repeats", type=int, default=3, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@user_errors
def bench(n, repeats, as_json) -> None:
    """Rollout throughput: trajectory-steps per second of the compiled kernel."""
    from ..bench import run_bench

    if n <= 0 or repeats <= 0:
        raise InputError("--n and --repeats must be positive counts")
    res = run_bench(n=n, repeats=repeats)
    if as_json:
        dump(res.to_dict())
    else:
        click.echo(f"{res.rollout_steps_per_s / 1e6:.1f} M trajectory-steps/s on "
                   f"{res.threads} threads ({n} x {res.steps} in {res.best_seconds:.3f} s); "
                   f"1000 discrete-MPC rollouts: {res.mpc_1000_seconds:.3f} s")
        click.echo(f"projection (Alg. 2, goal mode): {res.projection_steps_per_s / 1e6:.1f} M "
                   f"trajectory-steps/s ({res.projection_trajectories} rollouts in "
                   f"{res.projection_seconds:.3f} s)")
        click.echo(f"sweep scoring: {res.scoring_steps_per_s / 1e6:.1f} M trajectory-steps/s "
                   f"({res.scoring_designs} designs in {res.scoring_seconds:.3f} s)")
        click.echo(f"region design ({res.region_trajectories} trajectories): "
                   f"{res.region_steps_per_s / 1e6:.1f} M trajectory-steps/s noiseless, "
                   f"{res.region_diffusion_steps_per_s / 1e6:.1f} M with diffusion, "
                   f"{res.region_noisy_steps_per_s / 1e6:.1f} M with diffusion and sensor noise")
        click.echo(f"Janus swimmer, benchmark raster ({res.janus_trajectories} trajectories): "
                   f"{res.janus_steps_per_s / 1e6:.1f} M trajectory-steps/s with its noise, "
                   f"{res.janus_quiet_steps_per_s / 1e6:.1f} M without")


@main.command()
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Output directory (created; reused only if it holds a reproduction).")
@click.option("--seed", type=int, default=None, help="Offset added to every scenario seed.")
@click.option("--quick", is_flag=True, help="Reduced sizes for a smoke test.")
@click.option("--no-figures", "no_figures", is_flag=True,
              help="Build no figures: metrics.json, hardware and report text only.")
@scenario_option
@user_errors
def reproduce(out, seed, quick, no_figures, scenario) -> None:
    """Recompute the paper's results into DIR: figures, metrics.json, report.html."""
    from ..reproduce import OutputDirError, run_reproduction

    scn = load_scenario(scenario)
    check_out_dir(out)
    seeds = scn.seeds.model_dump()
    if seed is not None and not (min(seeds.values()) + seed >= 0
                                 and max(seeds.values()) + seed < 2**63):
        raise InputError(f"--seed {seed}: every scenario seed plus the offset must be in "
                         f"0..2^63-1; the seeds are {seeds}")
    try:
        with PhaseBar() as bar:  # a bar per stage on stderr, its ETA from the last run
            result = run_reproduction(scn, out, seed=seed, quick=quick, echo=click.echo,
                                      bar=bar, background_figures=True,
                                      figures=not no_figures)
    except OutputDirError as err:
        raise InputError(str(err)) from None
    click.echo("\n" + result.summary_text())
    click.echo(f"\nreport: {result.report}")


@main.group()
def design() -> None:
    """Synthesise designs: actuation first, projection onto sensors, sensing first."""

# Each command lives in its own module; the groups above own the names.
from .actuation_first import command as _actuation_first  # noqa: E402
from .explore import compare_command as _compare  # noqa: E402
from .explore import explore_command as _explore  # noqa: E402
from .explore import export_command as _export  # noqa: E402
from .learn import command as _learn  # noqa: E402
from .noise import score_command as _score  # noqa: E402
from .optimise import optimise_command as _optimise  # noqa: E402
from .scenario import group as _scenario  # noqa: E402
from .sensing_first import command as _sensing_first  # noqa: E402
from .sensors import project_command as _project_sensors  # noqa: E402
from .sensors import sensors_command as _sensors  # noqa: E402

main.add_command(_sensors)
main.add_command(_explore)
main.add_command(_compare)
main.add_command(_export)
main.add_command(_score)
main.add_command(_scenario)
design.add_command(_actuation_first)
design.add_command(_project_sensors)
design.add_command(_sensing_first)
design.add_command(_learn)
design.add_command(_optimise)


if __name__ == "__main__":  # pragma: no cover
    main()
