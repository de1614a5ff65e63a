"""The soak (issue 13): one long PALM-ET run with memory sampled every 1,000 episodes.

100,000 episodes of classic fickle Taxi (one trial, in this process, through
``run_experiment`` and its episodes.csv writer, as ``palm run --jobs 1`` runs it); the
resident set size is read from /proc every 1,000 episodes.  After the first thousand it
must stay flat: models stop growing once every abstract state has been seen, and nothing
else may keep what an episode made.  Slow (about a minute), so it runs only when asked:

    PALM_SOAK=1 python -m pytest -q -s tests/test_soak.py

``PALM_SOAK_EPISODES`` changes the length.  The figures of a run are in
docs/run-safety.md (section 11).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import read_rows, run_experiment
from palm_framework.plugins import default_registry

EPISODES = int(os.environ.get("PALM_SOAK_EPISODES", "100000"))
EVERY = 1000
#: Growth of the resident set allowed after episode 1,000 (allocator noise, not a leak: a
#: leak of even 100 bytes an episode would be 9.9 MB over 99,000 episodes).
ALLOWED_GROWTH = 4 * 2**20


def resident_bytes() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


class Sampler:
    """A progress reporter that samples the resident set every EVERY episodes."""

    def __init__(self) -> None:
        self.samples: list[tuple[int, int, float]] = []
        self.start_time = time.perf_counter()

    def start(self, total: int, done: int, episodes: int, slots: int) -> None:
        pass

    def episode(self, agent: str, trial: int, episode: int) -> None:
        if episode % EVERY == 0:
            elapsed = time.perf_counter() - self.start_time
            self.samples.append((episode, resident_bytes(), elapsed))

    def trial_done(self, agent: str, trial: int, rows: list) -> None:
        pass

    def close(self) -> None:
        pass


@pytest.mark.skipif(not os.environ.get("PALM_SOAK"), reason="slow: set PALM_SOAK=1 to run it")
def test_memory_is_flat_over_a_long_run(tmp_path) -> None:
    registry = default_registry()
    experiment = load_experiment("taxi-classic-fickle", registry, ["palm-et"])
    experiment.spec = experiment.spec.model_copy(update={"trials": 1, "episodes": EPISODES})
    sampler = Sampler()
    path = run_experiment(experiment, registry, tmp_path, sampler, jobs=1)
    rows = read_rows(path)
    assert len(rows) == EPISODES
    samples = sampler.samples
    assert len(samples) == EPISODES // EVERY
    first = samples[0][1]
    peak = max(rss for _, rss, _ in samples)
    last = samples[-1][1]
    mb = 2**20
    print(f"\nsoak: {EPISODES} episodes of taxi-classic-fickle palm-et in {samples[-1][2]:.1f} s")
    for episode, rss, elapsed in [*samples[:: max(1, len(samples) // 10)], samples[-1]]:
        print(f"  episode {episode:>7}: {rss / mb:7.1f} MB resident, {elapsed:6.1f} s")
    print(
        f"  after episode {EVERY}: {first / mb:.1f} MB; highest {peak / mb:.1f} MB; "
        f"last {last / mb:.1f} MB; growth {(peak - first) / mb:+.1f} MB"
    )
    settled = sum(int(r["steps"]) for r in rows[-1000:]) / 1000
    print(f"  mean steps over the last 1,000 episodes: {settled:.2f}")
    assert peak - first <= ALLOWED_GROWTH
