"""Why an agent never reached the goal: the subtasks that can never reach theirs.

When no episode of an agent reached the goal, ``palm run`` asks the exact analysis which
grounded subtasks of its hierarchy have a goal that holds at none of the reachable states of
trial 0's task (:attr:`~palm_framework.analysis.optimal.RecursiveResult.goal_never_reached`),
and names them.  Only for a task with exact transitions and at most :data:`MAX_STATES`
estimated ground states: the diagnosis must cost little beside the run it explains.
"""

from __future__ import annotations

from collections.abc import Iterable

from palm_framework.experiments.config import Experiment
from palm_framework.protocols import EstimatesStates, HasTransitions

#: Diagnose only tasks estimated to have at most this many ground states.
MAX_STATES = 200_000


def subtasks_never_done(experiment: Experiment, labels: Iterable[str]) -> dict[str, list[str]]:
    """Per agent label (of those given, with a hierarchy), the grounded subtasks that can
    never reach their goal on trial 0's task; empty where none is found or the task cannot
    be analysed (a simulator only, or too large or not estimated)."""
    from palm_framework.analysis.optimal import GroundModel, recursive_solution
    from palm_framework.experiments.runner import trial_task

    wanted = set(labels)
    agents = [a for a in experiment.agents if a.spec.label in wanted and a.hierarchy is not None]
    domain = experiment.domain
    if not agents or not isinstance(domain, EstimatesStates):
        return {}
    if domain.estimated_states(experiment.options) > MAX_STATES:
        return {}
    task = trial_task(experiment, 0)
    if not isinstance(task, HasTransitions):
        return {}
    ground = GroundModel(task)
    found: dict[str, list[str]] = {}
    for agent in agents:
        assert agent.hierarchy is not None
        never = recursive_solution(agent.hierarchy, task, ground).goal_never_reached
        if never:
            found[agent.spec.label] = list(never)
    return found
