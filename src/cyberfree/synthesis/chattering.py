"""The chattering policy of Fig. 4: the pointwise optimal mode on a fine raster.

The reading of the paper: docs/method.md §6.3.

Each cell centre gets one seeded value of the coordinates past the position (the paper's
cell: a velocity uniform in ``[−vmax, vmax]²``; another model: its ``sample_rest``, e.g.
the Janus heading), and the mode that minimises the episode cost of holding it for the MPC
horizon T from that state and then following a given policy (the final Algorithm 1 policy)
until tf. Where modes are nearly as good as each other, the sampled value decides, and the
map chatters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..metrics import Evaluation, Reference, evaluate, ideal_reference
from ..policies import RasterPolicy
from ..scenario import Scenario
from ..simulate import rollout, rollout_with

__all__ = ["ChatteringResult", "chattering_policy", "hold_then_follow_costs"]


@dataclass(frozen=True, eq=False)
class ChatteringResult:
    """The chattering raster, the costs that chose it, and its evaluation (docs/method.md §5.3)."""

    policy: RasterPolicy = field(repr=False)
    #: (nx, ny, d − 2) the sampled coordinates past the position per cell (the velocity of
    #: the paper's cell, the heading of the Janus swimmer)
    rest: np.ndarray = field(repr=False)
    costs: np.ndarray = field(repr=False)  # (nx, ny, modes) episode cost per held mode
    entropy_nats: float
    nodes: int
    edges: int
    kl_nats: float
    mean_final_distance: float
    mean_cost: float
    seed: int
    positions: np.ndarray | None = field(default=None, repr=False)  # (n, T+1, 2) float32

    @property
    def velocities(self) -> np.ndarray:
        """The paper cell's name for :attr:`rest`: the sampled velocity per cell."""
        return self.rest

    @property
    def entropy_bits(self) -> float:
        return self.entropy_nats / float(np.log(2.0))

    def to_dict(self, detail: bool = False) -> dict:
        out = {"entropy_nats": self.entropy_nats, "nodes": self.nodes,
               "kl_nats": self.kl_nats, "mean_final_distance": self.mean_final_distance}
        if detail:
            out |= {"entropy_bits": self.entropy_bits, "edges": self.edges,
                    "eval_cost": self.mean_cost, "resolution": list(self.policy.shape),
                    "seed": self.seed}
        return out


def hold_then_follow_costs(scn: Scenario, follow: RasterPolicy, states: np.ndarray,
                           modes: np.ndarray) -> np.ndarray:
    """Episode cost (tf) of holding ``modes[i]`` for T from ``states[i]``, then ``follow``.

    Two batched rollouts: the T held steps, then the rest of the episode from where they
    end under ``follow`` (the kernel's fast lookup path). The cost is the same sum as one
    episode, ``Σ dt·ℓ(s_{k+1}) + m(s_N)``, up to floating-point summation order.
    """
    H = min(scn.horizon_steps, scn.steps)
    held = rollout_with(scn, follow, states, steps=H, hold=modes, n_hold=H)
    if H == scn.steps:
        return held.cost
    e = held.final - scn.goal_state
    terminal = np.einsum("ni,ij,nj->n", e, scn.P1, e)
    rest = rollout(scn, follow, held.final, steps=scn.steps - H)
    return held.cost - terminal + rest.cost


def _sample_rest(scn: Scenario, rng: np.random.Generator, n: int) -> np.ndarray:
    """The coordinates past the position of ``n`` cells: the paper cell's velocity uniform in
    ``[−vmax, vmax]²`` (Fig. 4; its starts are at rest), another model's ``sample_rest``."""
    return scn.cell_model.sample_moving(scn, rng, n)


def chattering_policy(scn: Scenario, follow: RasterPolicy, *,
                      resolution: tuple[int, int] = (80, 120), seed: int | None = None,
                      reference: Reference | str | None = "mpc",
                      evaluation: bool = True) -> ChatteringResult:
    """The pointwise optimal raster (Fig. 4), evaluated like any design (docs/method.md §6.3, §5.3).

    All cells × modes are one batch of rollouts. ``seed`` (default
    ``scn.seeds.chattering``) draws the velocities (another model: its other coordinates);
    ties go to the lowest mode number.
    """
    nx, ny = resolution
    if nx <= 0 or ny <= 0:
        raise ValueError(f"resolution must be positive; got {resolution}")
    seed = scn.seeds.chattering if seed is None else seed
    grid = RasterPolicy.null(scn, (nx, ny))
    centres = grid.cell_centres().reshape(-1, 2)
    rest = _sample_rest(scn, np.random.default_rng(seed), len(centres))
    n_modes = scn.n_modes
    states = np.repeat(np.column_stack([centres, rest]), n_modes, axis=0)
    modes = np.tile(np.arange(n_modes, dtype=np.int32), len(centres))
    costs = hold_then_follow_costs(scn, follow, states, modes).reshape(nx, ny, n_modes)
    policy = RasterPolicy(np.argmin(costs, axis=-1), scn.bounds)
    nan = float("nan")
    ent_nats, nodes, edges, kl, dist, cost, pos = nan, 0, 0, nan, nan, nan, None
    if evaluation:
        if isinstance(reference, str):
            reference = ideal_reference(scn, reference)
        ev: Evaluation = evaluate(scn, policy, name="chattering", reference=reference)
        assert ev.entropy is not None
        ent_nats, nodes, edges = float(ev.entropy.nats), int(ev.entropy.nodes), ev.entropy.edges
        kl = nan if ev.kl_nats is None else float(ev.kl_nats)
        dist, cost = float(ev.mean_final_distance), float(ev.mean_cost)
        pos = ev.states[..., :2].astype(np.float32)
    return ChatteringResult(policy=policy, rest=rest.reshape(nx, ny, -1), costs=costs,
                            entropy_nats=ent_nats, nodes=nodes, edges=int(edges), kl_nats=kl,
                            mean_final_distance=dist, mean_cost=cost, seed=seed, positions=pos)
