"""The README's quick starts agree with the package as it is: the Python block runs (on a
small scenario), it names only public API, every command line names real commands and
options, and every scenario file shown loads."""

from __future__ import annotations

import inspect
import re
import shlex
from pathlib import Path

import click
import pytest

import cyberfree as cf
from cyberfree.cli import main

README = Path(__file__).resolve().parent.parent / "README.md"
#: pipelines that take a minute even on a small scenario; their runs are tested where they
#: live (test_sensing_first.py, test_reproduce.py); here their calls must bind to the API
HEAVY = ("sensing_first", "run_reproduction")


def blocks(lang: str, after: str | None = None) -> list[str]:
    """The README's fenced code blocks in ``lang`` (those under heading ``after`` only)."""
    text = README.read_text(encoding="utf-8")
    if after is not None:
        text = text.split(after, 1)[1].split("\n## ", 1)[0]
    return re.findall(rf"```{lang}\n(.*?)```", text, re.DOTALL)


def small_paper():
    """The paper's scenario with small Monte-Carlo sizes and a short horizon."""
    return cf.load_scenario("paper").with_changes(
        montecarlo={"n_eval": 60, "n_line_search": 30, "n_projection": 10, "kl_grid": [10, 15]},
        dynamics={"tf": 1.0}, mpc={"lattice_spacing": 1.0})


def test_python_quick_start_names_public_api_only():
    (code,) = blocks("python", "## Quick start: Python")
    used = set(re.findall(r"\bcf\.(\w+)", code))
    assert used and used <= set(cf.__all__), sorted(used - set(cf.__all__))


def test_python_quick_start_runs(tmp_path, monkeypatch, capsys):
    (code,) = blocks("python", "## Quick start: Python")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cf, "paper_scenario", small_paper)
    calls: dict[str, inspect.BoundArguments] = {}

    def binder(name: str):
        sig = inspect.signature(getattr(cf, name))

        def bound(*args, **kwargs):
            calls[name] = sig.bind(*args, **kwargs)   # TypeError if the README disagrees
        return bound

    for name in HEAVY:
        monkeypatch.setattr(cf, name, binder(name))
    namespace: dict = {}
    exec(compile(code, str(README), "exec"), namespace)
    assert set(calls) == set(HEAVY)
    assert isinstance(namespace["ev"], cf.Evaluation) and namespace["ev"].kl_nats > 0
    assert namespace["res"].cost.shape == (1000,)
    assert (tmp_path / "low" / "design.json").is_file()
    printed = capsys.readouterr().out
    assert "'sensors': ['1/2', '1/5']" in printed


def _command(words: list[str]) -> click.Command:
    """The command a command line runs: subcommand names until a plain command."""
    cmd: click.Command = main
    rest = [w for w in words if not w.startswith("-")]
    while isinstance(cmd, click.Group):
        assert rest and rest[0] in cmd.commands, f"no such command: {' '.join(words)}"
        cmd = cmd.commands[rest.pop(0)]
    return cmd


@pytest.mark.parametrize("line", [ln for b in blocks("sh", "## Quick start: command line")
                                  for ln in b.splitlines() if "cyberfree" in ln])
def test_command_line_quick_start_names_real_commands_and_options(line):
    words = shlex.split(line, comments=True)
    assert words[0].endswith("cyberfree")
    cmd = _command(words[1:])
    known = {opt for p in cmd.params for opt in (*p.opts, *p.secondary_opts)}
    given = {w.split("=", 1)[0] for w in words if w.startswith("--")}
    assert given <= known, f"{line!r}: unknown options {sorted(given - known)}"


def test_scenario_files_shown_load(tmp_path):
    shown = [b for b in blocks("toml") if "base" in b]
    assert shown
    for k, text in enumerate(shown):
        path = tmp_path / f"cell{k}.toml"
        path.write_text(text)
        assert cf.load_scenario(path).name
