"""Built-in domains, each a plugin module found through the ``palm_framework`` entry points."""
