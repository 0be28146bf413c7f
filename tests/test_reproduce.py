"""The one-command reproduction: outputs, determinism, safety of the output directory."""

import json
import os
import signal
import sys
import threading

import pytest
from click.testing import CliRunner

from cyberfree import paper_scenario
from cyberfree.cli import main
from cyberfree.interrupt import Interrupted
from cyberfree.reproduce import (
    MARKER,
    OutputDirError,
    _expected_steps,
    _Progress,
    _seeded,
    run_reproduction,
)

SECTIONS = {"controllers", "actuation_first", "sensors", "projections", "sensing_first",
            "paper_comparison", "timing"}
FIGURES = ["fig3_line_search", "fig4_chattering", "fig5_actuation_first", "fig7_sensor_library",
           "fig9_low_design", "fig10_high_design", "fig11_designs",
           "fig12_sensing_first_regions", "fig13_source_locations",
           "fig14_sensing_first_designs"]


def test_outputs_of_a_quick_reproduction(quick_reproduction):
    out = quick_reproduction.out
    metrics = json.loads((out / "metrics.json").read_text())
    assert SECTIONS <= set(metrics)
    for name in FIGURES:
        assert (out / "figures" / f"{name}.png").is_file(), name
    for design in ("low", "medium", "high", "actuators-1-4"):
        for f in ("design.json", "cell_logic.v", "cell_logic_tb.v", "circuit.svg",
                  "decision_diagram.svg"):
            assert (out / "hardware" / design / f).is_file(), (design, f)
    html = (out / "report.html").read_text()
    assert "Paper against measured" in html and "data:image/png;base64," in html
    assert "src=\"figures/" not in html  # self-contained
    assert (out / "report.md").read_text().startswith("# cyberfree")
    verdicts = [r["verdict"] for r in metrics["paper_comparison"]]
    assert verdicts and all(v == "reproduced" or v.startswith("differs: ") for v in verdicts)
    assert (out / MARKER).is_file()


def test_same_seed_same_metrics(quick_reproduction, tmp_path):
    """The same seed gives the same metrics, also without figures: a run that draws none
    (``--no-figures``) computes and reports everything else as one that draws them."""
    calls = []
    again = run_reproduction(paper_scenario(), tmp_path / "again", quick=True,
                             echo=lambda _m: None, bar=lambda *c: calls.append(c),
                             figures=False)
    # the bar: every stage from 0 to its end (done = total), and the counts kept for the
    # next run's totals
    ends = {label: done for label, done, total in calls if done == total}
    assert list(ends) == ["controllers", "actuation", "sensors", "sensing", "noise"]
    assert all(n > 0 for n in ends.values())
    assert [c for c in calls if c[1] == 0] == [(k, 0, None) for k in ends] or \
        all(c[2] is not None for c in calls)
    assert _expected_steps(_seeded(paper_scenario(), None, quick=True), True) == ends
    a = json.loads((quick_reproduction.out / "metrics.json").read_text())
    b = json.loads((again.out / "metrics.json").read_text())
    a.pop("timing")
    b.pop("timing")
    assert a == b
    assert not (again.out / "figures").exists()
    html = (again.out / "report.html").read_text()
    assert "drew no figures" in html and "<figure>" not in html
    assert "Paper against measured" in html
    assert sorted(p.name for p in (again.out / "hardware").iterdir()) == \
        sorted(p.name for p in (quick_reproduction.out / "hardware").iterdir())


def test_seed_changes_every_draw():
    scn = paper_scenario()
    shifted = _seeded(scn, 5, quick=False)
    assert all(getattr(shifted.seeds, k) == v + 5 for k, v in scn.seeds.model_dump().items())
    assert _seeded(scn, None, quick=False) == scn


def test_refuses_a_directory_that_is_not_a_reproduction(tmp_path):
    user = tmp_path / "mine"
    user.mkdir()
    (user / "thesis.tex").write_text("precious")
    with pytest.raises(OutputDirError, match="not a previous reproduction"):
        run_reproduction(paper_scenario(), user, quick=True, echo=lambda _m: None)
    res = CliRunner().invoke(main, ["reproduce", "--quick", "--out", str(user)])
    assert res.exit_code == 2 and "not a previous reproduction" in res.output
    assert (user / "thesis.tex").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


def test_interrupted_run_leaves_nothing(tmp_path, monkeypatch):
    import cyberfree.reproduce as rp

    def boom(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr(rp, "_controllers_stage", boom)
    with pytest.raises(KeyboardInterrupt):
        run_reproduction(paper_scenario(), tmp_path / "out", quick=True, echo=lambda _m: None)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(threading.current_thread() is not threading.main_thread(),
                    reason="signal handlers are set in the main thread only")
def test_a_ctrl_c_a_finaliser_swallowed_stops_the_run_at_its_next_step(tmp_path, monkeypatch,
                                                                       sigint_raises):
    """Python prints a KeyboardInterrupt raised in ``__del__`` and goes on; there the run
    only notes it (nothing is printed) and stops at its next progress step, leaving
    nothing behind."""

    class Interrupts:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10_000):  # the handler runs in here
                pass

    swallowed, lines = [], []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: swallowed.append(u.exc_type))

    def echo(line):
        lines.append(line)
        if len(lines) == 1:
            Interrupts()  # collected at once: its finaliser raises nothing

    with pytest.raises(Interrupted):
        run_reproduction(paper_scenario(), tmp_path / "out", quick=True, echo=echo)
    assert swallowed == [] and len(lines) == 1, lines
    assert list(tmp_path.iterdir()) == []


def test_reproduction_of_another_cell(tmp_path):
    """Four sources in a square: named designs that need absent sources are skipped, the
    actuator subsets follow the scenario, and every other section is still written."""
    scn = paper_scenario().with_changes(
        name="square4", workspace={"x": [0.0, 5.0], "y": [0.0, 5.0]},
        sources={"positions": [[1.0, 1.0], [4.0, 1.0], [1.0, 4.0], [4.0, 4.0]]},
        goal={"state": [2.5, 3.0, 0.0, 0.0]},
        montecarlo={"n_eval": 60, "n_line_search": 30, "n_projection": 15})
    rep = run_reproduction(scn, tmp_path / "square", quick=True, echo=lambda _m: None)
    m = rep.metrics
    assert m["sensors"]["comparators"] == 6 and m["sensors"]["skipped_designs"] == ["low"]
    assert set(m["projections"]) == {"medium", "high"}
    assert set(m["sensing_first"]["projections"]) == {"1,2,3,4", "1,2,3", "1,4"}
    assert rep.report.is_file()
    assert rep.figures and all((rep.out / "figures" / p.name).is_file()
                               for paths in rep.figures.values() for p in paths)


def test_stage_bar_totals_come_from_the_last_run():
    calls, lines = [], []
    progress = _Progress(lines.append, 2, lambda *c: calls.append(c), {"a": 2})
    progress.start("first stage", "a")
    for msg in ("x", "y", "z"):  # one step more than last time: the total grows with it
        progress(msg)
    progress.start("second stage", "b")  # never run before: no total
    progress("w")
    progress.close()
    assert calls == [("a", 0, 2), ("a", 1, 2), ("a", 2, 2), ("a", 3, 3), ("a", 3, 3),
                     ("b", 0, None), ("b", 1, None), ("b", 1, 1)]
    assert progress.steps == {"a": 3, "b": 1} and lines[0] == "[1/2] first stage"


def test_figures_are_drawn_in_background_only_when_asked_and_never_quick(tmp_path, monkeypatch):
    """``cyberfree reproduce`` asks for the background figure writer; from Python it is off
    by default (a spawned process imports the caller's main module), and a quick run never
    uses it."""
    import cyberfree.reproduce as rp
    from cyberfree.figures.writer import _SETTINGS

    seen = []

    def stages(scn, work, echo, quick, bar, background):
        seen.append((background, _SETTINGS.get()[0]))
        return rp.Reproduction(out=work, metrics={})

    monkeypatch.setattr(rp, "_run_stages", stages)
    scn = paper_scenario()
    for i, (quick, asked, figures) in enumerate([(False, False, True), (False, True, True),
                                                 (True, True, True), (False, True, False)]):
        run_reproduction(scn, tmp_path / str(i), quick=quick, background_figures=asked,
                         figures=figures)
    # without figures no writer starts and no format is written
    assert seen == [(False, ("png", "svg")), (True, ("png", "svg")), (False, ("png",)),
                    (False, ())]

    def refuse(*args, **kwargs):
        seen.append((kwargs["background_figures"], kwargs["figures"]))
        raise rp.OutputDirError("--out x: refused here")

    monkeypatch.setattr(rp, "run_reproduction", refuse)
    res = CliRunner().invoke(main, ["reproduce", "--out", str(tmp_path / "cli")])
    assert res.exit_code == 2 and seen[-1] == (True, True)
    res = CliRunner().invoke(main, ["reproduce", "--no-figures", "--out", str(tmp_path / "cli")])
    assert res.exit_code == 2 and seen[-1] == (True, False)


def test_a_cold_cache_compiles_the_later_stages_loops_in_another_process(monkeypatch):
    """The later stages' loops (region designs, then the noisy world's region, raster and
    MPC rollouts) compiled ahead; with all of them in the cache no process starts."""
    from cyberfree import reproduce as rp
    from cyberfree import simulate

    scn = paper_scenario()
    pairs = rp._later_rollouts(scn)
    assert [(p.plan(w).kind, w is scn) for w, p in pairs] == [
        ("region", True), ("region", False), ("raster", False), ("mpc", False)]
    rp._compile(pairs)
    assert all(simulate.rollout_compiled(*p) for p in pairs)
    with rp._kernels_ahead(scn) as proc:
        assert proc is None
    monkeypatch.setattr(simulate, "rollout_compiled", lambda *_: False)  # as if cold
    with rp._kernels_ahead(scn) as proc:
        assert proc is not None and proc.pid is not None
    assert proc.exitcode == 0
