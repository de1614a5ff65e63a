"""Pictures: hierarchies drawn as the paper draws them, episodes as frames, what a model
learned, and a run's report as one self-contained HTML page."""
