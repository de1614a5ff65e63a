"""R-MAXQ (Jong & Stone 2008, "Hierarchical model-based reinforcement learning: R-max + MAXQ").

It runs the same hierarchy files as PALM, but learns only the primitive actions' models, over
the task's ground states (R-MAX counts, shared by every subtask), and *computes* every
subtask's option model from them by dynamic programming (``rmaxq_solver``).  The abstraction
(``state``) of each subtask is ignored; its goal and failure are MAXQ termination conditions,
its pseudo-rewards the values of those states; ``when`` and the children's arguments are used
as PALM uses them.  A subtask maximises the task's reward on the way plus its pseudo-reward at
the end; the root the task's reward alone.  Execution is hierarchical, as in PALM: a child runs
until it ends.
"""

from __future__ import annotations

import time
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import ConfigDict, Field

from palm_framework.agent.episode import BaseAgent, Episode
from palm_framework.agent.spec import HierarchyAgentSpec
from palm_framework.baselines.primitive_models import PrimitiveModels
from palm_framework.baselines.rmaxq_solver import SubtaskSolver
from palm_framework.errors import RunError
from palm_framework.hierarchy.grounding import GroundedSubtask, Grounder
from palm_framework.hierarchy.loader import Hierarchy
from palm_framework.hookspecs import Register, hookimpl
from palm_framework.protocols import AgentContext, StepObserver, Task
from palm_framework.state import Action, State
from palm_framework.util.strict import StrictModel

Refresh = Literal["never", "doubling", "always"]


class RMaxQSettings(StrictModel):
    """R-MAXQ's settings; those left out come from the hierarchy (see ``resolved_settings``)."""

    model_config = ConfigDict(strict=True)

    m: int | None = Field(
        None,
        ge=1,
        description="Tries of a primitive (ground state, action) pair before it is known "
        "(default: the m of the root's learner in the hierarchy, else 5).",
    )
    vmax: float | None = Field(
        None,
        description="What an unknown primitive pair is worth to a subtask "
        "(default: that subtask's goal pseudo-reward).",
    )
    gamma: float | None = Field(
        None,
        gt=0.0,
        lt=1.0,
        description="Discount per primitive step, folded into every model "
        "(default: the gamma of the hierarchy's root).",
    )
    refresh: Refresh | None = Field(
        None,
        description="Re-estimating a known pair from later samples, as the rmax learner's "
        "setting (default: the root's learner's, else doubling).",
    )
    max_delta: float = Field(
        1e-6, gt=0.0, description="Value iteration stops when no value moves more than this."
    )
    max_sweeps: int = Field(1000, ge=1, description="... or after this many sweeps.")


def resolved_settings(settings: RMaxQSettings, hierarchy: Hierarchy) -> RMaxQSettings:
    """``settings`` with m, gamma and refresh filled in from the hierarchy's root.

    Raises ValueError (naming the setting) when the result cannot run: R-MAXQ folds the
    discount into its models, so it needs gamma < 1.
    """
    root = hierarchy.subtasks[hierarchy.root]
    learner = root.learner.settings
    m = settings.m if settings.m is not None else getattr(learner, "m", None)
    refresh = settings.refresh or getattr(learner, "refresh", None)
    if refresh not in ("never", "doubling", "always"):
        refresh = "doubling"
    gamma = settings.gamma if settings.gamma is not None else root.gamma
    if gamma >= 1.0:
        raise ValueError(
            f"gamma: R-MAXQ folds the discount into its models and needs gamma < 1; the "
            f"hierarchy's root has gamma {gamma:g}, so set 'gamma' in the agent's params"
        )
    return settings.model_copy(
        update={"m": int(m) if isinstance(m, int) else 5, "gamma": gamma, "refresh": refresh}
    )


class Solvers:
    """One :class:`SubtaskSolver` per grounded subtask, and who reads which primitive pairs."""

    def __init__(
        self,
        task: Task,
        primitives: PrimitiveModels,
        root: GroundedSubtask,
        vmax: float | None,
        max_delta: float,
        max_sweeps: int,
        rng: np.random.Generator,
    ) -> None:
        self.task = task
        self.primitives = primitives
        self.gamma = primitives.gamma
        self.root = root
        self.vmax = vmax
        self.max_delta = max_delta
        self.max_sweeps = max_sweeps
        self.rng = rng
        #: moves whenever rows that a parent has read change
        self.epoch = 0
        self._by_node: dict[GroundedSubtask, SubtaskSolver] = {}
        self._watchers: dict[int, list[SubtaskSolver]] = {}
        primitives.on_change = self._changed

    def solver(self, node: GroundedSubtask) -> SubtaskSolver:
        found = self._by_node.get(node)
        if found is None:
            found = self._by_node[node] = SubtaskSolver(self, node, node is self.root)
        return found

    @property
    def all(self) -> list[SubtaskSolver]:
        return list(self._by_node.values())

    def watch(self, state: int, solver: SubtaskSolver) -> None:
        self._watchers.setdefault(state, []).append(solver)

    def _changed(self, state: int, action: Action) -> None:
        for solver in self._watchers.get(state, ()):
            solver.primitive_changed(state, action)


class RMaxQSpec(HierarchyAgentSpec):
    """An R-MAXQ agent's entry in an experiment file (kind ``rmaxq``): a hierarchy, and its
    settings under ``params``."""

    params: RMaxQSettings = Field(default_factory=RMaxQSettings, description="R-MAXQ's settings.")


class RMaxQAgent(BaseAgent):
    """An R-MAXQ agent for one task: primitive models and subtask solutions persist across
    its episodes.  ``registry`` is accepted for a uniform constructor only.

    Registered as the agent kind ``rmaxq``: it runs a hierarchy, but keeps no PALM subtask
    models (its models are the primitive actions', over ground states).
    """

    Settings: ClassVar[type[RMaxQSpec]] = RMaxQSpec
    uses_hierarchy: ClassVar[bool] = True
    keeps_models: ClassVar[bool] = False

    @classmethod
    def check_settings(cls, settings: RMaxQSpec, hierarchy: Hierarchy) -> RMaxQSpec:
        """``settings`` with m, gamma and refresh filled in from the hierarchy's root;
        ValueError ``"params.gamma: ..."`` when they cannot run."""
        try:
            params = resolved_settings(settings.params, hierarchy)
        except ValueError as err:
            raise ValueError(f"params.{err}") from None
        return settings.model_copy(update={"params": params})

    @classmethod
    def build(cls, settings: RMaxQSpec, context: AgentContext) -> RMaxQAgent:
        """The agent of one trial, from its checked entry."""
        return cls(
            context.hierarchy,
            context.task,
            context.registry,
            context.seed,
            settings.params,
            step_cap=settings.step_cap,
        )

    def __init__(
        self,
        hierarchy: Hierarchy,
        task: Task,
        registry: Any,
        seed: np.random.SeedSequence | int,
        settings: RMaxQSettings | None = None,
        *,
        step_cap: int | None = None,
    ) -> None:
        self.hierarchy = hierarchy
        self.task = task
        self.settings = resolved_settings(settings or RMaxQSettings(), hierarchy)
        s = self.settings
        self.grounder = Grounder(hierarchy, task)
        m, gamma, refresh = s.m, s.gamma, s.refresh
        assert m is not None and gamma is not None and refresh is not None  # resolved above
        self.primitives = PrimitiveModels(m, gamma, refresh)
        self.solvers = Solvers(
            task,
            self.primitives,
            self.grounder.root,
            s.vmax,
            s.max_delta,
            s.max_sweeps,
            np.random.default_rng(seed),
        )
        self.step_cap = step_cap or task.step_cap
        self._episode: Episode | None = None
        self._stack: list[str] = []
        #: called after every primitive step with (subtask stack, action, new state, reward)
        self.on_step: StepObserver | None = None
        #: False in evaluation episodes: the primitive models learn nothing
        self.learning = True

    def play(self, state: State, episode: Episode) -> State:
        """Run the root subtask from ``state`` (one episode of the shared loop)."""
        self._episode = episode
        self._stack = [self.grounder.root.label]
        return self._run(self.grounder.root, state)

    def _run(self, node: GroundedSubtask, state: State) -> State:
        """Execute ``node`` from ``state`` until it ends (or the task does, or the cap)."""
        solver = self.solvers.solver(node)
        primitives, episode = self.primitives, self._episode
        assert episode is not None
        sid = primitives.intern(state)
        while solver.terminal_value(sid) is None and not episode.capped:
            began = time.perf_counter()
            ref = solver.decide(sid)
            episode.decided(began)
            if ref is None:
                raise RunError(
                    f"subtask {node.label} has no applicable child in a state where it is "
                    f"neither done nor failed ({state!r}); check its children's 'when' "
                    "conditions and its goal and failure"
                )
            if ref.action is not None:
                state, reward, _ = episode.step(state, ref.action, self._stack)
                nxt = primitives.intern(state)
                if self.learning:
                    primitives.update(sid, ref.action, nxt, reward)
                sid = nxt
            else:
                child = ref.subtask
                assert child is not None  # a child is a primitive action or a subtask
                self._stack.append(child.label)
                state = self._run(child, state)
                self._stack.pop()
                sid = primitives.intern(state)
        return state

    # inspection -------------------------------------------------------------------------

    def solve_counts(self) -> dict[str, int]:
        """How many times each grounded subtask was solved, by label."""
        return {s.node.label: s.solves for s in self.solvers.all}


@hookimpl
def register_agents(register: Register) -> None:
    """R-MAXQ on the hierarchy, the model-based hierarchical baseline: ``kind: "rmaxq"``."""
    register("rmaxq", RMaxQAgent)
