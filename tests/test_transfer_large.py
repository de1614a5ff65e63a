"""The full figures of the transfer presets; slow (minutes), so run only when asked:

    PALM_SLOW=1 python -m pytest -q tests/test_transfer_large.py

tests/test_transfer.py and tests/test_taxi_fuel.py hold the small versions that always run.
"""

from __future__ import annotations

import os

import pytest

from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import (
    early_and_cumulative,
    read_rows,
    run_experiment,
    settled_episodes,
)
from palm_framework.plugins import default_registry

pytestmark = pytest.mark.skipif(
    not os.environ.get("PALM_SLOW"), reason="slow: set PALM_SLOW=1 to run the full figures"
)


def test_taxi_large_given_and_transferred_navigation_jumpstart(tmp_path) -> None:
    """The paper's jumpstart on taxi-large (5 trials x 50 episodes)."""
    registry = default_registry()
    agents = ["palm-et", "palm-et-given-nav", "palm-et-nav-transferred"]
    experiment = load_experiment("taxi-large", registry, agents)
    figures = early_and_cumulative(read_rows(run_experiment(experiment, registry, tmp_path)), 10)
    et_first, et_total = figures["palm-et"]
    for label in agents[1:]:
        first, total = figures[label]
        assert first.mean - first.half_width > et_first.mean + et_first.half_width, label
        assert total.mean - total.half_width > et_total.mean + et_total.half_width, label


def test_taxi_fuel_from_ets_models_settles_sooner(tmp_path) -> None:
    """The taxi-fuel preset (10 trials x 1500 episodes): every trial started from ET's
    models settles before any trial from scratch."""
    registry = default_registry()
    experiment = load_experiment("taxi-fuel", registry)
    settled = settled_episodes(read_rows(run_experiment(experiment, registry, tmp_path)))
    assert max(settled["palm-et-fuel-from-et"]) < min(settled["palm-et-fuel"]), settled
    assert max(settled["palm-et-fuel"]) <= experiment.spec.episodes, settled
