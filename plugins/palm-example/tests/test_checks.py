"""The plugin passes palm-framework's checkers for plugin authors (palm_framework.testing):
one test per thing it registers, so a failure names it, plus its stochastic variant."""

from __future__ import annotations

import pytest
from palm_framework.plugins import load_plugins
from palm_framework.testing import assert_checks_pass, check_cases, check_domain, check_registered

from palm_example.four_rooms import FourRoomsDomain

#: This plugin and the built-ins its hierarchy names (R-MAX), and Taxi (its agent kind is
#: checked on a small Taxi task).
REGISTRY = load_plugins(only=("rmax", "taxi", "palm_example"))


@pytest.mark.parametrize("record", check_cases("palm_example", REGISTRY))
def test_passes_the_checkers(record) -> None:
    assert_checks_pass(check_registered(record, REGISTRY))


def test_slippery_moves_sample_what_transitions_say() -> None:
    assert_checks_pass(check_domain(FourRoomsDomain, {"correct_move_probability": 2 / 3}))
