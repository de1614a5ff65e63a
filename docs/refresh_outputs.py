"""Re-run every command output the docs quote as checked, and paste what it prints now.

    python docs/refresh_outputs.py

tests/test_docs.py fails when a quoted output goes stale; this rewrites the
``<!-- checked-output -->`` blocks (excerpts are left for a person to edit) and the output
of each ``<!-- checked-python -->`` example. Commands run from the repository root with only
the built-in plugins, as the test runs them.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

from palm_framework.testing import built_in_plugins

ROOT = Path(__file__).resolve().parent.parent
#: palm-framework's own plugins, and no other installed one, as tests/test_docs.py loads.
BUILT_INS = ",".join(built_in_plugins())
#: How the quoted outputs show the repository's path.
SHOWN_ROOT = "."
BLOCK = re.compile(r"(<!-- checked-output -->\s*\n```[^\n]*\n)(\$ palm [^\n]*)\n(.*?)(\n```)", re.S)


def run(command: str) -> str:
    """What ``command`` (a ``palm ...`` line) prints, stdout then stderr, paths shown short."""
    done = subprocess.run(
        [sys.executable, "-m", "palm_framework.cli", *shlex.split(command)[1:]],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PALM_PLUGINS": BUILT_INS},
        timeout=300,
    )
    return (done.stdout + done.stderr).replace(str(ROOT), SHOWN_ROOT).rstrip("\n")


#: A ```python block after ``<!-- checked-python -->``, then a ```text block of what it prints.
PYTHON_BLOCK = re.compile(
    r"(<!-- checked-python -->\s*\n```python\n)(.*?\n)(```\s*\n```text\n)(.*?)(```)", re.S
)


def run_python(code: str) -> str:
    """What a Python example prints (stdout, then stderr), run as the tests run it."""
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PALM_PLUGINS": BUILT_INS},
        timeout=300,
    )
    return (done.stdout + done.stderr).replace(str(ROOT), SHOWN_ROOT).rstrip("\n")


def _pasted(output: str) -> str:
    return f"{output}\n" if output else ""


def refresh(page: Path) -> bool:
    text = page.read_text(encoding="utf-8")
    new = BLOCK.sub(lambda m: f"{m[1]}{m[2]}\n{run(m[2][2:])}{m[4]}", text)
    new = PYTHON_BLOCK.sub(lambda m: f"{m[1]}{m[2]}{m[3]}{_pasted(run_python(m[2]))}{m[5]}", new)
    if new != text:
        page.write_text(new, encoding="utf-8")
    return new != text


if __name__ == "__main__":
    for page in sorted((ROOT / "docs").glob("*.md")):
        if refresh(page):
            print(f"updated {page.relative_to(ROOT)}")
