"""A timeout decorator on simulation time (py_trees' own ``Timeout`` reads wall time)."""

from __future__ import annotations

import math
from collections.abc import Iterator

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

    ``carry_over=True`` makes the budget the stage's over the whole mission: the time spent in
    earlier activations (a stage re-entered by an enclosing recovery, e.g. stages 4 and 5
    under ``GraspRecovery``) counts against ``duration``, so the stage with its retries never
    exceeds it. A tree is built per mission, so the node's lifetime is one mission;
    :meth:`reset_budget` starts a new one. Without it each activation gets the full budget
    (a bounded wait inside a stage, such as ``ReinitBoxTimeout``).
    """

    def __init__(
        self,
        name: str,
        child: py_trees.behaviour.Behaviour,
        duration: float,
        clock: Clock,
        stage: str | None = None,
        carry_over: bool = False,
    ) -> None:
        super().__init__(name=name, child=child)
        if not (duration > 0.0 and not math.isnan(duration)):
            raise ConfigError(f"{name}: timeout must be > 0 s, got {duration}")
        self.duration = duration  # [s] sim time
        self.clock = clock
        self.start_time = 0.0  # [s] sim time at initialise()
        self.expirations = 0
        self.stage = stage if stage is not None else name
        self.carry_over = carry_over
        self.spent = 0.0  # [s] sim time used by the earlier activations (counts if carry_over)
        self.entries = 0  # activations so far
        self._active = False

    def reset_budget(self) -> None:
        """Forget the time spent in earlier activations (a new mission)."""
        self.spent = 0.0
        self.entries = 0

    def initialise(self) -> None:
        """Start the clock."""
        self.start_time = self.clock()
        self.entries += 1
        self._active = True
        self.feedback_message = ""

    def terminate(self, new_status: Status) -> None:
        """Bank the time this activation used (once per activation)."""
        if self._active:
            self.spent += max(self.clock() - self.start_time, 0.0)
        self._active = False

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """Entered with the carried-over budget already spent: fail at once, without starting
        the child (it would command the robot for a tick it has no budget for)."""
        if self.carry_over and self.status != Status.RUNNING and self.spent >= self.duration:
            self.entries += 1
            self.expirations += 1
            self.feedback_message = (
                f"timed out after {self.duration:.2f} s over {self.entries} attempts "
                "(none left for this one)"
            )
            self.stop(Status.FAILURE)
            yield self
            return
        yield from super().tick()

    def update(self) -> Status:
        """Reflect the child, or fail it once the sim-time budget is spent."""
        elapsed = self.clock() - self.start_time
        if self.carry_over:
            elapsed += self.spent
        if self.decorated.status == Status.RUNNING and elapsed >= self.duration:
            self.decorated.stop(Status.INVALID)
            self.expirations += 1
            over = f" over {self.entries} attempts" if self.entries > 1 else ""
            self.feedback_message = f"timed out after {self.duration:.2f} s{over}"
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{self.duration - elapsed:.2f} s left"
        else:
            self.feedback_message = f"child finished after {elapsed:.2f} s"
        return self.decorated.status
