"""Errors of the perception package."""

from __future__ import annotations

from core.errors import PepperTaskError


class PerceptionError(PepperTaskError):
    """A perception module was given input it cannot process, or could not produce a result."""
