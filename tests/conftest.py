"""Suite-wide settings.

``palm run`` ends by writing report.html, which replays trial 0 of every agent; the many
small runs of this suite do not need it, so the suite switches it off (``PALM_REPORT=0``,
inherited by the subprocesses the tests start).  tests/test_pictures.py and
tests/test_report_browser.py switch it back on where they test it.
"""

from __future__ import annotations

import os

os.environ.setdefault("PALM_REPORT", "0")
