"""Errors of the sim package."""

from __future__ import annotations

from core.errors import PepperTaskError


class SimError(PepperTaskError):
    """The simulation cannot do what was asked (bad model, unstable physics)."""
