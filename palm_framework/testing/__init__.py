"""Checkers for plugin authors, in the spirit of Gymnasium's ``check_env``.

Each checker exercises a plugin the way the framework will, and returns a
:class:`CheckReport`: one :class:`CheckResult` per check, with every problem found and what
to fix (a plugin's exception becomes a problem too, never an exception of the checker).
:func:`assert_checks_pass` turns failures into one :class:`CheckError` (an
:class:`AssertionError`) for tests; ``palm check NAME`` prints the same reports.

- :func:`check_domain`, :func:`check_planner`, :func:`check_learner`, :func:`check_agent`:
  one class each;
- :func:`fake_model`: a small explicit SMDP for planner tests (:class:`FakeModel`);
- :func:`check_plugin`, :func:`assert_plugin_passes`, :func:`check_cases`: everything a
  plugin registers, by plugin name; :func:`built_in_plugins`: palm-framework's own.

See docs/plugins.md, "Checking a plugin".
"""

from palm_framework.testing.agents import check_agent
from palm_framework.testing.domains import check_domain
from palm_framework.testing.fake_model import FakeModel, fake_model
from palm_framework.testing.learners import check_learner
from palm_framework.testing.planners import check_planner
from palm_framework.testing.plugins import (
    assert_plugin_passes,
    built_in_plugins,
    check_cases,
    check_plugin,
    check_registered,
    records_of,
)
from palm_framework.testing.report import (
    CheckError,
    CheckReport,
    CheckResult,
    assert_checks_pass,
)

__all__ = [
    "CheckError",
    "CheckReport",
    "CheckResult",
    "FakeModel",
    "assert_checks_pass",
    "assert_plugin_passes",
    "built_in_plugins",
    "check_agent",
    "check_cases",
    "check_domain",
    "check_learner",
    "check_planner",
    "check_plugin",
    "check_registered",
    "fake_model",
    "records_of",
]
