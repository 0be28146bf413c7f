"""Stage: the paper in a noisy world (not in the paper; docs/method.md §1.1) — robustness
curves of the ideal controllers and the paper's designs under diffusion and sensor noise,
and each design with each single actuator broken.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

from ..policies import FixedMode, Policy
from ..robust import built_policy, failure_scores, robustness_curve, robustness_figure
from ..scenario import Scenario
from ..sensors import parse_sensors

__all__ = ["DIFFUSION_LEVELS", "SENSOR_LEVELS", "paper_designs", "run_stage", "verdicts"]

#: diffusion coefficients of the curve (0: the noiseless world)
DIFFUSION_LEVELS = (0.0, 0.003, 0.01, 0.03, 0.1)
#: receptor log-noise levels of the curve
SENSOR_LEVELS = (0.0, 0.3, 1.0, 3.0)


def paper_designs(scn: Scenario, actuation_first: Policy, projections: Mapping[str, dict]
                  ) -> dict[str, Policy]:
    """σ0, Algorithm 1's policy and the low / medium / high designs as built (their logic)."""
    designs: dict[str, Policy] = {"null policy σ0": FixedMode(0),
                                  "actuation first": actuation_first}
    for name, rec in projections.items():
        sensors = parse_sensors(list(rec["sensors"]), scn)
        table = {int(c): int(m) for c, m in rec["table"].items()}
        designs[f"sensors: {name}"] = built_policy(scn, sensors, table)[0]
    return designs


def verdicts(curve: dict, names: list[str]) -> dict[str, dict]:
    """Per policy: cost at the lowest and highest level and its ratio (how it degrades)."""
    out = {}
    for name in names:
        rows = [r for r in curve["rows"] if r["name"] == name]
        lo, hi = rows[0]["mean_cost"], rows[-1]["mean_cost"]
        out[name] = {"cost_quiet": lo, "cost_noisiest": hi,
                     "ratio": hi / lo if lo > 0 else float("inf")}
    return out


def run_stage(scn: Scenario, actuation_first: Policy, projections: Mapping[str, dict],
              fig_dir: Path, progress: Callable[[str], None], *, n: int | None = None
              ) -> tuple[dict, dict[str, list[Path]]]:
    """Robustness curves (diffusion; sensor noise for the sensed designs) and single
    failures of the paper's designs, over ``n`` seeded starts (default the scenario's)."""
    from ..figures.writer import save_plot

    designs = paper_designs(scn, actuation_first, projections)
    n = scn.montecarlo.n_eval if n is None else n
    progress(f"diffusion curve: {len(DIFFUSION_LEVELS)} levels x {len(designs) + 1} policies, "
             f"{n} rollouts each")
    diffusion = robustness_curve(scn, {"discrete MPC": "mpc", **designs}, "diffusion",
                                 DIFFUSION_LEVELS, n=n)
    sensed = {k: v for k, v in designs.items() if k.startswith("sensors:")}
    progress(f"sensor-noise curve: {len(SENSOR_LEVELS)} levels x {len(sensed) + 1} policies")
    sensor = robustness_curve(scn, {"discrete MPC": "mpc", **sensed}, "sensor",
                              SENSOR_LEVELS, n=n)
    progress("single actuator failures of the sensed designs")
    failures = {k: failure_scores(scn, v, name=k, n=n) for k, v in sensed.items()}
    names_d = list(dict.fromkeys(r["name"] for r in diffusion["rows"]))
    names_s = list(dict.fromkeys(r["name"] for r in sensor["rows"]))
    figures = {
        "noise_diffusion": save_plot(fig_dir / "noise_diffusion", robustness_figure, diffusion,
                                     "Diffusion"),
        "noise_sensor": save_plot(fig_dir / "noise_sensor", robustness_figure, sensor,
                                  "Sensor noise"),
    }
    metrics = {"n": n, "diffusion": diffusion, "sensor": sensor,
               "diffusion_verdicts": verdicts(diffusion, names_d),
               "sensor_verdicts": verdicts(sensor, names_s),
               "failures": {k: {"worst_failure": v["worst_failure"],
                                "worst_failure_mean_cost": v["worst_failure_mean_cost"],
                                "mean_cost": [r["mean_cost"] for r in v["rows"]]}
                            for k, v in failures.items()}}
    return metrics, figures
