"""The agent entries of an experiment file: the fields every kind has, and the bases a kind's
settings extend.

An agent kind (:class:`~palm_framework.protocols.AgentKind`) declares its ``Settings``: the
pydantic model of its whole entry in ``agents``.  It extends :class:`AgentSpec` (label,
kind, step cap, trials), :class:`HierarchyAgentSpec` when it runs a hierarchy (adds
``hierarchy`` and ``overrides``), or :class:`ModelAgentSpec` when it also keeps subtask
models that can be given, saved, loaded and pretrained (adds ``given_models``,
``load_models`` and ``pretrain``).  A kind's own knobs are fields of its ``Settings``
(the baselines keep theirs under ``params``).  The experiment file's ``agents`` are then
a union discriminated by ``kind``, each entry checked against its kind's model.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from palm_framework.hierarchy.schema import PluginChoice, PseudoRewardSpec

#: Agent labels and experiment names become folder and file names: a letter, digit or _
#: first, then letters, digits and ``._+-``; never a path.
SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._+-]{0,99}")


def safe_name(value: str) -> str:
    """``value`` if it is a :data:`SAFE_NAME`; ValueError saying what is allowed else."""
    if not SAFE_NAME.fullmatch(value):
        raise ValueError(
            "must be 1 to 100 of the characters A-Z a-z 0-9 . _ + - (not starting with . + "
            "or -): it names folders and files of the run"
        )
    return value


class StrictSettings(BaseModel):
    """The base of settings read from files: unknown keys refused, types not coerced
    (the string ``"1e-6"`` is no number)."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True, strict=True)


class SubtaskOverride(StrictSettings):
    """Replaces a subtask's planner, learner, pseudo-rewards or discount for one agent."""

    planner: PluginChoice | None = None
    learner: PluginChoice | None = None
    pseudo_rewards: PseudoRewardSpec | None = None
    reward: Literal["pseudo", "task"] | None = None
    gamma: float | None = Field(None, gt=0.0, le=1.0)


class Overrides(StrictSettings):
    """Changes an agent makes to its hierarchy file, without editing it."""

    defaults: SubtaskOverride = Field(default_factory=SubtaskOverride)
    subtasks: dict[str, SubtaskOverride] = Field(default_factory=dict)


class LoadModels(StrictSettings):
    """Saved models to start from (see palm_framework.transfer.store for the format)."""

    folder: str = Field(
        description="A folder of *.model.json files; relative paths are read beside this file."
    )
    subtasks: list[str] | None = Field(
        None, description="Load only the models of these subtasks (default: every one that fits)."
    )


class Pretrain(StrictSettings):
    """Learn on other tasks first, then carry some subtasks' models into each trial."""

    hierarchy: str | None = Field(
        None, description="The hierarchy trained on (default: the agent's own)."
    )
    domain: str | None = Field(
        None, description="The domain of the training tasks (default: the experiment's)."
    )
    options: dict[str, Any] = Field(
        default_factory=dict,
        description="Domain options of the training tasks: merged over the experiment's "
        "options, or on their own when 'domain' is given.",
    )
    tasks: int = Field(1, ge=1, description="How many training tasks, drawn one after another.")
    episodes: int = Field(ge=1, description="Episodes on each training task.")
    subtasks: list[str] = Field(
        min_length=1, description="The subtasks whose learned models are carried over."
    )


class AgentSpec(StrictSettings):
    """The fields of every agent entry, whatever its kind."""

    label: Annotated[str, AfterValidator(safe_name)] = Field(
        description="Name of the agent in episodes.csv and the summary."
    )
    kind: str = Field(
        "palm",
        description="The kind of agent, as registered by a plugin (`palm plugins` lists "
        "them); each kind has its own fields.",
    )
    step_cap: int | None = Field(None, ge=1, description="Per-episode step cap (task default).")
    trials: int | None = Field(
        None,
        ge=1,
        description="Run only this agent's first N trials (a slow baseline); default, and at "
        "most: the experiment's trials.",
    )


class HierarchyAgentSpec(AgentSpec):
    """An agent that runs a hierarchy file (``uses_hierarchy`` on its kind)."""

    hierarchy: str = Field(description="A hierarchy file, or a hierarchy registered by name.")
    overrides: Overrides = Field(default_factory=Overrides)


class ModelAgentSpec(HierarchyAgentSpec):
    """An agent whose subtask models can be given, loaded, saved and pretrained
    (``keeps_models`` on its kind)."""

    given_models: list[str] = Field(
        default_factory=list,
        description="Subtasks whose models are computed from the task's exact transitions "
        "instead of learned (every child must be a primitive).",
    )
    load_models: LoadModels | None = Field(None, description="Start from saved models.")
    pretrain: Pretrain | None = Field(
        None, description="Learn on other tasks first and carry models over."
    )


class AgentEntry(BaseModel):
    """An agent entry before its kind is known: its label and kind; the rest is checked
    against the kind's ``Settings``."""

    model_config = ConfigDict(extra="allow", strict=True)

    label: str = Field(description="Name of the agent in episodes.csv and the summary.")
    kind: str = Field("palm", description="The kind of agent, as registered by a plugin.")


#: The kind of an entry that names none (the default of ``AgentSpec.kind``).
DEFAULT_KIND: str = AgentSpec.model_fields["kind"].default
