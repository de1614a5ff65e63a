"""A text view of a hierarchy grounded on a task: what ``palm show`` prints."""

from __future__ import annotations

from palm_framework.hierarchy.grounding import ChildOption, GroundedSubtask, Grounder
from palm_framework.hierarchy.loader import Hierarchy
from palm_framework.protocols import Task


def describe_grounded(hierarchy: Hierarchy, task: Task) -> str:
    """Every subtask grounding reachable from the root, with its abstraction and children.

    Children whose arguments depend on the state (e.g. a passenger's goal cell) are shown
    with their argument expressions, since their grounding is made when they are offered.
    """
    grounder = Grounder(hierarchy, task)
    lines = [f"hierarchy {hierarchy.name!r} ({hierarchy.source}) on a {task.domain} task"]
    seen: set[str] = set()
    pending = [grounder.root]
    while pending:
        node = pending.pop(0)
        if node.label in seen:
            continue
        seen.add(node.label)
        lines.extend(_describe_node(node))
        for option in node.options:
            if option.fixed is not None and option.fixed.subtask is not None:
                pending.append(option.fixed.subtask)
    return "\n".join(lines)


def _describe_node(node: GroundedSubtask) -> list[str]:
    spec = node.spec
    model = node.model_key[0] + (
        f"({', '.join(map(str, node.model_key[1]))})" if node.model_key[1] else ""
    )
    shared = (
        f", shared across {', '.join(sorted(spec.share_model_across))}"
        if spec.share_model_across
        else ""
    )
    lines = [
        "",
        f"{node.label}   [model {model}{shared}; planner {spec.planner.name}, "
        f"learner {spec.learner.name}, gamma {spec.gamma}]",
    ]
    if spec.features is None:
        lines.append("  state: the whole ground state")
    else:
        lines.append("  state: " + "; ".join(f"{n} = {e.text}" for n, e in spec.features))
    lines.append(f"  goal: {spec.goal.text if spec.goal else '(the task goal)'}")
    if spec.failure is not None:
        lines.append(f"  failure: {spec.failure.text}")
    lines.append("  children:")
    lines.extend(f"    {_describe_option(o)}" for o in node.options)
    return lines


def _describe_option(option: ChildOption) -> str:
    loops = ", ".join(f"{v}={option.env[v]}" for v, *_ in option.spec.loops)
    if option.fixed is not None:
        text = option.fixed.label
    else:
        args = ", ".join(f"{p}={e.text}" for p, e in option.spec.args)
        text = f"{option.spec.task}({args})  [arguments read from the state]"
    when = f"  when {option.spec.when.text}" if option.spec.when is not None else ""
    where = f"  (for {loops})" if loops else ""
    return f"{text}{when}{where}"
