"""The project's exception base.

This module imports nothing of the project, so every package (``sim``, ``servo``,
``perception``, ``behaviours``, ``trees``) may derive its own error from it without
reversing the dependency arrows. The CLI turns any :class:`PepperTaskError` into one
clear line on stderr and exit code 2 (bad input) or 1 (a failed run).
"""


class PepperTaskError(Exception):
    """Base of every error the project raises on purpose."""


class ConfigError(PepperTaskError, ValueError):
    """A configuration file or option is malformed or out of range."""
