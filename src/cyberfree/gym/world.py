"""A scenario and a design as the environments step them (docs/rl.md): the arrays of the
generated step-N-lanes kernels, what the built cell observes, and which modes it may use.

A :class:`CellWorld` is plain data; :meth:`CellWorld.advance` moves any number of lanes one
step in one compiled call (:mod:`cyberfree.models.generate`, ``advance``), each lane at its
own step of its own episode, with the noise and readings the rollout of
:func:`cyberfree.simulate.rollout` draws there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from ..noise import noise_of, physical_actuators
from ..policies import mode_actuators
from ..scenario import Scenario, load_scenario
from ..sensors import Comparator, SensorError, parse_sensors, sensed_regions, sensor_pairs
from ..simulate import model_kernels, model_noise

__all__ = ["OBSERVATIONS", "SERIAL_LANES", "CellWorld", "GymInputError", "cell_world",
           "checked_starts", "region_index", "spaces_of"]

#: observation kinds: the design's region (``regions``) or its comparator bits (``bits``)
OBSERVATIONS = ("regions", "bits")
#: up to this many lanes step in one thread: a parallel call starts its threads at every
#: step, which on a shared 2-core machine costs more than it saves (benchmarks/README.md)
SERIAL_LANES = 1 << 17
#: region observations look codes up in a table up to this many sensors (else a search)
_LUT_SENSORS = 16


class GymInputError(ValueError):
    """An environment that cannot be built (a bad observation kind, memory bits); one line."""


@dataclass(frozen=True, eq=False)
class CellWorld:
    """Everything one step of a lane reads, as arrays (built by :func:`cell_world`).

    ``modes`` are the cell's modes the design may apply (action ``a`` applies mode
    ``modes[a]``; σ0 is action 0); ``region_codes`` the codes of the design's regions in D
    (observation ``regions``: index r is code ``region_codes[r]``, index R any other code);
    ``sensors`` empty for the full-state observation (the ideal-controller baseline).
    """

    scenario: Scenario = field(repr=False)
    sensors: tuple[Comparator, ...]
    modes: tuple[int, ...]
    observation: str  # "regions", "bits" or "state"
    region_codes: np.ndarray = field(repr=False)
    kernels: ModuleType = field(repr=False)
    par: np.ndarray = field(repr=False)
    sensor_noise: float = 0.0
    draws: bool = False
    stride: int = 0
    noise_seed: int = 0
    sens: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2), np.int64))
    src: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))
    prows: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((1, 1)))
    mode_array: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(1, np.int64))
    lookup: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, np.int64))
    #: the scenario's step, goal and weights, read once (the scenario derives them per read)
    kernel_args: tuple = field(repr=False, default=())

    @property
    def steps(self) -> int:
        """Steps of an episode, tf/dt."""
        return self.kernel_args[4]

    @property
    def dim(self) -> int:
        return self.scenario.cell_model.dim

    @property
    def n_regions(self) -> int:
        return len(self.region_codes)

    def advance(self, states: np.ndarray, nidx: np.ndarray, kstep: np.ndarray,
                actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every lane ``states[i]`` (in place) one step under mode ``modes[actions[i]]``,
        lane i at step ``kstep[i]`` drawing noise as ``nidx[i]``: (stage costs, dt-weighted,
        the terminal cost added on a lane's last step; codes read after the step)."""
        return self._call(states, nidx, kstep, True, self.mode_array[actions])

    def read(self, states: np.ndarray, nidx: np.ndarray, kstep: np.ndarray) -> np.ndarray:
        """The codes lanes read at their steps (an episode's first reading)."""
        return self._call(states, nidx, kstep, False, np.zeros(len(states), np.int64))[1]

    def _call(self, states, nidx, kstep, move, modes):
        fn = self.kernels.advance_serial if len(states) <= SERIAL_LANES \
            else self.kernels.advance
        seed, sensor, draws, stride, steps, dt, eps2, goal, Q, P1 = self.kernel_args
        return fn(states, nidx, kstep, move, seed, sensor, draws, stride, steps, dt, eps2,
                  self.par, self.sens, self.src, self.prows, goal, Q, P1, modes)

    def observe(self, states: np.ndarray, codes: np.ndarray) -> np.ndarray:
        """What the built cell senses: region indices (n,), comparator bits (n, k), or the
        states themselves (float64) without a design."""
        if self.observation == "state":
            return states.copy()
        if self.observation == "bits":
            return ((codes[:, None] >> np.arange(len(self.sensors))) & 1).astype(np.int8)
        if len(self.lookup):
            return self.lookup[codes]
        return region_index(self.region_codes, codes)

    def info_map(self) -> dict:
        """The observation's meaning: region index → comparator code (−1: any code outside
        the design's regions), the comparators (bit order) and the modes of the actions."""
        out: dict = {"modes": list(self.modes),
                     "mode_names": [self.scenario.cell_model.mode_names(self.scenario)[m]
                                    for m in self.modes]}
        if self.sensors:
            out["sensors"] = [c.name for c in self.sensors]
            out["region_codes"] = [int(c) for c in self.region_codes] + [-1]
        return out


def region_index(region_codes: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """Index of each code among the sorted ``region_codes``; ``len(region_codes)`` for a code
    that is none of them (a noisy reading, or a cell outside D)."""
    pos = np.searchsorted(region_codes, codes)
    hit = pos < len(region_codes)
    hit[hit] = region_codes[pos[hit]] == codes[hit]
    return np.where(hit, pos, len(region_codes)).astype(np.int64)


def _modes(scn: Scenario, actuators: str | Sequence[int | str] | None) -> tuple[int, ...]:
    """σ0 and every mode the chosen actuators make (all of the cell's without a choice)."""
    if actuators is None:
        return tuple(range(scn.n_modes))
    from ..explore.space import design_space

    return design_space(scn, actuators=actuators).library_modes()


def cell_world(scenario: Scenario | str = "paper",
               sensors: str | Sequence[str | Comparator] | None = None,
               actuators: str | Sequence[int | str] | None = None, *, memory_bits: int = 0,
               observation: str = "regions") -> CellWorld:
    """The world of ``scenario`` (a :class:`~cyberfree.scenario.Scenario` or a built-in name
    or TOML path) for a design of ``sensors`` (None: the full state is observed) and
    ``actuators`` (1-based ids or names; None: all); ``observation`` is ``regions`` or
    ``bits`` for a design. Bad input raises one line naming the field and rule."""
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if isinstance(memory_bits, bool) or not isinstance(memory_bits, int | np.integer) \
            or memory_bits < 0:
        raise GymInputError(f"memory_bits must be a count >= 0; got {memory_bits!r}")
    if memory_bits != 0:
        raise GymInputError(f"memory_bits must be 0: designs with memory (here {memory_bits} "
                            "bits) are not yet available")
    if observation not in OBSERVATIONS:
        raise GymInputError(f"observation must be one of {', '.join(OBSERVATIONS)}; "
                            f"got {observation!r}")
    if sensors is None:
        chosen: tuple[Comparator, ...] = ()
        kind = "state"
        codes = np.zeros(0, np.int64)
    else:
        chosen = parse_sensors(sensors if isinstance(sensors, str) else list(sensors), scn)
        if not chosen:
            raise SensorError("sensors: give at least one comparator, or None for the state")
        kind = observation
        codes = np.asarray(sensed_regions(scn, chosen).codes, dtype=np.int64)
    modes = _modes(scn, actuators)
    par, npar, stride = model_noise(scn)
    noise = noise_of(scn)
    acts = mode_actuators(scn)
    prows = physical_actuators(scn, acts, noise.fail)
    gk = model_kernels(scn, acts.shape[1])
    lookup = np.zeros(0, np.int64)
    if 0 < len(chosen) <= _LUT_SENSORS:
        lookup = region_index(codes, np.arange(1 << len(chosen), dtype=np.int64))
    return CellWorld(scenario=scn, sensors=chosen, modes=tuple(int(m) for m in modes),
                     mode_array=np.asarray(modes, np.int64), lookup=lookup,
                     kernel_args=(np.uint64(noise.seed), float(npar[0]), bool(npar[1]),
                                  int(stride), int(scn.steps), float(scn.dt),
                                  float(scn.dynamics.eps) ** 2,
                                  np.ascontiguousarray(scn.goal_state, dtype=np.float64),
                                  np.ascontiguousarray(scn.Q, dtype=np.float64),
                                  np.ascontiguousarray(scn.P1, dtype=np.float64)),
                     observation=kind, region_codes=codes, kernels=gk, par=par,
                     sensor_noise=float(npar[0]), draws=bool(npar[1]),
                     stride=int(stride),
                     noise_seed=int(noise.seed), sens=sensor_pairs(chosen),
                     src=np.ascontiguousarray(scn.source_xy, dtype=np.float64), prows=prows)


def spaces_of(world: CellWorld):
    """(observation space, action space) of one cell: Discrete(R + 1) regions (index R: a
    code outside them), MultiBinary(k) bits, or a float64 Box of the state; Discrete
    actions over the design's modes."""
    from gymnasium import spaces

    if world.observation == "regions":
        obs = spaces.Discrete(world.n_regions + 1)
    elif world.observation == "bits":
        obs = spaces.MultiBinary(len(world.sensors))
    else:
        obs = spaces.Box(-np.inf, np.inf, (world.dim,), np.float64)
    return obs, spaces.Discrete(len(world.modes))


def checked_starts(world: CellWorld, start, n: int) -> np.ndarray:
    """Given starts as (n, d) float64, C order; GymInputError naming the rule otherwise."""
    d = world.dim
    arr = np.asarray(start, dtype=np.float64)
    if arr.size != n * d or not np.all(np.isfinite(arr)):
        names = ",".join(world.scenario.cell_model.state_names)
        raise GymInputError(f"options['start'] must be {n} finite state(s) ({names}); got "
                            f"shape {arr.shape}")
    return np.ascontiguousarray(arr.reshape(n, d)).copy()
