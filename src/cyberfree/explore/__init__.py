"""The design-space layer: every design of a cell scored, stored, ranked (docs/explore.md).

``explore`` runs the exhaustive sweep; ``design_space`` says which designs exist;
``Store`` reads a sweep's ``designs.sqlite``; ``export_design`` writes any stored design's
hardware.
"""

from .front import OBJECTIVES, Front, pareto_front
from .space import DesignSpace, design_space
from .store import Store
from .sweep import ExploreResult, explore

__all__ = ["OBJECTIVES", "DesignSpace", "ExploreResult", "Front", "Store", "design_space",
           "explore", "pareto_front"]
