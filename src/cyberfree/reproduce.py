"""The paper pipeline: every stage once, its figures, ``metrics.json`` and the report."""

from __future__ import annotations

import shutil
import signal
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from multiprocessing import get_context
from multiprocessing.process import BaseProcess
from pathlib import Path

from .api import controller_policy
from .figures.writer import figure_formats, figures_in_background, save_plot
from .interrupt import Interrupted, interrupts_noted, raise_if_interrupted, sigint_ignored
from .io import write_json
from .metrics import evaluate, ideal_evaluation, ideal_reference
from .policies import Policy
from .scenario import Scenario
from .workers import ready_context

__all__ = ["OutputDirError", "Reproduction", "run_reproduction", "MARKER"]

MARKER = ".cyberfree-reproduction"
#: rollouts per policy and noise level of the noisy-world section (a time budget)
NOISE_ROLLOUTS = 300
#: what the figures are built from (plot functions and their inputs' classes, and the
#: scipy module their FSM graphs count nodes with) and the hardware's drawings and SBOL3
#: documents are made with: the background writers' fork server imports these once for
#: both writers (this process imports none of the drawing ones)
_FIGURE_MODULES = ("cyberfree.figures.actuation", "cyberfree.figures.sensing",
                   "cyberfree.figures.sensors", "cyberfree.robust", "cyberfree.hardware",
                   "cyberfree.hardware.diagrams", "sbol3", "cyberfree.synthesis.line_search",
                   "cyberfree.synthesis.chattering", "scipy.ndimage")


class OutputDirError(ValueError):
    """The output directory holds something that is not a previous reproduction."""


@dataclass
class Reproduction:
    """Where a reproduction wrote its outputs, and what it measured."""

    out: Path
    metrics: dict
    figures: dict[str, list[Path]] = field(default_factory=dict)

    @property
    def report(self) -> Path:
        return self.out / "report.html"

    def summary_text(self) -> str:
        """Every design's numbers and the paper-vs-measured verdicts, as terminal text."""
        from .report.comparison import design_summary
        from .report.html import format_value

        rows = design_summary(self.metrics)
        cols = ["design", "regions", "h (nats)", "gates", "KL (nats)", "mean cost",
                "final distance"]
        cells = [[format_value(r.get(c)) for c in cols] for r in rows]
        widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
        lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True))]
        lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True))
                  for row in cells]
        verdicts = [r["verdict"] for r in self.metrics.get("paper_comparison", [])]
        same = sum(v == "reproduced" for v in verdicts)
        lines.append(f"\npaper claims: {same} of {len(verdicts)} reproduced, "
                     f"{len(verdicts) - same} differ (reasons in the report)")
        return "\n".join(lines)


def _check_out(out: Path) -> None:
    if out.exists() and (not out.is_dir() or (any(out.iterdir()) and not (out / MARKER).exists())):
        raise OutputDirError(
            f"--out {out}: exists and is not a previous reproduction (no {MARKER}); "
            "choose a new directory"
        )


def _seeded(scn: Scenario, offset: int | None, quick: bool) -> Scenario:
    changes: dict = {}
    if offset:
        changes["seeds"] = {k: v + offset for k, v in scn.seeds.model_dump().items()}
    if quick:
        changes["montecarlo"] = {"n_eval": min(scn.montecarlo.n_eval, 200),
                                 "n_line_search": min(scn.montecarlo.n_line_search, 50),
                                 "n_projection": min(scn.montecarlo.n_projection, 40)}
    return scn.with_changes(**changes) if changes else scn


def run_reproduction(scn: Scenario, out: str | Path, *, seed: int | None = None,
                     quick: bool = False, echo: Callable[[str], None] = print,
                     bar: StageBar | None = None,
                     background_figures: bool = False, figures: bool = True) -> Reproduction:
    """Run every stage on ``scn`` and write figures, ``metrics.json`` and the report;
    ``echo`` gets a line per stage step, ``bar`` (if given) each stage's steps done and
    expected (``cyberfree reproduce`` draws them as progress bars with an ETA).

    With ``background_figures`` a full run's figures are built and drawn by two
    low-priority worker processes while the stages compute
    (:func:`~cyberfree.figures.writer.figures_in_background`; they import the caller's main
    module, so a script needs ``if __name__ == "__main__":``). ``cyberfree reproduce`` asks
    for it; a ``quick`` run's few small PNGs are always drawn in process (starting the
    workers would cost more than it saves).

    Without ``figures`` no figure is built: ``metrics.json``, the hardware and the report
    (its text and tables) are those of a run with them, in the time of the stages alone.

    The outputs are assembled in a temporary directory beside ``out`` and moved into place
    at the end, so an interrupted run leaves no half-written report; Ctrl-C raises
    :class:`~cyberfree.interrupt.Interrupted` saying so.
    """
    out = Path(out)
    _check_out(out)
    background_figures = background_figures and figures and not quick
    if background_figures:  # the writers' server imports while this does
        ready_context(_FIGURE_MODULES)
    scn = _seeded(scn, seed, quick)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    try:
        with interrupts_noted(), \
                figure_formats(() if not figures else ("png",) if quick else ("png", "svg"),
                               70 if quick else 130):
            rep = _run_stages(scn, work, echo, quick, bar, background_figures)
        (work / MARKER).write_text("cyberfree reproduction\n")
        if out.exists():
            shutil.rmtree(out)  # only ever a previous reproduction (checked above)
        work.rename(out)
    except KeyboardInterrupt:
        with sigint_ignored():
            shutil.rmtree(work, ignore_errors=True)
        was = "is as it was" if out.exists() else "was not created"
        raise Interrupted(f"interrupted: --out {out} {was} (the partial outputs are removed); "
                          "run the same command to start again") from None
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    rep.out = out
    return rep


#: a stage's progress: (stage, steps done, steps expected or None)
StageBar = Callable[[str, int, "int | None"], None]
#: the steps each stage reported in the last complete reproduction of a scenario
STEPS_FILE = "reproduce-steps.json"


class _Progress:
    """One line per stage step: stage name, elapsed time, what it is doing; with ``bar``,
    each stage's steps against those the last reproduction of the scenario reported (so a
    bar can show an ETA; None on a first run)."""

    def __init__(self, echo: Callable[[str], None], n_stages: int, bar: StageBar | None = None,
                 expected: dict[str, int] | None = None) -> None:
        self.echo = echo
        self.n = n_stages
        self.k = 0
        self.t0 = time.perf_counter()
        self.stage = ""
        self.label = ""
        self.bar = bar
        self.expected = expected or {}
        self.steps: dict[str, int] = {}

    def start(self, name: str, label: str) -> None:
        raise_if_interrupted()  # a Ctrl-C a finaliser swallowed stops the run here
        self.close()
        self.k += 1
        self.stage, self.label = name, label
        self.steps[label] = 0
        self.echo(f"[{self.k}/{self.n}] {name}")
        if self.bar:
            self.bar(label, 0, self.expected.get(label))

    def __call__(self, message: str) -> None:
        raise_if_interrupted()
        self.echo(f"      {time.perf_counter() - self.t0:6.1f} s  {self.stage}: {message}")
        self.steps[self.label] += 1
        if self.bar:
            n = self.steps[self.label]
            want = self.expected.get(self.label)
            self.bar(self.label, n, None if want is None else max(want, n))

    def close(self) -> None:
        """The running stage's bar at its end: done, whatever was expected."""
        if self.bar and self.label:
            self.bar(self.label, self.steps[self.label], self.steps[self.label])


def _steps_key(scn: Scenario, quick: bool) -> str:
    return f"{scn.fingerprint}:{'quick' if quick else 'full'}"


def _known_steps() -> dict:
    """Every scenario's steps per stage the cache keeps (empty if none or unreadable)."""
    import json

    from .cache import cache_dir

    try:
        known = json.loads((cache_dir() / STEPS_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return known if isinstance(known, dict) else {}


def _expected_steps(scn: Scenario, quick: bool) -> dict[str, int]:
    """The steps per stage of the last complete reproduction of ``scn`` here, if any."""
    steps = _known_steps().get(_steps_key(scn, quick))
    return dict(steps) if isinstance(steps, dict) else {}


def _save_steps(scn: Scenario, quick: bool, steps: dict[str, int]) -> None:
    from .cache import cache_dir

    known = _known_steps()
    known[_steps_key(scn, quick)] = steps
    try:
        write_json(cache_dir() / STEPS_FILE, known)
    except OSError:  # a read-only cache costs the next run its ETA, nothing else
        pass


def _later_rollouts(scn: Scenario) -> list[tuple[Scenario, Policy]]:
    """A world and a policy for each rollout loop the later stages run first: the sensors
    stage's region designs, then the noisy world's region, raster and MPC rollouts."""
    from .bench import BENCH_DIFFUSION, BENCH_SENSOR, benchmark_policy
    from .controllers import MPC
    from .noise import with_noise
    from .policies import RegionPolicy
    from .sensors import parse_sensors

    noisy = with_noise(scn, diffusion=BENCH_DIFFUSION, sensor=BENCH_SENSOR)
    pairs: list[tuple[Scenario, Policy]] = []
    if scn.n_sources >= 2:
        region = RegionPolicy(parse_sensors("1/2", scn), {0: 1, 1: 0})
        pairs += [(scn, region), (noisy, region)]
    return pairs + [(noisy, benchmark_policy(scn)), (noisy, MPC())]


def _compile(pairs: list[tuple[Scenario, Policy]]) -> None:
    """Compile each pair's loop by a two-step rollout."""
    from .simulate import initial_conditions, rollout

    for world, policy in pairs:
        rollout(world, policy, initial_conditions(world, 2, 0), steps=2)


def _compile_ahead(pairs: list[tuple[Scenario, Policy]]) -> None:
    """The compile-ahead process: :func:`_compile`, leaving Ctrl-C to the reproduction
    (which then stops it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        _compile(pairs)
    except Exception:  # noqa: BLE001 - the stage that runs the loop says what is wrong
        pass


@contextmanager
def _kernels_ahead(scn: Scenario) -> Iterator[BaseProcess | None]:
    """Where the kernel cache lacks loops the later stages run, one more process compiles
    them (:func:`_later_rollouts`) while the first stages compile theirs: numba compiles
    one function at a time in a process, and compiling is most of a first run. A stage
    that gets there first compiles the loop itself (numba writes its cache atomically); a
    failure here only leaves the stages to compile it (and to report what is wrong). Yields
    the process (None when every loop is compiled already)."""
    from .simulate import rollout_compiled

    try:
        todo = [pair for pair in _later_rollouts(scn) if not rollout_compiled(*pair)]
    except Exception:  # noqa: BLE001 - a cell these rollouts do not fit: the stages compile
        todo = []
    if not todo:
        yield None
        return
    proc = get_context("spawn").Process(target=_compile_ahead, args=(todo,), daemon=True)
    proc.start()
    try:
        yield proc
    except BaseException:
        proc.terminate()  # interrupted or failed: nothing to wait for
        raise
    finally:
        proc.join()


def _run_stages(scn: Scenario, work: Path, echo: Callable[[str], None], quick: bool = False,
                bar: StageBar | None = None, background: bool = False) -> Reproduction:
    from .report import write_report
    from .report.comparison import paper_comparison
    from .stages import actuation_first, sensing_first, sensors

    timing: dict[str, float] = {}
    metrics: dict = {"scenario": scn.name, "fingerprint": scn.fingerprint}
    figures: dict[str, list[Path]] = {}
    fig_dir = work / "figures"
    progress = _Progress(echo, 5, bar, _expected_steps(scn, quick) if bar else None)

    def timed(name: str, fn, *args, **kwargs):
        t = time.perf_counter()
        out = fn(*args, **kwargs)
        timing[name] = round(time.perf_counter() - t, 3)
        return out

    # in the background, every figure is written when the block ends, before the report
    with figures_in_background(preload=_FIGURE_MODULES) if background else nullcontext(), \
            _kernels_ahead(scn) if background else nullcontext():
        progress.start("ideal and null controllers", "controllers")
        metrics["controllers"], figs = timed("controllers", _controllers_stage, scn, fig_dir,
                                             progress)
        figures |= figs

        progress.start("actuation first", "actuation")
        af_metrics, figs, af_result = timed(
            "actuation_first", actuation_first.run_stage, scn, fig_dir, progress,
            progress=lambda msg: None if " try gamma=" in msg else progress(msg))  # iterates only
        metrics["actuation_first"] = af_metrics
        figures |= figs

        progress.start("sensors: library, projections, hardware", "sensors")
        metrics["sensors"], metrics["projections"], figs = timed(
            "sensors", sensors.run_stage, scn, af_result.final, fig_dir, work / "hardware",
            progress, max_rounds=3 if quick else 10)
        figures |= figs

        progress.start("sensing first: continuous locations, actuator projections", "sensing")
        metrics["sensing_first"], figs = timed(
            "sensing_first", sensing_first.run_stage, scn, fig_dir, work / "hardware", progress,
            actuation_first_metrics=metrics["projections"], **({"max_sweeps": 2} if quick else {}))
        figures |= figs

        progress.start("a noisy world: robustness curves and broken actuators", "noise")
        from .stages import noise as noise_stage

        metrics["noise"], figs = timed(
            "noise", noise_stage.run_stage, scn, af_result.final, metrics["projections"], fig_dir,
            progress, n=min(scn.montecarlo.n_eval, 100 if quick else NOISE_ROLLOUTS))
        figures |= figs
        stages_done = time.perf_counter()
    timing["figures_after_stages"] = round(time.perf_counter() - stages_done, 3)

    for section in ("actuation_first", "sensors", "projections", "sensing_first"):
        _move_seconds(metrics[section], timing, section)
    metrics["paper_comparison"] = paper_comparison(metrics)

    progress.close()
    metrics["timing"] = timing
    write_json(work / "metrics.json", metrics)
    rep = Reproduction(out=work, metrics=metrics, figures=figures)
    write_report(rep.out, rep.metrics, rep.figures, scn)
    echo(f"done in {time.perf_counter() - progress.t0:.1f} s")
    _save_steps(scn, quick, progress.steps)
    return rep


def _move_seconds(node, timing: dict[str, float], path: str) -> None:
    """Move every wall-time entry ("seconds") of a stage's metrics into ``timing``.

    Only ``metrics["timing"]`` may differ between two runs with the same seed.
    """
    if isinstance(node, dict):
        value = node.pop("seconds", None)
        if isinstance(value, dict):
            for key, sec in value.items():
                timing[f"{path}.{key}"] = round(float(sec), 3)
        elif value is not None:
            timing[path] = round(float(value), 3)
        for key, child in node.items():
            _move_seconds(child, timing, f"{path}.{key}")
    elif isinstance(node, list):
        for i, child in enumerate(node):
            _move_seconds(child, timing, f"{path}[{i}]")


def _controllers_stage(scn: Scenario, fig_dir: Path, progress: Callable[[str], None]
                       ) -> tuple[dict, dict[str, list[Path]]]:
    """The ideal controllers (each its own reference), the SAC-style MPC and the null policy
    (both against the discrete MPC)."""
    evs = []
    for name in ("mpc", "mpc-continuous"):
        progress(f"{name}: {scn.montecarlo.n_eval} rollouts")
        evs.append(ideal_evaluation(scn, name))
    mpc_ref = ideal_reference(scn, "mpc")
    progress("mpc-mig (SAC-style, by mode insertion gradient) and the null policy")
    for name in ("mpc-mig", "zero"):
        evs.append(evaluate(scn, controller_policy(name), name=name, reference=mpc_ref))
    figures = {}
    for ev in evs:
        figures[f"trajectories_{ev.name}"] = save_plot(
            fig_dir / f"trajectories_{ev.name}", "common.plot_trajectories", scn, ev.states,
            title=f"{ev.name}: {ev.n} trajectories")
    figures["policy_zero"] = save_plot(fig_dir / "policy_zero", "common.plot_policy_map", scn,
                                       controller_policy("zero"), title="null policy σ0")
    return {ev.name: ev.to_dict() for ev in evs}, figures
