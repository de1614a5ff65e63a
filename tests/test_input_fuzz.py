"""Property: no input palm reads makes it print a traceback or hang (issue 13).

Hierarchy files, experiment files, saved model files and run folders, each mutated at random
(see tests/input_fuzz.py, which also prints the counts reported in docs/run-safety.md), go
through the command line; every one is accepted or refused with a clean message.
``PALM_FUZZ_INPUTS`` sets the inputs per kind (default 25).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from input_fuzz import KINDS, fuzz, report

INPUTS = int(os.environ.get("PALM_FUZZ_INPUTS", "25"))


@pytest.mark.parametrize("kind", KINDS)
def test_no_input_gives_a_traceback_or_a_hang(kind: str) -> None:
    found = fuzz(INPUTS, seed=13, kinds=(kind,))
    counts = found[kind]
    assert counts.inputs == INPUTS
    assert counts.tracebacks == 0 and counts.hangs == 0, report(found)
    assert counts.clean_errors > 0  # the mutations reach the checks
