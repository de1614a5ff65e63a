"""Pydantic models of a hierarchy file: the JSON that ``palm schema`` publishes.

These models check the shape of the file (keys, types, required fields).  What the text of
an expression means, which names exist and whether the subtask graph is sound is checked
afterwards by :mod:`palm_framework.hierarchy.loader`, with the domain at hand.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, StrictBool, StrictInt, StrictStr

from palm_framework.util.strict import StrictModel

Expression = str
"""Text in the hierarchy expression language (see docs/hierarchy-language.md)."""


class PluginChoice(StrictModel):
    """A planner or learner by its registered name, with settings for its own model."""

    name: str = Field(description="Registered plugin name, as listed by `palm plugins`.")
    params: dict[str, Any] = Field(
        default_factory=dict, description="Settings, checked against the plugin's model."
    )


class PseudoRewardSpec(StrictModel):
    """A subtask's pseudo-reward: its model is learned from this alone."""

    goal: float = Field(10.0, description="Reward on the transition that reaches the goal.")
    failure: float = Field(-10.0, description="Reward on the transition that reaches failure.")
    step: float = Field(0.0, description="Reward on any other transition.")


class Defaults(StrictModel):
    """What every subtask uses unless it says otherwise."""

    planner: PluginChoice = Field(default_factory=lambda: PluginChoice(name="value_iteration"))
    learner: PluginChoice = Field(default_factory=lambda: PluginChoice(name="rmax"))
    pseudo_rewards: PseudoRewardSpec = Field(default_factory=PseudoRewardSpec)
    gamma: float = Field(0.99, gt=0.0, le=1.0, description="Discount per primitive step.")


class ChildSpec(StrictModel):
    """One child of a subtask: another subtask of this file or a primitive of the domain."""

    task: str = Field(description="Name of a subtask in this file or of a domain primitive.")
    args: dict[str, Expression | int | bool] = Field(
        default_factory=dict, description="Parameter of the child -> expression for its value."
    )
    for_: dict[str, str | list[StrictBool | StrictInt | StrictStr]] = Field(
        default_factory=dict,
        alias="for",
        description="Loop variables: name -> an object class, or a list of values (strings, "
        "integers or booleans, all of one type); one child per combination.",
    )
    when: Expression | None = Field(
        None, description="Condition on the state under which this child is applicable."
    )


class SubtaskSpec(StrictModel):
    """A lifted subtask (an L-AMDP): parameters, predicates, abstraction and children."""

    description: str = ""
    params: dict[str, str] = Field(
        default_factory=dict,
        description="Parameter name -> object class, or a value type (int, bool, str).",
    )
    goal: Expression | None = Field(
        None, description="Goal predicate; the root may omit it to mean the task's own goal."
    )
    failure: Expression | None = Field(None, description="Failure predicate.")
    state: dict[str, Expression] | Literal["*"] = Field(
        description='State abstraction: feature name -> expression; "*" keeps the ground state.'
    )
    children: list[ChildSpec] = Field(min_length=1)
    share_model_across: list[str] = Field(
        default_factory=list,
        description="Parameters the model does not depend on: their groundings share a model.",
    )
    planner: PluginChoice | None = None
    learner: PluginChoice | None = None
    pseudo_rewards: PseudoRewardSpec | None = None
    reward: Literal["pseudo", "task"] = Field(
        "pseudo",
        description="pseudo: the model learns from the pseudo-rewards alone; task: from the "
        "environment's reward (discounted over a child's steps) plus the goal and failure "
        "pseudo-rewards, so the task's own penalties are optimised too.",
    )
    gamma: float | None = Field(None, gt=0.0, le=1.0)


class HierarchySpec(StrictModel):
    """A hierarchy of L-AMDPs for one domain."""

    schema_: str | None = Field(None, alias="$schema")
    name: str
    description: str = ""
    domain: str = Field(description="Registered domain name, as listed by `palm plugins`.")
    root: str = Field("root", description="Name of the root subtask.")
    defaults: Defaults = Field(default_factory=Defaults)
    subtasks: dict[str, SubtaskSpec] = Field(min_length=1)
