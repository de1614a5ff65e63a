"""The subtask graph: a networkx DAG from the root down to the primitives."""

from __future__ import annotations

import networkx as nx

from palm_framework.errors import Problem
from palm_framework.hierarchy.schema import HierarchySpec


def subtask_graph(spec: HierarchySpec) -> nx.DiGraph:
    """Edges parent -> child over the subtasks of ``spec`` (primitives included as leaves)."""
    graph: nx.DiGraph[str] = nx.DiGraph()
    for name in spec.subtasks:
        graph.add_node(name, primitive=False)
    for name, sub in spec.subtasks.items():
        for child in sub.children:
            if child.task not in spec.subtasks:
                graph.add_node(child.task, primitive=True)
            graph.add_edge(name, child.task)
    return graph


def check_graph(
    spec: HierarchySpec, file: str, problems: list[Problem], unreachable: bool = True
) -> list[str]:
    """Report cycles and (if ``unreachable``) unused subtasks; return subtasks
    children-first when acyclic.

    A cycle is reported once per strongly connected group of subtasks (so a tangle of many
    cycles is one problem, not exponentially many), at the child entry that closes it.
    """
    graph = subtask_graph(spec)
    subtasks = list(spec.subtasks)
    inner = graph.subgraph(subtasks)
    position = {name: i for i, name in enumerate(subtasks)}
    cyclic = False
    components = sorted(
        (sorted(c, key=position.__getitem__) for c in nx.strongly_connected_components(inner)),
        key=lambda c: position[c[0]],
    )
    for component in components:
        first = component[0]
        if len(component) == 1 and not inner.has_edge(first, first):
            continue
        cyclic = True
        edges = nx.find_cycle(inner.subgraph(component), source=first)
        cycle = [u for u, _ in edges]
        start, target = edges[0]
        index = next(i for i, c in enumerate(spec.subtasks[start].children) if c.task == target)
        shown = " -> ".join([*cycle, cycle[0]])
        problems.append(
            Problem(
                file,
                f"subtasks.{start}.children[{index}].task",
                f"the subtask graph has a cycle: {shown}; a subtask cannot be its own descendant",
                target,
            )
        )
    if unreachable and spec.root in spec.subtasks:
        used = nx.descendants(graph, spec.root) | {spec.root}
        unused = [n for n in subtasks if n not in used]
        for name in unused:
            problems.append(
                Problem(
                    file,
                    f"subtasks.{name}",
                    f"subtask {name!r} is never used: it is not reachable from the root "
                    f"{spec.root!r}",
                    name,
                )
            )
    if cyclic:
        return []
    return list(reversed(list(nx.topological_sort(inner))))
