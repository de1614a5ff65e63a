"""What a checker returns: one result per check, every problem found, never the first only.

A checker runs every check it can and records what each found, so a plugin author sees all
that is wrong in one go.  :meth:`CheckReport.raise_if_failed` (or
:func:`~palm_framework.testing.assert_checks_pass`) turns the problems into one
:class:`CheckError`, an :class:`AssertionError`, for tests.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ValidationError

#: Problems of one check shown at most (the count of the others is given).
MAX_SHOWN = 5


@dataclass(frozen=True)
class CheckResult:
    """One check: what it checks, the problems found (none: it passed), or why it was skipped."""

    check: str
    problems: tuple[str, ...] = ()
    skipped: str | None = None

    @property
    def passed(self) -> bool:
        return not self.problems


@dataclass
class CheckReport:
    """Every check of one plugin thing (``kind`` ``name``, e.g. domain ``taxi``)."""

    kind: str
    name: str
    results: list[CheckResult] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(r.passed for r in self.results)

    @property
    def problems(self) -> list[str]:
        """Every problem as ``check: problem``."""
        return [f"{r.check}: {p}" for r in self.results for p in r.problems]

    @property
    def subject(self) -> str:
        return f"{self.kind} {self.name}"

    def lines(self) -> list[str]:
        """What ``palm check`` prints: a line per check, its problems indented below it."""
        out = []
        for r in self.results:
            if r.skipped is not None and r.passed:
                out.append(f"skip  {self.subject}: {r.check} ({r.skipped})")
                continue
            out.append(f"{'ok  ' if r.passed else 'FAIL'}  {self.subject}: {r.check}")
            out.extend(f"      - {p}" for p in r.problems[:MAX_SHOWN])
            if len(r.problems) > MAX_SHOWN:
                out.append(f"      - ... and {len(r.problems) - MAX_SHOWN} more")
        return out

    def raise_if_failed(self) -> None:
        """Raise :class:`CheckError` listing every problem, if there is one."""
        if not self.ok:
            raise CheckError([self])


class CheckError(AssertionError):
    """Checks that failed; the message lists each problem with what to fix."""

    def __init__(self, reports: Iterable[CheckReport]) -> None:
        self.reports = [r for r in reports if not r.ok]
        lines = []
        for report in self.reports:
            lines += [f"{report.subject}: {problem}" for problem in report.problems]
        count = len(lines)
        super().__init__(
            f"{count} check problem{'s' if count != 1 else ''}:\n"
            + "\n".join(f"  - {line}" for line in lines)
        )


def assert_checks_pass(reports: CheckReport | Iterable[CheckReport]) -> None:
    """For tests: raise one :class:`CheckError` naming every problem of ``reports``."""
    items = [reports] if isinstance(reports, CheckReport) else list(reports)
    if not all(r.ok for r in items):
        raise CheckError(items)


class Collector:
    """Builds a :class:`CheckReport`: each check runs in :meth:`run`, which records what it
    found and turns an exception of the plugin's code into a problem naming where it rose."""

    def __init__(self, kind: str, name: str) -> None:
        self.report = CheckReport(kind, name)

    def run(self, check: str, fn: Callable[[list[str]], str | None]) -> bool:
        """Run ``fn(problems)``; it appends problems and may return a reason it was skipped.
        Returns whether the check passed."""
        problems: list[str] = []
        skipped = None
        try:
            skipped = fn(problems)
        except Exception as exc:
            problems.append(f"raised {raised(exc)}")
        self.report.results.append(CheckResult(check, tuple(problems), skipped))
        return not problems

    def fail(self, check: str, problem: str) -> None:
        self.report.results.append(CheckResult(check, (problem,)))


def raised(exc: BaseException) -> str:
    """``Type: message (at file:line in function)``: where the plugin's code raised."""
    try:
        text = str(exc)
    except Exception:
        text = "<unprintable>"
    where = ""
    frames = traceback.extract_tb(exc.__traceback__)
    if frames:
        last = frames[-1]
        where = f" (at {last.filename.rsplit('/', 1)[-1]}:{last.lineno} in {last.name})"
    return f"{type(exc).__name__}: {text}{where}" if text else f"{type(exc).__name__}{where}"


def check_settings(
    plugin: Any, settings: Any, parsed: list[BaseModel], problems: list[str], kind: str
) -> None:
    """The check that a planner's or learner's ``Settings`` is a pydantic model and that
    ``settings`` (default: ``Settings()``) validate; the parsed settings go to ``parsed``."""
    model = getattr(plugin, "Settings", None)
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        problems.append(
            "Settings is not a pydantic BaseModel subclass; declare "
            f"`Settings = MySettings` on the {kind} class"
        )
        return
    try:
        value = (
            settings if isinstance(settings, BaseModel) else model.model_validate(settings or {})
        )
    except ValidationError as err:
        problems.append(
            f"the {'given' if settings else 'default'} settings do not validate against "
            f"{model.__name__}: {err.errors()[0]['msg']}; give every field a default"
        )
        return
    parsed.append(value)
