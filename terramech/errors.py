"""Error types of :mod:`terramech`.

Both subclass :class:`ValueError`, so callers that only catch ``ValueError`` still see them.
"""
from __future__ import annotations

__all__ = ["TerramechError", "SoilConfigError"]


class TerramechError(ValueError):
    """An argument or parameter is outside the range the model is defined for.

    The message names the argument, the offending value and the allowed range.
    """


class SoilConfigError(TerramechError):
    """A soil or wheel config file is invalid; the one-line message names the file and the key."""
