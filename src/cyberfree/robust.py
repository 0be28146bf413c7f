"""Scores in the noisy world: a saved design or a controller under diffusion, sensor noise
and broken actuators, robustness curves over noise levels, and single-failure tables
(docs/method.md §1.1).

A design file (``design.json`` of ``design project-sensors --out`` or ``export``) records the
scenario it was made on; it is scored as its hardware: the mode of *every* code comes from
its minimised logic (don't-cares included), so a noisy reading that never occurs in the
workspace gets what the built circuit outputs.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from .metrics import evaluate, ideal_evaluation, ideal_reference
from .noise import noise_of, with_noise
from .policies import Policy, RegionPolicy
from .scenario import Scenario, quiet_fingerprint
from .sensors import parse_sensors

__all__ = ["DesignFile", "DesignFileError", "built_policy", "load_design_file",
           "quiet_fingerprint",
           "score_policy", "robustness_curve", "failure_scores", "SWEEP_KINDS", "parse_sweep",
           "robustness_figure", "noise_notes"]

#: what a ``--sweep`` varies: option-like name → NoiseModel field
SWEEP_KINDS = {"diffusion": "diffusion", "sensor": "sensor"}
#: most levels of one sweep
MAX_LEVELS = 50


class DesignFileError(ValueError):
    """A design file that cannot be scored (unreadable, incomplete, another scenario)."""


@dataclass(frozen=True, eq=False)
class DesignFile:
    """A saved design: its name, its policy as built, and where it was made."""

    path: Path
    name: str
    policy: Policy
    hardware: str  # how codes outside the workspace are decided
    fingerprint: str | None
    reference: str | None


def _memory_bits(doc: Mapping, path: Path) -> int:
    """The file's ``memory_bits`` (0 when absent: a file without memory, or of format 1)."""
    from .hardware import DESIGN_FORMAT, MAX_MEMORY_BITS

    fmt = doc.get("format", 1)
    if isinstance(fmt, bool) or not isinstance(fmt, int) or not 1 <= fmt <= DESIGN_FORMAT:
        raise DesignFileError(f"{path}: format must be an integer in 1..{DESIGN_FORMAT} (this "
                              f"version reads up to {DESIGN_FORMAT}); got {fmt!r}")
    bits = doc.get("memory_bits", 0)
    if isinstance(bits, bool) or not isinstance(bits, int) or not 0 <= bits <= MAX_MEMORY_BITS:
        raise DesignFileError(f"{path}: memory_bits must be an integer in 0..{MAX_MEMORY_BITS}; "
                              f"got {bits!r}")
    return bits


def _memory_table(doc: Mapping, bits: int, codes: Sequence[int], path: Path
                  ) -> dict[tuple[int, int], tuple[int, int]]:
    """``memory_table`` as {(code, memory): (mode, next)}; DesignFileError on a wrong size."""
    states = 1 << bits
    raw = doc["memory_table"]
    if not isinstance(raw, Mapping) or sorted(int(c) for c in raw) != sorted(codes):
        raise DesignFileError(f"{path}: memory_table must list exactly its regions, each once")
    table = {}
    for c, rows in raw.items():
        if not isinstance(rows, list) or len(rows) != states or any(
                not isinstance(r, list) or len(r) != 2 for r in rows):
            raise DesignFileError(
                f"{path}: memory_table must give each region {states} [mode, next state] "
                f"pairs (one per memory state, memory_bits {bits}); region {c} has "
                f"{len(rows) if isinstance(rows, list) else type(rows).__name__}")
        for m, (mode, nxt) in enumerate(rows):
            if not 0 <= int(nxt) < states:
                raise DesignFileError(f"{path}: memory_table next states must be in "
                                      f"0..{states - 1}; region {c} has {nxt}")
            table[(int(c), m)] = (int(mode), int(nxt))
    return table


def load_design_file(path: str | Path, scn: Scenario) -> DesignFile:
    """Read ``design.json`` and rebuild its logic; refuse a design made on another scenario.

    Format 2 (docs/method.md §9.6) adds ``memory_bits`` and, for b > 0, ``memory_table``;
    a file without ``format`` is read as format 1 (no memory)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(doc, dict):
            raise TypeError("not a JSON object")
        bits = _memory_bits(doc, path)
        sensors = parse_sensors(list(doc["sensors"]), scn)
        codes = [int(c) for c in doc["regions"]]
        table = _memory_table(doc, bits, codes, path) if bits else \
            {int(c): int(m) for c, m in doc["table"].items()}
        modes = [int(m) for m in doc["modes"]]
    except DesignFileError:
        raise
    except (OSError, UnicodeDecodeError) as err:
        raise DesignFileError(f"{path}: cannot be read ({err})") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as err:
        raise DesignFileError(f"{path}: not a design file of 'design project-sensors --out' "
                              f"or 'export' ({type(err).__name__}: {err})") from None
    metrics = doc.get("metrics") or {}
    made_on = metrics.get("cell_fingerprint")
    here = quiet_fingerprint(scn)
    if made_on is not None and made_on != here:
        raise DesignFileError(
            f"{path}: made on scenario '{metrics.get('scenario', '?')}' (fingerprint "
            f"{made_on}), not on --scenario '{scn.name}' ({here}); score it on the scenario "
            "it was made with (noise options may still change its noise)")
    name = str(metrics.get("name") or ",".join(c.name for c in sensors))
    if not bits and set(codes) != set(table):
        raise DesignFileError(f"{path}: its table does not list exactly its regions")
    policy, hardware = built_policy(scn, sensors, table, modes, memory_bits=bits)
    return DesignFile(path, name, policy, hardware, metrics.get("scenario_fingerprint"),
                      metrics.get("reference"))


def built_policy(scn: Scenario, sensors, table: Mapping, modes: Sequence[int] | None = None,
                 *, memory_bits: int = 0) -> tuple[Policy, str]:
    """A design's table (region code → mode; with ``memory_bits`` > 0 {(code, memory):
    (mode, next)}) as its hardware behaves: every code's mode (and next state) from the
    minimised logic (don't-cares included), and a line saying so. Past the minimiser's
    sensor limit no logic is built: codes outside D then get σ0 (and keep the state)."""
    from .hardware import MAX_LOGIC_SENSORS, design_from_policy, mealy_design
    from .policies import MemoryPolicy
    from .stages.sensors import logic_policy

    if len(sensors) > MAX_LOGIC_SENSORS:
        policy = MemoryPolicy(sensors, table, memory_bits) if memory_bits else \
            RegionPolicy(sensors, table)
        return policy, ("table: codes outside the workspace get σ0 (no logic is built past "
                        f"{MAX_LOGIC_SENSORS} sensors)")
    values = [v[0] for v in table.values()] if memory_bits else list(table.values())
    used = [m for m in sorted(set(values) if modes is None else set(modes)) if m != 0]
    names = [c.name for c in sensors]
    logic = mealy_design(names, sorted({c for c, _ in table}), table, used, memory_bits) \
        if memory_bits else design_from_policy(names, sorted(table), dict(table), used)
    what = "mode" if not memory_bits else "mode and next memory state"
    return logic_policy(sensors, logic), (f"built logic: every code's {what} from the "
                                          "minimised circuit (don't-cares included)")


def noise_notes(scn: Scenario, ideal: bool) -> list[str]:
    """What the reader of a noisy score must know (ideal controllers, every actuator broken)."""
    noise = noise_of(scn)
    notes = []
    if ideal and noise.sensor > 0:
        notes.append("sensor noise not applied: the ideal controllers read the state (σ0 reads "
                     "nothing)")
    if len(noise.fail) == len(scn.cell_model.actuator_labels(scn)):
        notes.append("every actuator is broken: only diffusion moves the cell")
    return notes


def score_policy(scn: Scenario, policy: Policy, *, name: str, n: int | None = None,
                 seed: int | None = None, reference: str = "mpc") -> dict:
    """Cost, final distance, h and KL against the ideal ``reference`` under the same noise."""
    ref = ideal_reference(scn, reference, n=n, seed=seed)
    ev = evaluate(scn, policy, name=name, reference=ref, n=n, seed=seed)
    return {"name": name, "noise": noise_of(scn).to_dict(), "n": ev.n, "seed": ev.seed,
            "mean_cost": ev.mean_cost, "mean_final_distance": ev.mean_final_distance,
            "kl_nats": ev.kl_nats, "entropy_nats": ev.entropy_nats,
            "ideal_mean_cost": ref.mean_cost, "ideal_mean_final_distance": ref.mean_final_distance}


def parse_sweep(text: str) -> tuple[str, tuple[float, ...]]:
    """``"diffusion=0,0.001,0.01"`` → ("diffusion", levels); each level finite and >= 0."""
    from .noise import check_level

    kind, sep, rest = str(text).partition("=")
    kind = kind.strip()
    if not sep or kind not in SWEEP_KINDS:
        raise ValueError(f"--sweep must be KIND=L1,L2,... with KIND one of "
                         f"{', '.join(SWEEP_KINDS)}; got {text!r}")
    try:
        levels = tuple(check_level(float(v), f"--sweep {kind}") for v in rest.split(",")
                       if v.strip())
    except ValueError as err:
        if str(err).startswith("--sweep"):
            raise
        raise ValueError(f"--sweep {kind}: levels must be numbers; got {rest!r}") from None
    if not levels or len(levels) > MAX_LEVELS or len(set(levels)) != len(levels):
        raise ValueError(f"--sweep {kind}: give 1 to {MAX_LEVELS} distinct levels; got {rest!r}")
    return kind, tuple(sorted(levels))


def robustness_curve(scn: Scenario, policies: dict[str, Policy | str], kind: str,
                     levels: Sequence[float], *, n: int | None = None,
                     seed: int | None = None) -> dict:
    """Each policy (or ideal controller name) at each noise level: cost, final distance and
    KL against the discrete MPC under the same noise. Ideal controllers read the state."""
    rows = []
    for level in levels:
        noisy = with_noise(scn, **{SWEEP_KINDS[kind]: float(level)})
        for name, pol in policies.items():
            if isinstance(pol, str):
                ev = ideal_evaluation(noisy, pol, n=n, seed=seed)
                kl = 0.0 if pol == "mpc" else _kl(noisy, ev, n, seed)
                row = {"name": name, "mean_cost": ev.mean_cost,
                       "mean_final_distance": ev.mean_final_distance, "kl_nats": kl}
            else:
                row = score_policy(noisy, pol, name=name, n=n, seed=seed)
                row = {k: row[k] for k in ("name", "mean_cost", "mean_final_distance",
                                           "kl_nats")}
            rows.append({"level": float(level), **row})
    return {"kind": kind, "levels": [float(v) for v in levels],
            "base_noise": noise_of(scn).to_dict(), "reference": "mpc", "rows": rows}


def _kl(scn: Scenario, ev, n, seed) -> float:
    from .metrics import kl_divergence

    ref = ideal_reference(scn, "mpc", n=n, seed=seed)
    return kl_divergence(ref.histogram, ev.histogram, scn.montecarlo.kl_alpha)


def failure_scores(scn: Scenario, policy: Policy, *, name: str, n: int | None = None,
                   seed: int | None = None) -> dict:
    """The policy with each single actuator broken (on top of the scenario's noise)."""
    base = noise_of(scn)
    rows = []
    for i in range(1, len(scn.cell_model.actuator_labels(scn)) + 1):
        broken = with_noise(scn, fail=sorted({*base.fail, i}))
        rows.append({"fail": i, **score_policy(broken, policy, name=name, n=n, seed=seed)})
    worst = max(rows, key=lambda r: r["mean_cost"])
    return {"name": name, "rows": rows, "worst_failure": worst["fail"],
            "worst_failure_mean_cost": worst["mean_cost"]}


def robustness_figure(curve: dict, title: str = ""):
    """Cost, final distance and KL against the noise level, one line per policy."""
    from .figures.common import plt, tight_layout

    fig, axes = plt.subplots(1, 3, figsize=(11.0, 3.4))
    names = list(dict.fromkeys(r["name"] for r in curve["rows"]))
    for name in names:
        rows = [r for r in curve["rows"] if r["name"] == name]
        x = [r["level"] for r in rows]
        for ax, key in zip(axes, ("mean_cost", "mean_final_distance", "kl_nats"), strict=True):
            ax.plot(x, [r[key] for r in rows], marker="o", ms=3, label=name)
    label = {"diffusion": "diffusion D", "sensor": "sensor noise s"}[curve["kind"]]
    for ax, ylab in zip(axes, ("mean cost J", "final distance", "KL to the MPC (nats)"),
                        strict=True):
        ax.set_xlabel(label)
        ax.set_ylabel(ylab)
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    tight_layout(fig)
    return fig
