"""What a saved model depends on, and how a subtask of another hierarchy differs from it.

A model's counts are only meaningful for the same abstraction, the same goal and failure
(which decide the terminal states and the pseudo-reward on the way in), the same
pseudo-rewards, the same parameters and the same kind of learner.  Those must match for a
model to load.  Its children may differ: a child that is gone takes its transitions with it,
and a new child simply starts unknown.
"""

from __future__ import annotations

from typing import Any

from palm_framework.hierarchy.loader import Hierarchy

#: the parts of a signature that must be equal for a model to load
MUST_MATCH = ("state", "goal", "failure", "params", "share_model_across", "pseudo_rewards")


def subtask_signature(hierarchy: Hierarchy, name: str) -> dict[str, Any]:
    """The signature of subtask ``name``: the text of what its model depends on."""
    spec = hierarchy.spec.subtasks[name]
    checked = hierarchy.subtasks[name]
    rewards = checked.rewards
    return {
        "state": spec.state if spec.state == "*" else dict(spec.state),
        "goal": spec.goal,
        "failure": spec.failure,
        "params": dict(spec.params),
        "share_model_across": sorted(spec.share_model_across),
        "pseudo_rewards": {
            "goal": rewards.goal,
            "failure": rewards.failure,
            "step": rewards.step,
        },
        "children": sorted({child.task for child in spec.children}),
        "learner": checked.learner.name,
        # only where it is not the default, so that older model files keep their signature
        **({"reward": checked.reward} if checked.reward != "pseudo" else {}),
    }


def differences(saved: dict[str, Any], current: dict[str, Any]) -> list[str]:
    """Human-readable reasons why a saved model cannot serve ``current``; empty if it can."""
    out: list[str] = []
    for part in MUST_MATCH:
        old, new = saved.get(part), current.get(part)
        if old == new:
            continue
        if part == "state" and isinstance(old, dict) and isinstance(new, dict):
            out.extend(_feature_differences(old, new))
        else:
            out.append(f"{part} was {_show(old)}, is now {_show(new)}")
    learned, learns = saved.get("reward", "pseudo"), current.get("reward", "pseudo")
    if learned != learns:
        out.append(f"learned from the {learned} reward, but this subtask learns from the {learns}")
    if saved.get("learner") != current.get("learner"):
        out.append(
            f"learned by {saved.get('learner')!r}, but this subtask's learner is "
            f"{current.get('learner')!r}"
        )
    return out


def _feature_differences(old: dict[str, str], new: dict[str, str]) -> list[str]:
    out = []
    for name in old:
        if name not in new:
            out.append(f"state feature {name!r} ({old[name]}) is gone")
        elif old[name] != new[name]:
            out.append(f"state feature {name!r} was {old[name]!r}, is now {new[name]!r}")
    for name in new:
        if name not in old:
            out.append(f"state feature {name!r} ({new[name]}) is new")
    if not out:
        out.append(f"state features are in another order: {list(old)} then, {list(new)} now")
    return out


def _show(value: Any) -> str:
    return "absent" if value is None else repr(value)
