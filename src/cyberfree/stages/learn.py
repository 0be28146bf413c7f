"""Stage: a learned design (docs/rl.md) — a table learned on the vector environment
(:func:`cyberfree.synthesis.learning.learn_table`), scored and built as every design is
(:func:`cyberfree.stages.sensors.table_design`): the same design files as
``design project-sensors``, with ``learning.json`` in place of ``projection.json``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..metrics import ideal_reference
from ..scenario import Scenario
from ..sensors import NAMED_DESIGNS, Comparator, parse_sensors
from ..synthesis.learning import LEARN_LANES, learn_table
from .sensors import SensorDesign, table_design

__all__ = ["learn_design"]


def learn_design(scn: Scenario, sensors: str | Sequence[str | Comparator],
                 actuators: str | Sequence[int | str] | None = None, *, memory_bits: int = 0,
                 episodes: int = 2000, seed: int = 0, lanes: int = LEARN_LANES,
                 out: str | Path | None = None, name: str | None = None,
                 eval_reference: str | None = "mpc", figures: bool = True,
                 bench: bool = True) -> SensorDesign:
    """Learn a table of ``sensors`` × the modes of ``actuators`` (tabular Q-learning over
    ``episodes`` episodes, seeded by ``seed``), evaluate it against the ideal
    ``eval_reference`` and build its hardware; with ``out``, write the design files there
    (``design.json`` last)."""
    chosen = parse_sensors(sensors if isinstance(sensors, str) else list(sensors), scn)
    if name is None:
        key = sensors.strip().lower() if isinstance(sensors, str) else ""
        name = key if key in NAMED_DESIGNS else ",".join(s.name for s in chosen)
    res = learn_table(scn, chosen, actuators, memory_bits=memory_bits, episodes=episodes,
                      seed=seed, lanes=lanes)
    ref = ideal_reference(scn, eval_reference) if eval_reference else None
    return table_design(scn, res, res.table, name=name, design_table="learned", reference=ref,
                        reference_label="learned (tabular Q-learning)", out=out,
                        figures=figures, bench=bench)
