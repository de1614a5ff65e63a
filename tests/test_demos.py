"""Demonstrations: the file format, recording from the exact optimum and from an agent, and
every kind of bad demonstrations file (one clear message with file and line, exit 2).

Exact answers where they exist: an optimal Taxi demonstration is as long as the flat
optimum from its start, and every step is a transition the task gives positive probability.
"""

from __future__ import annotations

import dataclasses
import json
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from palm_framework.analysis.optimal import flat_optimum
from palm_framework.cli import main
from palm_framework.discovery.demos import (
    FORMAT,
    Demonstration,
    read_demonstrations,
    write_demonstrations,
)
from palm_framework.discovery.recording import (
    StartAt,
    record_agent,
    record_optimal,
    resample_task,
)
from palm_framework.domains.taxi import TaxiDomain
from palm_framework.errors import ProblemsError
from palm_framework.experiments.config import check_experiment, load_experiment
from palm_framework.hookspecs import hookimpl
from palm_framework.plugins import default_registry, load_plugins
from palm_framework.protocols import Task
from palm_framework.state import Action, State, StateLayout

ROOT = Path(__file__).resolve().parent.parent
FOUR_ROOMS = ROOT / "plugins" / "palm-example" / "experiments" / "four-rooms.json"


@pytest.fixture(scope="module")
def registry():
    return default_registry()


def header_of(experiment) -> dict[str, Any]:
    return {"domain": experiment.spec.domain, "options": experiment.options.model_dump(mode="json")}


def check_steps(task: Task, demo: Demonstration) -> None:
    """Every step of ``demo`` is an outcome of positive probability, with its reward."""
    assert task.initial_state() == demo.states[0]
    for state, action, reward, nxt in demo.transitions():
        assert action in task.actions(state)
        outcomes = [(p, r) for p, s, r in task.transitions(state, action) if s == nxt and p > 0]
        assert outcomes, f"{action} from {state} cannot lead to {nxt}"
        assert reward in [r for _, r in outcomes]
    assert task.is_terminal(demo.states[-1]) == demo.success
    assert not any(task.is_terminal(s) for s in demo.states[:-1])


def types_of(demo: Demonstration) -> list[tuple[type, ...]]:
    return [tuple(map(type, s.values)) for s in demo.states]


# --------------------------------------------------------------------------- round trips


def experiments(registry) -> dict[str, Any]:
    found = {
        "taxi": check_experiment(
            {
                "name": "taxi-2",
                "domain": "taxi",
                "options": {"layout": "small", "passengers": 2},
                "agents": [{"label": "q", "kind": "qlearning"}],
            },
            "taxi-2",
            registry,
        ),
        "taxi-fuel": load_experiment("taxi-fuel", registry),
        "cleanup": load_experiment("cleanup-2rooms-5x5-1target", registry),
    }
    return found


@pytest.mark.parametrize("name", ["taxi", "taxi-fuel", "cleanup", "four_rooms"])
def test_write_then_read_gives_equal_states(name: str, registry, tmp_path: Path) -> None:
    if name == "four_rooms":
        pytest.importorskip("palm_example")
        experiment = load_experiment(str(FOUR_ROOMS), registry)
    else:
        experiment = experiments(registry)[name]
    demos = record_optimal(experiment, 2, seed=3, starts="reachable")
    path = tmp_path / "demos.jsonl"
    write_demonstrations(path, demos, header_of(experiment))
    back = read_demonstrations(path, experiment.domain)
    assert back.domain == experiment.spec.domain
    assert list(back.demonstrations) == demos
    for mine, theirs in zip(demos, back.demonstrations, strict=True):
        assert types_of(theirs) == types_of(mine)  # True is not 1, "3" is not 3
        assert theirs.states == mine.states
        assert theirs.static_objects == mine.static_objects
        assert theirs.layout.objects == mine.layout.objects
    again = tmp_path / "again.jsonl"
    write_demonstrations(again, back.demonstrations, back.header)
    assert again.read_bytes() == path.read_bytes()


def test_tuple_and_numpy_values_round_trip(tmp_path: Path) -> None:
    layout = StateLayout({"thing": ["a"]}, {"thing": ("pos", "tag", "weight")})
    states = (
        State(layout, ((1, 2), "x", 0.1)),
        State(layout, ((np.int64(1), 3), None, 2.5)),
    )
    demo = Demonstration(
        "toy",
        layout,
        {"box": {"b": {"corner": (0, (1, 2))}}},
        states,
        (Action("move", ("a",)),),
        (-0.05,),
        True,
        7,
    )
    path = tmp_path / "toy.jsonl"
    write_demonstrations(path, [demo], {})
    back = read_demonstrations(path).demonstrations[0]
    assert back == demo
    assert back.states[1].values == ((1, 3), None, 2.5)
    assert type(back.states[1].values[0]) is tuple
    assert back.static_objects == {"box": {"b": {"corner": (0, (1, 2))}}}
    assert hash(back.states[0]) == hash(states[0])


def test_a_value_without_json_form_writes_nothing(tmp_path: Path) -> None:
    layout = StateLayout({"thing": ["a"]}, {"thing": ("v",)})
    demo = Demonstration("toy", layout, {}, (State(layout, (object(),)),), (), (), True)
    path = tmp_path / "out.jsonl"
    with pytest.raises(ValueError, match="no JSON form"):
        write_demonstrations(path, [demo], {})
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- optimal


def test_optimal_taxi_demonstrations_have_the_optimal_length(registry) -> None:
    experiment = load_experiment("taxi-classic", registry)
    domain = experiment.domain
    options = experiment.options.model_dump(mode="json")
    own = record_optimal(experiment, 2, seed=0, starts="task")
    assert [d.steps for d in own] == [15, 15]  # the classic task's optimum
    demos = record_optimal(experiment, 6, seed=0, starts="reachable")
    assert len({d.states[0] for d in demos}) == 6  # reachable starts differ
    for demo in demos:
        task = resample_task(domain, options, demo)
        assert isinstance(task, StartAt)
        assert demo.success
        assert demo.steps == flat_optimum(task)
        check_steps(task, demo)


def test_fickle_taxi_demonstrations_follow_the_true_model(registry) -> None:
    experiment = load_experiment("taxi-classic-fickle", registry)
    options = experiment.options.model_dump(mode="json")
    demos = record_optimal(experiment, 8, seed=2, starts="reachable")
    goals = {d.states[0].get("p0", "goal") for d in demos}
    assert len(goals) > 1  # the fickle passenger's goals are all reachable
    for demo in demos:
        assert demo.success
        check_steps(resample_task(experiment.domain, options, demo), demo)


def test_optimal_fuel_taxi_never_heads_for_an_empty_tank(registry) -> None:
    experiment = load_experiment("taxi-fuel", registry)
    options = experiment.options.model_dump(mode="json")
    demos = record_optimal(experiment, 8, seed=1, starts="reachable")
    for demo in demos:
        task = resample_task(experiment.domain, options, demo)
        assert demo.success and not task.is_failure(demo.states[-1])
        check_steps(task, demo)


def test_the_same_seed_gives_the_same_file(tmp_path: Path, capsys) -> None:
    files = [tmp_path / f"{n}.jsonl" for n in ("a", "b", "c")]
    for path, seed in zip(files, ("4", "4", "5"), strict=True):
        args = ["demos", "taxi-classic", "--episodes", "3", "--seed", seed, "--out", str(path)]
        assert main([*args, "--starts", "reachable"]) == 0
    out = capsys.readouterr().out
    assert "3 demonstration(s) of taxi-classic (optimal, starts reachable)" in out
    assert "3 reached the goal" in out
    assert files[0].read_bytes() == files[1].read_bytes()
    assert files[0].read_bytes() != files[2].read_bytes()
    header = json.loads(files[0].read_text().splitlines()[0])
    assert header["format"] == FORMAT and header["source"]["seed"] == 4
    assert header["episodes"] == 3


# --------------------------------------------------------------------------- agent


def test_agent_demonstrations_are_its_episodes_from_drawn_starts(registry) -> None:
    experiment = load_experiment("taxi-small", registry)
    options = experiment.options.model_dump(mode="json")
    demos = record_agent(experiment, None, registry, 2, 1, "reachable", train_episodes=20)
    assert demos == record_agent(experiment, "palm-et", registry, 2, 1, "reachable", 20)
    starts = [d.states[0] for d in demos]
    assert starts[0] != starts[1]
    for demo in demos:
        assert demo.success
        check_steps(resample_task(experiment.domain, options, demo), demo)


class _NoTransitions:
    """Taxi whose tasks hide their exact transitions, as a simulator-only plugin would."""

    name = "blind-taxi"
    Options = TaxiDomain.Options
    classes = TaxiDomain.classes
    primitives = TaxiDomain.primitives
    helpers = TaxiDomain.helpers

    def sample_task(self, options, rng):
        task = TaxiDomain().sample_task(options, rng)

        def transitions(state, action):
            raise NotImplementedError

        task.transitions = transitions
        return task


def test_a_task_without_exact_transitions_is_refused_by_name() -> None:
    plugin = types.ModuleType("blind")

    @hookimpl
    def register_domains(register) -> None:
        register("blind-taxi", _NoTransitions)

    plugin.register_domains = register_domains
    registry = load_plugins(
        only=("taxi", "hierarchies", "rmax", "qlearning"), extra=[("blind", plugin)]
    )
    data = {"name": "b", "domain": "blind-taxi", "agents": [{"label": "q", "kind": "qlearning"}]}
    experiment = check_experiment(data, "blind.json", registry)
    with pytest.raises(ProblemsError, match=r"blind-taxi.*no exact transitions.*--source optimal"):
        record_optimal(experiment, 1, 0)
    with pytest.raises(ProblemsError, match=r"no exact transitions.*--starts reachable"):
        record_agent(experiment, "q", registry, 1, 0, "reachable", 0)


# --------------------------------------------------------------------------- bad input


@pytest.fixture(scope="module")
def good_lines(registry, tmp_path_factory) -> list[str]:
    experiment = load_experiment("taxi-classic", registry)
    demos = record_optimal(experiment, 2, seed=0, starts="reachable")
    path = tmp_path_factory.mktemp("good") / "demos.jsonl"
    write_demonstrations(path, demos, header_of(experiment))
    return path.read_text(encoding="utf-8").splitlines()


def edit(lines: list[str], number: int, change) -> list[str]:
    """``lines`` with line ``number`` (from 1) parsed, changed, and written back."""
    out = list(lines)
    value = json.loads(out[number - 1])
    change(value)
    out[number - 1] = json.dumps(value)
    return out


def _set(path: list[Any], value: Any):
    def change(obj: Any) -> None:
        for key in path[:-1]:
            obj = obj[key]
        obj[path[-1]] = value

    return change


def _failed(obj: dict[str, Any]) -> None:
    obj["success"] = False


def _no_format(obj: dict[str, Any]) -> None:
    del obj["format"]


BAD: dict[str, tuple[Any, str, str]] = {
    # name: (how to break the good lines, where, what the message says)
    "truncated": (lambda ls: "\n".join(ls)[:-25], "line 3", "truncated"),
    "malformed JSON": (
        lambda ls: [ls[0], ls[1].replace('"states":', '"states" ', 1), ls[2]],
        "line 2, column",
        "malformed JSON: Expecting ':' delimiter",
    ),
    "not a header": (lambda ls: edit(ls, 1, _no_format), "line 1", "has no 'format'"),
    "wrong format": (lambda ls: edit(ls, 1, _set(["format"], "csv")), "line 1: format", "csv"),
    "wrong version": (lambda ls: edit(ls, 1, _set(["version"], 2)), "line 1: version", "version 2"),
    "short state": (
        lambda ls: edit(ls, 2, _set(["states", 3], [0, 1])),
        "line 2: states[3]",
        "has 2 value(s); the layout has 7",
    ),
    "lengths disagree": (
        lambda ls: edit(ls, 3, lambda o: o["rewards"].pop()),
        "line 3: rewards",
        "reward(s) for",
    ),
    "unknown action": (
        lambda ls: edit(ls, 2, _set(["actions", 1], ["fly", []])),
        "line 2: actions[1]",
        "unknown action 'fly'",
    ),
    "unknown object": (
        lambda ls: edit(ls, 3, _set(["actions", 0], ["pickup", ["p9"]])),
        "line 3: actions[0][1][0]",
        "unknown object 'p9'",
    ),
    "only failed": (lambda ls: edit(edit(ls, 2, _failed), 3, _failed), "", "only failed episodes"),
    "another domain": (
        lambda ls: edit(ls, 1, _set(["domain"], "cleanup")),
        "line 2: layout.attributes.taxi",
        "domain 'cleanup' declares no state class 'taxi'",
    ),
    "undeclared attribute": (
        lambda ls: edit(ls, 2, _set(["static_objects", "depot", "R", "colour"], "red")),
        "line 2: static_objects.depot",
        "no attribute 'colour'",
    ),
    "wrong value type": (
        lambda ls: edit(ls, 2, _set(["states", 0, 4], 1)),
        "line 2: states[0][4]",
        "p0.in_taxi is declared bool; got the number 1",
    ),
    "goal names no depot": (
        lambda ls: edit(ls, 3, _set(["states", 1, 5], "Q")),
        "line 3: states[1][5]",
        "p0.goal is declared a depot object's name or null; got the string 'Q'",
    ),
    "bad options": (
        lambda ls: edit(ls, 1, _set(["options", "layout"], "hexagon")),
        "line 1: options.layout",
        "Input should be 'small', 'classic', 'medium' or 'large'",
    ),
    "two files joined": (lambda ls: [*ls, ls[0]], "line 4", "a second header line"),
    "lost a line": (lambda ls: ls[:2], "line 1: episodes", "the header says 2 episode(s)"),
    "empty": (lambda ls: "", "", "the file is empty"),
}


@pytest.mark.parametrize("name", BAD)
def test_bad_demonstrations_file_is_one_clear_error(
    name: str, good_lines: list[str], tmp_path: Path, capsys
) -> None:
    breaker, where, says = BAD[name]
    broken = breaker(good_lines)
    text = broken if isinstance(broken, str) else "\n".join(broken) + "\n"
    path = tmp_path / "demos.jsonl"
    path.write_text(text, encoding="utf-8")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"error: {path}: {where}" in err
    assert says in err
    assert "Traceback" not in err
    assert all(line not in err for line in good_lines)  # no line is echoed whole


def test_the_good_file_validates(good_lines: list[str], tmp_path: Path, capsys) -> None:
    path = tmp_path / "demos.jsonl"
    path.write_text("\n".join(good_lines) + "\n", encoding="utf-8")
    assert main(["validate", str(path)]) == 0
    assert "ok:" in capsys.readouterr().out


def test_unreadable_and_non_utf8_files(tmp_path: Path, good_lines: list[str], capsys) -> None:
    missing = tmp_path / "missing.jsonl"
    assert main(["validate", str(missing)]) == 2
    assert f"{missing}: cannot read the file" in capsys.readouterr().err
    latin = tmp_path / "latin.jsonl"
    latin.write_bytes(("\n".join(good_lines[:2]) + "\n").encode() + b'{"x": "caf\xe9"}\n')
    assert main(["validate", str(latin)]) == 2
    assert f"{latin}: line 3: not UTF-8 text: byte 0xe9" in capsys.readouterr().err


def test_reading_for_another_domain_is_refused(good_lines: list[str], registry, tmp_path) -> None:
    path = tmp_path / "taxi.jsonl"
    path.write_text("\n".join(good_lines) + "\n", encoding="utf-8")
    cleanup = registry.domain("cleanup")()
    with pytest.raises(ProblemsError, match="line 1: domain: demonstrations of domain 'taxi'"):
        read_demonstrations(path, cleanup)
    assert len(read_demonstrations(path, TaxiDomain()).successful()) == 2


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--episodes", "0"], "--episodes: must be at least 1"),
        (["--agent", "palm-et"], "--agent: needs --source agent"),
        (["--option", "layout=hexagon"], "--option.layout"),
        (["--source", "agent", "--agent", "nobody"], "--agent: no agent labelled so"),
        (["--source", "optimal", "--train-episodes", "5"], "--train-episodes: needs --source"),
        (["--option", "passengers=0"], "--option.passengers"),
    ],
)
def test_bad_demos_arguments_write_nothing(args, says, tmp_path: Path, capsys) -> None:
    out = tmp_path / "demos.jsonl"
    assert main(["demos", "taxi-small", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
    assert not out.exists()


def test_an_unwritable_out_is_one_error(tmp_path: Path, capsys) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    assert main(["demos", "taxi-small", "--episodes", "1", "--out", str(out)]) == 2
    assert f"{out}: cannot write the file" in capsys.readouterr().err
    assert list(out.iterdir()) == []
    assert [p.name for p in tmp_path.iterdir()] == ["taken"]


def test_demonstration_lengths_must_agree() -> None:
    layout = StateLayout({"thing": ["a"]}, {"thing": ("v",)})
    with pytest.raises(ValueError, match="one state more than actions"):
        Demonstration("toy", layout, {}, (State(layout, (1,)),), (Action("go"),), (0.0,), True)
    assert dataclasses.is_dataclass(Demonstration)


def test_the_docs_example_is_what_palm_demos_writes(tmp_path: Path, capsys) -> None:
    out = tmp_path / "taxi-demos.jsonl"
    args = ["--episodes", "3", "--seed", "0", "--starts", "reachable", "--out", str(out)]
    assert main(["demos", "taxi-classic-fickle", *args]) == 0
    assert out.read_bytes() == (ROOT / "docs" / "examples" / "taxi-demos.jsonl").read_bytes()


def test_a_goal_out_of_reach_is_one_error_and_writes_nothing(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demos.jsonl"
    dry = ["--option", "fuel_start=1", "--option", "fuel_station=[4,0]"]  # one move of fuel
    assert main(["demos", "taxi-fuel", *dry, "--episodes", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "error: taxi-fuel: demonstration 0: no policy surely reaches the goal" in err
    assert "nothing was written" in err and not out.exists()
