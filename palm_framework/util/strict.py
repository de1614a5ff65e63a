"""The strict pydantic base of every file format the package reads.

A key that the format does not know is an error (a typo must not be silently ignored), a
field may be given by its name or its alias, and NaN or Infinity is refused (issue 13).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

__all__ = ["StrictModel"]


class StrictModel(BaseModel):
    """A pydantic model that refuses unknown keys and non-finite numbers."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True, allow_inf_nan=False)
