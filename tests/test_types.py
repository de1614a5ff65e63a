"""The package type-checks: ``python -m mypy palm_framework`` reports no error.

mypy is configured in pyproject.toml ([tool.mypy]) and installed by the 'test' extra, with the
stubs of the libraries it reads.  A cold run costs about 19 s of CPU (numpy's and pydantic's
types are large), so it starts in a child process when this module is collected, before any
test runs, and works on the second core while the other tests run; the test below only waits
for its verdict.  Its cache is the default ``.mypy_cache`` of the checkout, so a second run is
a matter of seconds.
"""

from __future__ import annotations

import atexit
import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HAS_MYPY = importlib.util.find_spec("mypy") is not None
#: Wait at most this long for the verdict (a cold run on a busy 2-core machine: 30-80 s).
TIMEOUT = 600

_RUN: subprocess.Popen[str] | None = None


def _stop(run: subprocess.Popen[str]) -> None:
    if run.poll() is None:
        run.kill()


if HAS_MYPY:
    _RUN = subprocess.Popen(
        [sys.executable, "-m", "mypy", "palm_framework"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    # If the test is deselected or the session stops early, the check must not outlive it.
    atexit.register(_stop, _RUN)


@pytest.mark.skipif(not HAS_MYPY, reason="mypy is installed by the 'test' extra")
def test_mypy_reports_no_errors() -> None:
    assert _RUN is not None
    output, _ = _RUN.communicate(timeout=TIMEOUT)
    assert _RUN.returncode == 0, output
    assert "Success: no issues found" in output, output


def test_mypy_is_configured_and_installed_by_the_test_extra() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert config["tool"]["mypy"]["packages"] == ["palm_framework"]
    test_extra = config["project"]["optional-dependencies"]["test"]
    assert any(dep.startswith("mypy") for dep in test_extra), test_extra


def test_the_package_says_it_is_typed() -> None:
    """PEP 561: py.typed in the package, and listed as package data so a wheel carries it."""
    assert (ROOT / "palm_framework" / "py.typed").is_file()
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "py.typed" in config["tool"]["setuptools"]["package-data"]["palm_framework"]
