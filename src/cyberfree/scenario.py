"""The synthetic-cell environment as validated, frozen data (paper Sec. III; docs/method.md §1).

A :class:`Scenario` holds every number of the environment: workspace, sources, goal,
dynamics, cost weights, MPC horizon, Monte-Carlo sizes and seeds. It is read from TOML
(``load_scenario``) and checked once, at the edge; everything downstream assumes it is valid.
A file may start with ``base = "paper"`` (a built-in or a path relative to the file) and give
only what differs: tables merge key by key, any other value (lists too) replaces the base's.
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

__all__ = ["Scenario", "ScenarioError", "load_scenario", "merge_tables", "paper_scenario",
           "quiet_fingerprint", "resolve_scenario"]

#: bound of every coordinate (workspace, sources, goal): squares stay far from overflow
MAX_COORD = 1e6
#: smallest side of the workspace
MIN_SIDE = 1e-6
#: most sources: comparators grow as n^2 and actuator subsets as 2^n
MAX_SOURCES = 32
#: most steps in an episode (tf / dt)
MAX_STEPS = 10_000_000
#: most candidate locations of the continuous MPC's lattice over the workspace
MAX_LATTICE = 10_000
#: bound of every cost weight: an episode's cost stays far from overflow
MAX_WEIGHT = 1e12
#: base files followed from one scenario file
MAX_BASE_DEPTH = 8

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
PositiveInt = Annotated[int, Field(gt=0)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Coord = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_COORD, le=MAX_COORD)]
Interval = Annotated[list[Coord], Field(min_length=2, max_length=2)]
Seed = Annotated[int, Field(ge=0, le=2**63 - 1)]


class ScenarioError(ValueError):
    """A scenario that breaks a rule; the message names the field and the rule."""


class _Section(BaseModel):
    # strict: a string, a bool or a float never passes for a number or a count
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Workspace(_Section):
    """The rectangle D where initial positions are drawn (docs/method.md §1)."""

    x: Interval
    y: Interval

    @model_validator(mode="after")
    def _ordered(self) -> Workspace:
        for name in ("x", "y"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"workspace.{name} must be [low, high] with low < high")
            if hi - lo < MIN_SIDE:
                raise ValueError(f"workspace.{name} must be at least {MIN_SIDE} wide; "
                                 f"got [{lo}, {hi}]")
        return self


class Sources(_Section):
    """Chemical source positions, 1-based ids in list order."""

    positions: Annotated[list[Annotated[list[Coord], Field(min_length=2, max_length=2)]],
                         Field(min_length=1, max_length=MAX_SOURCES)]


#: most state coordinates of a cell model
MAX_DIM = 16


class Goal(_Section):
    """The goal state, one value per state coordinate of the cell model."""

    state: Annotated[list[Coord], Field(min_length=2, max_length=MAX_DIM)]


class ModelTable(BaseModel):
    """``[model]``: which cell (``kind``) and its parameters, validated by the model
    (docs/models.md). Absent, the paper's point cell."""

    model_config = ConfigDict(extra="allow", frozen=True, strict=True)
    kind: Annotated[str, Field(min_length=1)] = "point"

    @property
    def params(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


class Dynamics(_Section):
    dt: PositiveFloat
    tf: PositiveFloat
    eps: PositiveFloat
    vmax: PositiveFloat


Weight = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_WEIGHT, le=MAX_WEIGHT)]
Matrix4 = list[Weight] | list[list[Weight]]


class Cost(_Section):
    Q: Matrix4
    P1: Matrix4

    @field_validator("Q", "P1")
    @classmethod
    def _shape(cls, value: Any) -> Any:
        try:
            shape = np.asarray(value, dtype=float).shape
        except ValueError:
            shape = None
        if shape is None or len(shape) not in (1, 2) or not 2 <= shape[0] <= MAX_DIM \
                or (len(shape) == 2 and shape[0] != shape[1]):
            # the cell's own dimension is checked with the scenario, where its model is known
            got = "rows of unequal length" if shape is None else f"shape {shape}"
            raise ValueError(f"must be a length-d diagonal or a dxd matrix (d = the cell's "
                             f"state, 4 for the paper's cell); got {got}")
        m = _as_matrix(value)
        scale = max(float(np.abs(m).max()), 1.0)
        if not np.allclose(m, m.T, rtol=0.0, atol=1e-12 * scale):
            i, j = np.unravel_index(np.argmax(np.abs(m - m.T)), m.shape)
            raise ValueError(f"must be symmetric; [{i}][{j}] = {m[i, j]} but "
                             f"[{j}][{i}] = {m[j, i]}")
        lowest = float(np.linalg.eigvalsh(m).min())
        if lowest < -1e-12 * scale:
            raise ValueError(f"must be positive semi-definite; its smallest eigenvalue is "
                             f"{lowest:.6g} (a negative weight rewards moving away forever)")
        if float(np.linalg.eigvalsh(m[:2, :2]).min()) <= 0:
            raise ValueError("position weights (the x, y block) must be positive; "
                             "otherwise the goal costs nothing to miss")
        return value


class MPC(_Section):
    horizon: PositiveFloat
    lattice_spacing: PositiveFloat


#: the table optimiser's starts when ``[montecarlo] n_optimise`` is absent
DEFAULT_N_OPTIMISE = 200


class MonteCarlo(_Section):
    n_eval: PositiveInt
    n_line_search: PositiveInt
    n_projection: PositiveInt
    kl_grid: Annotated[list[PositiveInt], Field(min_length=2, max_length=2)]
    kl_alpha: PositiveFloat
    n_optimise: PositiveInt | None = None  # the table optimiser's starts (default below)

    @property
    def optimise_starts(self) -> int:
        """Starts the table optimiser scores its tables on (docs/method.md
        §17): ``n_optimise``, else :data:`DEFAULT_N_OPTIMISE`."""
        return DEFAULT_N_OPTIMISE if self.n_optimise is None else self.n_optimise


class Seeds(_Section):
    eval: Seed
    line_search: Seed
    projection: Seed
    chattering: Seed
    sensing_first: Seed
    noise: Seed | None = None  # the [noise] table's generator (0 when absent)
    optimise: Seed | None = None  # the table optimiser's starts (see optimise_seed)

    @model_validator(mode="after")
    def _distinct_optimise(self) -> Seeds:
        """The optimisation starts are none of the others: not the evaluation starts, not
        the front's fresh ones (eval + 1), not any other stage's."""
        if self.optimise is None:
            return self
        for name, value in self._others().items():
            if self.optimise == value:
                raise ValueError(f"seeds.optimise: must differ from seeds.{name} = {value}; "
                                 f"got {self.optimise}")
        return self

    def _others(self) -> dict[str, int]:
        return {"eval": self.eval, "eval + 1 (the fresh starts)": self.eval + 1,
                "line_search": self.line_search, "projection": self.projection,
                "chattering": self.chattering, "sensing_first": self.sensing_first}

    @property
    def optimise_seed(self) -> int:
        """``optimise``, else one past every other seed (5 for the paper's 0..4)."""
        if self.optimise is not None:
            return self.optimise
        return min(max(self._others().values()) + 1, 2**63 - 1)

    def model_dump(self, **kwargs: Any) -> dict[str, Any]:
        """The values; an absent noise or optimise seed is left out (as in the file)."""
        data = super().model_dump(**kwargs)
        for key in ("noise", "optimise"):
            if key in data and data[key] is None:
                del data[key]
        return data


#: bound of a noise level (diffusion coefficient, sensor log-noise)
MAX_NOISE = 1e6


class Noise(_Section):
    """The optional noisy world (docs/method.md §1.1): translational diffusion D, receptor
    log-noise s on every concentration, rotational diffusion D_r of a cell with a heading,
    and broken actuators (1-based ids of the cell's actuators)."""

    diffusion: Annotated[float, Field(ge=0, le=MAX_NOISE, allow_inf_nan=False)] = 0.0
    sensor: Annotated[float, Field(ge=0, le=MAX_NOISE, allow_inf_nan=False)] = 0.0
    rotation: Annotated[float, Field(ge=0, le=MAX_NOISE, allow_inf_nan=False)] = 0.0
    fail: list[Annotated[int, Field(ge=1)]] = Field(default_factory=list)

    @field_validator("fail")
    @classmethod
    def _distinct(cls, value: list[int]) -> list[int]:
        if len(set(value)) != len(value):
            raise ValueError(f"must list each actuator once; got {value}")
        return value


class Scenario(_Section):
    """The environment of one study: a frozen, validated record (docs/method.md §1).

    The numeric views (``sources``, ``goal``, ``Q`` …) are NumPy arrays derived from the
    validated fields; ``steps`` and ``horizon_steps`` are the step counts of tf and T.
    """

    name: Annotated[str, Field(min_length=1)]
    workspace: Workspace
    sources: Sources
    goal: Goal
    dynamics: Dynamics
    model: ModelTable | None = None
    cost: Cost
    mpc: MPC
    montecarlo: MonteCarlo
    seeds: Seeds
    noise: Noise | None = None

    @model_validator(mode="before")
    @classmethod
    def _model_weights(cls, data: Any) -> Any:
        """A scenario without a ``[cost]`` table takes its cell model's weights for Q and P1
        (docs/models.md §1); one that has it is left as written."""
        if not isinstance(data, dict) or "cost" in data:
            return data
        table = data.get("model") or {}
        if not isinstance(table, dict):
            return data
        from .models import model_class

        cell_class = model_class(str(table.get("kind", "point")))  # unknown: its one line
        try:
            cell = cell_class.from_table({k: v for k, v in table.items() if k != "kind"})
        except ValidationError:  # bad parameters, named where the table is validated:
            try:  # the weights of the defaults meanwhile
                cell = cell_class()
            except ValidationError:
                return data
        w = [float(v) for v in cell.default_weights()]
        return {**data, "cost": {"Q": w, "P1": list(w)}}

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        cell = self.cell_model
        d = cell.dim
        for name in ("Q", "P1"):
            shape = np.asarray(getattr(self.cost, name), dtype=float).shape
            if shape not in ((d,), (d, d)):
                raise ValueError(f"cost.{name}: must be a length-{d} diagonal or a {d}x{d} "
                                 f"matrix (the {cell.kind} cell's state "
                                 f"{', '.join(cell.state_names)}); got shape {shape}")
        if len(self.goal.state) != d:
            raise ValueError(f"goal.state: must give the {d} coordinates of the {cell.kind} "
                             f"cell's state ({', '.join(cell.state_names)}); got "
                             f"{len(self.goal.state)}")
        n_act = len(cell.actuator_labels(self))
        if self.noise is not None and self.noise.fail and max(self.noise.fail) > n_act:
            raise ValueError(f"noise.fail: actuator {max(self.noise.fail)} does not exist; "
                             f"actuators are 1..{n_act}")
        if self.noise is not None and self.noise.rotation and "rotation" not in cell.noise_keys:
            raise ValueError(f"noise.rotation: the {cell.kind} cell has no heading to turn; "
                             "leave it out or 0")
        (x0, x1), (y0, y1) = self.workspace.x, self.workspace.y
        gx, gy = self.goal.state[:2]
        if not (x0 <= gx <= x1 and y0 <= gy <= y1):
            raise ValueError(
                f"goal.state position ({gx}, {gy}) must lie inside the workspace "
                f"[{x0}, {x1}] x [{y0}, {y1}]"
            )
        if self.dynamics.tf < self.dynamics.dt:
            raise ValueError("dynamics.tf must be at least one step dt")
        if self.dynamics.tf / self.dynamics.dt > MAX_STEPS:
            raise ValueError(f"dynamics.tf / dynamics.dt must be at most {MAX_STEPS} steps; "
                             f"got {self.dynamics.tf / self.dynamics.dt:.4g}")
        if self.mpc.horizon < self.dynamics.dt:
            raise ValueError("mpc.horizon must be at least one step dynamics.dt")
        if self.mpc.horizon > self.dynamics.tf:
            raise ValueError(f"mpc.horizon must be at most the episode dynamics.tf = "
                             f"{self.dynamics.tf}; got {self.mpc.horizon}")
        lattice = np.prod(np.floor((self.bounds[:, 1] - self.bounds[:, 0])
                                   / self.mpc.lattice_spacing) + 1)
        if lattice > MAX_LATTICE:
            raise ValueError(f"mpc.lattice_spacing {self.mpc.lattice_spacing} puts "
                             f"{lattice:.4g} candidate locations on the workspace; at most "
                             f"{MAX_LATTICE} (use a wider spacing)")
        xy = self.source_xy
        near = _SAME_POINT * float(np.abs(self.bounds).max() + 1.0)
        gaps = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        gaps[np.diag_indices(len(xy))] = np.inf
        if gaps.min() <= near:
            i, j = sorted(np.unravel_index(np.argmin(gaps), gaps.shape))
            raise ValueError(f"sources.positions: sources {i + 1} and {j + 1} are the same "
                             f"point ({xy[i, 0]}, {xy[i, 1]}); each source must be a "
                             "distinct point")
        if 2 * self.dynamics.eps >= gaps.min():
            raise ValueError(f"dynamics.eps must be less than half the smallest distance "
                             f"between two sources ({gaps.min():.6g}), so that a comparator "
                             f"reads the side of its bisector; got {self.dynamics.eps}")
        return self

    # Numeric views -------------------------------------------------------------------
    @cached_property
    def cell_model(self) -> Any:
        """The cell model (:mod:`cyberfree.models`) of the ``[model]`` table."""
        from .models import model_class

        table = self.model or ModelTable()
        cls = model_class(table.kind)
        try:
            return cls.from_table(table.params)
        except ValidationError as err:
            first = err.errors()[0]
            loc = ".".join(str(p) for p in first["loc"])
            msg = first["msg"].removeprefix("Value error, ")
            if first["type"] == "extra_forbidden":
                raise ValueError(f"model.{loc}: unknown parameter of the {table.kind} "
                                 "cell") from None
            raise ValueError(f"model.{loc}: {msg} (got {first.get('input')!r})") from None

    @property
    def n_modes(self) -> int:
        """Discrete modes of the cell, σ0 included."""
        return self.cell_model.n_modes(self)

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

    def model_dump(self, **kwargs: Any) -> dict[str, Any]:
        """Every value, without the optional noise table and seed when absent (as in the
        file): a noiseless scenario keeps the fingerprint, caches and TOML it had before."""
        data = super().model_dump(**kwargs)
        if data.get("noise", 0) is None:
            del data["noise"]
        if isinstance(data.get("seeds"), dict) and data["seeds"].get("noise", 0) is None:
            del data["seeds"]["noise"]
        if isinstance(data.get("seeds"), dict) and data["seeds"].get("optimise", 0) is None:
            del data["seeds"]["optimise"]
        if isinstance(data.get("montecarlo"), dict) and \
                data["montecarlo"].get("n_optimise", 0) is None:
            del data["montecarlo"]["n_optimise"]
        if "model" in data and (data["model"] is None or data["model"] == {"kind": "point"}):
            del data["model"]  # the paper's cell, named or not: the same scenario
        if isinstance(data.get("noise"), dict) and data["noise"].get("rotation") == 0.0:
            del data["noise"]["rotation"]
        return data

    def with_changes(self, **sections: dict[str, Any]) -> Scenario:
        """A copy with some section fields replaced, validated again.

        Example: ``scn.with_changes(montecarlo={"n_eval": 100})``.
        """
        data = self.model_dump()
        for section, values in sections.items():
            if isinstance(values, dict):
                data[section] = {**(data.get(section) or {}), **values}
            else:
                data[section] = values
        return _validate(data, source=f"{self.name} (modified)")

    def to_toml(self) -> str:
        """The scenario as TOML text that ``load_scenario`` reads back identically."""
        lines = [f"name = {json.dumps(self.name)}"]
        for section, values in self.model_dump().items():
            if section == "name":
                continue
            lines.append(f"\n[{section}]")
            for key, value in values.items():
                lines.append(f"{key} = {json.dumps(value)}")
        return "\n".join(lines) + "\n"


_SAME_POINT = 1e-9  # sources closer than this (relative to the workspace) coincide


def quiet_fingerprint(scn: Scenario) -> str:
    """A hash of the cell: every value but its name and its noise. A design file is checked
    against it, so a design made in a quiet world can be scored in a noisy variant (or a
    renamed copy) of the same cell, and nowhere else."""
    data = scn.model_dump()
    for key in ("name", "noise"):
        data.pop(key, None)
    data["seeds"].pop("noise", None)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def _as_matrix(value: list) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    return np.diag(arr) if arr.ndim == 1 else arr


def _format_error(err: ValidationError, source: str) -> str:
    errors = err.errors()
    # of the errors at the first field, the deepest: for a value that may be a list or a
    # matrix it is the one of the form the user wrote
    first = max((e for e in errors if e["loc"][:2] == errors[0]["loc"][:2]),
                key=lambda e: len(e["loc"]))
    # union members appear in the location as type names ("list[float]"); users never wrote them
    loc = ".".join(str(p) for p in first["loc"] if not str(p).startswith(("list[", "float")))
    msg = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        return f"{source}: unknown key '{loc}'"
    if first["type"] == "missing":
        return f"{source}: missing key '{loc}'"
    got = first.get("input")
    got_s = "" if isinstance(got, dict) else f" (got {got!r})"
    if not loc or msg.startswith(loc):  # a rule across fields names them itself
        return f"{source}: {msg}"
    return f"{source}: {loc}: {msg}{got_s}"


def _validate(data: dict[str, Any], source: str) -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_error(err, source)) from None


BUILTIN = ("paper", "large", "janus")


def merge_tables(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: tables merge key by key, any other value replaces whole."""
    merged = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge_tables(merged[key], value)
        else:
            merged[key] = value
    return merged


def _read_table(name_or_path: str | Path, relative_to: Path | None,
                chain: tuple[str, ...]) -> tuple[dict[str, Any], str]:
    """The TOML table of a built-in or a file with its base chain merged in, and its label."""
    if str(name_or_path) in BUILTIN:
        text = (resources.files("cyberfree") / "scenarios" / f"{name_or_path}.toml").read_text()
        label, key, here = f"scenario '{name_or_path}'", f"builtin:{name_or_path}", None
    else:
        path = Path(name_or_path)
        if relative_to is not None and not path.is_absolute():
            path = relative_to / path
        if not path.is_file():
            where = f"scenario {Path(chain[-1]).name}: base " if chain else "scenario: "
            raise ScenarioError(f"{where}{str(name_or_path)!r} is neither a built-in "
                                f"({', '.join(BUILTIN)}) nor an existing TOML file")
        label, key, here = f"scenario {path.name}", str(path.resolve()), path.parent
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise ScenarioError(f"{label}: cannot be read as UTF-8 text: "
                                f"{getattr(err, 'strerror', None) or err}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{label}: not valid TOML: {err}") from None
    if "base" not in data:
        return data, label
    base = data.pop("base")
    if not isinstance(base, str) or not base.strip():
        raise ScenarioError(f"{label}: base must be a built-in name ({', '.join(BUILTIN)}) or "
                            f"a path to a scenario file, relative to this one; got {base!r}")
    if key in chain:
        raise ScenarioError(f"{label}: base files loop back to this file")
    if len(chain) >= MAX_BASE_DEPTH:
        raise ScenarioError(f"{label}: more than {MAX_BASE_DEPTH} base files in a chain")
    parent, _ = _read_table(base, here, (*chain, key))
    merged = merge_tables(parent, data)
    if "name" not in data and here is not None:  # a cell of its own: not called "paper"
        merged["name"] = path.stem
    return merged, label


def resolve_scenario(name_or_path: str | Path = "paper") -> dict[str, Any]:
    """The scenario's table with every ``base`` merged in (not validated yet)."""
    return _read_table(name_or_path, None, ())[0]


def load_scenario(name_or_path: str | Path = "paper") -> Scenario:
    """Load a built-in scenario by name (``"paper"``) or a TOML file by path.

    A file with ``base = NAME_OR_PATH`` gives only what differs from its base (see
    :func:`merge_tables`); the resolved scenario is what is validated and fingerprinted.
    Raises :class:`ScenarioError` with one line naming the field and the rule.
    """
    data, label = _read_table(name_or_path, None, ())
    return _validate(data, label)


def paper_scenario() -> Scenario:
    """The built-in scenario with the paper's values (paper Sec. III; docs/method.md §1)."""
    return load_scenario("paper")
