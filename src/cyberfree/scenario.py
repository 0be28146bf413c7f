"""The synthetic-cell environment as validated, frozen data (SPEC §2, paper Sec. III).

A :class:`Scenario` holds every number of the environment: workspace, sources, goal,
dynamics, cost weights, MPC horizon, Monte-Carlo sizes and seeds. It is read from TOML
(``load_scenario``) and checked once, at the edge; everything downstream assumes it is valid.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

__all__ = ["Scenario", "ScenarioError", "load_scenario", "paper_scenario"]

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
PositiveInt = Annotated[int, Field(gt=0)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Interval = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class ScenarioError(ValueError):
    """A scenario that breaks a rule; the message names the field and the rule."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


class Workspace(_Section):
    """The rectangle D where initial positions are drawn (SPEC §2)."""

    x: Interval
    y: Interval

    @model_validator(mode="after")
    def _ordered(self) -> Workspace:
        for name in ("x", "y"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"workspace.{name} must be [low, high] with low < high")
        return self


class Sources(_Section):
    """Chemical source positions, 1-based ids in list order."""

    positions: Annotated[list[Annotated[list[Finite], Field(min_length=2, max_length=2)]],
                         Field(min_length=1)]


class Goal(_Section):
    state: Annotated[list[Finite], Field(min_length=4, max_length=4)]


class Dynamics(_Section):
    dt: PositiveFloat
    tf: PositiveFloat
    eps: PositiveFloat
    vmax: PositiveFloat


Matrix4 = list[Finite] | list[list[Finite]]


class Cost(_Section):
    Q: Matrix4
    P1: Matrix4

    @field_validator("Q", "P1")
    @classmethod
    def _shape(cls, value: Any) -> Any:
        arr = np.asarray(value, dtype=float)
        if arr.shape not in ((4,), (4, 4)):
            raise ValueError(
                f"must be a length-4 diagonal or a 4x4 matrix; got shape {arr.shape}"
            )
        return value


class MPC(_Section):
    horizon: PositiveFloat
    lattice_spacing: PositiveFloat


class MonteCarlo(_Section):
    n_eval: PositiveInt
    n_line_search: PositiveInt
    n_projection: PositiveInt
    kl_grid: Annotated[list[PositiveInt], Field(min_length=2, max_length=2)]
    kl_alpha: PositiveFloat


class Seeds(_Section):
    eval: Annotated[int, Field(ge=0)]
    line_search: Annotated[int, Field(ge=0)]
    projection: Annotated[int, Field(ge=0)]
    chattering: Annotated[int, Field(ge=0)]
    sensing_first: Annotated[int, Field(ge=0)]


class Scenario(_Section):
    """The environment of one study: a frozen, validated record (SPEC §2).

    The numeric views (``sources``, ``goal``, ``Q`` …) are NumPy arrays derived from the
    validated fields; ``steps`` and ``horizon_steps`` are the step counts of tf and T.
    """

    name: Annotated[str, Field(min_length=1)]
    workspace: Workspace
    sources: Sources
    goal: Goal
    dynamics: Dynamics
    cost: Cost
    mpc: MPC
    montecarlo: MonteCarlo
    seeds: Seeds

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        (x0, x1), (y0, y1) = self.workspace.x, self.workspace.y
        gx, gy = self.goal.state[:2]
        if not (x0 <= gx <= x1 and y0 <= gy <= y1):
            raise ValueError(
                f"goal.state position ({gx}, {gy}) must lie inside the workspace "
                f"[{x0}, {x1}] x [{y0}, {y1}]"
            )
        if self.dynamics.tf < self.dynamics.dt:
            raise ValueError("dynamics.tf must be at least one step dt")
        if self.mpc.horizon < self.dynamics.dt:
            raise ValueError("mpc.horizon must be at least one step dynamics.dt")
        return self

    # Numeric views -------------------------------------------------------------------
    @property
    def n_sources(self) -> int:
        return len(self.sources.positions)

    @property
    def source_xy(self) -> np.ndarray:
        """Source positions, shape (n_sources, 2)."""
        return np.asarray(self.sources.positions, dtype=np.float64)

    @property
    def bounds(self) -> np.ndarray:
        """Workspace as ``[[x0, x1], [y0, y1]]``."""
        return np.asarray([self.workspace.x, self.workspace.y], dtype=np.float64)

    @property
    def goal_state(self) -> np.ndarray:
        return np.asarray(self.goal.state, dtype=np.float64)

    @property
    def Q(self) -> np.ndarray:  # noqa: N802 - the paper's symbol
        return _as_matrix(self.cost.Q)

    @property
    def P1(self) -> np.ndarray:  # noqa: N802 - the paper's symbol
        return _as_matrix(self.cost.P1)

    @property
    def dt(self) -> float:
        return self.dynamics.dt

    @property
    def steps(self) -> int:
        """Steps in an episode of length tf."""
        return int(round(self.dynamics.tf / self.dynamics.dt))

    @property
    def horizon_steps(self) -> int:
        """Steps in the MPC prediction horizon T."""
        return max(1, int(round(self.mpc.horizon / self.dynamics.dt)))

    @cached_property
    def fingerprint(self) -> str:
        """A short hash of every value, for on-disk caches keyed by scenario."""
        blob = json.dumps(self.model_dump(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def with_changes(self, **sections: dict[str, Any]) -> Scenario:
        """A copy with some section fields replaced, validated again.

        Example: ``scn.with_changes(montecarlo={"n_eval": 100})``.
        """
        data = self.model_dump()
        for section, values in sections.items():
            if isinstance(values, dict):
                data[section] = {**data[section], **values}
            else:
                data[section] = values
        return _validate(data, source=f"{self.name} (modified)")

    def to_toml(self) -> str:
        """The scenario as TOML text that ``load_scenario`` reads back identically."""
        lines = [f'name = "{self.name}"']
        for section, values in self.model_dump().items():
            if section == "name":
                continue
            lines.append(f"\n[{section}]")
            for key, value in values.items():
                lines.append(f"{key} = {json.dumps(value)}")
        return "\n".join(lines) + "\n"


def _as_matrix(value: list) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    return np.diag(arr) if arr.ndim == 1 else arr


def _format_error(err: ValidationError, source: str) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
    msg = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        return f"{source}: unknown key '{loc}'"
    if first["type"] == "missing":
        return f"{source}: missing key '{loc}'"
    got = first.get("input")
    got_s = "" if isinstance(got, dict) else f" (got {got!r})"
    return f"{source}: {loc}: {msg}{got_s}"


def _validate(data: dict[str, Any], source: str) -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_error(err, source)) from None


BUILTIN = ("paper",)


def load_scenario(name_or_path: str | Path = "paper") -> Scenario:
    """Load a built-in scenario by name (``"paper"``) or a TOML file by path.

    Raises :class:`ScenarioError` with one line naming the field and the rule.
    """
    text: str
    if str(name_or_path) in BUILTIN:
        text = (resources.files("cyberfree") / "scenarios" / f"{name_or_path}.toml").read_text()
        source = f"scenario '{name_or_path}'"
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ScenarioError(
                f"scenario: '{name_or_path}' is neither a built-in ({', '.join(BUILTIN)}) "
                "nor an existing TOML file"
            )
        text = path.read_text()
        source = f"scenario {path.name}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: not valid TOML: {err}") from None
    return _validate(data, source)


def paper_scenario() -> Scenario:
    """The built-in scenario with the paper's values (SPEC §2)."""
    return load_scenario("paper")
