"""A timeout decorator on simulation time (py_trees' own ``Timeout`` reads wall time)."""

from __future__ import annotations

import math

import py_trees
from py_trees.common import Status

from core.errors import ConfigError
from trees.clock import Clock


class SimTimeout(py_trees.decorators.Decorator):
    """Run the child for at most ``duration`` seconds of simulation time.

    The clock starts when the decorator is entered (``initialise()``); on a tick where the
    child is still RUNNING and ``clock() - start >= duration`` the child is stopped (its
    leaves' ``terminate()`` leave the robot safe) and the decorator returns FAILURE with
    "timed out after ... s". Otherwise it reflects the child's status.

    ``expirations`` counts the timeouts over the decorator's lifetime, under the label
    ``stage`` (for the report).
    """

    def __init__(
        self,
        name: str,
        child: py_trees.behaviour.Behaviour,
        duration: float,
        clock: Clock,
        stage: str | None = None,
    ) -> None:
        super().__init__(name=name, child=child)
        if not (duration > 0.0 and not math.isnan(duration)):
            raise ConfigError(f"{name}: timeout must be > 0 s, got {duration}")
        self.duration = duration  # [s] sim time
        self.clock = clock
        self.start_time = 0.0  # [s] sim time at initialise()
        self.expirations = 0
        self.stage = stage if stage is not None else name

    def initialise(self) -> None:
        """Start the clock."""
        self.start_time = self.clock()
        self.feedback_message = ""

    def update(self) -> Status:
        """Reflect the child, or fail it once the sim-time budget is spent."""
        elapsed = self.clock() - self.start_time
        if self.decorated.status == Status.RUNNING and elapsed >= self.duration:
            self.decorated.stop(Status.INVALID)
            self.expirations += 1
            self.feedback_message = f"timed out after {self.duration:.2f} s"
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{self.duration - elapsed:.2f} s left"
        else:
            self.feedback_message = f"child finished after {elapsed:.2f} s"
        return self.decorated.status
