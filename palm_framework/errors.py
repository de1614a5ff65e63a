"""User-facing errors: each problem says the file, the JSON path and the offending text."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from pydantic import ValidationError


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input file."""

    file: str
    path: str
    message: str
    text: str | None = None

    def __str__(self) -> str:
        where = f"{self.file}: {self.path}" if self.path else self.file
        shown = f"\n    text: {self.text}" if self.text is not None else ""
        return f"{where}: {self.message}{shown}"


class ProblemsError(Exception):
    """Raised with every problem found, so a user can fix them all at once."""

    def __init__(self, problems: Sequence[Problem]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


def json_path(parts: Iterable[object]) -> str:
    """``("subtasks", "get", "children", 1, "when")`` -> ``subtasks.get.children[1].when``."""
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def problems_from_validation(
    err: ValidationError, file: str, prefix: Sequence[object] = ()
) -> list[Problem]:
    """Turn pydantic's errors into problems with JSON paths under ``prefix``."""
    problems = []
    for item in err.errors(include_url=False):
        loc = [p for p in item["loc"] if not (isinstance(p, str) and "[" in p and p.endswith("]"))]
        value = item.get("input")
        text = None if isinstance(value, dict | list) or value is None else repr(value)
        problems.append(Problem(file, json_path([*prefix, *loc]), item["msg"], text))
    return problems
