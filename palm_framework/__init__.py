"""palm-framework: model-based hierarchical reinforcement learning with Lifted Abstract MDPs.

``__version__`` is the one source of the package's version (pyproject.toml reads it), and
``PLUGIN_API`` the version of the contract plugins are written against (see
:mod:`palm_framework.plugin_api`).
"""

__version__ = "0.1.0"

#: The plugin API: (major, minor).  The minor grows when something is added that plugins may
#: use; the major when something a plugin relies on changes or goes.  A plugin states the API
#: it needs with a module attribute ``PALM_PLUGIN_API = (1, 0)``.
PLUGIN_API: tuple[int, int] = (1, 0)

__all__ = ["PLUGIN_API", "__version__"]
