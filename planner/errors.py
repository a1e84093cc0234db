"""Error types of :mod:`planner` (both subclass :class:`ValueError`)."""
from __future__ import annotations

__all__ = ["PlannerError", "RoverConfigError"]


class PlannerError(ValueError):
    """An argument is invalid; the one-line message names the argument and what was expected."""


class RoverConfigError(PlannerError):
    """A rover config is invalid; the one-line message names the file and the key."""
