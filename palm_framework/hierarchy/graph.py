"""The subtask graph: a networkx DAG from the root down to the primitives."""

from __future__ import annotations

import networkx as nx

from palm_framework.errors import Problem
from palm_framework.hierarchy.schema import HierarchySpec


def subtask_graph(spec: HierarchySpec) -> nx.DiGraph:
    """Edges parent -> child over the subtasks of ``spec`` (primitives included as leaves)."""
    graph = nx.DiGraph()
    for name, sub in spec.subtasks.items():
        graph.add_node(name, primitive=False)
        for child in sub.children:
            if child.task not in spec.subtasks:
                graph.add_node(child.task, primitive=True)
            graph.add_edge(name, child.task)
    return graph


def check_graph(spec: HierarchySpec, file: str, problems: list[Problem]) -> list[str]:
    """Report cycles and unused subtasks; return subtasks children-first when acyclic."""
    graph = subtask_graph(spec)
    subtasks = [n for n in graph if not graph.nodes[n]["primitive"]]
    cycles = list(nx.simple_cycles(graph.subgraph(subtasks)))
    for cycle in cycles:
        shown = " -> ".join([*cycle, cycle[0]])
        problems.append(
            Problem(
                file,
                f"subtasks.{cycle[0]}.children",
                f"the subtask graph has a cycle: {shown}",
                shown,
            )
        )
    if spec.root in graph:
        unused = sorted(set(subtasks) - {spec.root} - nx.descendants(graph, spec.root))
        for name in unused:
            problems.append(
                Problem(
                    file,
                    f"subtasks.{name}",
                    f"subtask {name!r} is not reachable from the root {spec.root!r}",
                    name,
                )
            )
    if cycles:
        return []
    return list(reversed(list(nx.topological_sort(graph.subgraph(subtasks)))))
