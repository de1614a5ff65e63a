"""Any PALM domain as a ``gymnasium.Env``: a task drawn at every reset, its step as the step.

The env holds no rules of its own: ``reset`` draws a task from the domain (and its start, where
the task samples starts) with the env's own generator ``np_random``, which Gymnasium seeds from
``reset(seed=...)``; ``step`` is the task's ``step`` with the same generator.  So an episode is
exactly the PALM task's episode, and a domain from any plugin gets an env without writing one.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pydantic import BaseModel, ValidationError

from palm_framework.analysis.starts import can_sample_starts, draw_start, reachable_starts
from palm_framework.envs.observations import ObservationCodec
from palm_framework.errors import ProblemsError, problems_from_validation
from palm_framework.plugins import default_registry, validate_settings
from palm_framework.protocols import Domain, HasFailure, RendersRGB, Task
from palm_framework.state import Action, State

RENDER_MODES = ("ansi", "rgb_array")
#: Where an episode starts: the task's initial state, or a fresh draw (as an experiment's
#: ``"starts"``).
STARTS = ("task", "sample")
#: Tasks whose reachable states are remembered for ``starts="sample"``, at most.
_START_CACHE = 64
#: The generator that draws the task the spaces are built from (never the episodes' tasks).
_PROBE_SEED = 0


def resolve_domain(domain: str | Domain | type) -> Domain:
    """A domain instance from a registered name (any installed plugin's), a class or itself."""
    if isinstance(domain, str):
        return default_registry().domain(domain)()
    if isinstance(domain, type):
        return domain()
    return domain


def validate_options(domain: Domain, values: Mapping[str, Any]) -> BaseModel:
    """``values`` checked by the domain's Options model; a ProblemsError names each key."""
    data = dict(values)
    try:
        return validate_settings(domain, data, kind="domain")
    except ValidationError as err:
        label = f"options of PALM domain {domain.name!r}"
        raise ProblemsError(
            problems_from_validation(err, label, data=data, model=type(domain).Options)
        ) from None


class PalmEnv(gym.Env[Any, np.int64]):
    """A PALM domain as a Gymnasium environment.

    ``domain`` is a registered domain name (``"taxi"``, ``"cleanup"``, a plugin's), a domain
    class or instance.  Its options come as keyword arguments (or as the mapping
    ``options``; keywords win) and are validated by the domain's ``Options`` model.

    Spaces: ``Discrete`` actions, in the order of the task's ``actions`` (names in
    :attr:`action_names`); observations ``MultiDiscrete`` (``observation="multidiscrete"``)
    or nested ``Dict`` (``"dict"``: object -> attribute -> ``Discrete``), built from the
    domain's declared attribute values.  ``include_static`` (default True) adds the task's
    static objects, which a drawn task may vary (Cleanup's room colors).

    ``starts="task"`` (the default) starts every episode from the drawn task's initial
    state; ``"sample"`` draws a start from ``np_random``: the task's ``sample_start`` where
    it has one, else a non-terminal state reachable from its initial state, uniformly (the
    rule of an experiment's ``"starts": "sample"``; it needs exact transitions).

    ``terminated`` is the task's terminal flag; ``truncated`` comes at the task's step cap;
    ``info`` says ``goal`` and ``failure`` (the task's ``is_failure``, where it has one).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(
        self,
        domain: str | Domain | type | None = None,
        *,
        options: Mapping[str, Any] | None = None,
        observation: str = "multidiscrete",
        include_static: bool = True,
        starts: str = "task",
        render_mode: str | None = None,
        **option_values: Any,
    ) -> None:
        if domain is None:
            raise TypeError(
                "PalmEnv needs a domain: a registered name, e.g. "
                "gymnasium.make('palm/Domain-v0', domain='taxi')"
            )
        self.domain: Domain = resolve_domain(domain)
        self.options: BaseModel = validate_options(
            self.domain, {**(options or {}), **option_values}
        )
        probe = self.domain.sample_task(self.options, np.random.default_rng(_PROBE_SEED))
        self.render_mode = render_mode
        self.starts = starts
        # What this domain can draw (checkers make the env once per mode listed here).
        self.metadata = {**self.metadata, "render_modes": self._check_modes(probe)}
        self._reachable: dict[tuple[State, str], list[State]] = {}
        self.codec = ObservationCodec(
            self.domain, self.options, probe, kind=observation, include_static=include_static
        )
        self.observation_space = self.codec.space
        self.actions: tuple[Action, ...] = tuple(probe.actions(probe.initial_state()))
        self.action_names = [str(a) for a in self.actions]
        self.action_space = spaces.Discrete(len(self.actions))
        self.task: Task = probe
        self.state: State = probe.initial_state()
        self.steps = 0
        self._static = tuple(self.codec.static_codes(probe))
        self._offered: object = None

    # ------------------------------------------------------------------ Gymnasium API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Draw a task and its start from ``np_random`` (seeded by ``seed``)."""
        super().reset(seed=seed)
        if options:
            raise ValueError(
                f"PalmEnv.reset takes no options (got {sorted(options)}); options of the "
                "domain go to gymnasium.make"
            )
        task = self.domain.sample_task(self.options, self.np_random)
        self.codec.check_task(task)
        start = self._draw_start(task)
        offered = task.actions(start)
        if tuple(offered) != self.actions:
            raise ValueError(
                f"a task drawn from domain {self.domain.name!r} offers other actions than the "
                "first one; a Discrete action space needs the same actions in every task"
            )
        self.task, self.state, self.steps = task, start, 0
        self._offered = offered
        self._static = tuple(self.codec.static_codes(task))
        return self.codec.encode(start, self._static), self._info(start, False)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """The task's step; truncated at its step cap."""
        chosen = self.actions[int(action)]
        offered = self.task.actions(self.state)
        if offered is not self._offered and chosen not in offered:
            raise ValueError(f"action {chosen} is not offered in this state")
        nxt, reward, terminal = self.task.step(self.state, chosen, self.np_random)
        self.state = nxt
        self.steps += 1
        truncated = not terminal and self.steps >= self.task.step_cap
        obs = self.codec.encode(nxt, self._static)
        return obs, float(reward), bool(terminal), truncated, self._info(nxt, terminal)

    def render(self) -> Any:
        """``ansi``: the task's text picture; ``rgb_array``: its RGB frame; else None."""
        if self.render_mode == "ansi":
            return self.task.render(self.state) + "\n"
        if self.render_mode == "rgb_array":
            task = self.task
            assert isinstance(task, RendersRGB)  # checked when the env was made
            return task.render_rgb(self.state)
        return None

    # ------------------------------------------------------------------ helpers

    def _check_modes(self, probe: Task) -> list[str]:
        """Refuse a render mode or start rule the domain's tasks cannot serve; return the
        render modes they can."""
        pictures = isinstance(probe, RendersRGB)
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode must be one of {', '.join(RENDER_MODES)} or None, got "
                f"{self.render_mode!r}"
            )
        if self.render_mode == "rgb_array" and not pictures:
            raise ValueError(
                f"domain {self.domain.name!r} cannot draw pictures (its tasks have no "
                "render_rgb: palm_framework.protocols.RendersRGB); use render_mode='ansi'"
            )
        if self.starts not in STARTS:
            raise ValueError(f"starts must be one of {', '.join(STARTS)}, got {self.starts!r}")
        if self.starts == "sample" and not can_sample_starts(probe):
            raise ValueError(
                "starts='sample' needs tasks that sample their starts or have exact "
                f"transitions; domain {self.domain.name!r}'s have neither"
            )
        return [m for m in RENDER_MODES if m != "rgb_array" or pictures]

    def _draw_start(self, task: Task) -> State:
        if self.starts == "task":
            return task.initial_state()
        return draw_start(task, self.np_random, self._start_candidates)

    def _start_candidates(self, task: Task) -> list[State]:
        """The non-terminal states reachable in ``task``, remembered per distinct task."""
        key = (task.initial_state(), repr(task.static_objects))
        found = self._reachable.get(key)
        if found is None:
            found = reachable_starts(task)
            if len(self._reachable) >= _START_CACHE:
                self._reachable.clear()
            self._reachable[key] = found
        return found

    def _info(self, state: State, terminal: bool) -> dict[str, Any]:
        if not terminal:
            return {"goal": False, "failure": False}
        failure = isinstance(self.task, HasFailure) and bool(self.task.is_failure(state))
        return {"goal": not failure, "failure": failure}

    def decode(self, observation: Any) -> State:
        """The PALM state an observation shows."""
        return self.codec.decode(observation)
