"""The shared helpers of palm_framework.util and palm_framework.learners.counts."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from palm_framework.learners.counts import counts_data, read_counts
from palm_framework.util.draws import BufferedDraws
from palm_framework.util.strict import StrictModel
from palm_framework.util.suggest import closest, likeliest, suggest

# --------------------------------------------------------------------------- buffered draws


@pytest.mark.parametrize("block", [1, 3, 4096])
def test_buffered_draws_are_the_generators_draws_in_order(block: int) -> None:
    buffered = BufferedDraws(np.random.default_rng(7), block=block)
    plain = np.random.default_rng(7)
    got = [buffered.draw() for _ in range(10_000)]
    assert got == [plain.random() for _ in range(10_000)]


def test_a_hot_loop_reading_values_and_at_keeps_the_stream() -> None:
    """The inlined use (UCT's simulation loop): locals, refill at the end, at stored back."""
    buffered = BufferedDraws(np.random.default_rng(1), block=5)
    got = [buffered.draw(), buffered.draw()]
    values, at = buffered.values, buffered.at
    for _ in range(12):
        if at >= len(values):
            values, at = buffered.refill(), 0
        got.append(values[at])
        at += 1
    buffered.at = at
    got.append(buffered.draw())
    assert got == np.random.default_rng(1).random(15).tolist()


def test_shuffled_is_fisher_yates_on_the_draws() -> None:
    buffered = BufferedDraws(np.random.default_rng(3))
    order = buffered.shuffled(6)
    plain = np.random.default_rng(3)
    expected = list(range(6))
    for i in range(5, 0, -1):
        j = int(plain.random() * (i + 1))
        expected[i], expected[j] = expected[j], expected[i]
    assert order == expected
    assert sorted(order) == list(range(6))
    assert buffered.shuffled(0) == [] and buffered.shuffled(1) == [0]


def test_shuffled_is_uniform_over_permutations() -> None:
    buffered = BufferedDraws(np.random.default_rng(0))
    seen: dict[tuple[int, ...], int] = {}
    for _ in range(6000):
        key = tuple(buffered.shuffled(3))
        seen[key] = seen.get(key, 0) + 1
    assert len(seen) == 6
    assert all(850 < n < 1150 for n in seen.values()), seen


def test_a_block_of_zero_is_refused() -> None:
    with pytest.raises(ValueError, match="block must be at least 1"):
        BufferedDraws(np.random.default_rng(0), block=0)


# --------------------------------------------------------------------------- did you mean


def test_closest_and_suggest_are_difflibs_single_match() -> None:
    assert closest("chidren", ["children", "task", "name"]) == "children"
    assert closest("zzz", ["children"]) is None
    assert suggest("chidren", ["children"]) == "; did you mean 'children'?"
    assert suggest("zzz", ["children"]) == ""
    assert suggest("x", {"x1": 1}) == "; did you mean 'x1'?"  # a mapping's keys


def test_likeliest_also_takes_case_initials_prefixes_and_substrings() -> None:
    known = ["value_iteration", "brtdp", "uct", "rmax"]
    assert likeliest("Value_Iteraton", known) == "value_iteration"
    assert likeliest("vi", known) == "value_iteration"  # initials
    assert likeliest("br", known) == "brtdp"  # a prefix
    assert likeliest("iter", known) == "value_iteration"  # a substring
    assert likeliest("qqq", known) is None
    assert likeliest("", known) is None
    assert likeliest("vi", []) is None


# --------------------------------------------------------------------------- strict base


class _Point(StrictModel):
    x: float
    name: str = "p"


def test_strict_model_refuses_unknown_keys_and_non_finite_numbers() -> None:
    assert _Point(x=1.5).x == 1.5
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        _Point.model_validate({"x": 1.0, "y": 2.0})
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValidationError, match="finite"):
            _Point(x=bad)


# --------------------------------------------------------------------------- counts format


def test_counts_round_trip_sorted_and_typed() -> None:
    tries = {(1, 0): 3, (0, 2): 1}
    tallies = {(1, 0): {(4, 1): [2, 0.5], (2, 2): [1, -1.0]}, (0, 2): {(0, 1): [1, 0.0]}}
    data = counts_data("rmax-counts/1", 5, 10.0, tries, tallies)
    assert data == {
        "format": "rmax-counts/1",
        "m": 5,
        "vmax": 10.0,
        "pairs": [
            {
                "state": 0,
                "action": 2,
                "n": 1,
                "outcomes": [{"next": 0, "k": 1, "count": 1, "reward_sum": 0.0}],
            },
            {
                "state": 1,
                "action": 0,
                "n": 3,
                "outcomes": [
                    {"next": 2, "k": 2, "count": 1, "reward_sum": -1.0},
                    {"next": 4, "k": 1, "count": 2, "reward_sum": 0.5},
                ],
            },
        ],
    }
    assert read_counts(data, "rmax-counts/1", "R-MAX counts") == (tries, tallies)


def test_read_counts_refuses_another_format_and_inconsistent_n() -> None:
    data = counts_data("e3-counts/1", 1, 1.0, {(0, 0): 2}, {(0, 0): {(1, 1): [2, 0.0]}})
    with pytest.raises(ValueError, match="not R-MAX counts: format 'e3-counts/1'"):
        read_counts(data, "rmax-counts/1", "R-MAX counts")
    data["pairs"][0]["n"] = 3
    with pytest.raises(ValueError, match=r"pair \(0, 0\): n=3 disagrees"):
        read_counts(data, "e3-counts/1", "E3 counts")
