"""Shared pieces of the command line: user errors (exit 2), JSON output, common options."""

from __future__ import annotations

import functools
import json
import sys

import click

from ..scenario import ScenarioError
from ..sensors import SensorError


class InputError(ValueError):
    """A command-line value that breaks a rule."""


def user_errors(fn):
    """Turn a user error into one line on stderr and exit code 2 (no traceback)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (ScenarioError, SensorError, InputError) as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(2)

    return wrapper


def dump(data) -> None:
    """Print ``data`` as indented JSON."""
    click.echo(json.dumps(data, indent=2))


scenario_option = click.option(
    "--scenario", "scenario", default="paper", show_default=True,
    help="Built-in scenario name or a TOML scenario file.")

json_option = click.option("--json", "as_json", is_flag=True, help="Print JSON only.")
