"""PALM's Phases 1 and 2: learn a hierarchy from demonstrations, and turn task graphs into
hierarchies of L-AMDPs (see docs/hierarchy-learning.md and docs/demonstrations.md).

The steps, each usable alone::

    demos = read_demonstrations("taxi.jsonl", registry=registry)      # or record_optimal(...)
    result = learn_task_graph(demos, domain)                          # Phase 1
    print(result.task_graph.describe())
    hierarchy_json = to_hierarchy(result.task_graph, domain)          # Phase 2
"""

from palm_framework.discovery.demos import (
    Demonstration,
    DemonstrationSet,
    read_demonstrations,
    write_demonstrations,
)
from palm_framework.discovery.learn import (
    LearningSettings,
    Phase1Result,
    learn_hierarchy,
    learn_task_graph,
)
from palm_framework.discovery.phase2 import to_hierarchy
from palm_framework.discovery.recording import record_agent, record_optimal
from palm_framework.discovery.task_graph import TaskGraph, read_task_graph

__all__ = [
    "Demonstration",
    "DemonstrationSet",
    "LearningSettings",
    "Phase1Result",
    "TaskGraph",
    "learn_hierarchy",
    "learn_task_graph",
    "read_demonstrations",
    "read_task_graph",
    "record_agent",
    "record_optimal",
    "to_hierarchy",
    "write_demonstrations",
]
