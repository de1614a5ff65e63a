"""Task graphs: what Phase 1 learns and Phase 2 turns into L-AMDPs.

A task graph is a MAXQ-style DAG.  Each node is a lifted subtask with parameters, a goal (and
optionally a failure) predicate, and the variables relevant to it; each edge a call of a child
(a node or a domain primitive) with argument bindings, optional loop variables and an optional
applicability condition.  Every predicate, binding and relevant variable is text in the
hierarchy language, so an expert can write a task graph by hand (``docs/hierarchy-learning.md``
documents the JSON format) and ``palm convert`` turns it into a hierarchy like a learned one.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

import networkx as nx
from pydantic import Field, ValidationError

from palm_framework.errors import Problem, ProblemsError, problems_from_validation
from palm_framework.util.strict import StrictModel
from palm_framework.util.suggest import suggest

FORMAT: Final = "palm-task-graph"
VERSION: Final = 1


# --------------------------------------------------------------------------- the file format


class CallSpec(StrictModel):
    """A node's call of a child: another node or a domain primitive."""

    task: str = Field(description="A node of this graph or a primitive of the domain.")
    args: dict[str, str | int | bool] = Field(
        default_factory=dict, description="Child parameter -> expression in the caller's scope."
    )
    for_: dict[str, str] = Field(
        default_factory=dict, alias="for", description="Loop variable -> object class."
    )
    when: str | None = Field(None, description="When the call is applicable (an expression).")


class NodeSpec(StrictModel):
    """A subtask of the task graph."""

    description: str = ""
    params: dict[str, str] = Field(
        default_factory=dict, description="Parameter -> object class, or int, bool, str."
    )
    goal: str | None = Field(None, description="Goal predicate; the root may omit it.")
    failure: str | None = Field(None, description="Failure predicate.")
    relevant: list[str] | dict[str, str] = Field(
        default_factory=list,
        description="Expressions of the variables the subtask's dynamics depend on, beyond "
        "those its goal and failure read: a list, or feature name -> expression to name "
        "the features of the state abstraction.",
    )
    children: list[CallSpec] = Field(min_length=1)


class TaskGraphSpec(StrictModel):
    """A task graph file."""

    format: Literal["palm-task-graph"] = FORMAT
    version: Literal[1] = VERSION
    name: str
    description: str = ""
    domain: str
    root: str = "root"
    gamma: float = Field(0.99, gt=0.0, le=1.0, description="The ground task's discount.")
    nodes: dict[str, NodeSpec] = Field(min_length=1)


# --------------------------------------------------------------------------- in memory


@dataclass
class Call:
    task: str
    args: dict[str, str] = field(default_factory=dict)
    loops: dict[str, str] = field(default_factory=dict)
    when: str | None = None


@dataclass
class Node:
    name: str
    params: dict[str, str] = field(default_factory=dict)
    goal: str | None = None
    failure: str | None = None
    relevant: list[str] = field(default_factory=list)
    children: list[Call] = field(default_factory=list)
    description: str = ""
    #: expression -> the feature name an expert gave it
    names: dict[str, str] = field(default_factory=dict)


@dataclass
class TaskGraph:
    """A task graph; ``nodes`` in the order they were found (the root first)."""

    name: str
    domain: str
    root: str
    nodes: dict[str, Node]
    gamma: float = 0.99
    description: str = ""

    def primitives(self) -> list[str]:
        seen: dict[str, None] = {}
        for node in self.nodes.values():
            for call in node.children:
                if call.task not in self.nodes:
                    seen.setdefault(call.task, None)
        return list(seen)

    def to_networkx(self) -> nx.DiGraph:
        """Nodes (``primitive`` False) and primitives (``primitive`` True, ``label`` their
        name), one edge per distinct parent-child pair."""
        graph: nx.DiGraph[str] = nx.DiGraph()
        for name in self.nodes:
            graph.add_node(name, primitive=False, label="subtask")
        for name, node in self.nodes.items():
            for call in node.children:
                if call.task not in self.nodes:
                    graph.add_node(call.task, primitive=True, label=call.task)
                graph.add_edge(name, call.task)
        return graph

    def describe(self) -> str:
        """The graph as text, top-down, each node once."""
        lines = [f"task graph {self.name} (domain {self.domain}, gamma {self.gamma:g})"]
        for name, node in self.nodes.items():
            params = ", ".join(f"{p}: {t}" for p, t in node.params.items())
            lines.append(f"{name}({params})")
            if node.goal:
                lines.append(f"    goal:     {node.goal}")
            if node.failure:
                lines.append(f"    failure:  {node.failure}")
            if node.relevant:
                lines.append(f"    relevant: {', '.join(node.relevant)}")
            for call in node.children:
                args = ", ".join(f"{k}={v}" for k, v in call.args.items())
                loops = "".join(f" for {v} in {c}" for v, c in call.loops.items())
                when = f" when {call.when}" if call.when else ""
                kind = "" if call.task in self.nodes else "  (primitive)"
                lines.append(f"    -> {call.task}({args}){loops}{when}{kind}")
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        nodes: dict[str, Any] = {}
        for name, node in self.nodes.items():
            entry: dict[str, Any] = {}
            if node.description:
                entry["description"] = node.description
            if node.params:
                entry["params"] = node.params
            if node.goal is not None:
                entry["goal"] = node.goal
            if node.failure is not None:
                entry["failure"] = node.failure
            if node.relevant and node.names:
                entry["relevant"] = {node.names.get(r, r): r for r in node.relevant}
            elif node.relevant:
                entry["relevant"] = node.relevant
            entry["children"] = [_call_json(c) for c in node.children]
            nodes[name] = entry
        return {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "description": self.description,
            "domain": self.domain,
            "root": self.root,
            "gamma": self.gamma,
            "nodes": nodes,
        }


def _call_json(call: Call) -> dict[str, Any]:
    out: dict[str, Any] = {"task": call.task}
    if call.loops:
        out["for"] = call.loops
    if call.args:
        out["args"] = call.args
    if call.when:
        out["when"] = call.when
    return out


def from_spec(spec: TaskGraphSpec) -> TaskGraph:
    nodes = {
        name: Node(
            name,
            dict(n.params),
            n.goal,
            n.failure,
            list(n.relevant.values()) if isinstance(n.relevant, dict) else list(n.relevant),
            [
                Call(c.task, {k: str(v) for k, v in c.args.items()}, dict(c.for_), c.when)
                for c in n.children
            ],
            n.description,
            {e: k for k, e in n.relevant.items()} if isinstance(n.relevant, dict) else {},
        )
        for name, n in spec.nodes.items()
    }
    return TaskGraph(spec.name, spec.domain, spec.root, nodes, spec.gamma, spec.description)


def read_task_graph(path: str | Path) -> tuple[TaskGraph, dict[str, Any]]:
    """Read and shape-check a task graph file; the raw JSON comes back for error paths."""
    from palm_framework.hierarchy.loader import read_json

    file = str(path)
    data = read_json(Path(path))
    if not isinstance(data, dict):
        raise ProblemsError([Problem(file, "", "a task graph file holds one JSON object")])
    if data.get("format") != FORMAT:
        raise ProblemsError(
            [Problem(file, "format", f'not a task graph file: expected "format": "{FORMAT}"')]
        )
    try:
        spec = TaskGraphSpec.model_validate(data)
    except ValidationError as err:
        raise ProblemsError(
            problems_from_validation(err, file, [], data=data, model=TaskGraphSpec)
        ) from None
    return from_spec(spec), data


def check_structure(graph: TaskGraph, primitives: Mapping[str, Any], file: str) -> None:
    """The checks the hierarchy loader cannot phrase in task-graph terms: the root exists,
    every child is a node or a primitive of the domain, and the graph has no cycle."""
    problems: list[Problem] = []
    if graph.root not in graph.nodes:
        problems.append(Problem(file, "root", f"no node named {graph.root!r}"))
    for name, node in graph.nodes.items():
        for i, call in enumerate(node.children):
            if call.task not in graph.nodes and call.task not in primitives:
                hint = suggest(call.task, [*graph.nodes, *primitives])
                problems.append(
                    Problem(
                        file,
                        f"nodes.{name}.children[{i}].task",
                        f"{call.task!r} is neither a node of this graph nor a primitive of "
                        f"domain {graph.domain!r}{hint}",
                    )
                )
    inner = graph.to_networkx().subgraph(graph.nodes)
    position = {name: i for i, name in enumerate(graph.nodes)}
    for found in nx.simple_cycles(inner):
        first = min(range(len(found)), key=lambda i: position[found[i]])
        cycle = found[first:] + found[:first]  # from the node the file lists first
        path = " -> ".join([*cycle, cycle[0]])
        problems.append(Problem(file, f"nodes.{cycle[0]}.children", f"cycle: {path}"))
        break
    if problems:
        raise ProblemsError(problems)


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    """Write atomically: a temporary file beside ``path``, renamed over it when complete."""
    tmp = path.with_name(f".{path.name}.partial")
    try:
        tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
