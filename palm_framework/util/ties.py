"""The one tolerance within which two values count as tied.

Planners, the exact analysis and the baselines break ties among actions whose values lie
within it of the best; they must agree on it, or a policy that one calls optimal another
calls a mistake.  Some use it as an absolute band (``q >= best - TIE_TOLERANCE``), others
scaled by ``max(1, |best|)``: each keeps its own rule, only the number is shared.
"""

from __future__ import annotations

__all__ = ["TIE_TOLERANCE"]

TIE_TOLERANCE = 1e-9
