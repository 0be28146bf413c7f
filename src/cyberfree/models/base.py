"""The cell-model protocol (docs/models.md): what a cell is, for every algorithm of cyberfree.

A model declares its state (the first two coordinates are the position that regions,
rasters and the KL histogram read), its physical actuators and the modes they make (row 0
is σ0, nothing on), a step function compiled with numba, its parameters with validation,
and optionally its noise, the Jacobian of its step and its own sensor reading. Kernels are
generated for the model (:mod:`cyberfree.models.generate`), so its step runs inside the
compiled lockstep loop.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict

from ..noise_model import NoiseModel

__all__ = ["CellModel", "ModelError", "ModelParams", "ScenarioView"]


class ScenarioView(Protocol):
    """The scenario as a cell model reads it (a :class:`cyberfree.scenario.Scenario` is one).

    The models sit below the scenario, which builds its cell from the ``[model]`` table, so
    they name what they read of it rather than the class.
    """

    @property
    def dt(self) -> float:
        """The step dynamics.dt."""

    @property
    def n_sources(self) -> int:
        """The number of chemical sources."""

    @property
    def source_xy(self) -> np.ndarray:
        """The sources' positions (n_sources, 2)."""

    @property
    def dynamics(self) -> Any:
        """The ``[dynamics]`` table (``dt``, ``vmax``, ``eps`` …)."""


class ModelError(ValueError):
    """What a cell model cannot do (an algorithm that does not apply to it); one line."""


class ModelParams(BaseModel):
    """Base of a model's parameters: strict, frozen, no unknown keys (the ``[model]`` table)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class CellModel(ABC):
    """A cell: state, modes, compiled step and parameters.

    Subclasses set the class attributes and implement :meth:`mode_rows`,
    :meth:`mode_names` and :meth:`step_parameters`. The compiled functions are scalar:
    ``s`` is the state as a tuple of d floats, ``row`` a mode row as a tuple of k floats,
    ``par`` the floats of :meth:`step_parameters` as a tuple, and each returns tuples, so the
    generated loops advance 64 lanes at a time with the model's arithmetic inlined
    (docs/models.md §2). ``step(s, row, par)`` returns the next state without noise;
    ``noise(s, par, z)``, when given, returns what ``n_noise`` standard normal draws ``z``
    (a tuple) add to it in the noisy world (Euler-Maruyama); ``jacobian(s, row, par)``,
    when given, returns ∂step/∂s as d rows of d; the mode insertion gradient then uses the
    adjoint, otherwise finite differences of the simulated cost. ``adjoint`` and
    ``insertion``, given together, are a hand-derived exact adjoint of the step (the
    ``adjoint`` method of the insertion gradient and the SAC-style MPC rule ``mig``,
    docs/method.md §3).
    """

    #: the name a scenario's ``[model] kind`` uses
    kind: ClassVar[str]
    #: state coordinates; the first two are the position (x, y)
    state_names: ClassVar[tuple[str, ...]]
    #: physical actuators, 1-based in ``noise.fail`` and in the explore design space
    actuator_names: ClassVar[tuple[str, ...]]
    #: standard normal draws per step the noise function reads
    n_noise: ClassVar[int] = 0
    #: the parameters of the ``[model]`` table (a :class:`ModelParams` subclass)
    Params: ClassVar[type[ModelParams]] = ModelParams
    #: the compiled step, ``step(s, row, par) -> next state`` (tuples)
    step: ClassVar[Callable[..., tuple]]
    #: the compiled noise, ``noise(s, par, z) -> what the draws z add to the state``, or None
    noise: ClassVar[Callable[..., tuple] | None] = None
    #: the compiled Jacobian ∂step/∂s, ``jacobian(s, row, par) -> d rows of d``, or None
    jacobian: ClassVar[Callable[..., tuple] | None] = None
    #: the compiled reading of one source, ``reading(s, sx, sy, par, eps2) -> float``, the
    #: source at (sx, sy); lower reads stronger (a comparator (i, j) reads 1 when source
    #: i's is lower), or None: ``max(r², ε²)`` at the position (the concentration 1/r² of
    #: docs/method.md §7.1, compared without a division)
    reading: ClassVar[Callable[..., float] | None] = None
    #: the exact adjoint of the step, ``adjoint(s, s1, row, par, lam) -> λᵀ ∂s1/∂s`` (s1 the
    #: step from s under row, λ = ∂J/∂s1; the stage cost's gradient is added by the
    #: generator), or None
    adjoint: ClassVar[Callable[..., tuple] | None] = None
    #: with ``adjoint``: the insertion gradient at s of mode row against the nominal row,
    #: ``insertion(s, s1, row, nominal, par, lam) -> float`` (s1 the nominal's step)
    insertion: ClassVar[Callable[..., float] | None] = None
    #: a mode row may be any attraction point (sensing first, continuous MPC)
    continuous_actuation: ClassVar[bool] = False
    #: mode n attracts the cell to source n, so the workspace's numbered sources name the
    #: modes (no legend of mode names in the figures)
    modes_are_sources: ClassVar[bool] = False
    #: the paper's cell: its named designs (low, medium, high) are located in a design
    #: space, and Algorithm 1 runs at rest as the paper does
    paper_designs: ClassVar[bool] = False
    #: noise keys of the ``[noise]`` table the model reads, besides ``sensor`` and ``fail``
    noise_keys: ClassVar[tuple[str, ...]] = ("diffusion",)

    def __init__(self, params: ModelParams | None = None) -> None:
        self.params = self.Params() if params is None else params

    @classmethod
    def from_table(cls, table: dict[str, Any]) -> CellModel:
        """The model with the parameters of a ``[model]`` table (``kind`` removed);
        pydantic's ValidationError names a bad field."""
        return cls(cls.Params.model_validate(table))

    # What a subclass provides ------------------------------------------------------------
    @abstractmethod
    def mode_rows(self, scn: ScenarioView) -> np.ndarray:
        """The rows of the discrete modes (n_modes, k); row 0 is σ0."""

    @abstractmethod
    def mode_names(self, scn: ScenarioView) -> tuple[str, ...]:
        """A short name per mode, in row order (figures, hardware, tables)."""

    @abstractmethod
    def step_parameters(self, scn: ScenarioView, noise: NoiseModel) -> np.ndarray:
        """The float vector ``par`` the step reads: dt, the model's parameters, and the
        scales of its noise draws (zero in a quiet world)."""

    # Defaults a subclass may override ---------------------------------------------------
    @property
    def dim(self) -> int:
        return len(self.state_names)

    def actuator_labels(self, scn: ScenarioView) -> tuple[str, ...]:
        """The physical actuators' names, 1-based in ``noise.fail`` and the design space."""
        return self.actuator_names

    def senses_position_only(self) -> bool:
        """True when a reading depends on the position alone: regions are then exact
        polygons of D (docs/method.md §7.2); otherwise they are found from sampled states."""
        return type(self).reading is None

    def n_modes(self, scn: ScenarioView) -> int:
        return len(self.mode_rows(scn))

    def sample_rest(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """The coordinates past the position of ``n`` starts (n, d − 2); zeros by default
        (no draw, so a model at rest keeps the random stream of the position draws)."""
        return np.zeros((n, self.dim - 2))

    def sample_moving(self, scn: ScenarioView, rng: np.random.Generator, n: int
                      ) -> np.ndarray:
        """The coordinates past the position of ``n`` cells in motion (the chattering
        policy's samples, docs/method.md §6.3); :meth:`sample_rest` by default."""
        return np.asarray(self.sample_rest(rng, n), dtype=np.float64)

    def mode_uses(self, scn: ScenarioView) -> list[frozenset[int]]:
        """The actuators (1-based) each mode needs, in row order; σ0 needs none. By default
        mode i needs actuator i."""
        return [frozenset()] + [frozenset({i}) for i in range(1, self.n_modes(scn))]

    def broken_rows(self, scn: ScenarioView, rows: np.ndarray, fail: Sequence[int]) -> np.ndarray:
        """``rows`` as the world applies them with actuators ``fail`` (1-based) broken: by
        default, column ``i − 1`` of every row is zeroed for a broken actuator i."""
        out = np.array(rows, dtype=np.float64, copy=True)
        for i in fail:
            out[:, i - 1] = 0.0
        return np.ascontiguousarray(out)

    def default_weights(self) -> np.ndarray:
        """Diagonal of Q and P1 a scenario gets when it gives none: position only."""
        w = np.zeros(self.dim)
        w[:2] = 10.0
        return w

    def describe(self) -> str:
        return (f"{self.kind}: state ({', '.join(self.state_names)}), actuators "
                f"{', '.join(self.actuator_names)}")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.params == self.params  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self), self.params))
