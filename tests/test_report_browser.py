"""The report of ``palm run taxi-classic-fickle`` in a real browser (headless Chromium).

The page is loaded as a file, with a checker script put in front of everything else: it
records uncaught errors, failed loads and ``console.error`` calls, waits for the page to
load (every image loaded and decoded, or failed), checks that every image has a size (the
hidden logarithmic ones too: a size means the browser decoded it) and writes what it found
into the page, which Chromium's ``--dump-dom`` prints.  CI installs Debian's ``chromium``
package (.ci/run); without a browser the test is skipped.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from palm_framework.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

CHECKER = """<script>
window.__problems = [];
window.addEventListener('error', function (e) {
  var what = e.target && e.target.src ? 'failed to load ' + e.target.src.slice(0, 60)
                                      : String(e.message);
  window.__problems.push(what);
}, true);
var __consoleError = console.error;
console.error = function () {
  window.__problems.push(Array.prototype.join.call(arguments, ' '));
  __consoleError.apply(console, arguments);
};
window.addEventListener('load', function () {
  var images = Array.prototype.map.call(document.images, function (img) {
    return img.complete && img.naturalWidth > 0 ? 'ok' : 'undecodable';
  });
  var rows = document.querySelectorAll('table.summary tbody tr');
  var agents = Array.prototype.map.call(rows, function (r) { return r.cells[0].textContent; });
  var out = document.createElement('pre');
  out.id = 'palm-check';
  out.textContent = JSON.stringify({images: images, problems: window.__problems,
                                    agents: agents});
  document.body.appendChild(out);
});
</script>"""


def browse(page: Path) -> dict:
    """Load ``page`` with the checker in headless Chromium; what the checker found."""
    checked = page.with_name("checked-" + page.name)
    text = page.read_text(encoding="utf-8")
    checked.write_text(text.replace("<head>", "<head>" + CHECKER, 1), encoding="utf-8")
    done = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=20000",
         "--dump-dom", checked.as_uri()],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    found = re.search(r'<pre id="palm-check">(.*?)</pre>', done.stdout, re.S)
    assert found, "the checker never reported: the page did not finish loading"
    return json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (installed by .ci/run)")
def test_the_fickle_taxi_report_loads_cleanly_in_chromium(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("PALM_REPORT", "1")
    folder = tmp_path / "run"
    args = ["run", "taxi-classic-fickle", "--trials", "2", "--episodes", "60", "--jobs", "1",
            "--quiet", "--out", str(folder)]  # fmt: skip
    assert main(args) == 0
    found = browse(folder / "report.html")
    assert found["problems"] == []
    assert len(found["images"]) == 8 + 3 + 3  # curves, hierarchies, episodes
    assert set(found["images"]) == {"ok"}
    assert found["agents"] == ["palm-et", "palm-ht", "rmax-flat"]


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (installed by .ci/run)")
def test_the_checker_sees_a_broken_image(tmp_path) -> None:
    """The check above could pass by seeing nothing: a page with a bad image and a script
    error must be caught."""
    page = tmp_path / "bad.html"
    page.write_text(
        "<!DOCTYPE html><html><head><title>x</title></head><body>"
        "<img src='data:image/png;base64,iVBORw0KGgoAAAAN'><script>undefinedThing();</script>"
        "<table class='summary'><tbody><tr><td>a</td></tr></tbody></table></body></html>",
        encoding="utf-8",
    )
    found = browse(page)
    assert found["images"] == ["undecodable"]
    assert any("undefinedThing" in p for p in found["problems"])
    assert found["agents"] == ["a"]
