"""Errors of the behaviours package."""

from __future__ import annotations

from core.errors import PepperTaskError


class BehavioursError(PepperTaskError):
    """A leaf was built or set up with a module that does not fit its contract."""
