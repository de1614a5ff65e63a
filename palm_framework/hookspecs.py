"""Pluggy hook specifications: how a plugin adds domains, planners and learners.

Every hook receives a ``register`` callback.  A plugin module (named by an entry point of the
group ``palm_framework``) implements any of them with :data:`hookimpl`::

    from palm_framework.hookspecs import hookimpl

    @hookimpl
    def register_planners(register):
        register("policy_iteration", PolicyIteration)

A planner class is built as ``Cls(settings, rng)``, a learner as ``Cls(settings, context)``,
a domain as ``Cls()``; each declares its pydantic settings (``Settings``, or ``Options`` for a
domain) as a class attribute.  An agent kind is built as ``Cls.build(settings, context)``
and declares ``Settings`` (its experiment entry), ``uses_hierarchy`` and ``keeps_models``
(:class:`palm_framework.protocols.AgentKind`).  A hierarchy registered by name is a path to
its JSON file.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pluggy

PROJECT = "palm_framework"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

Register = Callable[[str, Any], None]


@hookspec
def register_domains(register: Register) -> None:
    """Call ``register(name, DomainClass)`` for each domain the plugin provides."""


@hookspec
def register_planners(register: Register) -> None:
    """Call ``register(name, PlannerClass)`` for each planner the plugin provides."""


@hookspec
def register_learners(register: Register) -> None:
    """Call ``register(name, LearnerClass)`` for each model learner the plugin provides."""


@hookspec
def register_hierarchies(register: Register) -> None:
    """Call ``register(name, path)`` for each hierarchy file the plugin ships."""


@hookspec
def register_agents(register: Register) -> None:
    """Call ``register(name, AgentKindClass)`` for each agent kind the plugin provides."""
