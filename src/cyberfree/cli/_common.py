"""Shared pieces of the command line: user errors (exit 2), JSON output, common options."""

from __future__ import annotations

import functools
import json
import os
import sys
from pathlib import Path

import click

from ..interrupt import EXIT_INTERRUPTED
from ..memory import MemoryLimitError
from ..models.base import ModelError
from ..scenario import ScenarioError
from ..sensors import SensorError


class InputError(ValueError):
    """A command-line value that breaks a rule."""


def user_errors(fn):
    """Turn a user error into one line on stderr and exit code 2, and Ctrl-C into one line
    (what was kept, when the command says) and exit code 130; no traceback."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (ScenarioError, SensorError, InputError, MemoryLimitError, ModelError) as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(2)
        except KeyboardInterrupt as err:
            interrupted(str(err))

    return wrapper


def interrupted(message: str = "") -> None:
    """Exit on Ctrl-C: one line on stderr, exit code 130."""
    click.echo(message or "interrupted", err=True)
    sys.exit(EXIT_INTERRUPTED)


def dump(data) -> None:
    """Print ``data`` as indented JSON."""
    click.echo(json.dumps(data, indent=2))


scenario_option = click.option(
    "--scenario", "scenario", default="paper", show_default=True,
    help="Built-in scenario name or a TOML scenario file.")

json_option = click.option("--json", "as_json", is_flag=True, help="Print JSON only.")


def check_out_dir(out: Path | None, option: str = "--out") -> None:
    """Refuse an output directory that cannot be created or written, before any work."""
    if out is None:
        return
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {out}: exists and is not a directory")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{option} {out}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {out}: no permission to write in {parent}")


class OneLineErrors(click.Group):
    """A command group whose usage errors (unknown option, bad value, missing argument) are
    one line on stderr and exit code 2, like every other user error."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.UsageError as err:
            where = f" (see '{err.ctx.command_path} --help')" if err.ctx else ""
            message = " ".join(err.format_message().split())
            click.echo(f"error: {message}{where}", err=True)
            sys.exit(2)
        except click.ClickException as err:
            err.show()
            sys.exit(err.exit_code)
        except click.Abort as err:
            if isinstance(err.__context__, KeyboardInterrupt):  # Ctrl-C outside a command
                interrupted(str(err.__context__))
            click.echo("Aborted!", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


class PhaseBar:
    """A rich progress bar per phase on stderr (explore's designs, fresh seed and hardware;
    reproduce's stages), each with its count, elapsed time and ETA; ``rated`` phases also
    show designs per second. Called as ``bar(phase, done, total)``; total None: unknown."""

    def __init__(self, rated: tuple[str, ...] = ()):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(
            TextColumn("{task.description:>11}"), BarColumn(bar_width=20), MofNCompleteColumn(),
            TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TextColumn("ETA"),
            TimeRemainingColumn(), console=Console(stderr=True), transient=False)
        self.tasks: dict[str, int] = {}
        self.first: dict[str, tuple[float, int]] = {}
        self.rated = rated

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.tasks:  # started by the first report: a refused input prints no bar
            self.progress.__exit__(*exc)
        return False

    def __call__(self, what: str, done: int, total: int | None, note: str = "") -> None:
        import time

        if not self.tasks:
            self.progress.__enter__()
        if what not in self.tasks:
            self.tasks[what] = self.progress.add_task(what, total=total, completed=done,
                                                      rate="")
            self.first[what] = (time.perf_counter(), done)
            return
        t0, d0 = self.first[what]
        dt = time.perf_counter() - t0
        rate = f"{(done - d0) / dt:,.0f} designs/s" if dt > 0 and what in self.rated else ""
        self.progress.update(self.tasks[what], completed=done, total=total,
                             rate=f"{note}  {rate}" if note else rate)
