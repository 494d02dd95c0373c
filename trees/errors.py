"""Errors of the trees package."""

from __future__ import annotations

from core.errors import PepperTaskError


class TreeError(PepperTaskError):
    """A tree could not be built as asked (duplicate node names, a module not wired)."""
