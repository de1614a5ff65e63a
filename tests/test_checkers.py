"""The checkers for plugin authors (palm_framework.testing) and ``palm check``.

Every built-in domain, planner, learner and hierarchy, and the example plugin, passes them;
plugins broken on purpose (defined here) fail them with a message that says what to fix.
"""

from __future__ import annotations

import random
from importlib import metadata
from typing import Any

import numpy as np
import pytest
from palm_example.four_rooms import FourRoomsDomain, FourRoomsTask
from palm_example.policy_iteration import PolicyIteration
from pydantic import BaseModel

from palm_framework.baselines.qlearning import QLearningAgent
from palm_framework.cli import main
from palm_framework.hookspecs import hookimpl
from palm_framework.learners.rmax import RMax, RMaxModel
from palm_framework.planners.value_iteration import ValueIteration
from palm_framework.plugins import ENTRY_POINT_GROUP, load_plugins
from palm_framework.protocols import HelperSpec, Outcome
from palm_framework.state import Action, State
from palm_framework.testing import (
    CheckError,
    CheckReport,
    FakeModel,
    assert_checks_pass,
    assert_plugin_passes,
    built_in_plugins,
    check_agent,
    check_cases,
    check_domain,
    check_learner,
    check_planner,
    check_plugin,
    check_registered,
    fake_model,
    records_of,
)


@pytest.fixture(scope="module")
def registry():
    return load_plugins()


def problems_of(report: CheckReport, check: str) -> list[str]:
    """The problems of the one check whose title starts with ``check``."""
    found = [r for r in report.results if r.check.startswith(check)]
    assert len(found) == 1, [r.check for r in report.results]
    return list(found[0].problems)


# --------------------------------------------------------------------------- the built-ins


def test_the_built_in_plugins_are_the_entry_points_of_palm_framework() -> None:
    ours = {
        ep.name
        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)
        if ep.dist is not None and ep.dist.metadata["Name"] == "palm-framework"
    }
    assert built_in_plugins() == sorted(ours)
    assert {"taxi", "cleanup", "value_iteration", "uct", "brtdp", "rmax", "e3"} <= ours


@pytest.mark.parametrize("record", check_cases("all"))
def test_every_registered_thing_passes(record, registry) -> None:
    assert_checks_pass(check_registered(record, registry))


@pytest.mark.parametrize(
    ("domain", "options"),
    [
        ("taxi", {"fickle_probability": 0.3}),
        ("taxi", {"correct_move_probability": 0.8}),
        ("taxi-fuel", {"fuel": 6}),
        ("four_rooms", {"correct_move_probability": 2 / 3, "layout": "small"}),
    ],
)
def test_stochastic_variants_pass(domain, options, registry) -> None:
    report = check_domain(registry.domain(domain), options)
    assert_checks_pass(report)
    assert problems_of(report, "sampled steps agree") == []


def test_the_example_plugin_passes_by_plugin_and_by_distribution(registry) -> None:
    assert_plugin_passes("palm_example", registry)
    names = {(r.kind, r.name) for r in records_of("palm-example", registry)}
    assert names == {
        ("domain", "four_rooms"),
        ("planner", "policy_iteration"),
        ("hierarchy", "four-rooms"),
        ("agent", "sarsa"),
    }
    assert {(r.kind, r.name) for r in records_of("taxi", registry)} == {
        ("domain", "taxi"),
        ("domain", "taxi-fuel"),
    }


def test_an_unknown_name_is_refused_with_a_guess(registry) -> None:
    with pytest.raises(LookupError, match="did you mean 'four_rooms'"):
        records_of("four_room", registry)


# --------------------------------------------------------------------------- broken domains


class SlipperyStepTask(FourRoomsTask):
    """Its step slips one move in four, its transitions() says moves never slip."""

    def step(self, state, action, rng):
        if rng.random() < 0.25:
            action = Action("west" if action.name != "west" else "east")
        return super().step(state, action, rng)


class HalfSlipTask(FourRoomsTask):
    """transitions() promises 2/3 the intended way; step goes it half the time only."""

    def step(self, state, action, rng):
        if rng.random() < 0.5:
            return super().step(state, action, np.random.default_rng(0))  # intended move
        moves = ["north", "south", "east", "west"]
        moves.remove(action.name)
        other = Action(moves[int(rng.integers(3))])
        cell = self._dest[state.values][self._move_index(other)]
        return State(self.layout, cell), self._reward(cell), cell == self.goal

    def transitions(self, state, action):
        return super().transitions(state, action)


class WrongHelpersTask(FourRoomsTask):
    def in_hallway(self, state, x, y):  # declared bool
        return int(super().in_hallway(state, x, y))

    def room_of(self, state, x):  # declared (x, y)
        return None


class UndeclaredActionTask(FourRoomsTask):
    def actions(self, state):
        return (*super().actions(state), Action("jump"))

    def step(self, state, action, rng):
        if action.name == "jump":
            return state, -1.0, False
        return super().step(state, action, rng)


class StringStateTask(FourRoomsTask):
    def initial_state(self):
        return State(self.layout, ("1", 1))


class GlobalRandomStepTask(FourRoomsTask):
    def step(self, state, action, rng):
        return super().step(state, action, np.random.default_rng(random.randrange(10**6)))


class NeverTerminalTask(FourRoomsTask):
    def step(self, state, action, rng):
        nxt, reward, _ = super().step(state, action, rng)
        return nxt, reward, False


class NoWestTransitionsTask(FourRoomsTask):
    def transitions(self, state, action):
        if action.name == "west":
            raise NotImplementedError("west is not modelled")
        return super().transitions(state, action)


def broken_domain(task_cls: type, **extra: Any) -> type:
    """Four rooms whose tasks are ``task_cls``; ``extra`` overrides class attributes."""

    class Broken(FourRoomsDomain):
        def sample_task(self, options, rng):
            task = super().sample_task(options, rng)
            return task_cls(task.grid, task.start, task.goal, task.options)

    for key, value in extra.items():
        setattr(Broken, key, value)
    Broken.__name__ = task_cls.__name__.replace("Task", "Domain")
    return Broken


SMALL = {"layout": "small"}


def test_a_step_that_disagrees_with_transitions_is_named() -> None:
    report = check_domain(broken_domain(SlipperyStepTask), SMALL)
    problem, *_ = problems_of(report, "sampled steps agree")
    assert "which transitions() does not list" in problem
    assert "make step() and transitions() describe the same dynamics" in problem
    assert not report.ok and report.problems[0].startswith("sampled steps agree")


def test_transitions_that_raise_are_named_with_the_pair() -> None:
    report = check_domain(broken_domain(NoWestTransitionsTask), SMALL)
    problems = problems_of(report, "sampled steps agree")
    assert problems and all(
        ", west): NotImplementedError: west is not modelled" in p for p in problems
    )
    assert "in transitions)" in problems[0]  # where it rose


def test_a_step_whose_frequencies_disagree_with_transitions_is_named() -> None:
    report = check_domain(broken_domain(HalfSlipTask), {**SMALL, "correct_move_probability": 2 / 3})
    problems = problems_of(report, "sampled steps agree")
    assert problems and all("but transitions() gives it p = " in p for p in problems)
    assert "make step() sample the distribution transitions() returns" in problems[0]
    assert "allowed difference at 300 samples" in problems[0]


def test_helpers_of_the_wrong_type_or_arity_are_named() -> None:
    report = check_domain(broken_domain(WrongHelpersTask), SMALL)
    problems = problems_of(report, "helpers accept")
    assert any(
        p.startswith("room_of: cannot be called as room_of(state, x, y) as declared")
        for p in problems
    ), problems
    assert any(
        p.startswith("in_hallway(") and "returned 0, which is not a bool" in p for p in problems
    ), problems


def test_an_undeclared_action_and_a_state_off_its_types_are_named() -> None:
    report = check_domain(broken_domain(UndeclaredActionTask), SMALL)
    (problem, *_) = problems_of(report, "actions() are declared")
    assert "Action(name='jump', args=())" in problem and "not among the declared" in problem
    report = check_domain(broken_domain(StringStateTask), SMALL)
    assert any("agent.x = '1' is not an int" in p for p in problems_of(report, "states match")), (
        report.problems
    )


def test_randomness_outside_the_given_generator_is_named() -> None:
    report = check_domain(
        broken_domain(GlobalRandomStepTask), {**SMALL, "correct_move_probability": 0.5}
    )
    problems = problems_of(report, "sampled steps agree")
    assert any("is not reproducible" in p for p in problems), problems


def test_a_terminal_flag_that_disagrees_with_is_terminal_is_named() -> None:
    report = check_domain(broken_domain(NeverTerminalTask), SMALL)
    problems = problems_of(report, "sampled steps agree")
    assert any("says terminal=False" in p and "the two must agree" in p for p in problems)


def test_bad_declarations_are_all_named_at_once() -> None:
    class NotPydantic:
        pass

    helpers = {
        **FourRoomsDomain.helpers,
        "odd": HelperSpec("odd", ("x",), returns="colour", param_types=("int", "int")),
    }
    report = check_domain(broken_domain(FourRoomsTask, Options=NotPydantic, helpers=helpers))
    assert (
        "Options is the class NotPydantic, not a pydantic BaseModel subclass"
        in (problems_of(report, "Options is")[0])
    )
    declared = problems_of(report, "classes, primitives")
    assert any("helpers['odd'].returns is 'colour'" in p for p in declared)
    assert any("1 params but 2 param_types" in p for p in declared)
    assert len(report.results) == 2  # nothing past the options can be checked


def test_attribute_values_must_hold_every_value() -> None:
    def too_few(self, options):
        return {**FourRoomsDomain.attribute_values(self, options), "agent": {"x": (1,)}}

    report = check_domain(broken_domain(FourRoomsTask, attribute_values=too_few), SMALL)
    problems = problems_of(report, "attribute_values()")
    assert sorted(problems) == [
        "agent.x = 2 is not among the values attribute_values() declares for agent.x",
        "attribute_values() declares no values for agent.y",
    ]


def test_sample_task_must_use_its_generator() -> None:
    class Unseeded(FourRoomsDomain):
        def sample_task(self, options, rng):
            return super().sample_task(options, np.random.default_rng(random.randrange(10**6)))

    report = check_domain(Unseeded, {"goal": "random"})
    (problem, *_) = problems_of(report, "sample_task is reproducible")
    assert "draw every random choice from the rng sample_task is given" in problem


# --------------------------------------------------------------------------- planners


class FirstActionPlanner:
    """Returns action 0 whether or not it is applicable."""

    class Settings(BaseModel):
        pass

    def __init__(self, settings, rng) -> None:
        pass

    def plan(self, model, state):
        return 0


class GlobalRandomPlanner(FirstActionPlanner):
    def plan(self, model, state):
        return random.choice(list(model.actions(state)))


class StaleCachePlanner(ValueIteration):
    """Keeps the first plan it made at a state, whatever the model's version."""

    def __init__(self, settings, rng) -> None:
        super().__init__(settings, rng)
        self.kept: dict[int, int] = {}

    def plan(self, model, state):
        if state not in self.kept:
            self.kept[state] = super().plan(model, state)
        return self.kept[state]


class RaisingPlanner(FirstActionPlanner):
    def plan(self, model, state):
        raise RuntimeError("no plan today")


def test_a_planner_returning_an_inapplicable_action_is_named() -> None:
    report = check_planner(FirstActionPlanner)
    problems = [p for r in report.results for p in r.problems]
    assert any(
        "returned action 0, which is not applicable there" in p
        and "choose among model.actions(state) only" in p
        for p in problems
    ), problems


def test_a_planner_that_ignores_the_version_or_its_generator_is_named() -> None:
    report = check_planner(StaleCachePlanner)
    (problem,) = problems_of(report, "plans on the new version")
    assert "must be dropped when model.version changes" in problem
    random.seed(1)
    report = check_planner(GlobalRandomPlanner)
    (problem,) = problems_of(report, "is deterministic under a seed")
    assert "draw every random choice" in problem


def test_a_planner_that_raises_is_named_with_where() -> None:
    report = check_planner(RaisingPlanner)
    (problem, *_) = problems_of(report, "returns an applicable action: a chain")
    assert "raised RuntimeError: no plan today (at test_checkers.py:" in problem


def test_the_built_in_planners_pass_with_other_settings() -> None:
    assert_checks_pass(check_planner(ValueIteration, {"max_sweeps": 3}))
    assert_checks_pass(check_planner(PolicyIteration, seed=5))


# --------------------------------------------------------------------------- learners


class FrozenVersionModel(RMaxModel):
    @property
    def version(self) -> int:
        return 0


class FrozenVersionLearner(RMax):
    def __init__(self, settings, context) -> None:
        super().__init__(settings, context)
        model = self._model
        self._model = FrozenVersionModel(
            model.space, model.gamma, model.rewards, model.vmax, model.failure_possible
        )


class RestlessVersionLearner(RMax):
    def update(self, state, action, next_state, reward, k):
        self._model._changes += 1
        return super().update(state, action, next_state, reward, k)


class AlwaysNewLearner(RMax):
    def update(self, state, action, next_state, reward, k):
        super().update(state, action, next_state, reward, k)
        return False


class NarrowBoundsModel(RMaxModel):
    def reward_bounds(self) -> tuple[float, float]:
        return 0.0, 1.0


class NarrowBoundsLearner(RMax):
    def __init__(self, settings, context) -> None:
        super().__init__(settings, context)
        model = self._model
        self._model = NarrowBoundsModel(
            model.space, model.gamma, model.rewards, model.vmax, model.failure_possible
        )


class _ModelSwap(RMax):
    """R-MAX with its model replaced by an instance of ``Model`` (a broken variant)."""

    Model: type[RMaxModel] = RMaxModel

    def __init__(self, settings, context) -> None:
        super().__init__(settings, context)
        model = self._model
        self._model = self.Model(
            model.space, model.gamma, model.rewards, model.vmax, model.failure_possible
        )


class LowValueBoundModel(RMaxModel):
    def value_bound(self) -> float:
        return 0.5  # below the unknown pairs' vmax and the learned positive rewards


class FallingValueBoundModel(RMaxModel):
    def value_bound(self) -> float:
        return 1e6 / (1 + len(self._known))  # ample, but it falls as pairs are learned


class LowValueBoundLearner(_ModelSwap):
    Model = LowValueBoundModel


class FallingValueBoundLearner(_ModelSwap):
    Model = FallingValueBoundModel


def test_a_value_bound_below_a_pair_or_falling_is_named() -> None:
    problems = problems_of(check_learner(LowValueBoundLearner), "a declared value_bound()")
    assert problems and "need a value bound of at least" in problems[0], problems
    assert "above value_bound() = 0.5" in problems[0]
    problems = problems_of(check_learner(FallingValueBoundLearner), "a declared value_bound()")
    assert problems and "value_bound() fell from" in problems[0], problems


def test_a_learner_whose_version_does_not_change_with_its_model_is_named() -> None:
    report = check_learner(FrozenVersionLearner)
    problems = problems_of(report, "model.version changes exactly")
    assert any("but model.version stayed 0" in p for p in problems), problems
    assert "change version whenever an outcome, action or ending changes" in problems[0]


def test_a_learner_whose_version_moves_for_nothing_is_named() -> None:
    report = check_learner(RestlessVersionLearner)
    problems = problems_of(report, "model.version changes exactly")
    assert problems and "though nothing the model shows changed" in problems[0]


def test_update_must_return_what_is_known_said() -> None:
    report = check_learner(AlwaysNewLearner)
    problems = problems_of(report, "update() returns")
    assert problems and "returned False but is_known(" in problems[0]
    assert "was True before it" in problems[0]


def test_reward_bounds_must_hold_every_reward() -> None:
    report = check_learner(NarrowBoundsLearner)
    problems = problems_of(report, "reward_bounds()")
    assert problems and "outside reward_bounds() = (0.0, 1.0)" in problems[0]


def test_the_learners_pass_with_every_refresh() -> None:
    for refresh in ("never", "doubling", "always"):
        assert_checks_pass(check_learner(RMax, {"refresh": refresh, "m": 2}))


# --------------------------------------------------------------------------- fake models


def test_fake_model_reads_its_table_and_changes_like_a_learned_model() -> None:
    model = fake_model(
        {0: {0: [(1.0, 1, -1.0, 1)], 1: [(0.5, 0, 0.0, 2), (0.5, 2, 1.0, 1)]}}, terminal=[2]
    )
    assert isinstance(model, FakeModel)
    assert model.actions(0) == (0, 1) and model.actions(2) == () and model.is_terminal(2)
    assert model.outcomes(0, 1)[1] == Outcome(0.5, 2, 1.0, 1)
    assert model.reward_bounds() == (-1.0, 1.0) and model.states() == [0, 1, 2]
    model.set_outcomes(0, 3, [(1.0, 2, 5.0, 1)])
    model.remove_action(0, 0)
    assert model.version == 2 and model.actions(0) == (1, 3)
    with pytest.raises(ValueError, match=r"sum to 0\.9, not 1"):
        fake_model({0: {0: [(0.9, 1, 0.0, 1)]}})


# --------------------------------------------------------------------------- reports


def test_check_error_lists_every_problem() -> None:
    reports = [check_planner(FirstActionPlanner), check_learner(AlwaysNewLearner)]
    with pytest.raises(CheckError) as caught:
        assert_checks_pass(reports)
    text = str(caught.value)
    assert "planner FirstActionPlanner: returns an applicable action" in text
    assert "learner AlwaysNewLearner: update() returns" in text
    assert len(caught.value.reports) == 2


# --------------------------------------------------------------------------- palm check


class BrokenPlugin:
    """A plugin registering a broken planner and a broken domain."""

    @hookimpl
    def register_planners(self, register) -> None:
        register("first_action", FirstActionPlanner)

    @hookimpl
    def register_domains(self, register) -> None:
        register("slippery_rooms", broken_domain(SlipperyStepTask))


def with_broken_plugin(monkeypatch) -> None:
    import palm_framework.plugins as plugins

    registry = load_plugins(only=["palm_example"], extra=[("broken", BrokenPlugin)])
    monkeypatch.setattr(plugins, "default_registry", lambda: registry)


def test_palm_check_passes_the_example_plugin(capsys) -> None:
    assert main(["check", "palm_example"]) == 0
    out = capsys.readouterr().out
    assert "ok    domain four_rooms: sampled steps agree with transitions()" in out
    assert "ok    planner policy_iteration: is deterministic under a seed" in out
    assert "ok    hierarchy four-rooms: loads and validates" in out
    assert out.strip().splitlines()[-1].endswith("0 failed, 1 skipped")


def test_palm_check_fails_a_broken_plugin_with_exit_2(monkeypatch, capsys) -> None:
    with_broken_plugin(monkeypatch)
    assert main(["check", "broken"]) == 2
    captured = capsys.readouterr()
    assert "FAIL  planner first_action: returns an applicable action" in captured.out
    assert "FAIL  domain slippery_rooms: sampled steps agree with transitions()" in captured.out
    assert "which transitions() does not list" in captured.out
    assert "error: " in captured.err and "Traceback" not in captured.err
    assert "fix: domain slippery_rooms, planner first_action" in captured.err


def test_palm_check_refuses_an_unknown_name_or_misplaced_options(capsys) -> None:
    assert main(["check", "polcy_iteration"]) == 2
    err = capsys.readouterr().err
    assert "unknown plugin or registered name 'polcy_iteration'" in err
    assert "did you mean 'policy_iteration'?" in err
    assert main(["check", "rmax", "--option", "layout=small"]) == 2
    assert "only domains take options" in capsys.readouterr().err


def test_palm_check_passes_options_to_domains(capsys) -> None:
    assert main(["check", "four_rooms", "--option", "correct_move_probability=0.5", "--quiet"]) == 0
    assert capsys.readouterr().out.startswith("13 check(s) of 1 thing(s)")
    assert main(["check", "four_rooms", "--option", "layout=huge", "--quiet"]) == 2
    assert "the options given do not validate" in capsys.readouterr().out


def test_check_plugin_takes_options_per_name(registry) -> None:
    (report,) = check_plugin(
        "four_rooms", registry, {"four_rooms": {"options": {"layout": "nope"}}}
    )
    assert not report.ok and "do not validate against FourRoomsOptions" in report.problems[0]


def test_the_plugin_guide_lists_the_built_in_entry_points() -> None:
    import re
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    guide = (root / "docs" / "plugins.md").read_text(encoding="utf-8")
    block = re.search(r"```toml\n(\[project\.entry-points\.palm_framework\]\n.*?)```", guide, re.S)
    assert block is not None, "docs/plugins.md section 1 lost its entry-point block"
    listed = tomllib.loads(block[1])["project"]["entry-points"]["palm_framework"]
    pyproject = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
    declared = pyproject["project"]["entry-points"]["palm_framework"]
    assert listed == declared, (
        "docs/plugins.md section 1 must list pyproject.toml's [project.entry-points."
        f"palm_framework] table as it is; missing {sorted(declared.keys() - listed.keys())}, "
        f"extra {sorted(listed.keys() - declared.keys())}"
    )


def test_a_name_the_registry_resolves_can_be_checked(registry) -> None:
    pytest.importorskip("gymnasium")
    (record,) = records_of("gym:FrozenLake-v1", registry)
    assert (record.kind, record.name) == ("domain", "gym:FrozenLake-v1")
    report = check_registered(record, registry)
    assert report.subject == "domain gym:FrozenLake-v1"
    assert problems_of(report, "Options is a pydantic model") == []


# --------------------------------------------------------------------------- agent kinds


class UnseededQLearning(QLearningAgent):
    """Seeds its generator from the global random module, not from its context."""

    @classmethod
    def build(cls, settings, context):
        agent = super().build(settings, context)
        agent.rng = np.random.default_rng(random.randrange(10**9))
        return agent


class NeedsAlphaSpec(QLearningAgent.Settings):
    alpha_decay: float  # no default: an experiment must give it


class NeedsAlphaQLearning(QLearningAgent):
    Settings = NeedsAlphaSpec


class AgentPlugin:
    @hookimpl
    def register_agents(self, register) -> None:
        register("unseeded", UnseededQLearning)
        register("needs_alpha", NeedsAlphaQLearning)


@pytest.fixture(scope="module")
def agent_registry():
    found = load_plugins(only=["taxi", "hierarchies"], extra=[("agents", AgentPlugin)])
    assert found.problems == []
    return found


def test_an_agent_kind_that_ignores_its_seeds_is_named(agent_registry) -> None:
    random.seed(3)
    report = check_agent(UnseededQLearning, "unseeded", agent_registry, episodes=2)
    assert problems_of(report, "runs from an experiment file") == []
    (problem,) = problems_of(report, "is deterministic under a seed")
    assert "draw every random choice from the generators of the AgentContext" in problem


def test_an_agent_kind_whose_settings_need_a_value_is_named(agent_registry) -> None:
    report = check_agent(NeedsAlphaQLearning, "needs_alpha", agent_registry)
    (problem,) = problems_of(report, "runs from an experiment file")
    assert (
        "agents[0].alpha_decay" in problem and "give every field of Settings a default" in problem
    )
    report = check_agent(
        NeedsAlphaQLearning,
        "needs_alpha",
        agent_registry,
        settings={"alpha_decay": 0.5},
        episodes=2,
    )
    assert_checks_pass(report)


def test_an_agent_kind_declaring_too_little_is_named() -> None:
    class Hierarchical(QLearningAgent):
        uses_hierarchy = True

    class Unsure(QLearningAgent):
        keeps_models = "no"  # type: ignore[assignment]

    report = check_agent(Hierarchical, "hierarchical")
    (problem,) = problems_of(report, "Settings, uses_hierarchy")
    assert "does not extend HierarchyAgentSpec" in problem
    assert len(report.results) == 1
    (problem,) = problems_of(check_agent(Unsure, "unsure"), "Settings, uses_hierarchy")
    assert problem == "keeps_models is 'no'; declare it True or False"
