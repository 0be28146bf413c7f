"""Algorithm 1 — actuation first: mode insertion gradient + line search (paper Sec. V, Alg. 1).

From a start policy (default: σ0 everywhere), every iteration computes the mode insertion
gradient ``d^k`` of every raster cell (at rest for the paper's cell; for a model with more
coordinates past the position, such as the Janus heading, the mean over K sampled values of
them, the same for every cell) against the current policy in one batched compiled pass,
then searches the step size: cell ``s`` switches to ``i* = argmin_i d_i(s)``
when ``−γ·d_{i*}(s) > 1`` — reading the policy as a one-hot vector, that is where mode i*
overtakes the default control in ``σ^k − γ·d^k`` (Fig. 3). γ restarts at γ₀ and doubles until
the mean episode cost over the fixed line-search starts drops by at least ε_J. A candidate
is accepted while its graph entropy rises by less than ε_h; every iterate is kept.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import Enum
from pathlib import Path

import numpy as np

from ..cache import cache_dir
from ..controllers import mode_insertion_gradient
from ..metrics import Evaluation, Reference, evaluate, ideal_reference
from ..policies import Policy, RasterPolicy
from ..scenario import Scenario
from ..simulate import initial_conditions, rollout

__all__ = [
    "StopReason",
    "Iterate",
    "MigProfile",
    "ActuationFirstResult",
    "actuation_first",
    "actuation_first_cached",
    "store_cached",
    "cell_states",
    "rest_samples",
    "switch_cells",
]

#: bump when the algorithm changes what it returns, so on-disk caches are recomputed
ALGORITHM_VERSION = 1
#: second word of the rest samples' seed ``(seeds.line_search, REST_STREAM)``: a stream
#: apart from the line-search starts drawn from ``seeds.line_search`` itself
REST_STREAM = 1

Progress = Callable[[str], None] | None


class StopReason(Enum):
    """Why Algorithm 1 stopped; the value is the message for people."""

    COMPLEXITY = "complexity would rise by eps_h or more; the previous iterate is returned"
    NO_DECREASE = "no step size up to gamma_max lowers J by eps_J"
    MAX_ITER = "iteration cap reached"


@dataclass(frozen=True, eq=False)
class Iterate:
    """One column of Fig. 5: a policy of Algorithm 1 and its scores.

    ``mean_cost`` is J, the objective of the line search: the mean episode cost over the
    ``n_line_search`` seeded starts. h, KL, final distance and ``eval_cost`` come from the
    design evaluation over the ``n_eval`` starts (docs/method.md §5.3), KL against the discrete MPC.
    ``gamma`` is the accepted step size (None for the start policy, k = 0).
    """

    k: int
    gamma: float | None
    policy: RasterPolicy = field(repr=False)
    mean_cost: float
    entropy_nats: float
    kl_nats: float
    mean_final_distance: float
    nodes: int
    edges: int = 0
    eval_cost: float = float("nan")
    switched: int = 0  # cells changed from the previous iterate
    #: d^k (nx, ny, modes) relative to σ^k, as used for the next step (None when rejected)
    mig: np.ndarray | None = field(default=None, repr=False)
    positions: np.ndarray | None = field(default=None, repr=False)  # (n, T+1, 2) float32

    def to_dict(self, detail: bool = False) -> dict:
        out = {"k": self.k, "gamma": self.gamma, "mean_cost": self.mean_cost,
               "entropy_nats": self.entropy_nats, "kl_nats": self.kl_nats,
               "mean_final_distance": self.mean_final_distance, "nodes": self.nodes}
        if detail:
            out |= {"entropy_bits": self.entropy_nats / float(np.log(2.0)),
                    "edges": self.edges, "eval_cost": self.eval_cost,
                    "switched": self.switched}
        return out


@dataclass(frozen=True, eq=False)
class MigProfile:
    """Data of Fig. 3: the MIG of the start policy along a line through the workspace.

    ``values[j, i] = [σ⁰(p_j) = i] − γ·d_i(p_j)`` is what the figure draws for step size
    ``gammas[g]`` (computed there); the assigned mode is its argmax.
    """

    positions: np.ndarray  # (n, 2) points on the line
    coordinate: np.ndarray  # (n,) the coordinate along the line (for the x axis)
    axis: str  # "x" or "y": which coordinate varies
    mig: np.ndarray  # (n, modes) d^0 (at rest, or the mean over the rest samples)
    modes: np.ndarray  # (n,) σ⁰ on the line
    gammas: tuple[float, float, float]  # minimum, low, high complexity

    def values(self, gamma: float) -> np.ndarray:
        onehot = np.zeros_like(self.mig)
        onehot[np.arange(len(self.modes)), self.modes] = 1.0
        return onehot - gamma * self.mig

    def assigned(self, gamma: float) -> np.ndarray:
        """Mode assigned on the line at step size γ (docs/method.md §6.1)."""
        return switch_cells(self.modes, self.mig, gamma)


@dataclass(frozen=True, eq=False)
class ActuationFirstResult:
    """Every iterate of Algorithm 1 (k = 0 is the start policy) and why it stopped."""

    iterates: tuple[Iterate, ...]
    stop_reason: StopReason
    parameters: dict
    profile: MigProfile | None = field(default=None, repr=False)
    rejected: Iterate | None = field(default=None, repr=False)  # candidate that jumped h

    @property
    def final(self) -> RasterPolicy:
        """The policy Algorithm 1 returns."""
        return self.iterates[-1].policy

    @property
    def final_iterate(self) -> Iterate:
        return self.iterates[-1]

    @property
    def has_trajectories(self) -> bool:
        return all(it.positions is not None for it in self.iterates)

    def to_dict(self, detail: bool = False) -> dict:
        """The ``design actuation-first --json`` document; ``detail`` adds parameters and the
        rejected candidate."""
        out: dict = {"iterations": [it.to_dict(detail) for it in self.iterates],
                     "stop_reason": self.stop_reason.value}
        if detail:
            out["parameters"] = dict(self.parameters)
            out["rejected"] = None if self.rejected is None else self.rejected.to_dict(True)
        return out


# -- the update rule -------------------------------------------------------------------------

def cell_states(policy: RasterPolicy, rest: np.ndarray | None = None) -> np.ndarray:
    """States at every cell centre, row-major like ``modes``: at rest, (nx·ny, 4) (the
    paper's cell), or with ``rest`` (K, d − 2) each centre once per row of ``rest``
    (cell-major), shape (nx·ny·K, d)."""
    return _states_at(policy.cell_centres().reshape(-1, 2),
                      np.zeros((1, 2)) if rest is None else rest)


def _states_at(positions: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Every position (n, 2) with every row of ``rest`` (K, d − 2): (n·K, d), cell-major."""
    n, k = len(positions), len(rest)
    states = np.empty((n * k, 2 + rest.shape[1]))
    states[:, :2] = np.repeat(positions, k, axis=0)
    states[:, 2:] = np.tile(rest, (n, 1))
    return states


def rest_samples(scn: Scenario, k: int, seed: int | None = None) -> np.ndarray:
    """K values of the coordinates past the position, (K, d − 2), from the model's
    ``sample_rest`` seeded ``(seed, REST_STREAM)`` (default seed ``seeds.line_search``);
    a single row when they are all equal (the point cell at rest: one sample is the mean)."""
    if k < 1:
        raise ValueError(f"k must be >= 1; got {k}")
    seed = scn.seeds.line_search if seed is None else seed
    rest = np.asarray(scn.cell_model.sample_rest(np.random.default_rng([seed, REST_STREAM]), k),
                      dtype=np.float64).reshape(k, scn.cell_model.dim - 2)
    return rest[:1] if np.all(rest == rest[:1]) else rest


def switch_cells(modes: np.ndarray, mig: np.ndarray, gamma: float) -> np.ndarray:
    """Update rule (docs/method.md §6.1): a cell takes ``argmin_i d_i`` where ``−γ·d_min > 1``.

    Every other cell keeps its mode.

    ``modes`` (...,), ``mig`` (..., n_modes) with ``d`` relative to ``modes`` (so
    ``d[mode] = 0``). Returns the new modes (same shape as ``modes``).
    """
    best = np.argmin(mig, axis=-1)
    dmin = np.take_along_axis(mig, best[..., None], axis=-1)[..., 0]
    return np.where(-gamma * dmin > 1.0, best, modes).astype(modes.dtype)


def _start_raster(scn: Scenario, start: Policy | None,
                  resolution: tuple[int, int] | None) -> RasterPolicy:
    if start is None:
        return RasterPolicy.null(scn, resolution or (40, 60))
    if isinstance(start, RasterPolicy) and (resolution is None
                                            or tuple(resolution) == start.shape):
        return RasterPolicy(start.modes.copy(), start.bounds)
    grid = RasterPolicy.null(scn, resolution or (40, 60))
    return RasterPolicy(start.actuators(scn, grid.cell_centres()), scn.bounds)


def _line_profile(scn: Scenario, policy: RasterPolicy, mig_fn, gamma1: float | None,
                  gamma0: float, gamma_max: float, n: int = 400) -> MigProfile:
    """d⁰ along a vertical line: the raster column through the source nearest the goal (the
    goal's own column without sources). ``mig_fn`` maps positions (n, 2) to d (n, modes).

    On the paper scenario that is x = 1.05, beside sources 1, 3 and 5, where the MIG is
    strongest, so the three step sizes show one mode, a few, and the pointwise optimum.
    """
    (x0, x1), (y0, y1) = scn.bounds
    src = scn.source_xy
    goal = scn.goal_state[:2]
    near = src[np.argmin(np.hypot(*(src - goal).T))] if len(src) else goal
    nx = policy.shape[0]
    col = int(np.clip((near[0] - x0) / (x1 - x0) * nx, 0, nx - 1))
    x_line = x0 + (col + 0.5) * (x1 - x0) / nx
    ys = np.linspace(y0, y1, n)
    pos = np.column_stack([np.full(n, x_line), ys])
    d = mig_fn(pos)
    modes = policy.actuators(scn, pos).astype(np.int64)
    descent = -d.min(axis=1)
    descent = descent[descent > 0]
    low = gamma1 if gamma1 is not None else gamma0 * 100
    if descent.size:
        minimum = min(gamma0, 0.5 / descent.max())
        # high: nearly every point with descent switches (the pointwise optimum)
        high = min(gamma_max, max(8.0 * low, 1.0 / np.quantile(descent, 0.05)))
    else:
        minimum, high = gamma0, gamma_max
    return MigProfile(positions=pos, coordinate=ys, axis="y", mig=d, modes=modes,
                      gammas=(float(minimum), float(low), float(high)))


def _iterate(k: int, gamma: float | None, policy: RasterPolicy, J: float, ev: Evaluation,
             switched: int, mig: np.ndarray | None) -> Iterate:
    ent = ev.entropy
    assert ent is not None and ev.kl_nats is not None
    return Iterate(k=k, gamma=gamma, policy=policy, mean_cost=float(J),
                   entropy_nats=float(ent.nats), kl_nats=float(ev.kl_nats),
                   mean_final_distance=float(ev.mean_final_distance), nodes=int(ent.nodes),
                   edges=int(ent.edges), eval_cost=float(ev.mean_cost), switched=switched,
                   mig=mig, positions=ev.states[..., :2].astype(np.float32))


def actuation_first(
    scn: Scenario,
    *,
    start: Policy | None = None,
    resolution: tuple[int, int] | None = (40, 60),
    eps_h: float = 1.25,
    eps_j: float = 10.0,
    gamma0: float = 1e-3,
    growth: float = 2.0,
    gamma_max: float = 1e6,
    max_iter: int = 50,
    reference: Reference | str = "mpc",
    n_rest: int = 8,
    progress: Progress = None,
) -> ActuationFirstResult:
    """Algorithm 1 of the paper (docs/method.md §6): a low-complexity raster policy by MIG search.

    J uses ``scn.montecarlo.n_line_search`` starts seeded ``scn.seeds.line_search``; h, KL
    and final distance use the evaluation starts (``n_eval``, ``seeds.eval``).

    Parameters
    ----------
    start : the start policy σ⁰ (default σ0 everywhere). A raster of another shape, or any
        policy with a position map, is sampled at the cell centres of ``resolution``.
    resolution : raster shape (nx, ny); None keeps a raster start's own shape.
    eps_h, eps_j : complexity tolerance (nats) and sufficient cost decrease.
    gamma0, growth, gamma_max : line search: γ = γ₀·growᵏ until J drops by ε_J or γ > γ_max.
    max_iter : cap on accepted iterations.
    reference : ideal controller for KL (default the discrete MPC).
    n_rest : K, the values of the coordinates past the position a cell's MIG is
        averaged over (:func:`rest_samples`, seed ``seeds.line_search``); the point cell
        is at rest, one state per cell whatever K.
    progress : callable receiving one terminal line per event; None = silent.
    """
    if eps_h <= 0 or eps_j <= 0:
        raise ValueError(f"eps_h and eps_j must be positive; got {eps_h}, {eps_j}")
    if not (gamma0 > 0 and growth > 1 and gamma_max >= gamma0):
        raise ValueError("need gamma0 > 0, growth > 1 and gamma_max >= gamma0")
    if max_iter < 0:
        raise ValueError(f"max_iter must be >= 0; got {max_iter}")
    if n_rest < 1:
        raise ValueError(f"n_rest must be >= 1; got {n_rest}")
    say = progress or (lambda _msg: None)
    if isinstance(reference, str):
        reference = ideal_reference(scn, reference)
    policy = _start_raster(scn, start, resolution)
    rest = rest_samples(scn, n_rest)
    centres = policy.cell_centres().reshape(-1, 2)
    starts = initial_conditions(scn, scn.montecarlo.n_line_search, scn.seeds.line_search)

    def objective(p: RasterPolicy) -> float:
        return float(rollout(scn, p, starts).cost.mean())

    def mig_of(p: RasterPolicy, positions: np.ndarray = centres) -> np.ndarray:
        """d at ``positions`` (n, 2): the mean over the rest samples."""
        d = mode_insertion_gradient(scn, _states_at(positions, rest), nominal=p)
        d = d.reshape(len(positions), len(rest), -1)
        return d[:, 0] if len(rest) == 1 else d.mean(axis=1)

    params = {"resolution": list(policy.shape), "eps_h": eps_h, "eps_j": eps_j,
              "gamma0": gamma0, "growth": growth, "gamma_max": gamma_max,
              "max_iter": max_iter, "n_line_search": scn.montecarlo.n_line_search,
              "seed_line_search": scn.seeds.line_search, "n_eval": reference.n,
              "seed_eval": reference.seed, "reference": reference.controller}
    if not scn.cell_model.paper_designs:  # the paper's cell: at rest, as the paper
        params["n_rest"] = len(rest)

    J = objective(policy)
    d = mig_of(policy)
    ev = evaluate(scn, policy, name="k=0", reference=reference)
    iterates = [_iterate(0, None, policy, J, ev, 0, d.reshape(*policy.shape, -1))]
    h = iterates[0].entropy_nats
    say(f"k=0 start: J={J:.2f} h={h:.4f} nats nodes={iterates[0].nodes} "
        f"KL={iterates[0].kl_nats:.3f}")
    stop = StopReason.MAX_ITER
    rejected = None
    flat = policy.modes.ravel()
    for k in range(1, max_iter + 1):
        found = None
        gamma = gamma0
        last_switch: np.ndarray | None = None
        # every cell with descent has switched at the latest when γ > 1/min|d_min|
        dmin = d.min(axis=1)
        g_all = 1.0 / -dmin[dmin < 0].max() if (dmin < 0).any() else np.inf
        while gamma <= gamma_max:
            new = switch_cells(flat, d, gamma)
            changed = new != flat
            if last_switch is None or not np.array_equal(changed, last_switch):
                last_switch = changed
                if changed.any():
                    cand = RasterPolicy(new.reshape(policy.shape), policy.bounds)
                    cand_J = objective(cand)
                    say(f"k={k} try gamma={gamma:.4g}: {int(changed.sum())} cells switch, "
                        f"J={cand_J:.2f} (need <= {J - eps_j:.2f})")
                    if cand_J <= J - eps_j:
                        found = (gamma, cand, cand_J, int(changed.sum()))
                        break
            if gamma > g_all:  # larger steps give the same candidate
                break
            gamma *= growth
        if found is None:
            stop = StopReason.NO_DECREASE
            say(f"k={k}: {stop.value}")
            break
        gamma, cand, cand_J, n_sw = found
        ev = evaluate(scn, cand, name=f"k={k}", reference=reference)
        it = _iterate(k, float(gamma), cand, cand_J, ev, n_sw, None)
        if not it.entropy_nats < h + eps_h:
            rejected = it
            stop = StopReason.COMPLEXITY
            say(f"k={k} rejected: h={it.entropy_nats:.4f} >= {h:.4f} + {eps_h}; "
                f"{stop.value}")
            break
        d_new = mig_of(cand)
        it = replace(it, mig=d_new.reshape(*cand.shape, -1))
        iterates.append(it)
        say(f"k={k} accepted gamma={gamma:.4g}: J={cand_J:.2f} h={it.entropy_nats:.4f} nats "
            f"nodes={it.nodes} KL={it.kl_nats:.3f} final distance={it.mean_final_distance:.3f}")
        policy, J, h, d, flat = cand, cand_J, it.entropy_nats, d_new, cand.modes.ravel()
    else:
        say(f"{stop.value} ({max_iter})")

    g1 = iterates[1].gamma if len(iterates) > 1 else (
        rejected.gamma if rejected is not None else None)
    start_policy = iterates[0].policy
    profile = _line_profile(scn, start_policy, lambda s: mig_of(start_policy, s), g1, gamma0,
                            gamma_max)
    return ActuationFirstResult(iterates=tuple(iterates), stop_reason=stop, parameters=params,
                                profile=profile, rejected=rejected)


# -- on-disk cache --------------------------------------------------------------------------

_MEMO: dict[str, ActuationFirstResult] = {}


def _cache_key(scn: Scenario, kwargs: dict) -> str:
    import inspect

    sig = inspect.signature(actuation_first)
    bound = sig.bind_partial(scn, **kwargs)
    bound.apply_defaults()
    spec = {k: v for k, v in bound.arguments.items() if k not in ("scn", "start", "progress")}
    # keyed by the samples used: the point cell at rest uses one whatever K
    spec["n_rest"] = len(rest_samples(scn, spec["n_rest"])) if spec["n_rest"] >= 1 else 0
    if not isinstance(spec["reference"], str):
        raise TypeError("the cache keys reference controllers by name")
    start = bound.arguments["start"]
    if "resolution" in spec and spec["resolution"] is not None:
        spec["resolution"] = list(spec["resolution"])
    if start is not None:
        if not isinstance(start, RasterPolicy):
            raise TypeError("the cache keys raster start policies only")
        spec["start"] = hashlib.sha256(start.modes.tobytes() + start.bounds.tobytes()
                                       + str(start.shape).encode()).hexdigest()[:16]
    blob = json.dumps({"v": ALGORITHM_VERSION, **spec}, sort_keys=True, default=str)
    return f"{scn.fingerprint}-{hashlib.sha256(blob.encode()).hexdigest()[:16]}"


def _cache_path(key: str) -> Path:
    return cache_dir() / f"actuation-first-{key}.npz"


def _save(path: Path, result: ActuationFirstResult) -> None:
    from ..io import atomic_path

    its = result.iterates + ((result.rejected,) if result.rejected is not None else ())
    meta = {"stop_reason": result.stop_reason.name, "parameters": result.parameters,
            "has_rejected": result.rejected is not None,
            "iterates": [it.to_dict(detail=True) for it in its],
            "bounds": result.final.bounds.tolist()}
    arrays = {"modes": np.stack([it.policy.modes for it in its]),
              "mig": np.stack([it.mig for it in result.iterates])}
    p = result.profile
    if p is not None:
        meta["profile"] = {"axis": p.axis, "gammas": list(p.gammas)}
        arrays |= {"p_positions": p.positions, "p_coordinate": p.coordinate, "p_mig": p.mig,
                   "p_modes": p.modes}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, meta=json.dumps(meta), **arrays)


def _load(path: Path) -> ActuationFirstResult:
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        modes, mig = data["modes"], data["mig"]
        bounds = np.asarray(meta["bounds"])
        its = []
        for j, row in enumerate(meta["iterates"]):
            its.append(Iterate(
                k=row["k"], gamma=row["gamma"], policy=RasterPolicy(modes[j], bounds),
                mean_cost=row["mean_cost"], entropy_nats=row["entropy_nats"],
                kl_nats=row["kl_nats"], mean_final_distance=row["mean_final_distance"],
                nodes=row["nodes"], edges=row["edges"], eval_cost=row["eval_cost"],
                switched=row["switched"], mig=mig[j] if j < len(mig) else None))
        profile = None
        if "profile" in meta:
            profile = MigProfile(positions=data["p_positions"], coordinate=data["p_coordinate"],
                                 axis=meta["profile"]["axis"], mig=data["p_mig"],
                                 modes=data["p_modes"],
                                 gammas=tuple(meta["profile"]["gammas"]))
    rejected = its.pop() if meta["has_rejected"] else None
    return ActuationFirstResult(iterates=tuple(its), stop_reason=StopReason[meta["stop_reason"]],
                                parameters=meta["parameters"], profile=profile,
                                rejected=rejected)


def store_cached(scn: Scenario, result: ActuationFirstResult, **kwargs) -> None:
    """Remember ``result`` as the Algorithm 1 run of ``scn`` with these keyword arguments."""
    key = _cache_key(scn, kwargs)
    _MEMO[key] = result
    try:
        _save(_cache_path(key), result)
    except OSError:
        pass  # a read-only cache only costs time


def actuation_first_cached(scn: Scenario, *, use_disk: bool = True,
                           **kwargs) -> ActuationFirstResult:
    """:func:`actuation_first` for ``scn`` and ``kwargs``, computed once and reused.

    Looks in memory, then in ``cache_dir()`` (keyed by ``scn.fingerprint``, the parameters
    and the algorithm version), and computes (then stores) on a miss. A result loaded from
    disk holds policies, MIGs and numbers but no trajectories (``has_trajectories``).
    """
    key = _cache_key(scn, kwargs)
    if key in _MEMO:
        return _MEMO[key]
    path = _cache_path(key)
    if use_disk and path.is_file():
        try:
            result = _load(path)
        except (OSError, KeyError, ValueError, IndexError, zipfile.BadZipFile):
            result = None
        if result is not None:
            _MEMO[key] = result
            return result
    result = actuation_first(scn, **kwargs)
    _MEMO[key] = result
    if use_disk:
        try:
            _save(path, result)
        except OSError:
            pass
    return result
