"""The Janus swimmer's trajectories under σ0, always running, the heading-aware MPC and the
best sensed design found by ``cyberfree explore`` (README: "Another body").

Run: ``python examples/janus_trajectories.py [OUT.png]`` (default docs/images/).
"""

import sys
from pathlib import Path

import matplotlib.pyplot as plt

from cyberfree import MPC, FixedMode, RasterPolicy, RegionPolicy, load_scenario, parse_sensors
from cyberfree.figures.common import plot_trajectories
from cyberfree.simulate import initial_conditions, rollout
from cyberfree.stages.sensors import project_design

#: the best design of the sweep over ten comparators (with propulsion and torque), built as
#: ``cyberfree design project-sensors --sensors 1/2,1/3,1/5,3/6 --scenario janus`` builds it
BEST_SENSORS = "1/2,1/3,1/5,3/6"


def main(out: Path) -> dict[str, float]:
    """Draw the four panels into ``out``; returns each panel's mean cost J."""
    scn = load_scenario("janus")
    sensors = parse_sensors(BEST_SENSORS, scn)
    # Alg. 2 of Algorithm 1's policy, which is σ0 on this cell (docs/models.md §4)
    design = project_design(scn, BEST_SENSORS, RasterPolicy.null(scn))
    starts = initial_conditions(scn, 200, scn.seeds.eval)
    panels = [("σ0", FixedMode(0)), ("always run", FixedMode(1)),
              ("MPC (sees its heading)", MPC()),
              (f"{BEST_SENSORS}: 4 comparators", RegionPolicy(sensors, design.table))]
    fig, axes = plt.subplots(1, 4, figsize=(12, 4.4))
    costs = {}
    for ax, (name, policy) in zip(axes, panels, strict=True):
        res = rollout(scn, policy, starts, record=True)
        costs[name] = float(res.cost.mean())
        plot_trajectories(scn, res.states, ax=ax, title=f"{name}\nJ = {res.cost.mean():.0f}",
                          alpha=0.35)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(f"wrote {out}")
    return costs


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else
         Path(__file__).parent.parent / "docs" / "images" / "janus_trajectories.png")
