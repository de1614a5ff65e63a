"""How many demonstrations Phase 1 needs on classic fickle Taxi.

For each count N and each of several seeds, record N optimal demonstrations (reachable starts,
as `palm demos taxi-classic-fickle --starts reachable --seed S` does), learn the task graph,
and check whether it has HT's structure (a networkx isomorphism that ignores subtask names)
and whether its recursive optimum equals HT's.  Prints one row per N.

    python benchmarks/study_demonstration_count.py [--seeds 10]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import networkx as nx
import numpy as np

from palm_framework.analysis.optimal import GroundModel, recursive_optimum
from palm_framework.discovery import learn_task_graph, record_optimal, to_hierarchy
from palm_framework.experiments.config import load_experiment
from palm_framework.hierarchy.graph import subtask_graph
from palm_framework.hierarchy.loader import check_hierarchy, load_hierarchy
from palm_framework.hierarchy.schema import HierarchySpec
from palm_framework.plugins import load_plugins

ROOT = Path(__file__).resolve().parent.parent
COUNTS = (1, 2, 3, 5, 10, 20)


def labelled(graph: nx.DiGraph) -> nx.DiGraph:
    for node, data in graph.nodes(data=True):
        data["label"] = node if data["primitive"] else "subtask"
    return graph


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    registry = load_plugins(only=["taxi", "hierarchies", "value_iteration", "rmax"])
    experiment = load_experiment("taxi-classic-fickle", registry)
    options = experiment.options.model_dump()
    spec = HierarchySpec.model_validate_json(
        (ROOT / "hierarchies" / "taxi-hiergen.json").read_text()
    )
    ht = labelled(subtask_graph(spec))
    task = experiment.domain.sample_task(experiment.options, np.random.default_rng(0))
    ground = GroundModel(task)
    ht_optimum = recursive_optimum(load_hierarchy("taxi-hiergen", registry), task, ground)
    print(f"HT's recursive optimum on trial 0's task: {ht_optimum:.4f}")
    print(f"{'N':>3}  {'HT structure':>12}  {'HT optimum':>10}  other outcomes (subtasks: count)")
    for n in COUNTS:
        same, optimal, other = 0, 0, Counter()
        for seed in range(args.seeds):
            demos = record_optimal(experiment, n, seed, starts="reachable")
            graph = learn_task_graph(demos, experiment.domain, options=options).task_graph
            match = nx.is_isomorphic(
                labelled(graph.to_networkx()), ht, node_match=lambda a, b: a["label"] == b["label"]
            )
            same += match
            data = json.loads(json.dumps(to_hierarchy(graph, experiment.domain)))
            hierarchy = check_hierarchy(data, f"N={n} seed={seed}", registry)
            value = recursive_optimum(hierarchy, task, ground)
            optimal += abs(value - ht_optimum) < 1e-9
            if not match:
                other[len(graph.nodes)] += 1
        rest = ", ".join(f"{k}: {v}" for k, v in sorted(other.items())) or "-"
        print(f"{n:>3}  {same:>7}/{args.seeds:<4}  {optimal:>5}/{args.seeds:<4}  {rest}")


if __name__ == "__main__":
    main()
