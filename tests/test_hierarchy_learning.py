"""Phases 1 and 2: action models, CATs, the decomposition, the learned task graph, Phase 2.

The yardsticks are exact: Taxi's rules say what each action changes and checks; the paper's
HT is the structure HierGen found; ET written as a task graph must convert to a hierarchy that
acts exactly as hierarchies/taxi-expert.json does.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from palm_framework.analysis.optimal import GroundModel, reachable_states, recursive_optimum
from palm_framework.cli import main
from palm_framework.discovery import (
    LearningSettings,
    learn_task_graph,
    read_task_graph,
    record_optimal,
    to_hierarchy,
)
from palm_framework.discovery.action_models import (
    exact_samples,
    follower_pairs,
    learn_action_models,
)
from palm_framework.discovery.cat import END, START, build_cat, trajectory, ultimate_actions
from palm_framework.discovery.decompose import Knowledge, decompose
from palm_framework.discovery.goals import learn_classifier
from palm_framework.discovery.variables import vocabulary_of
from palm_framework.experiments.config import load_experiment
from palm_framework.hierarchy.graph import subtask_graph
from palm_framework.hierarchy.loader import check_hierarchy, load_hierarchy
from palm_framework.hierarchy.schema import HierarchySpec
from palm_framework.plugins import load_plugins
from palm_framework.state import Action

ROOT = Path(__file__).resolve().parent.parent
EXPERT_GRAPH = ROOT / "docs" / "examples" / "taxi-expert.task-graph.json"


@pytest.fixture(scope="module")
def registry():
    return load_plugins(only=["taxi", "cleanup", "hierarchies", "value_iteration", "rmax", "palm"])


@pytest.fixture(scope="module")
def fickle(registry):
    return load_experiment("taxi-classic-fickle", registry)


@pytest.fixture(scope="module")
def demos(fickle):
    """The 20 demonstrations the shipped taxi-learned.json was learned from."""
    return record_optimal(fickle, 20, 0, starts="reachable")


@pytest.fixture(scope="module")
def learned(demos, fickle):
    return learn_task_graph(demos, fickle.domain, options=fickle.options.model_dump())


@pytest.fixture(scope="module")
def exact_models(fickle):
    task = fickle.domain.sample_task(fickle.options, np.random.default_rng(0))
    states = reachable_states(task)
    vocab = vocabulary_of(fickle.domain, [task.layout])
    samples = exact_samples(task, states)
    return task, vocab, learn_action_models(samples, vocab), follower_pairs(samples)


def run_rows(spec: dict, tmp_path: Path, name: str) -> list[dict[str, str]]:
    """Run an experiment given as a dict in this process; its episodes.csv rows, timing
    columns left out."""
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(spec), encoding="utf-8")
    folder = tmp_path / f"run-{name}"
    argv = ["run", str(path), "--out", str(folder), "--jobs", "1", "--quiet", "--no-plot"]
    assert main([*argv, "--no-report"]) == 0
    with (folder / "episodes.csv").open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return [{k: v for k, v in r.items() if k not in ("seconds", "plan_seconds")} for r in rows]


# --------------------------------------------------------------------------- action models


def test_exact_action_models_are_taxis_rules(exact_models) -> None:
    _, vocab, models, _ = exact_models
    assert vocab.singletons == {"taxi"}  # a passenger is an action's argument
    pickup, putdown = models["pickup"], models["putdown"]
    assert pickup.changes == {"$0.in_taxi"}
    assert pickup.parents["$0.in_taxi"] == {"$0.x", "$0.y", "taxi.x", "taxi.y"}
    assert pickup.sets_constant == {"$0.in_taxi": True}
    assert putdown.parents["$0.in_taxi"] == {"$0.in_taxi", "taxi.x", "taxi.y"}
    assert putdown.sets_constant == {"$0.in_taxi": False}
    # classic Taxi's walls are all vertical: a move north or south depends on y alone
    assert models["north"].parents["taxi.y"] == {"taxi.y"}
    assert models["east"].parents["taxi.x"] == {"taxi.x", "taxi.y"}
    # a rider moves with the taxi; a fickle rider's goal changes at random
    assert models["east"].changes == {"taxi.x", "passenger.x", "passenger.goal"}
    assert "passenger.goal" in models["east"].random_effects
    assert "passenger.in_taxi" in models["east"].parents["passenger.x"]


def test_a_riding_passenger_follows_the_taxi(exact_models) -> None:
    *_, followers = exact_models
    assert (("p0", "x"), ("taxi", "x")) in followers
    assert (("taxi", "x"), ("p0", "x")) not in followers


def test_learned_models_agree_with_exact_ones(learned, exact_models) -> None:
    """Exploration around 20 demonstrations finds the same parents as the exact models."""
    _, _, exact, _ = exact_models
    for name in ("pickup", "putdown", "north", "east"):
        for effect in ("$0.in_taxi", "taxi.x", "taxi.y"):
            if effect in exact[name].parents:
                assert learned.models[name].parents[effect] == exact[name].parents[effect]


# --------------------------------------------------------------------------- CAT and segments


def _episode(task, moves_to_passenger, moves_to_goal):
    """States and actions of a scripted episode from the task's start."""
    rng = np.random.default_rng(0)
    state = task.initial_state()
    states, actions = [state], []
    for name in [*moves_to_passenger, "pickup", *moves_to_goal, "putdown"]:
        action = Action(name, ("p0",)) if name in ("pickup", "putdown") else Action(name)
        state, _, _ = task.step(state, action, rng)
        states.append(state)
        actions.append(action)
    return states, actions


@pytest.fixture(scope="module")
def scripted(registry, exact_models):
    """Classic Taxi without fickleness: from (0, 3) to B (3, 0), pick up, then to R (0, 4)."""
    from palm_framework.domains.taxi import TaxiDomain, TaxiOptions

    task = TaxiDomain().sample_task(TaxiOptions(), np.random.default_rng(0))
    to_b = ["south", "east", "east", "east", "south", "south"]
    to_r = ["north", "north", "west", "west", "west", "north", "north"]
    states, actions = _episode(task, to_b, to_r)
    assert task.is_terminal(states[-1]) and len(actions) == 15  # the optimum
    _, _, models, followers = exact_models
    return task, states, actions, models, followers


def test_cat_edges(scripted) -> None:
    _, states, actions, models, _ = scripted
    traj = trajectory(states, actions, models)
    goal = {("p0", "in_taxi"), ("p0", "x"), ("p0", "y")}
    cat = build_cat(traj, goal)
    pickup, putdown = 6, 14
    assert str(actions[pickup]) == "pickup(p0)" and str(actions[putdown]) == "putdown(p0)"
    assert ("p0", "in_taxi") in cat.edges[pickup, putdown]["vars"]
    # the pickup checks where the taxi is: the last east move set x, the last south move y
    assert cat.edges[3, pickup]["vars"] == {("taxi", "x")}
    assert cat.edges[5, pickup]["vars"] == {("taxi", "y")}
    assert cat.edges[START, pickup]["vars"] >= {("p0", "x"), ("p0", "y")}
    # the end checks the goal: the last moves set the rider's position, the putdown in_taxi
    assert cat.edges[putdown, END]["vars"] == {("p0", "in_taxi")}
    assert ("p0", "y") in cat.edges[13, END]["vars"]
    # the ultimate actions: the last west (x), the last north (y) and the putdown
    assert ultimate_actions(cat) == [11, 13, 14]
    assert nx.is_directed_acyclic_graph(cat)


def test_decomposition_of_one_episode(scripted) -> None:
    _, states, actions, models, followers = scripted
    traj = trajectory(states, actions, models)
    goal = {("p0", "in_taxi"): False, ("p0", "x"): 0, ("p0", "y"): 4}
    root = decompose(traj, Knowledge(models, frozenset(followers)), goal)
    get, drive, putdown = root.children
    assert (get.start, get.end, drive.start, drive.end) == (0, 7, 7, 14)
    assert get.goal == {("p0", "in_taxi"): True}
    assert drive.leaf and drive.goal == {("taxi", "x"): 0, ("taxi", "y"): 4}
    assert putdown.primitive and str(actions[putdown.start]) == "putdown(p0)"
    nav, pickup = get.children
    assert nav.leaf and nav.goal == {("taxi", "x"): 3, ("taxi", "y"): 0}
    assert pickup.primitive


# --------------------------------------------------------------------------- goals


def test_learned_root_goal_is_the_tasks_goal(learned, fickle) -> None:
    """On every reachable state, the learned goal holds exactly where the task is done."""
    goal = learned.root_goal
    assert goal is not None
    task = fickle.domain.sample_task(fickle.options, np.random.default_rng(0))
    for state in reachable_states(task):
        assert all(t.holds(state, "p0", task.static_objects, task) for t in goal.templates) == (
            task.is_terminal(state)
        )


def test_classifier_refuses_what_no_conjunction_separates(exact_models) -> None:
    task, vocab, _, _ = exact_models
    states = reachable_states(task)[:20]
    same = [(s, task.static_objects, None) for s in states]
    assert learn_classifier(vocab, same, same) is None


# --------------------------------------------------------------------------- the task graph


def task_graph_of(name: str) -> nx.DiGraph:
    """A shipped hierarchy's subtask graph, primitives labelled by name, subtasks alike."""
    spec = HierarchySpec.model_validate_json(
        (ROOT / "hierarchies" / f"{name}.json").read_text(encoding="utf-8")
    )
    graph = subtask_graph(spec)
    for node, data in graph.nodes(data=True):
        data["label"] = node if data["primitive"] else "subtask"
    return graph


def same_structure(a: nx.DiGraph, b: nx.DiGraph) -> bool:
    """Isomorphic, with primitives matched by name and subtasks by nothing."""
    return nx.is_isomorphic(a, b, node_match=lambda x, y: x["label"] == y["label"])


def test_learned_task_graph_has_hts_structure(learned, registry) -> None:
    graph = learned.task_graph
    assert same_structure(graph.to_networkx(), task_graph_of("taxi-hiergen"))
    root = graph.nodes[graph.root]
    drives = [n for n in graph.nodes.values() if n.params == {"x": "int", "y": "int"}]
    assert len(drives) == 1
    assert drives[0].goal == "taxi.x == x and taxi.y == y"
    assert drives[0].relevant == ["taxi.x", "taxi.y"]
    calls = {c.task: c for c in root.children}
    assert calls[drives[0].name].args == {"x": "p.goal.x", "y": "p.goal.y"}
    get = next(n for n in graph.nodes.values() if n.params == {"p": "passenger"})
    assert get.goal == "p.in_taxi"
    assert {c.task: c.args for c in get.children}[drives[0].name] == {"x": "p.x", "y": "p.y"}


def test_a_different_structure_is_not_taken_for_hts() -> None:
    assert not same_structure(task_graph_of("taxi-expert"), task_graph_of("taxi-hiergen"))


@pytest.mark.parametrize("n", [5, 10])
def test_fewer_demonstrations(n, demos, fickle, registry) -> None:
    """The structure holds with 10 demonstrations (and with these seeds 5; see the docs)."""
    result = learn_task_graph(demos[:n], fickle.domain, options=fickle.options.model_dump())
    assert same_structure(result.task_graph.to_networkx(), task_graph_of("taxi-hiergen"))


def test_shipped_learned_hierarchy_is_what_the_commands_write(learned, fickle, tmp_path) -> None:
    """hierarchies/taxi-learned.json comes from the commands docs/hierarchy-learning.md
    quotes; learning again must give the same file."""
    shipped = json.loads((ROOT / "hierarchies" / "taxi-learned.json").read_text("utf-8"))
    graph = learned.task_graph
    graph.name = "taxi-learned"
    again = to_hierarchy(graph, fickle.domain)
    # $schema points at the repository's docs, which an installed package does not carry
    assert shipped.pop("$schema") == "../docs/hierarchy.schema.json"
    again.pop("$schema")
    assert again == shipped


def test_learned_hierarchy_validates_and_is_as_good_as_ht(learned, fickle, registry) -> None:
    data = to_hierarchy(learned.task_graph, fickle.domain)
    hierarchy = check_hierarchy(json.loads(json.dumps(data)), "learned", registry)
    task = fickle.domain.sample_task(fickle.options, np.random.default_rng(0))
    ground = GroundModel(task)
    ht = load_hierarchy("taxi-hiergen", registry)
    assert recursive_optimum(hierarchy, task, ground) == pytest.approx(
        recursive_optimum(ht, task, ground), abs=1e-9
    )


def test_learning_is_deterministic(demos, fickle) -> None:
    options = fickle.options.model_dump()
    a = learn_task_graph(demos, fickle.domain, LearningSettings(seed=3), options)
    b = learn_task_graph(demos, fickle.domain, LearningSettings(seed=3), options)
    assert a.task_graph.to_json() == b.task_graph.to_json()


# --------------------------------------------------------------------------- Phase 2


def test_phase2_converts_et_to_et(registry, tmp_path) -> None:
    """ET as an expert's task graph: the same recursive optimum as taxi-expert.json and,
    under the same seed, the same episodes."""
    out = tmp_path / "et.json"
    assert main(["convert", str(EXPERT_GRAPH), "--out", str(out)]) == 0
    converted = load_hierarchy(out, registry)
    expert = load_hierarchy("taxi-expert", registry)
    experiment = load_experiment("taxi-classic-fickle", registry)
    task = experiment.domain.sample_task(experiment.options, np.random.default_rng(0))
    ground = GroundModel(task)
    assert recursive_optimum(converted, task, ground) == pytest.approx(
        recursive_optimum(expert, task, ground), abs=1e-12
    )
    rows = {}
    for name, hierarchy in (("expert", "taxi-expert"), ("converted", str(out))):
        spec = {
            "name": f"round-trip-{name}",
            "domain": "taxi",
            "options": {"layout": "classic", "fickle_probability": 0.05},
            "agents": [{"label": "palm-et", "hierarchy": hierarchy}],
            "trials": 2,
            "episodes": 120,
            "seed": 4,
        }
        rows[name] = run_rows(spec, tmp_path, name)
    assert rows["expert"] == rows["converted"]
    assert len(rows["expert"]) == 2 * 120


def test_convert_names_its_features_as_the_graph_does(registry, tmp_path) -> None:
    graph, _ = read_task_graph(EXPERT_GRAPH)
    data = to_hierarchy(graph, registry.domain("taxi")())
    assert data["subtasks"]["put"]["state"] == {
        "p_in_taxi": "p.in_taxi",
        "taxi_at": "depot_at(taxi.x, taxi.y)",
        "p_at": "'taxi' if p.in_taxi else depot_at(p.x, p.y)",
        "p_goal": "p.goal",
    }
    assert data["subtasks"]["navigate"]["state"] == {"taxi_x": "taxi.x", "taxi_y": "taxi.y"}
    assert list(data["subtasks"]) == ["root", "get", "put", "navigate"]


# --------------------------------------------------------------------------- bad input


def _graph_with(tmp_path: Path, change) -> Path:
    data = json.loads(EXPERT_GRAPH.read_text(encoding="utf-8"))
    change(data)
    path = tmp_path / "graph.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (
            lambda d: d["nodes"]["navigate"]["children"].append({"task": "get"}),
            "nodes.get.children: cycle: get -> navigate -> get",
        ),
        (
            lambda d: d["nodes"]["get"]["children"].append({"task": "pick_up"}),
            "nodes.get.children[2].task: 'pick_up' is neither a node of this graph nor a "
            "primitive of domain 'taxi'; did you mean 'pickup'?",
        ),
        (lambda d: d.update(format="palm-hierarchy"), "format: not a task graph file"),
        (lambda d: d["nodes"]["get"].update(goal="p.in_taxy"), "nodes.get.goal"),
        (lambda d: d.update(domain="texi"), "domain: "),
    ],
    ids=["cycle", "unknown-primitive", "format", "bad-expression", "unknown-domain"],
)
def test_bad_task_graphs(change, expected, tmp_path, capsys) -> None:
    path = _graph_with(tmp_path, change)
    out = tmp_path / "out.json"
    assert main(["convert", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: {expected}" in err
    assert "Traceback" not in err
    assert not out.exists()


def test_bad_demonstrations_write_nothing(tmp_path, capsys) -> None:
    demos = tmp_path / "demos.jsonl"
    assert main(["demos", "taxi-small", "--episodes", "3", "--out", str(demos)]) == 0
    text = demos.read_text(encoding="utf-8")
    demos.write_text(text[: len(text) - 25], encoding="utf-8")  # cut inside the last line
    out = tmp_path / "learned.json"
    assert main(["learn-hierarchy", str(demos), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{demos}: line 4" in err and "Traceback" not in err
    assert not out.exists()


def test_only_failed_demonstrations(tmp_path, capsys) -> None:
    demos = tmp_path / "demos.jsonl"
    assert main(["demos", "taxi-small", "--episodes", "2", "--out", str(demos)]) == 0
    lines = demos.read_text(encoding="utf-8").splitlines()
    failed = [lines[0]] + [ln.replace('"success":true', '"success":false') for ln in lines[1:]]
    demos.write_text("\n".join(failed) + "\n", encoding="utf-8")
    out = tmp_path / "learned.json"
    assert main(["learn-hierarchy", str(demos), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{demos}: only failed episodes" in err and "Traceback" not in err
    assert not out.exists()


# --------------------------------------------------------------------------- other domains


def test_four_rooms_end_to_end(tmp_path, capsys) -> None:
    """The example plugin's domain: recorded, learned, validated and run by PALM."""
    pytest.importorskip("palm_example")
    experiment = ROOT / "plugins" / "palm-example" / "experiments" / "four-rooms.json"
    demos, learned = tmp_path / "rooms.jsonl", tmp_path / "rooms-learned.json"
    assert main(["demos", str(experiment), "--starts", "reachable", "--out", str(demos)]) == 0
    assert main(["learn-hierarchy", str(demos), "--out", str(learned)]) == 0
    printed = capsys.readouterr().out
    assert "goal:     agent.x == goal.x and agent.y == goal.y" in printed
    spec = json.loads(experiment.read_text(encoding="utf-8"))
    spec["agents"] = [{"label": "palm-learned", "hierarchy": str(learned)}]
    spec["trials"] = 1
    steps = [int(r["steps"]) for r in run_rows(spec, tmp_path, "rooms")]
    assert steps[-10:] == [20] * 10  # the example's optimum: "optimal episodes take 20 steps"


def test_palm_settles_on_the_learned_hierarchy(tmp_path) -> None:
    """PALM on hierarchies/taxi-learned.json, fickle classic Taxi: the last 50 episodes of
    three trials within 5% of the hierarchy's recursive optimum (17.4978, HT's)."""
    spec = json.loads((ROOT / "experiments" / "learned-taxi-fickle.json").read_text("utf-8"))
    spec["agents"] = [a for a in spec["agents"] if a["label"] == "palm-learned"]
    spec["trials"] = 3
    rows = run_rows(spec, tmp_path, "learned")
    settled = [int(r["steps"]) for r in rows if int(r["episode"]) > 250]
    assert len(settled) == 3 * 50
    assert np.mean(settled) <= 1.05 * 17.4978
