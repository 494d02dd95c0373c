"""The project's exception base.

This module imports nothing of the project, so every package derives its own error from
:class:`PepperTaskError` without reversing the dependency arrows (``servo.errors.ServoError``,
``perception.errors.PerceptionError``, ``sim.errors.SimError``, ``behaviours.errors.
BehaviourError``, ``trees.errors.TreeError``, ``pepper_task.errors.AppError``).
:class:`ConfigError` is shared: every package validates its own configuration dataclasses.
The CLI turns any :class:`PepperTaskError` into one clear line on stderr and exit code 2 (bad
input, :class:`ConfigError`) or 1 (a failed run).

Configuration dataclasses validate with :func:`require`, naming the field at fault
(``"<field>: <message>"``); the loader (``pepper_task.config``) prefixes the key path of
the section, so a bad file reads ``config: servo.hand.gain.gain_at_zero: must be >= 0``.
"""


class PepperTaskError(Exception):
    """Base of every error the project raises on purpose."""


class ConfigError(PepperTaskError, ValueError):
    """A configuration file or option is malformed or out of range."""


def require(condition: bool, key: str, message: str) -> None:
    """Raise :class:`ConfigError` ``"<key>: <message>"`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(f"{key}: {message}")
