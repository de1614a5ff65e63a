"""Transfer of subtask models: saved files, loading into a new task, given and pretrained models."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from palm_framework.abstract_space import Ending
from palm_framework.agent.palm import PalmAgent, SubtaskModel
from palm_framework.cli import main
from palm_framework.experiments.config import check_experiment, load_experiment
from palm_framework.experiments.runner import (
    early_and_cumulative,
    make_agent,
    read_rows,
    run_experiment,
    trial_task,
)
from palm_framework.hierarchy.loader import check_hierarchy
from palm_framework.plugins import default_registry
from palm_framework.protocols import IMAGINED
from palm_framework.transfer.keys import key_from_json, key_to_json
from palm_framework.transfer.store import (
    SUFFIX,
    install,
    read_model_file,
    save_models,
)

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def registry():
    return default_registry()


def trained(registry, experiment: str, label: str, episodes: int) -> PalmAgent:
    exp = load_experiment(experiment, registry, [label])
    palm, env_rng = make_agent(exp, exp.agents[0], trial_task(exp, 0), 0, registry)
    for _ in range(episodes):
        palm.run_episode(env_rng)
    return palm


def fresh(registry, experiment: str, label: str, seed: int = 99) -> PalmAgent:
    exp = load_experiment(experiment, registry, [label])
    return PalmAgent(exp.agents[0].hierarchy, trial_task(exp, 0), registry, seed)


def by_keys(model: SubtaskModel) -> dict:
    """A model's content in keys: per state its ending and children, per pair its outcomes."""
    space, learned = model.space, model.learner.model
    out = {}
    for s, key in enumerate(space.state_keys):
        pairs = {}
        for a in space.applicable[s]:
            pairs[space.action_keys[a]] = sorted(
                (
                    o.probability,
                    "imagined" if o.next_state == IMAGINED else space.state_keys[o.next_state],
                    o.reward,
                    o.k,
                )
                for o in learned.outcomes(s, a)
            )
        out[key] = (space.endings[s], pairs)
    return out


def solved(model: SubtaskModel, start: object) -> tuple[dict, dict]:
    """Values and greedy child sets (by key) of every state planned from ``start``."""
    space = model.space
    ids, values, q = model.planner.solve(model.learner.model, space.state_id(start))
    value_of = {space.state_keys[s]: round(float(v), 9) for s, v in zip(ids, values, strict=True)}
    greedy = {}
    for s, per_action in q.items():
        best = max(per_action.values())
        greedy[space.state_keys[s]] = {
            space.action_keys[a] for a, v in per_action.items() if v >= best - 1e-9
        }
    return value_of, greedy


def test_keys_round_trip_through_json() -> None:
    key = (None, (("taxi", "R"), ("B", "G")), 3, True, ("$p",))
    text = json.dumps(key_to_json(key))
    assert key_from_json(json.loads(text)) == key
    with pytest.raises(TypeError, match="JSON cannot hold"):
        key_to_json((object(),))


def test_a_saved_model_loads_back_to_the_same_values_and_greedy_actions(registry, tmp_path) -> None:
    palm = trained(registry, "taxi-classic", "palm-et", 40)
    written = save_models(palm, tmp_path)
    assert sorted(p.name for p in written) == sorted(
        f"{n}{SUFFIX}"
        for n in ["root", "get", "put", "navigate(R)", "navigate(G)", "navigate(B)", "navigate(Y)"]
    )
    again = fresh(registry, "taxi-classic", "palm-et")
    for path in written:
        install(again, read_model_file(path))
    assert set(again.models) == set(palm.models)
    start = palm.task.initial_state()
    for key, model in palm.models.items():
        loaded = again.models[key]
        assert by_keys(loaded) == by_keys(model), key
        assert loaded.learner.known_pairs() == model.learner.known_pairs() > 0
        node = palm.grounder.ground(key[0], ("p0",) if key[0] in ("get", "put") else key[1])
        abstract = node.abstract(start)
        if model.space.state_id(abstract) is not None and node.ending(start) is Ending.RUNNING:
            assert solved(loaded, abstract) == solved(model, abstract), key


def test_cli_saves_models_and_a_new_run_starts_from_them(tmp_path, capsys) -> None:
    models = tmp_path / "models"
    args = ["run", "taxi-small", "--agents", "palm-et", "--trials", "1", "--quiet"]
    assert main([*args, "--episodes", "40", "--out", str(tmp_path / "a")]) == 0
    out_b = ["--episodes", "40", "--out", str(tmp_path / "b"), "--save-models", str(models)]
    assert main([*args, *out_b]) == 0
    folder = models / "palm-et" / "trial-0"
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        f"{n}{SUFFIX}" for n in ["root", "get", "put", *(f"navigate({d})" for d in "RGBY")]
    )
    fresh_run = [int(r["steps"]) for r in read_rows(tmp_path / "b" / "episodes.csv")]
    # saving models changes nothing in the run; an agent that knows nothing explores long
    assert fresh_run == [int(r["steps"]) for r in read_rows(tmp_path / "a" / "episodes.csv")]
    assert fresh_run[0] > 10 * 6
    out_c = ["--episodes", "3", "--out", str(tmp_path / "c"), "--load-models", str(folder)]
    assert main([*args, *out_c]) == 0
    loaded_run = [int(r["steps"]) for r in read_rows(tmp_path / "c" / "episodes.csv")]
    # Optimal is 6 (3 moves, pickup, 1 move, putdown); the loaded models may still try a
    # pair that is not yet known, but never relearn from scratch.
    assert all(steps >= 6 for steps in loaded_run), loaded_run
    assert sum(loaded_run) * 3 < sum(fresh_run[:3]), (loaded_run, fresh_run[:3])
    written = json.loads((tmp_path / "c" / "experiment.json").read_text())
    assert written["agents"][0]["load_models"] == {"folder": str(folder.resolve())}
    # The run folder's experiment.json starts from the same models again, to the same rows.
    again = ["run", str(tmp_path / "c" / "experiment.json"), "--quiet", "--out"]
    assert main([*again, str(tmp_path / "d")]) == 0
    assert [int(r["steps"]) for r in read_rows(tmp_path / "d" / "episodes.csv")] == loaded_run
    capsys.readouterr()


def test_loading_only_named_subtasks(registry, tmp_path) -> None:
    palm = trained(registry, "taxi-classic", "palm-et", 40)
    save_models(palm, tmp_path)
    data = load_experiment("taxi-classic", registry, ["palm-et"]).spec.model_dump(by_alias=True)
    data["agents"][0]["load_models"] = {"folder": str(tmp_path), "subtasks": ["navigate"]}
    exp = check_experiment(data, "exp.json", registry, ["palm-et"])
    assert sorted(r.data.label for r in exp.agents[0].loaded) == [
        "navigate(B)",
        "navigate(G)",
        "navigate(R)",
        "navigate(Y)",
    ]
    agent, _ = make_agent(exp, exp.agents[0], trial_task(exp, 0), 0, registry)
    assert sorted(k[0] for k in agent.models) == ["navigate"] * 4


def test_bad_load_requests_are_clear_errors(tmp_path, capsys) -> None:
    args = ["run", "taxi-small", "--agents", "palm-et", "--trials", "1", "--episodes", "2"]
    args += ["--quiet", "--out", str(tmp_path / "out")]
    assert main([*args, "--load-subtasks", "navigate"]) == 2
    assert "--load-subtasks: needs --load-models DIR" in capsys.readouterr().err
    assert main([*args, "--load-models", str(tmp_path / "none")]) == 2
    assert "--load-models: no such folder of model files" in capsys.readouterr().err
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / f"root{SUFFIX}").write_text('{"format": "palm-model/1", "subtask": 3}')
    assert main([*args, "--load-models", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert f"m/root{SUFFIX}: subtask: expected a string, got the number 3" in err
    assert "missing required field 'counts'" in err
    assert "Traceback" not in err
    (tmp_path / "m" / f"root{SUFFIX}").write_text('{"format": "palm-model/9"}')
    assert main([*args, "--load-models", str(tmp_path / "m")]) == 2
    assert "unsupported model format 'palm-model/9'" in capsys.readouterr().err


def test_a_model_of_another_abstraction_is_refused_saying_what_differs(
    registry, tmp_path, capsys
) -> None:
    palm = trained(registry, "taxi-small", "palm-et", 10)
    save_models(palm, tmp_path / "m")
    data = json.loads((ROOT / "hierarchies" / "taxi-expert.json").read_text())
    data.pop("$schema")
    data["subtasks"]["navigate"]["state"] = {"x": "taxi.x", "y": "taxi.y + 0"}
    data["subtasks"]["get"]["pseudo_rewards"] = {"goal": 5}
    (tmp_path / "h.json").write_text(json.dumps(data))
    experiment = {
        "name": "x",
        "domain": "taxi",
        "options": {"layout": "small"},
        "agents": [{"label": "et", "hierarchy": str(tmp_path / "h.json")}],
        "trials": 1,
        "episodes": 1,
    }
    (tmp_path / "e.json").write_text(json.dumps(experiment))
    out = ["--quiet", "--out", str(tmp_path / "o"), "--load-models", str(tmp_path / "m")]
    out += ["--load-subtasks", "navigate,get,put,root"]  # named: each one must fit
    assert main(["run", str(tmp_path / "e.json"), *out]) == 2
    err = capsys.readouterr().err
    assert (
        f"navigate(B){SUFFIX}: signature: the saved model of navigate(B) does not fit subtask "
        f"'navigate' of {tmp_path / 'h.json'}: state feature 'y' was 'taxi.y', is now "
        "'taxi.y + 0'"
    ) in err
    assert "get.model.json: signature: the saved model of get does not fit" in err
    assert "pseudo_rewards was {'goal': 10.0, 'failure': -10.0, 'step': 0.0}, is now " in err
    assert "root.model.json" not in err and "put.model.json" not in err
    assert not (tmp_path / "o").exists()


def test_removing_a_child_discards_only_the_transitions_through_it(registry, tmp_path) -> None:
    palm = trained(registry, "taxi-fuel", "palm-et-fuel-from-et", 150)
    save_models(palm, tmp_path)
    saved = read_model_file(tmp_path / f"root{SUFFIX}")
    through = [p for p in saved.data.counts.pairs if p.action[0] == "get_fuel"]
    others = [p for p in saved.data.counts.pairs if p.action[0] != "get_fuel"]
    assert through and others
    data = json.loads((ROOT / "hierarchies" / "taxi-fuel-expert.json").read_text())
    data.pop("$schema")
    data["subtasks"]["root"]["children"].pop()  # get_fuel
    del data["subtasks"]["get_fuel"]
    hierarchy = check_hierarchy(data, "no-fuel-stop.json", registry)
    agent = PalmAgent(hierarchy, palm.task, registry, 5)
    report = install(agent, saved)
    assert (report.pairs, report.dropped_pairs) == (len(others), len(through))
    assert report.dropped_children == ("get_fuel",)
    model = agent.models[("root", ())]
    space = model.space
    assert all(key[0] != "get_fuel" for key in space.action_keys)
    old = palm.models[("root", ())]
    for pair in others:
        s = space.state_id(key_from_json(pair.state))
        a = space.action_keys.index(key_from_json(pair.action))
        assert model.learner.tries(s, a) == pair.n
        old_s = old.space.state_id(key_from_json(pair.state))
        old_a = old.space.action_keys.index(key_from_json(pair.action))
        assert model.learner.is_known(s, a) == old.learner.is_known(old_s, old_a)
    assert len(space.state_keys) == len(saved.data.states)


def test_a_given_navigation_model_is_the_exact_one(registry) -> None:
    data = {
        "name": "given",
        "domain": "taxi",
        "options": {"layout": "classic", "correct_move_probability": 0.8},
        "agents": [{"label": "g", "hierarchy": "taxi-expert", "given_models": ["navigate"]}],
        "trials": 1,
        "episodes": 1,
    }
    exp = check_experiment(data, "given.json", registry)
    task = trial_task(exp, 0)
    palm, env_rng = make_agent(exp, exp.agents[0], task, 0, registry)
    palm.run_episode(env_rng)
    model = palm.models[("navigate", ("R",))]
    space, learned = model.space, model.learner.model
    assert space.num_states == 25
    assert sorted(k for k, e in zip(space.state_keys, space.endings, strict=True) if e) == [(0, 4)]
    east = space.action_keys.index(("east", ()))
    # From (0, 2): east with 0.8, north and south 0.1 each, no wall around.
    outs = {
        space.state_keys[o.next_state]: o.probability
        for o in learned.outcomes(space.state_id((0, 2)), east)
    }
    assert outs == pytest.approx({(1, 2): 0.8, (0, 3): 0.1, (0, 1): 0.1})
    # From (0, 0): the wall stops east, the border stops south: (0, 0) keeps 0.9.
    outs = {
        space.state_keys[o.next_state]: o.probability
        for o in learned.outcomes(space.state_id((0, 0)), east)
    }
    assert outs == pytest.approx({(0, 0): 0.9, (0, 1): 0.1})
    north = space.action_keys.index(("north", ()))
    (reward,) = {
        o.reward
        for o in learned.outcomes(space.state_id((0, 3)), north)
        if space.state_keys[o.next_state] == (0, 4)
    }
    assert reward == 10.0
    assert palm.known_fraction()["navigate(R)"] == 1.0
    version = learned.version
    palm.run_episode(env_rng)
    assert learned.version == version  # nothing is learned in a given model


def test_given_models_need_primitive_children(registry) -> None:
    data = {
        "name": "given",
        "domain": "taxi",
        "agents": [{"label": "g", "hierarchy": "taxi-expert", "given_models": ["nav", "get"]}],
    }
    with pytest.raises(Exception) as info:
        check_experiment(data, "given.json", registry)
    shown = [str(p) for p in info.value.problems]
    assert shown == [
        "given.json: agents[0].given_models[0]: the hierarchy has no subtask 'nav'\n    text: nav",
        "given.json: agents[0].given_models[1]: subtask 'get' has subtask children; a given "
        "model needs every child to be a primitive\n    text: get",
    ]


def test_pretraining_must_fit_the_agent(registry) -> None:
    data = {
        "name": "pre",
        "domain": "taxi",
        "agents": [
            {
                "label": "p",
                "hierarchy": "taxi-expert",
                "pretrain": {"hierarchy": "taxi-hiergen", "episodes": 2, "subtasks": ["navigate"]},
            }
        ],
    }
    with pytest.raises(Exception) as info:
        check_experiment(data, "pre.json", registry)
    assert [str(p) for p in info.value.problems] == [
        "pre.json: agents[0].pretrain.subtasks[0]: hierarchy 'taxi-hiergen' has no subtask "
        "'navigate'"
    ]


def test_pretrained_navigation_is_carried_and_nothing_else(registry) -> None:
    data = {
        "name": "pre",
        "domain": "taxi",
        "options": {"layout": "classic"},
        "agents": [
            {
                "label": "p",
                "hierarchy": "taxi-expert",
                "pretrain": {
                    "options": {"passengers": 2},
                    "tasks": 2,
                    "episodes": 5,
                    "subtasks": ["navigate"],
                },
            }
        ],
    }
    exp = check_experiment(data, "pre.json", registry)
    pre = exp.agents[0].pretrain
    assert pre is not None and pre.options.passengers == 2  # type: ignore[attr-defined]
    assert pre.options.layout == "classic"  # type: ignore[attr-defined]
    agent, _ = make_agent(exp, exp.agents[0], trial_task(exp, 0), 0, registry)
    assert {k[0] for k in agent.models} == {"navigate"}
    assert all(m.learner.known_pairs() > 0 for m in agent.models.values())
    again, _ = make_agent(exp, exp.agents[0], trial_task(exp, 0), 0, registry)
    assert {k: by_keys(m) for k, m in again.models.items()} == {
        k: by_keys(m) for k, m in agent.models.items()
    }  # pretraining is seeded like everything else


def test_given_and_transferred_navigation_jumpstart_on_classic(registry, tmp_path) -> None:
    """The small version of the taxi-large figure (see docs for the full command)."""
    data = {
        "name": "jumpstart",
        "domain": "taxi",
        "options": {"layout": "classic"},
        "agents": [
            {"label": "et", "hierarchy": "taxi-expert"},
            {"label": "given", "hierarchy": "taxi-expert", "given_models": ["navigate"]},
            {
                "label": "transferred",
                "hierarchy": "taxi-expert",
                "pretrain": {
                    "options": {"passengers": 2},
                    "episodes": 20,
                    "subtasks": ["navigate"],
                },
            },
        ],
        "trials": 5,
        "episodes": 25,
    }
    exp = check_experiment(data, "jumpstart.json", registry)
    figures = early_and_cumulative(read_rows(run_experiment(exp, registry, tmp_path)), 10)
    et_first, et_total = figures["et"]
    for label in ("given", "transferred"):
        first, total = figures[label]
        assert first.mean - first.half_width > et_first.mean + et_first.half_width, label
        assert total.mean - total.half_width > et_total.mean + et_total.half_width, label


def test_a_whole_folder_loads_what_fits_and_says_what_it_dropped(registry, tmp_path, capsys):
    palm = trained(registry, "taxi-classic", "palm-et", 60)
    save_models(palm, tmp_path / "m")
    out = ["--trials", "1", "--episodes", "3", "--quiet", "--no-plot", "--load-models"]
    out += [str(tmp_path / "m"), "--out", str(tmp_path / "o")]
    # the fuel root sees the tank and fails on an empty one: ET's root does not fit
    assert main(["run", "taxi-fuel", "--agents", "palm-et-fuel", *out]) == 0
    err = capsys.readouterr().err
    assert (
        f"warning: {tmp_path / 'm' / 'root'}{SUFFIX}: signature: dropped: the saved model of "
        "root does not fit subtask 'root' of hierarchy 'taxi-fuel-expert': state feature "
        "'fuel' (taxi.fuel) is new; failure was absent, is now 'taxi.fuel == 0'"
    ) in err
    # one note on loading (3 episodes of fuel Taxi may also warn that none reached the goal)
    assert err.count("warning:") - err.count("episodes reached the goal") == 1, err
    written = json.loads((tmp_path / "o" / "experiment.json").read_text())
    assert written["agents"][0]["load_models"] == {"folder": str((tmp_path / "m").resolve())}
    exp = load_experiment(str(tmp_path / "o" / "experiment.json"), registry)
    assert sorted(r.data.label for r in exp.agents[0].loaded) == sorted(
        ["get", "put", *(f"navigate({d})" for d in "RGBY")]
    )
    # nothing that fits is an error, as before
    for path in (tmp_path / "m").iterdir():
        if path.name != f"root{SUFFIX}":
            path.unlink()
    out[-1] = str(tmp_path / "o2")
    assert main(["run", "taxi-fuel", "--agents", "palm-et-fuel", *out]) == 2
    err = capsys.readouterr().err
    assert "error: " in err and "does not fit subtask 'root'" in err and "Traceback" not in err


def test_loading_counts_made_with_another_m_warns(registry, tmp_path, capsys) -> None:
    palm = trained(registry, "taxi-small", "palm-et", 10)
    save_models(palm, tmp_path / "m")
    data = json.loads((ROOT / "hierarchies" / "taxi-expert.json").read_text())
    data.pop("$schema")
    data["subtasks"]["navigate"]["learner"] = {"name": "rmax", "params": {"m": 10}}
    (tmp_path / "h.json").write_text(json.dumps(data))
    experiment = {
        "name": "x",
        "domain": "taxi",
        "options": {"layout": "small"},
        "agents": [{"label": "et", "hierarchy": str(tmp_path / "h.json")}],
        "trials": 1,
        "episodes": 1,
    }
    (tmp_path / "e.json").write_text(json.dumps(experiment))
    out = ["--quiet", "--no-plot", "--out", str(tmp_path / "o"), "--load-models"]
    assert main(["run", str(tmp_path / "e.json"), *out, str(tmp_path / "m")]) == 0
    err = capsys.readouterr().err
    navigations = sorted(p.name for p in (tmp_path / "m").glob("navigate*"))
    assert navigations
    for name in navigations:
        assert (
            f"warning: {tmp_path / 'm' / name}: counts.m: the counts were made with m = 5, but "
            "this subtask's learner has m = 10: pairs with 5 to 9 samples start unknown"
        ) in err
    assert err.count("warning:") == len(navigations), err


def test_a_fully_loaded_agent_acts_as_the_one_that_saved_it(registry, tmp_path) -> None:
    # After 100 episodes ET's put still has unknown pairs at Y, and at B its plan ties
    # navigate(R) (the goal in 8 steps) with navigate(Y) (an unknown pair's vmax = 10 in 8):
    # the saving agent's draw took navigate(R).  The file records that choice, so the
    # loaded agent takes it too instead of exploring (77, 31, 31, 31, then 15 steps before).
    exp = load_experiment("taxi-classic", registry, ["palm-et"])
    saver, env = make_agent(exp, exp.agents[0], trial_task(exp, 0), 0, registry)
    for _ in range(100):
        saver.run_episode(env)
    save_models(saver, tmp_path)
    after = [saver.run_episode(env).steps for _ in range(5)]
    assert after == [15] * 5
    put = json.loads((tmp_path / f"put{SUFFIX}").read_text())
    at_b = next(s for s in put["states"] if s["key"] == ["B", "taxi", "R"])
    assert at_b["choice"] == ["navigate", ["R"]]
    data = exp.spec.model_dump(by_alias=True)
    data["agents"][0]["load_models"] = {"folder": str(tmp_path)}
    loaded_exp = check_experiment(data, "exp.json", registry, ["palm-et"])
    loaded, env = make_agent(loaded_exp, loaded_exp.agents[0], trial_task(exp, 0), 0, registry)
    assert [loaded.run_episode(env).steps for _ in range(5)] == after
    # without the recorded choices the loaded planner draws its own ties, and explores
    for path in tmp_path.glob(f"*{SUFFIX}"):
        content = json.loads(path.read_text())
        for state in content["states"]:
            state.pop("choice", None)
        path.write_text(json.dumps(content))
    loaded_exp = check_experiment(data, "exp.json", registry, ["palm-et"])
    drawn, env = make_agent(loaded_exp, loaded_exp.agents[0], trial_task(exp, 0), 0, registry)
    assert [drawn.run_episode(env).steps for _ in range(5)] == [77, 31, 31, 31, 15]
