"""``palm check PLUGIN-OR-NAME``: the checkers of :mod:`palm_framework.testing` from the shell.

It prints a line per check (``ok``, ``FAIL`` with what to fix below it, or ``skip`` and
why), then a summary; the exit status is 0 when every check passed and 2 when one did not
(or the name is unknown), never with a traceback.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from palm_framework.errors import Problem, ProblemsError

EXIT_FAILED = 2


def add_commands(sub: Any) -> None:
    """Register ``check`` on the ``palm`` subparsers."""
    check = sub.add_parser(
        "check",
        help="run the checkers for plugin authors on a plugin or a registered name",
        description="Check a domain, planner, learner or hierarchy as the framework will use "
        "it: by registered name, by plugin (entry point or distribution), or 'all'.",
    )
    check.add_argument(
        "target",
        metavar="PLUGIN-OR-NAME",
        help="a registered domain, planner, learner or hierarchy; a plugin's entry-point or "
        "distribution name (everything it registers); or 'all'",
    )
    from palm_framework.cli import _option_argument

    _option_argument(check, "for the domains checked (default: their defaults)")
    check.add_argument("--seed", type=int, default=0, help="seed of every check (default 0)")
    check.add_argument("--quiet", action="store_true", help="print only failures and the summary")
    check.set_defaults(handler=cmd_check)


def cmd_check(args: argparse.Namespace) -> int:
    from palm_framework.cli import _option_values, _registry
    from palm_framework.testing.plugins import check_registered, records_of

    registry = _registry(args)
    options = _option_values(args.option)
    try:
        records = records_of(args.target, registry)
    except LookupError as err:
        raise ProblemsError(
            [Problem("command line", "PLUGIN-OR-NAME", str(err), args.target)]
        ) from None
    if not records:
        raise ProblemsError(
            [
                Problem(
                    "command line", "PLUGIN-OR-NAME", "it registers nothing to check", args.target
                )
            ]
        )
    if options and not any(r.kind == "domain" for r in records):
        raise ProblemsError(
            [Problem("command line", "--option", "only domains take options; none is checked")]
        )
    checks = failed = skipped = 0
    failing: list[str] = []
    for record in records:
        extra = {"options": options} if record.kind == "domain" and options else {}
        if record.kind != "hierarchy":
            extra["seed"] = args.seed
        report = check_registered(record, registry, **extra)
        for line in report.lines():
            if not args.quiet or not line.startswith(("ok", "skip")):
                print(line)
        checks += len(report.results)
        failed += sum(not r.passed for r in report.results)
        skipped += sum(r.passed and r.skipped is not None for r in report.results)
        if not report.ok:
            failing.append(report.subject)
    summary = f"{checks} check(s) of {len(records)} thing(s): {checks - failed - skipped} passed"
    summary += f", {failed} failed, {skipped} skipped"
    if failed:
        print(f"error: {summary}; fix: {', '.join(failing)} (see the FAIL lines)", file=sys.stderr)
        return EXIT_FAILED
    print(summary)
    return 0
