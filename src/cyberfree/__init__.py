"""cyberfree: algorithmic design of embodied intelligence for robots without a processor.

A reproduction and extension of Pervan & Murphey, "Algorithmic Design for Embodied
Intelligence in Synthetic Cells" (IEEE T-ASE 2020). The layers, bottom up:

- :mod:`~cyberfree.scenario` — the environment as validated data (``load_scenario``);
- :mod:`~cyberfree.sensors` — chemical comparators, their regions;
- :mod:`~cyberfree.policies`, :mod:`~cyberfree.controllers` — what the cell does; ideal MPC;
- :mod:`~cyberfree.simulate` — compiled batched rollouts (``rollout``);
- :mod:`~cyberfree.metrics` — graph entropy, K-L divergence, ``evaluate``;
- :mod:`~cyberfree.figures`, :mod:`~cyberfree.reproduce` — pictures and the paper pipeline.
"""

from .api import controller_policy, evaluate_controller, simulate_one
from .controllers import MPC, ContinuousMPC, mode_insertion_gradient
from .describe import ScenarioFacts, check_scenario, scenario_facts
from .memory import MemoryLimitError
from .metrics import (
    Evaluation,
    GraphEntropy,
    Reference,
    evaluate,
    graph_entropy,
    ideal_reference,
    kl_divergence,
    transition_entropy,
)
from .policies import (
    ContinuousRegionPolicy,
    FixedMode,
    MemoryPolicy,
    Plan,
    Policy,
    RasterPolicy,
    RegionPolicy,
    load_policy,
)
from .scenario import Scenario, ScenarioError, load_scenario, paper_scenario
from .sensors import (
    Comparator,
    RegionMap,
    SensorError,
    comparator_library,
    count_regions,
    distinct_comparators,
    equivalence_classes,
    parse_sensors,
    region_codes,
    region_map,
    sensed_regions,
)
from .simulate import RolloutResult, initial_conditions, rollout

__version__ = "0.1.0"

# Heavier layers (synthesis, hardware, figures, the pipeline) load on first use, so that
# `import cyberfree` and every CLI command stay quick to start.
_LAZY = {
    "actuation_first": "cyberfree.synthesis.line_search",
    "chattering_policy": "cyberfree.synthesis.chattering",
    "project": "cyberfree.synthesis.projection",
    "continuous_region_policy": "cyberfree.synthesis.sensing_first",
    "sensing_first": "cyberfree.stages.sensing_first",
    "project_design": "cyberfree.stages.sensors",
    "table_design": "cyberfree.stages.sensors",
    "learn_design": "cyberfree.stages.learn",
    "run_reproduction": "cyberfree.reproduce",
    "run_bench": "cyberfree.bench",
    "explore_designs": "cyberfree.explore.sweep",
    "design_space": "cyberfree.explore.space",
    "export_stored": "cyberfree.explore.export",
    "with_noise": "cyberfree.noise",
    "load_design_file": "cyberfree.robust",
    "built_policy": "cyberfree.robust",
    "score_policy": "cyberfree.robust",
    "robustness_curve": "cyberfree.robust",
    "failure_scores": "cyberfree.robust",
    "optimise_design": "cyberfree.explore.tables",
    "compare_stores": "cyberfree.explore.compare",
    "optimise_table": "cyberfree.synthesis.optimise",
    "table_front": "cyberfree.synthesis.optimise",
    "table_objective": "cyberfree.synthesis.optimise",
}
#: public names that differ from the name in their module
_ALIASES = {"explore_designs": "explore"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), _ALIASES.get(name, name))
    raise AttributeError(f"module 'cyberfree' has no attribute {name!r}")

__all__ = [
    "actuation_first", "chattering_policy", "continuous_region_policy", "design_space",
    "explore_designs", "export_stored", "project", "with_noise", "load_design_file",
    "built_policy", "score_policy", "robustness_curve", "failure_scores",
    "learn_design", "optimise_design", "compare_stores", "optimise_table", "table_front",
    "table_objective", "project_design", "table_design", "run_bench", "run_reproduction",
    "sensing_first",
    "MPC", "Comparator", "ContinuousMPC", "ContinuousRegionPolicy", "Evaluation", "FixedMode",
    "MemoryPolicy",
    "GraphEntropy", "MemoryLimitError", "Plan", "Policy", "RasterPolicy", "Reference", "RegionMap",
    "RegionPolicy", "RolloutResult", "Scenario", "ScenarioError", "ScenarioFacts",
    "SensorError", "check_scenario", "comparator_library", "controller_policy", "count_regions",
    "distinct_comparators", "equivalence_classes", "evaluate", "evaluate_controller",
    "graph_entropy", "ideal_reference", "initial_conditions", "kl_divergence", "load_policy",
    "load_scenario", "mode_insertion_gradient", "paper_scenario", "parse_sensors",
    "region_codes", "region_map", "rollout", "sensed_regions", "scenario_facts", "simulate_one",
    "transition_entropy",
]
