"""Declared capabilities, refused by name; the agent's guard rails; the agent's layering.

A task is a simulator unless it declares more (protocols.py): a small simulator-only Taxi,
defined here, has the Task core and nothing else, and every command that needs exact
transitions refuses it with one line, exit 2.  A planner that raises or answers with an
action its subtask does not offer stops the run with a message naming it, its subtask, the
state (feature by feature) and the trial, exit 2, the finished rows kept.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from palm_framework import cli
from palm_framework.discovery.learn import LearningSettings, learn_task_graph
from palm_framework.discovery.recording import record_optimal
from palm_framework.domains.taxi import TaxiDomain
from palm_framework.errors import PluginFault, ProblemsError
from palm_framework.experiments.config import LoadModels, attach_models, check_experiment
from palm_framework.experiments.runner import read_rows, run_experiment, run_trial
from palm_framework.hookspecs import hookimpl
from palm_framework.learners.rmax import RMax
from palm_framework.planners.value_iteration import ValueIterationSettings
from palm_framework.plugins import load_plugins
from palm_framework.protocols import (
    ExportsCounts,
    HasFailure,
    HasStartDistribution,
    HasTransitions,
    SamplesStarts,
    Task,
)

ROOT = Path(__file__).resolve().parent.parent
BUILT_INS = ("taxi", "hierarchies", "rmax", "value_iteration", "palm", "qlearning")


class SimulatedTaxi:
    """A Taxi task seen through the Task core only: it can be run, not solved exactly."""

    def __init__(self, task: Any) -> None:
        self._task = task
        self.domain = "sim-taxi"
        self.layout = task.layout
        self.static_objects = task.static_objects
        self.step_cap = task.step_cap

    def initial_state(self) -> Any:
        return self._task.initial_state()

    def actions(self, state: Any) -> Any:
        return self._task.actions(state)

    def step(self, state: Any, action: Any, rng: np.random.Generator) -> Any:
        return self._task.step(state, action, rng)

    def is_terminal(self, state: Any) -> bool:
        return self._task.is_terminal(state)

    def render(self, state: Any) -> str:
        return self._task.render(state)

    def helper(self, name: str) -> Any:
        return self._task.helper(name)


class SimulatorTaxiDomain(TaxiDomain):
    """Taxi, but its tasks are simulators only."""

    name = "sim-taxi"

    def sample_task(self, options: Any, rng: np.random.Generator) -> Any:
        return SimulatedTaxi(super().sample_task(options, rng))


class RaisingPlanner:
    """Takes the first offered child 60 times, then raises."""

    Settings = ValueIterationSettings

    def __init__(self, settings: Any, rng: np.random.Generator) -> None:
        self.calls = 0

    def plan(self, model: Any, state: int) -> int:
        self.calls += 1
        if self.calls > 60:
            raise ValueError("the planner's own bug")
        return model.actions(state)[0]


class StrayPlanner:
    """Answers with an action id no subtask offers."""

    Settings = ValueIterationSettings

    def __init__(self, settings: Any, rng: np.random.Generator) -> None:
        pass

    def plan(self, model: Any, state: int) -> int:
        return 1000 + max(model.actions(state))


class PlainRMax:
    """R-MAX without ExportsCounts: it learns, but cannot save or load what it learned."""

    Settings = RMax.Settings

    def __init__(self, settings: Any, context: Any) -> None:
        self._inner = RMax(settings, context)

    @property
    def model(self) -> Any:
        return self._inner.model

    def update(self, state: int, action: int, next_state: int, reward: float, k: int) -> bool:
        return self._inner.update(state, action, next_state, reward, k)

    def is_known(self, state: int, action: int) -> bool:
        return self._inner.is_known(state, action)


def _plugin() -> types.ModuleType:
    module = types.ModuleType("capability_plugin")

    @hookimpl
    def register_domains(register: Any) -> None:
        register("sim-taxi", SimulatorTaxiDomain)

    @hookimpl
    def register_planners(register: Any) -> None:
        register("raising", RaisingPlanner)
        register("stray", StrayPlanner)

    @hookimpl
    def register_learners(register: Any) -> None:
        register("plain_rmax", PlainRMax)

    module.register_domains = register_domains  # type: ignore[attr-defined]
    module.register_planners = register_planners  # type: ignore[attr-defined]
    module.register_learners = register_learners  # type: ignore[attr-defined]
    return module


@pytest.fixture(scope="module")
def registry() -> Any:
    found = load_plugins(only=BUILT_INS, extra=[("capabilities", _plugin())])
    assert found.problems == []
    return found


@pytest.fixture
def sim_hierarchy(tmp_path: Path) -> Path:
    """taxi-expert, for the simulator-only domain."""
    data = json.loads((ROOT / "hierarchies" / "taxi-expert.json").read_text(encoding="utf-8"))
    data.pop("$schema", None)
    data["domain"] = "sim-taxi"
    path = tmp_path / "sim-taxi-expert.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def experiment(domain: str, agents: list[dict[str, Any]], **more: Any) -> dict[str, Any]:
    return {
        "name": "caps",
        "domain": domain,
        "options": {"layout": "small"},
        "agents": agents,
        "trials": 1,
        "episodes": 3,
        **more,
    }


def run_cli(registry: Any, monkeypatch: Any, capsys: Any, *argv: str) -> tuple[int, str, str]:
    monkeypatch.setattr(cli, "_registry", lambda args: registry)
    monkeypatch.setenv("PALM_REPORT", "0")
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path: Path, data: dict[str, Any], name: str = "exp.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- capabilities


def test_a_simulator_is_a_task_without_the_exact_capabilities(registry) -> None:
    options = SimulatorTaxiDomain.Options(layout="small")
    task = SimulatorTaxiDomain().sample_task(options, np.random.default_rng(0))
    exact = TaxiDomain().sample_task(options, np.random.default_rng(0))
    assert isinstance(task, Task) and isinstance(exact, Task)
    assert not isinstance(task, HasTransitions | HasFailure)
    assert isinstance(exact, HasTransitions) and isinstance(exact, HasFailure)
    assert not isinstance(exact, HasStartDistribution | SamplesStarts)
    assert issubclass(RMax, ExportsCounts) and not issubclass(PlainRMax, ExportsCounts)


def test_palm_optimum_refuses_a_simulator_by_name(
    registry, sim_hierarchy, tmp_path, monkeypatch, capsys
) -> None:
    path = write(
        tmp_path, experiment("sim-taxi", [{"label": "p", "hierarchy": str(sim_hierarchy)}])
    )
    code, out, err = run_cli(registry, monkeypatch, capsys, "optimum", str(path))
    assert code == 2 and out == ""
    assert err.count("error:") == 1 and "Traceback" not in err
    assert "palm optimum needs the task's exact transitions" in err
    assert "HasTransitions" in err and "sim-taxi" in err


def test_given_models_refuse_a_simulator_when_loaded(registry, sim_hierarchy) -> None:
    agent = {"label": "g", "hierarchy": str(sim_hierarchy), "given_models": ["navigate"]}
    with pytest.raises(ProblemsError) as caught:
        check_experiment(experiment("sim-taxi", [agent]), "exp.json", registry)
    (problem,) = caught.value.problems
    assert problem.path == "agents[0].given_models"
    assert "HasTransitions" in problem.message and "sim-taxi" in problem.message
    # the same agent on Taxi itself loads
    taxi = {**agent, "hierarchy": "taxi-expert"}
    assert check_experiment(experiment("taxi", [taxi]), "exp.json", registry).agents


def test_saved_models_refuse_a_learner_that_cannot_load_them(registry, tmp_path) -> None:
    saved = tmp_path / "models"
    source = check_experiment(
        experiment("taxi", [{"label": "p", "hierarchy": "taxi-expert"}]), "a.json", registry
    )
    run_experiment(source, registry, tmp_path / "run", save_models=saved)
    folder = saved / "p" / "trial-0"
    files = sorted(folder.glob("*.model.json"))
    assert files
    for file in files:  # as if saved by a learner of that name: the files fit plain_rmax
        data = json.loads(file.read_text(encoding="utf-8"))
        data["signature"]["learner"] = data["learner"]["name"] = "plain_rmax"
        file.write_text(json.dumps(data), encoding="utf-8")
    plain = {"defaults": {"learner": {"name": "plain_rmax"}}}
    agent = {"label": "q", "hierarchy": "taxi-expert", "overrides": plain}
    with pytest.raises(ProblemsError) as caught:
        check_experiment(
            experiment("taxi", [{**agent, "load_models": {"folder": str(folder)}}]),
            "b.json",
            registry,
        )
    messages = {p.path: p.message for p in caught.value.problems}
    assert set(messages) == {"agents[0].load_models"}
    assert "learner 'plain_rmax' cannot load saved models" in messages["agents[0].load_models"]
    assert "ExportsCounts" in messages["agents[0].load_models"]
    # --load-models on the command line: refused alike
    loaded = check_experiment(experiment("taxi", [agent]), "b.json", registry)
    with pytest.raises(ProblemsError) as caught:
        attach_models(
            loaded, LoadModels(folder=str(folder)), "command line", "--load-models", registry
        )
    assert {p.path for p in caught.value.problems} == {"--load-models"}


def test_phase1_exact_models_refuse_a_simulator(registry) -> None:
    taxi = check_experiment(
        experiment("taxi", [{"label": "p", "hierarchy": "taxi-expert"}]), "t.json", registry
    )
    demos = record_optimal(taxi, 3, 0)
    options = {"layout": "small"}
    with pytest.raises(ProblemsError) as caught:
        learn_task_graph(demos, SimulatorTaxiDomain(), LearningSettings(models="exact"), options)
    assert "models 'exact' need the task's exact transitions" in str(caught.value)
    assert learn_task_graph(demos, TaxiDomain(), LearningSettings(models="exact"), options)


# --------------------------------------------------------------------------- guard rails


def _with_planner(name: str) -> dict[str, Any]:
    planner = {"subtasks": {"navigate": {"planner": {"name": name}}}}
    return {"label": "p", "hierarchy": "taxi-expert", "overrides": planner, "step_cap": 20}


def test_a_raising_planner_is_named_with_subtask_state_and_trial(
    registry, tmp_path, monkeypatch, capsys
) -> None:
    path = write(tmp_path, experiment("taxi", [_with_planner("raising")], episodes=10))
    out = tmp_path / "run"
    code, _, err = run_cli(
        registry, monkeypatch, capsys, "run", str(path), "--out", str(out), "--quiet",
        "--no-plot", "--jobs", "1",
    )  # fmt: skip
    assert code == 2 and "Traceback" not in err
    assert "agent 'p', trial 0, episode " in err
    assert "planner 'raising' of subtask navigate(" in err
    assert "raised ValueError: the planner's own bug" in err
    assert "at state taxi.x=" in err and "p0.in_taxi=" in err
    rows = read_rows(out / "episodes.csv")  # what was finished is kept
    assert 1 <= len(rows) < 10 and all(int(r["steps"]) <= 20 for r in rows)
    assert f"episode {len(rows) + 1}:" in err


def test_a_planner_choosing_an_action_not_offered_is_named(registry) -> None:
    exp = check_experiment(experiment("taxi", [_with_planner("stray")]), "s.json", registry)
    with pytest.raises(PluginFault) as caught:
        list(run_trial(exp, exp.agents[0], 0, registry))
    message = str(caught.value)
    assert message.startswith("agent 'p', trial 0, episode 1: planner 'stray' of subtask navigate(")
    assert "which is not offered here" in message and "taxi.y=" in message


def test_palm_run_warns_when_an_agent_never_reached_the_goal(
    registry, tmp_path, monkeypatch, capsys
) -> None:
    agents = [
        {"label": "capped", "kind": "qlearning", "step_cap": 1},
        {"label": "fine", "hierarchy": "taxi-expert"},
    ]
    path = write(tmp_path, experiment("taxi", agents))
    out = tmp_path / "run"
    code, _, err = run_cli(
        registry, monkeypatch, capsys, "run", str(path), "--out", str(out), "--quiet", "--no-plot"
    )
    assert code == 0
    warned = [line for line in err.splitlines() if "reached the goal" in line]
    assert warned == [
        "warning: agent capped: none of its 3 episodes reached the goal (check its hierarchy's "
        "goals and 'when' conditions, the step cap, its settings)"
    ]
    summary = (out / "summary.md").read_text(encoding="utf-8")
    assert "**Warning:** agent capped: none of its 3 episodes reached the goal" in summary
    assert "agent fine:" not in summary


def test_palm_run_names_the_subtasks_that_can_never_reach_their_goal(
    registry, tmp_path, monkeypatch, capsys
) -> None:
    hierarchy = json.loads((ROOT / "hierarchies" / "taxi-expert.json").read_text())
    hierarchy["name"] = "taxi-nav-off-the-grid"
    hierarchy["subtasks"]["navigate"]["goal"] = "taxi.x == d.x + 10 and taxi.y == d.y"
    nav = write(tmp_path, hierarchy, "nav.json")
    agents = [
        {"label": "lost", "hierarchy": str(nav)},
        {"label": "fine", "hierarchy": "taxi-expert"},
    ]
    path = write(tmp_path, experiment("taxi", agents))
    code, _, err = run_cli(
        registry, monkeypatch, capsys, "run", str(path), "--out", str(tmp_path / "run"),
        "--quiet", "--no-plot",
    )  # fmt: skip
    assert code == 0
    named = [line for line in err.splitlines() if "exact analysis" in line]
    assert named == [
        "warning: agent lost: the exact analysis of trial 0's task finds that navigate(B), "
        "navigate(G), navigate(R), navigate(Y) can never reach their goals (a goal true at none "
        "of the reachable states)"
    ]


# --------------------------------------------------------------------------- strict settings


@pytest.mark.parametrize(
    ("change", "path"),
    [
        ({"trials": "2"}, "trials"),
        (
            {"options": {"layout": "small", "fickle_probability": "0.1"}},
            "options.fickle_probability",
        ),
        (
            {"agents": [{"label": "q", "kind": "qlearning", "params": {"epsilon": "1e-6"}}]},
            "agents[0].params.epsilon",
        ),
        (
            {
                "agents": [
                    {
                        "label": "p",
                        "hierarchy": "taxi-expert",
                        "overrides": {
                            "defaults": {
                                "planner": {
                                    "name": "value_iteration",
                                    "params": {"max_delta": "1e-6"},
                                }
                            }
                        },
                    }
                ]
            },
            "defaults.planner.params.max_delta",
        ),
    ],
)
def test_a_number_written_as_a_string_is_refused(registry, change, path) -> None:
    data = {**experiment("taxi", [{"label": "p", "hierarchy": "taxi-expert"}]), **change}
    with pytest.raises(ProblemsError) as caught:
        check_experiment(data, "exp.json", registry)
    (problem,) = caught.value.problems
    assert problem.path == path
    assert "expected" in problem.message or "valid number" in problem.message


# --------------------------------------------------------------------------- layering

LOWER = ("palm_framework.agent", "palm_framework.baselines")
HIGHER = ("palm_framework.analysis", "palm_framework.transfer", "palm_framework.experiments")


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
    return found


def test_agents_import_no_analysis_transfer_or_experiments() -> None:
    files = [p for package in LOWER for p in (ROOT / package.replace(".", "/")).glob("*.py")]
    assert len(files) >= 8
    offending = {
        f"{p.relative_to(ROOT)}: {name}"
        for p in files
        for name in _imports(p)
        if name.startswith(HIGHER)
    }
    assert offending == set()
    # nor anything they import, transitively
    code = (
        "import sys, palm_framework.agent.palm, palm_framework.agent.episode, "
        "palm_framework.baselines; "
        f"print(sorted(m for m in sys.modules if m.startswith({HIGHER!r})))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


# --------------------------------------------------------------------------- old files


def test_a_run_folder_written_by_the_old_main_still_loads(registry) -> None:
    """Before agent kinds, experiment.json wrote every field for every agent."""
    old = experiment(
        "taxi",
        [
            {
                "label": "q",
                "kind": "qlearning",
                "params": {"learning_rate": 0.1},
                "wait_for_children": True,
                "overrides": {"defaults": {}, "subtasks": {}},
                "given_models": [],
            },
            {
                "label": "p",
                "kind": "palm",
                "hierarchy": "taxi-expert",
                "params": {},
                "wait_for_children": True,
                "overrides": {"defaults": {}, "subtasks": {}},
                "given_models": [],
            },
        ],
    )
    q, p = check_experiment(old, "experiment.json", registry).agents
    assert (q.spec.kind, q.hierarchy, q.spec.params.learning_rate) == ("qlearning", None, 0.1)
    assert p.spec.kind == "palm" and p.hierarchy is not None
    # at any other value such a field is refused, at its place
    old["agents"][0]["wait_for_children"] = False
    with pytest.raises(ProblemsError) as caught:
        check_experiment(old, "experiment.json", registry)
    assert [p.path for p in caught.value.problems] == ["agents[0].wait_for_children"]


# --------------------------------------------------------------------------- registration


class _NoSpec:
    Settings = ValueIterationSettings  # not an agent entry
    uses_hierarchy = keeps_models = False

    @classmethod
    def build(cls, settings: Any, context: Any) -> Any:
        return None


class _ClaimsModels(_NoSpec):
    from palm_framework.agent.spec import HierarchyAgentSpec as Settings  # no ModelAgentSpec

    uses_hierarchy = keeps_models = True


class _NoBuild:
    from palm_framework.agent.spec import AgentSpec as Settings

    uses_hierarchy = keeps_models = False


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        (_NoSpec, "_NoSpec.Settings must be a subclass of palm_framework.agent.spec.AgentSpec"),
        (_ClaimsModels, "Settings must extend palm_framework.agent.spec.ModelAgentSpec"),
        (_NoBuild, "_NoBuild.build(settings, context) is missing"),
    ],
)
def test_an_agent_kind_that_does_not_declare_what_the_core_needs_is_refused(
    kind: Any, message: str
) -> None:
    module = types.ModuleType("bad_kind")

    @hookimpl
    def register_agents(register: Any) -> None:
        register("bad", kind)

    module.register_agents = register_agents  # type: ignore[attr-defined]
    registry = load_plugins(only=(), extra=[("bad_kind", module)])
    assert "bad" not in registry.agents
    (problem,) = registry.problems
    assert message in problem.message
