"""Phase 2: a task graph becomes a hierarchy of L-AMDPs (the paper's procedure).

In reverse topological order of the graph, every primitive stays a primitive child and every
node becomes one lifted subtask, the root last:

- goal and failure: the node's own (the root's may be absent: the task's own goal);
- pseudo-rewards in the goal-fail shape: the file's defaults, +10 at the goal, -10 at a
  failure, 0 a step;
- parameters: the node's;
- the state abstraction: every dynamic variable read by the goal, the failure and the
  parameters, then the node's relevant variables, each once;
- children: the calls of the node, with their bindings, loops and conditions;
- gamma: the ground task's, as the graph records it.

The output is an ordinary hierarchy file: it carries ``$schema``, validates, and every setting
a person would add (a planner, a learner, ``share_model_across``) can be added by hand.
"""

from __future__ import annotations

import ast
import os
import re
from pathlib import Path
from typing import Any

import networkx as nx

from palm_framework.discovery.task_graph import Call, Node, TaskGraph
from palm_framework.protocols import Domain

#: The repository's published schema, for the ``$schema`` of a written file.
SCHEMA_FILE = Path(__file__).resolve().parent.parent.parent / "docs" / "hierarchy.schema.json"

DEFAULTS: dict[str, Any] = {
    "planner": {"name": "value_iteration"},
    "learner": {"name": "rmax", "params": {"m": 5}},
    "pseudo_rewards": {"goal": 10, "failure": -10, "step": 0},
}


def to_hierarchy(graph: TaskGraph, domain: Domain, out: Path | None = None) -> dict[str, Any]:
    """The hierarchy JSON of ``graph`` (``out``: where it will be written, for ``$schema``)."""
    sorted_nodes = reversed(list(nx.topological_sort(graph.to_networkx())))
    order = [n for n in sorted_nodes if n in graph.nodes]
    subtasks: dict[str, Any] = {}
    for name in order:
        subtasks[name] = _subtask(graph.nodes[name], domain, is_root=name == graph.root)
    # the file lists the root first, then the others top-down, as people write them
    listed = {graph.root: subtasks[graph.root]}
    for name in reversed(order):
        listed.setdefault(name, subtasks[name])
    return {
        "$schema": _schema_reference(out),
        "name": graph.name,
        "description": graph.description or f"Converted from the task graph {graph.name}.",
        "domain": graph.domain,
        "root": graph.root,
        "defaults": {**DEFAULTS, "gamma": graph.gamma},
        "subtasks": listed,
    }


def _schema_reference(out: Path | None) -> str:
    """The published schema relative to the written file (``palm schema`` prints it where
    the repository's copy is not at hand)."""
    if out is not None and SCHEMA_FILE.exists():
        try:
            return Path(os.path.relpath(SCHEMA_FILE, out.resolve().parent)).as_posix()
        except ValueError:  # another drive
            pass
    return "hierarchy.schema.json"


def _subtask(node: Node, domain: Domain, is_root: bool) -> dict[str, Any]:
    entry: dict[str, Any] = {}
    if node.description:
        entry["description"] = node.description
    if node.params:
        entry["params"] = dict(node.params)
    if node.goal is not None:
        entry["goal"] = node.goal
    if node.failure is not None:
        entry["failure"] = node.failure
    entry["state"] = abstraction(node, domain)
    entry["children"] = [_child(c) for c in node.children]
    return entry


def _child(call: Call) -> dict[str, Any]:
    out: dict[str, Any] = {"task": call.task}
    if call.loops:
        out["for"] = dict(call.loops)
    if call.args:
        out["args"] = dict(call.args)
    if call.when:
        out["when"] = call.when
    return out


def abstraction(node: Node, domain: Domain) -> dict[str, str]:
    """Feature name -> expression: the dynamic variables the goal and failure read (of the
    parameters' objects, the singletons, or every object of a quantified class), then the
    relevant ones, each once."""
    texts: list[str] = []
    class_wide: dict[str, list[str]] = {}
    for text in (node.goal, node.failure):
        if text:
            found, wide = dynamic_references(text, node.params, domain)
            texts += found
            for cls, attrs in wide.items():
                class_wide.setdefault(cls, [])
                class_wide[cls] += [a for a in attrs if a not in class_wide[cls]]
    features: dict[str, str] = {}
    used: set[str] = set()
    for text in [*texts, *_class_wide_texts(class_wide, node), *node.relevant]:
        if text in features.values():
            continue
        features[_feature_name(node.names.get(text, text), used)] = text
    return features


def _class_wide_texts(class_wide: dict[str, list[str]], node: Node) -> list[str]:
    out = []
    for cls, attrs in class_wide.items():
        if any(r.endswith(f" in {cls}]") for r in node.relevant):
            continue  # the relevant variables already list this class
        var = "o" if "o" not in node.params else "o_"
        fields = ", ".join(f"{var}.{a}" for a in attrs)
        out.append(f"[({fields}{',' if len(attrs) == 1 else ''}) for {var} in {cls}]")
    return out


def _feature_name(text: str, used: set[str]) -> str:
    if text.startswith("[") and " in " in text:
        base = text.rsplit(" in ", 1)[1].rstrip("]").strip() + "s"
    else:
        base = re.sub(r"_+", "_", "".join(c if c.isalnum() else "_" for c in text)).strip("_")
        base = base[:32].rstrip("_") or "feature"
    name, n = base, 1
    while name in used:
        n += 1
        name = f"{base}_{n}"
    used.add(name)
    return name


def dynamic_references(
    text: str, params: dict[str, str], domain: Domain
) -> tuple[list[str], dict[str, list[str]]]:
    """The dynamic variables an expression reads: ``p.x`` and ``taxi.x`` as texts, and for
    variables bound by a comprehension over a class, that class's attributes."""
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError:
        return [], {}
    bound: dict[str, str] = {}
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.comprehension)
            and isinstance(node.target, ast.Name)
            and isinstance(node.iter, ast.Name)
        ):
            bound[node.target.id] = node.iter.id
    found: list[str] = []
    wide: dict[str, list[str]] = {}
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute) or not isinstance(node.value, ast.Name):
            continue
        name, attr = node.value.id, node.attr
        if name in bound:
            cls = bound[name]
            if _is_dynamic(domain, cls, attr) and attr not in wide.setdefault(cls, []):
                wide[cls].append(attr)
        elif name in params:
            if _is_dynamic(domain, params[name], attr):
                found.append(f"{name}.{attr}")
        elif _is_dynamic(domain, name, attr):
            found.append(f"{name}.{attr}")
    return list(dict.fromkeys(found)), wide


def _is_dynamic(domain: Domain, cls: str, attr: str) -> bool:
    spec = domain.classes.get(cls)
    return spec is not None and not spec.static and attr in spec.attributes
