"""Errors of the servo package."""

from __future__ import annotations

from core.errors import PepperTaskError


class ServoError(PepperTaskError):
    """A control law was called with inputs it cannot serve (wrong shapes, unknown joints)."""
