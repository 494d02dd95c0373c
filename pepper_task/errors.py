"""Errors of the application (CLI, runs, benchmarks)."""

from __future__ import annotations

from core.errors import PepperTaskError


class AppError(PepperTaskError):
    """A command could not do its work (an unwritable output, a failed campaign job)."""
