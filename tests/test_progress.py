"""Progress: bars on a terminal, a line per trial elsewhere, nothing when quiet."""

from __future__ import annotations

import io

from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.progress import BarProgress, LineProgress, make_progress
from palm_framework.experiments.runner import run_experiment
from palm_framework.plugins import default_registry


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def small(registry):
    experiment = load_experiment("taxi-small", registry, ["palm-et", "palm-ht"])
    experiment.spec.trials, experiment.spec.episodes = 2, 5
    return experiment


def test_the_kind_of_progress_follows_the_stream() -> None:
    assert make_progress(quiet=True, stream=Terminal()) is None
    assert isinstance(make_progress(quiet=False, stream=Terminal()), BarProgress)
    assert isinstance(make_progress(quiet=False, stream=io.StringIO()), LineProgress)


def test_bars_count_trials_and_episodes() -> None:
    bars = BarProgress(Terminal())
    bars.start(total=4, done=1, episodes=5, slots=2)  # one trial done before (resumed)
    bars.episode("a", 0, 3)
    bars.episode("b", 0, 1)
    first, second = bars.slots
    assert (first.desc, first.n, second.desc, second.n) == ("a trial 0: ", 3, "b trial 0: ", 1)
    bars.trial_done("a", 0, [])
    bars.episode("a", 0, 5)  # a late report of a finished trial changes nothing
    assert (bars.trials.n, first.n) == (2, 0)
    bars.episode("b", 1, 2)  # the free slot takes the next trial
    assert (first.desc, first.n) == ("b trial 1: ", 2)
    bars.close()
    assert bars.slots == [] and bars.trials is None


def test_a_run_draws_its_bars(tmp_path) -> None:
    registry = default_registry()
    stream = Terminal()
    run_experiment(small(registry), registry, tmp_path, make_progress(False, stream), jobs=1)
    assert "trials: 100%" in stream.getvalue() and "4/4" in stream.getvalue()


def test_lines_say_which_trial_ended(tmp_path) -> None:
    registry = default_registry()
    stream = io.StringIO()
    run_experiment(small(registry), registry, tmp_path, make_progress(False, stream), jobs=1)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 4 and lines[0].startswith("  palm-et trial 0: last episode ")
    assert lines[-1].endswith("(4/4 trials)")
