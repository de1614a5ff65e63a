"""palm-example: a policy-iteration planner, a four-rooms domain and a hierarchy for it.

Installed, it is found by palm-framework through the entry point ``palm_example`` of the
group ``palm_framework`` (see :mod:`palm_example.plugin`).
"""

__version__ = "0.1.0"
