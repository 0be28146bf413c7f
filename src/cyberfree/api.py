"""Python doors of the CLI commands: what each command computes, callable from a notebook."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .controllers import MPC, ContinuousMPC
from .metrics import evaluate, ideal_evaluation, ideal_reference
from .noise import noise_of
from .policies import FixedMode, Policy
from .scenario import Scenario
from .simulate import rollout

__all__ = ["simulate_one", "controller_policy", "evaluate_controller"]


def controller_policy(name: str) -> Policy:
    """The policy behind a controller name of the CLI."""
    policies = {"zero": FixedMode(0), "mpc": MPC(), "mpc-mig": MPC("mig"),
                "mpc-continuous": ContinuousMPC()}
    if name not in policies:
        raise ValueError(f"controller must be one of {', '.join(policies)}; got {name!r}")
    return policies[name]


def simulate_one(scn: Scenario, start: np.ndarray, *, mode: int | None = None,
                 controller: str | None = None, steps: int | None = None) -> dict:
    """One trajectory as plain lists: positions and the cell's other coordinates (K+1 rows;
    ``velocities`` for the paper's cell), the state names, modes and cost J.

    ``modes`` are the applied actuators, one per step; for the continuous MPC they index its
    candidate list (0 = σ0, 1..n = library sources, then the lattice).
    """
    policy = FixedMode(mode) if mode is not None else controller_policy(controller or "mpc")
    res = rollout(scn, policy, np.asarray(start, dtype=float)[None, :], steps=steps, record=True)
    states = res.states[0]
    names = scn.cell_model.state_names
    out = {"positions": states[:, :2].tolist()}
    if names == ("x", "y", "vx", "vy"):  # the paper's cell: the keys it always had
        out["velocities"] = states[:, 2:].tolist()
    else:
        out.update(rest=states[:, 2:].tolist(), state_names=list(names))
    return {**out, "modes": res.actuators[0].astype(int).tolist(), "cost": float(res.cost[0])}


def evaluate_controller(scn: Scenario, controller: str, *, n: int | None = None,
                        seed: int | None = None, out: Path | None = None) -> dict:
    """Evaluate an ideal or null controller (docs/method.md §5.3); KL against its ideal reference.

    The zero policy and the discrete MPC are compared with the discrete MPC, the
    continuous MPC with itself (so the ideal's KL to itself is 0).
    """
    from .robust import noise_notes

    policy = controller_policy(controller)
    ref_name = "mpc-continuous" if controller == "mpc-continuous" else "mpc"
    if controller == ref_name:
        ev = ideal_evaluation(scn, controller, n=n, seed=seed)
    else:
        ref = ideal_reference(scn, ref_name, n=n, seed=seed)
        ev = evaluate(scn, policy, name=controller, reference=ref, n=n, seed=seed)
    summary = {"controller": controller, "n": ev.n, "mean_cost": ev.mean_cost,
               "mean_final_distance": ev.mean_final_distance, "kl_nats": ev.kl_nats,
               "entropy_nats": ev.entropy_nats}
    noise = noise_of(scn)
    if not noise.quiet:  # a quiet scenario prints what it always printed
        summary["noise"] = noise.to_dict()
        summary["notes"] = noise_notes(scn, ideal=True)
    if out is not None:
        from .figures import plot_trajectories, save_figure
        from .io import write_json

        write_json(Path(out) / "evaluation.json", summary)
        save_figure(plot_trajectories(scn, ev.states, title=f"{controller}: trajectories"),
                    Path(out) / f"trajectories_{controller}")
    return summary
