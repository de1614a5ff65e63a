"""Gymnasium -> PALM: a Gymnasium environment as a PALM domain (``"domain": "gym:<id>"``).

Needs the optional extra ``palm-framework[gym]``.  :mod:`~palm_framework.gym.domain` makes
the domain and its tasks, :mod:`~palm_framework.gym.adapters` the translation of states and
actions (a generic one for ``Discrete`` and ``MultiDiscrete`` observations), and
:mod:`~palm_framework.gym.toy_text` the object-oriented adapters of Taxi, FrozenLake and
CliffWalking.  See ``docs/gymnasium.md``.
"""

from palm_framework.gym.adapters import Adapter, GenericAdapter
from palm_framework.gym.domain import (
    PREFIX,
    GymTask,
    GymUnavailable,
    ModelGymTask,
    adapter_for,
    domain_class,
    make_domain,
)

__all__ = [
    "PREFIX",
    "Adapter",
    "GenericAdapter",
    "GymTask",
    "GymUnavailable",
    "ModelGymTask",
    "adapter_for",
    "domain_class",
    "make_domain",
]
