"""PALM's domains as Gymnasium environments (palm_framework.envs): the API, and the same
episodes as the PALM tasks themselves."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.wrappers import RecordEpisodeStatistics, TimeLimit  # noqa: E402

from palm_framework.domains.taxi import TaxiDomain  # noqa: E402
from palm_framework.envs import ENV_IDS, GENERIC_ID, PalmEnv  # noqa: E402
from palm_framework.errors import ProblemsError  # noqa: E402
from palm_framework.experiments.config import PRESET_FOLDER  # noqa: E402
from palm_framework.plugins import UnknownPluginError  # noqa: E402
from palm_framework.state import Action  # noqa: E402

IDS = [env.id for env in ENV_IDS]


def _four_rooms_installed() -> bool:
    try:
        import palm_example  # noqa: F401
    except ImportError:
        return False
    return True


# --------------------------------------------------------------------------- the checker


@pytest.mark.parametrize("env_id", IDS)
def test_every_id_passes_check_env(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker's warning fails the test too
        check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", ["palm/Taxi2Fickle-v0", "palm/Cleanup-v0"])
def test_dict_observations_pass_check_env(env_id: str) -> None:
    env = gym.make(env_id, observation="dict", render_mode="ansi")
    assert isinstance(env.observation_space, gym.spaces.Dict)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", ["palm/Taxi-v0", "palm/CleanupTwoRooms-v0"])
def test_sampled_starts_pass_check_env(env_id: str) -> None:
    env = gym.make(env_id, starts="sample", include_static=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (env.unwrapped.task.layout.size,)  # the state alone
    assert env.unwrapped.decode(obs) == env.unwrapped.state


@pytest.mark.skipif(not _four_rooms_installed(), reason="the example plugin is not installed")
def test_a_plugins_domain_gets_an_env() -> None:
    """four_rooms (plugins/palm-example) declares its values; its goal is drawn per reset."""
    env = gym.make(GENERIC_ID, domain="four_rooms", layout="small", goal="random")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    goals = set()
    for seed in range(8):
        env.reset(seed=seed)
        goal = env.unwrapped.task.static_objects["goal"]["goal"]
        goals.add((goal["x"], goal["y"]))
    assert len(goals) > 1
    assert env.unwrapped.metadata["render_modes"] == ["ansi"]  # it draws no pictures


def test_ids_mirror_the_presets() -> None:
    for env in ENV_IDS:
        if env.preset is None:
            continue
        preset = json.loads((PRESET_FOLDER / f"{env.preset}.json").read_text(encoding="utf-8"))
        assert (preset["domain"], preset["options"]) == (env.domain, env.options), env.id


def test_the_docs_list_every_id() -> None:
    from pathlib import Path

    page = Path(__file__).resolve().parent.parent / "docs" / "gymnasium.md"
    text = page.read_text(encoding="utf-8")
    for env in ENV_IDS:
        options = ", ".join(f"{k}={v!r}" for k, v in env.options.items())
        assert f"| `{env.id}` | `{env.domain}` | {options} |" in text, env.id
    assert f"`{GENERIC_ID}`" in text


# --------------------------------------------------------------------------- seeds and episodes


def _walk(env, seed: int, steps: int, action_seed: int = 0):
    """Observations, rewards and flags of one run of random actions after reset(seed)."""
    actions = np.random.default_rng(action_seed).integers(env.action_space.n, size=steps)
    obs, _ = env.reset(seed=seed)
    out = [obs.tolist()]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(int(a))
        out.append((obs.tolist(), reward, terminated, truncated))
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize(
    ("env_id", "options"),
    [("palm/TaxiFickle-v0", {"correct_move_probability": 0.8}), ("palm/Cleanup-v0", {})],
)
def test_reset_seed_reproduces_the_episode(env_id: str, options: dict) -> None:
    first = _walk(gym.make(env_id, **options), seed=5, steps=60)
    env = gym.make(env_id, **options)
    _walk(env, seed=9, steps=10)  # another episode first: nothing carries over
    assert _walk(env, seed=5, steps=60) == first
    assert _walk(env, seed=6, steps=60) != first


def test_reset_draws_a_task_from_the_seed() -> None:
    """Cleanup's room colors and positions are drawn: different seeds, different tasks."""
    env = gym.make("palm/Cleanup-v0")
    starts = {tuple(env.reset(seed=seed)[0].tolist()) for seed in range(6)}
    assert len(starts) == 6


@pytest.mark.parametrize(
    ("env_id", "options"),
    [
        ("palm/TaxiFickle-v0", {"correct_move_probability": 0.85}),
        ("palm/Taxi2Fickle-v0", {}),
        ("palm/TaxiFuel-v0", {}),
        ("palm/CleanupTwoRooms-v0", {}),
    ],
)
def test_an_episode_is_the_tasks_episode(env_id: str, options: dict) -> None:
    """The env's steps and rewards equal the PALM task's, stepped directly with the same
    actions and a generator seeded as Gymnasium seeds ``np_random``."""
    env = gym.make(env_id, **options)
    raw = env.unwrapped
    seed, actions = 11, np.random.default_rng(1).integers(env.action_space.n, size=120)
    obs, _ = env.reset(seed=seed)

    rng = np.random.default_rng(seed)
    task = raw.domain.sample_task(raw.options, rng)
    state = task.initial_state()
    assert raw.decode(obs) == state
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(int(a))
        state, want_reward, want_terminal = task.step(state, raw.actions[a], rng)
        assert raw.decode(obs) == state
        assert (reward, terminated) == (want_reward, want_terminal)
        assert info["goal"] == (want_terminal and not info["failure"])
        if terminated or truncated:
            break


@pytest.mark.parametrize("env_id", ["palm/Taxi2Fickle-v0", "palm/TaxiFuel-v0", "palm/Cleanup-v0"])
@pytest.mark.parametrize("observation", ["multidiscrete", "dict"])
def test_observations_decode_back_to_the_state(env_id: str, observation: str) -> None:
    env = gym.make(env_id, observation=observation)
    raw = env.unwrapped
    env.action_space.seed(3)
    obs, _ = env.reset(seed=3)
    for _ in range(40):
        assert obs in env.observation_space
        assert raw.decode(obs) == raw.state
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()


def test_a_vector_observation_shows_attribute_values() -> None:
    """Integers are observed as they are, other values as their index in the declared list."""
    env = gym.make("palm/Taxi-v0")
    obs, _ = env.reset(seed=0)
    shown = dict(zip(env.unwrapped.codec.names, obs.tolist(), strict=True))
    assert shown["taxi.x"] == 0 and shown["taxi.y"] == 3  # the classic start
    assert (shown["p0.x"], shown["p0.y"], shown["p0.in_taxi"]) == (3, 0, 0)  # waiting on B
    assert shown["p0.goal"] == ["R", "G", "B", "Y"].index("R")
    assert (shown["G.x"], shown["G.y"]) == (4, 4)  # a static depot


def test_sampled_starts_are_reachable_and_seeded() -> None:
    """starts='sample': a non-terminal state reachable in the task, drawn from np_random."""
    from palm_framework.analysis.optimal import reachable_states

    env = gym.make("palm/Taxi-v0", starts="sample")
    raw = env.unwrapped
    allowed = {s for s in reachable_states(raw.task) if not raw.task.is_terminal(s)}
    starts = []
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        assert raw.state in allowed and raw.decode(obs) == raw.state
        starts.append(raw.state)
    assert len(set(starts)) > 10
    assert [raw.decode(env.reset(seed=seed)[0]) for seed in range(20)] == starts
    fixed = gym.make("palm/Taxi-v0").unwrapped  # starts="task": the task's initial state
    for seed in range(5):
        fixed.reset(seed=seed)
        assert fixed.state == fixed.task.initial_state()


def test_starts_must_be_known() -> None:
    with pytest.raises(ValueError, match="starts must be one of task, sample"):
        gym.make("palm/Taxi-v0", starts="random")


# --------------------------------------------------------------------------- ends of episodes


def test_goal_is_reported_in_info() -> None:
    """Small Taxi: the taxi at (0, 4), the passenger at B (0, 1) bound for R (0, 2)."""
    env = gym.make("palm/TaxiSmall-v0")
    names = env.unwrapped.action_names
    env.reset(seed=0)
    plan = ["south", "south", "south", "pickup(p0)", "north", "putdown(p0)"]
    for name in plan:
        _, reward, terminated, truncated, info = env.step(names.index(name))
    assert (terminated, truncated, info) == (True, False, {"goal": True, "failure": False})
    assert reward == pytest.approx(-0.05 + 1.0)


def test_an_empty_tank_is_a_failure() -> None:
    env = gym.make("palm/TaxiFuel-v0")  # 8 units at the start
    north = env.unwrapped.action_names.index("north")
    env.reset(seed=0)
    for _ in range(8):
        _, _, terminated, truncated, info = env.step(north)
    assert (terminated, truncated, info) == (True, False, {"goal": False, "failure": True})


def test_truncated_at_the_tasks_step_cap() -> None:
    env = gym.make("palm/Taxi-v0", step_cap=5)
    west = env.unwrapped.action_names.index("west")  # (0, 3): the border stops it
    env.reset(seed=0)
    flags = [env.step(west)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]


# --------------------------------------------------------------------------- Gymnasium's tools


@pytest.mark.parametrize("env_id", IDS)
def test_a_random_agent_with_gymnasiums_wrappers(env_id: str) -> None:
    env = RecordEpisodeStatistics(TimeLimit(gym.make(env_id), max_episode_steps=30))
    env.action_space.seed(0)
    for episode in range(2):
        _, _ = env.reset(seed=episode)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert obs in env.observation_space
            total += reward
            done = terminated or truncated
        assert info["episode"]["l"] <= 30
        assert info["episode"]["r"] == pytest.approx(total)
    assert len(env.length_queue) == 2


def test_make_vec_runs_the_envs() -> None:
    envs = gym.make_vec("palm/Cleanup-v0", num_envs=2, vectorization_mode="sync")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, envs.single_observation_space.shape[0])
    obs, rewards, *_ = envs.step(envs.action_space.sample())
    assert rewards.shape == (2,)
    envs.close()


@pytest.mark.parametrize("env_id", IDS)
def test_rgb_frames_keep_their_shape(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    env.action_space.seed(0)
    shapes = set()
    for seed in range(2):  # Cleanup draws a new task every reset
        env.reset(seed=seed)
        for _ in range(3):
            frame = env.render()
            assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
            shapes.add(frame.shape)
            env.step(env.action_space.sample())
    assert len(shapes) == 1


def test_ansi_render_is_the_tasks_text() -> None:
    env = gym.make("palm/Taxi-v0", render_mode="ansi")
    env.reset(seed=0)
    raw = env.unwrapped
    assert env.render() == raw.task.render(raw.state) + "\n"


# --------------------------------------------------------------------------- bad input


def test_a_misspelt_option_is_named() -> None:
    with pytest.raises(ProblemsError, match="layuot: unknown field 'layuot'; did you mean"):
        gym.make("palm/Taxi-v0", layuot="small")


def test_a_bad_option_value_is_named() -> None:
    with pytest.raises(ProblemsError, match="options of PALM domain 'taxi': layout"):
        gym.make("palm/Taxi-v0", layout="huge")


def test_an_unknown_domain_is_named() -> None:
    with pytest.raises(UnknownPluginError, match="did you mean 'taxi'"):
        gym.make(GENERIC_ID, domain="taxy")


def test_the_generic_id_needs_a_domain() -> None:
    with pytest.raises(TypeError, match="PalmEnv needs a domain"):
        gym.make(GENERIC_ID)


def test_rgb_needs_the_capability() -> None:
    class Plain:
        """A Taxi task without the picture capability."""

        def __init__(self, task):
            self._task = task

        def __getattr__(self, name):
            if name == "render_rgb":
                raise AttributeError(name)
            return getattr(self._task, name)

    class TextOnly:
        name = "text-only"
        Options = TaxiDomain.Options
        attribute_values = TaxiDomain.attribute_values

        def sample_task(self, options, rng):
            return Plain(TaxiDomain().sample_task(options, rng))

    with pytest.raises(ValueError, match="cannot draw pictures"):
        PalmEnv(TextOnly(), render_mode="rgb_array")
    assert PalmEnv(TextOnly(), render_mode="ansi").metadata["render_modes"] == ["ansi"]


def test_a_domain_without_declared_values_is_refused() -> None:
    class Undeclared:
        name = "undeclared"
        Options = TaxiDomain.Options
        sample_task = TaxiDomain.sample_task

    with pytest.raises(TypeError, match="does not declare its attributes' values"):
        PalmEnv(Undeclared())


def test_a_value_outside_the_declaration_is_refused() -> None:
    env = PalmEnv("taxi")
    env.reset(seed=0)
    bad = env.state.replace([("taxi", "x", 7)])
    with pytest.raises(ValueError, match=r"taxi\.x = 7 is not among the domain's declared"):
        env.codec.encode(bad)


def test_an_action_index_maps_to_the_tasks_action() -> None:
    env = PalmEnv("taxi", passengers=2)
    assert env.actions[env.action_names.index("pickup(p1)")] == Action("pickup", ("p1",))


# --------------------------------------------------------------------------- optional


def test_the_core_imports_without_gymnasium() -> None:
    """Every module but the Gymnasium bridges imports with gymnasium hidden; the bridge
    says which extra to install."""
    code = """
import importlib, pkgutil, sys
sys.modules["gymnasium"] = None
import palm_framework
for info in pkgutil.walk_packages(palm_framework.__path__, "palm_framework."):
    if not info.name.startswith(("palm_framework.envs", "palm_framework.gym")):
        importlib.import_module(info.name)
try:
    import palm_framework.envs
except ImportError as err:
    print(err)
"""
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert "pip install 'palm-framework[gym]'" in done.stdout
