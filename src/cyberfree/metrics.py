"""Design metrics: graph entropy of a policy's FSM (paper Eq. 5) and K-L divergence between
trajectory distributions (paper Eq. 6), and the evaluation of a design (docs/method.md §5).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .cache import cache_dir
from .policies import (
    ContinuousRegionPolicy,
    FixedMode,
    MemoryPolicy,
    Policy,
    RasterPolicy,
    RegionPolicy,
)
from .scenario import Scenario
from .sensors import sensed_regions
from .simulate import initial_conditions, rollout

__all__ = [
    "GraphEntropy",
    "Evaluation",
    "Reference",
    "graph_entropy",
    "transition_entropy",
    "kl_divergence",
    "raster_components",
    "fsm_nodes",
    "ideal_reference",
    "ideal_evaluation",
    "evaluate",
]


@dataclass(frozen=True)
class GraphEntropy:
    """Graph entropy of an FSM (paper Eq. 5; docs/method.md §5.1): nats and bits, node and
    non-self edge counts."""

    nats: float
    nodes: int
    edges: int
    visited_nodes: int

    @property
    def bits(self) -> float:
        return self.nats / np.log(2.0)


def transition_counts(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct transitions (from, to) between consecutive steps of ``labels`` (n, T), counted."""
    labels = np.asarray(labels, dtype=np.int64)
    lo = labels.min()
    span = int(labels.max() - lo) + 1
    shifted = labels - lo
    code = (shifted[:, :-1] * span + shifted[:, 1:]).ravel()  # one int64 per pair
    if span * span <= _DENSE_PAIRS:  # few labels: count by index (the same sorted pairs)
        counts = np.bincount(code, minlength=span * span)
        pairs = np.flatnonzero(counts)
        counts = counts[pairs]
    else:
        pairs, counts = np.unique(code, return_counts=True)
    a, b = np.divmod(pairs, span)
    return a + lo, b + lo, counts


#: label pairs counted in a dense array (8 bytes each) rather than by sorting
_DENSE_PAIRS = 1 << 22


def transition_entropy(labels: np.ndarray, n_nodes: int | None = None) -> GraphEntropy:
    """Entropy of the joint transition distribution of node sequences ``labels`` (n, T).

    Every consecutive pair of steps counts, self-transitions included; the counts are
    normalised to a joint distribution A and ``h = −Σ A log A`` (natural log).
    """
    labels = np.asarray(labels, dtype=np.int64)
    if labels.ndim != 2 or labels.shape[1] < 2:
        raise ValueError("labels must be (n_trajectories, n_steps >= 2)")
    a, b, counts = transition_counts(labels)
    p = counts / counts.sum()
    h = max(0.0, float(-(p * np.log(p)).sum()))  # 0.0, not -0.0, for one node
    visited = len(np.union1d(a, b))  # with T >= 2 every label is in some pair
    return GraphEntropy(
        nats=h,
        nodes=int(n_nodes if n_nodes is not None else visited),
        edges=int((a != b).sum()),
        visited_nodes=int(visited),
    )


def raster_components(modes: np.ndarray) -> tuple[np.ndarray, int]:
    """Label the maximal 4-connected areas of equal mode of a raster (docs/method.md §5.1)."""
    from scipy import ndimage  # here: importing it costs every process half a second

    labels = np.zeros(modes.shape, np.int64)
    total = 0
    for m in np.unique(modes):
        lab, k = ndimage.label(modes == m)  # default structure: 4-connectivity
        labels[lab > 0] = lab[lab > 0] + total - 1
        total += k
    return labels, total


def fsm_nodes(policy: Policy, scn: Scenario, positions: np.ndarray,
              memory: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """FSM node of every position and the policy's node count, or raise for no FSM.

    Nodes are the sensor regions of a region policy, the equal-mode areas of a raster, and
    the (region, memory state) pairs of a policy with memory, whose ``memory`` (n, T − 1)
    is the state read at each step (docs/method.md §5.1).
    """
    if isinstance(policy, MemoryPolicy):
        if memory is None:
            raise TypeError("a policy with memory needs its memory states for FSM nodes")
        codes = policy.codes(scn, positions)
        m = policy.n_memory
        mem = np.empty(codes.shape, np.int64)
        mem[:, :-1] = memory
        # the state after the last step, which no step reads: the table's next state
        last = mem[:, -2] if codes.shape[1] > 1 else np.zeros(len(codes), np.int64)
        mnext = policy.plan(scn).mnext
        mem[:, -1] = mnext[codes[:, -2] * m + last] if codes.shape[1] > 1 else 0
        return codes * m + mem, _region_count(scn, policy) * m
    if isinstance(policy, FixedMode):
        return np.zeros(np.shape(positions)[:-1], np.int64), 1
    if isinstance(policy, RasterPolicy):
        from .policies import raster_index

        comp, total = raster_components(policy.modes)
        i, j = raster_index(positions, policy.bounds, policy.shape)
        return comp[i, j], total
    if isinstance(policy, RegionPolicy | ContinuousRegionPolicy):
        codes = policy.codes(scn, positions)
        return codes, _region_count(scn, policy)
    raise TypeError(f"{type(policy).__name__} has no finite state machine")


def _region_count(scn: Scenario,
                  policy: RegionPolicy | ContinuousRegionPolicy | MemoryPolicy) -> int:
    return sensed_regions(scn, policy.sensors).n_regions


def graph_entropy(policy: Policy, scn: Scenario, positions: np.ndarray,
                  memory: np.ndarray | None = None) -> GraphEntropy:
    """Graph entropy of ``policy`` along its own trajectories: ``positions`` (n, T, 2), or
    states (n, T, d) for a cell whose readings depend on more than its position; ``memory``
    (n, T − 1) the states of a policy with memory."""
    labels, n_nodes = fsm_nodes(policy, scn, positions, memory)
    return transition_entropy(labels, n_nodes)


def kl_divergence(p_counts: np.ndarray, q_counts: np.ndarray, alpha: float = 1e-6) -> float:
    """``KL(P‖Q) = Σ P log(P/Q)`` in nats of two histograms, pseudo-count α (paper Eq. 6)."""
    p = np.asarray(p_counts, dtype=float).ravel() + alpha
    q = np.asarray(q_counts, dtype=float).ravel() + alpha
    if p.shape != q.shape:
        raise ValueError(f"histograms differ in shape: {p.shape} vs {q.shape}")
    p /= p.sum()
    q /= q.sum()
    return float(max((p * np.log(p / q)).sum(), 0.0))


def kl_divergences(p_counts: np.ndarray, q_rows: np.ndarray, alpha: float = 1e-6
                   ) -> np.ndarray:
    """:func:`kl_divergence` of ``p_counts`` against each row of ``q_rows`` (T, …) at once,
    each value the same float as the one-histogram call (the same sums, row by row)."""
    p = np.asarray(p_counts, dtype=float).ravel() + alpha
    q = np.asarray(q_rows, dtype=float)
    q = q.reshape(len(q), int(np.prod(q.shape[1:]))) + alpha
    if q.shape[1:] != p.shape:
        raise ValueError(f"histograms differ in shape: {p.shape} vs {q.shape[1:]}")
    p /= p.sum()
    q /= q.sum(axis=1, keepdims=True)
    return np.maximum((p * np.log(p / q)).sum(axis=1), 0.0)


# -- reference distribution of the ideal controller, computed once -------------------------

@dataclass(frozen=True, eq=False)
class Reference:
    """The ideal controller's occupancy histogram P over the same starts (docs/method.md §5.2)."""

    controller: str
    n: int
    seed: int
    histogram: np.ndarray
    mean_cost: float
    mean_final_distance: float


_REFERENCES: dict[tuple, Reference] = {}


def _ideal_policy(controller: str) -> Policy:
    from .controllers import MPC, ContinuousMPC

    if controller == "mpc":
        return MPC()
    if controller == "mpc-continuous":
        return ContinuousMPC()
    raise ValueError(f"controller must be 'mpc' or 'mpc-continuous'; got {controller!r}")


def ideal_reference(scn: Scenario, controller: str = "mpc", *, n: int | None = None,
                    seed: int | None = None, use_disk: bool = True) -> Reference:
    """P of the ideal controller, from memory, the on-disk cache, or computed once."""
    n = scn.montecarlo.n_eval if n is None else n
    seed = scn.seeds.eval if seed is None else seed
    key = (scn.fingerprint, controller, n, seed, tuple(scn.montecarlo.kl_grid))
    if key in _REFERENCES:
        return _REFERENCES[key]
    path = cache_dir() / f"reference-{'-'.join(map(str, key))}.npz"
    ref = None
    if use_disk and path.is_file():
        try:
            with np.load(path) as d:
                ref = Reference(controller, n, seed, d["histogram"], float(d["mean_cost"]),
                                float(d["mean_final_distance"]))
        except (OSError, KeyError, ValueError):
            ref = None
    if ref is None:
        ev = ideal_evaluation(scn, controller, n=n, seed=seed)
        ref = Reference(controller, n, seed, ev.histogram, ev.mean_cost, ev.mean_final_distance)
        if use_disk:
            from .io import atomic_path

            try:
                with atomic_path(path) as tmp, open(tmp, "wb") as fh:
                    np.savez(fh, histogram=ref.histogram, mean_cost=ref.mean_cost,
                             mean_final_distance=ref.mean_final_distance)
            except OSError:
                pass  # a read-only cache only costs time
    _REFERENCES[key] = ref
    return ref


_IDEAL_EVALUATIONS: dict[tuple, Evaluation] = {}


def ideal_evaluation(scn: Scenario, controller: str = "mpc", *, n: int | None = None,
                     seed: int | None = None) -> Evaluation:
    """The ideal controller's own evaluation (KL 0 by definition), computed once per process.

    Its histogram is the reference P of :func:`ideal_reference`, so the ideal's rollouts
    are never run twice.
    """
    n = scn.montecarlo.n_eval if n is None else n
    seed = scn.seeds.eval if seed is None else seed
    key = (scn.fingerprint, controller, n, seed, tuple(scn.montecarlo.kl_grid))
    if key not in _IDEAL_EVALUATIONS:
        ev = evaluate(scn, _ideal_policy(controller), name=controller, reference=None, n=n,
                      seed=seed)
        _IDEAL_EVALUATIONS[key] = replace(ev, kl_nats=0.0)
    return _IDEAL_EVALUATIONS[key]


@dataclass(frozen=True, eq=False)
class Evaluation:
    """A design scored over M seeded rollouts (docs/method.md §5.3)."""

    name: str
    n: int
    seed: int
    mean_cost: float
    mean_final_distance: float
    kl_nats: float | None
    entropy: GraphEntropy | None
    costs: np.ndarray = field(repr=False)
    states: np.ndarray = field(repr=False)  # (n, steps+1, 4)
    histogram: np.ndarray = field(repr=False)

    @property
    def entropy_nats(self) -> float | None:
        return None if self.entropy is None else self.entropy.nats

    def to_dict(self) -> dict:
        """Summary numbers as JSON-ready values."""
        out = {"name": self.name, "n": self.n, "seed": self.seed,
               "mean_cost": self.mean_cost, "mean_final_distance": self.mean_final_distance,
               "kl_nats": self.kl_nats, "entropy_nats": self.entropy_nats}
        if self.entropy is not None:
            out |= {"entropy_bits": self.entropy.bits, "nodes": self.entropy.nodes,
                    "edges": self.entropy.edges}
        return out


def evaluate(scn: Scenario, policy: Policy, *, name: str = "design",
             reference: Reference | str | None = "mpc", n: int | None = None,
             seed: int | None = None) -> Evaluation:
    """Score a design: M seeded rollouts → mean cost, final distance, h, KL (docs/method.md §5.3).

    ``reference`` is the ideal controller's :class:`Reference`, or the name of one
    (``"mpc"``, ``"mpc-continuous"``) to look up or compute once; None skips KL.
    """
    n = scn.montecarlo.n_eval if n is None else n
    seed = scn.seeds.eval if seed is None else seed
    if isinstance(reference, str):
        reference = ideal_reference(scn, reference, n=n, seed=seed)
    starts = initial_conditions(scn, n, seed)
    res = rollout(scn, policy, starts, record=True, histogram=tuple(scn.montecarlo.kl_grid))
    try:
        ent: GraphEntropy | None = graph_entropy(policy, scn, res.states, res.memory)
    except TypeError:
        ent = None
    kl = None
    if reference is not None:
        if reference.n != n or reference.seed != seed:
            raise ValueError("reference and design must share the same starts (n and seed)")
        kl = kl_divergence(reference.histogram, res.histogram, scn.montecarlo.kl_alpha)
    return Evaluation(name=name, n=n, seed=seed, mean_cost=float(res.cost.mean()),
                      mean_final_distance=float(res.final_distance(scn).mean()),
                      kl_nats=kl, entropy=ent, costs=res.cost, states=res.states,
                      histogram=res.histogram)
