"""Leaf: open or close the right hand and wait for it to settle (simulation time)."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours.common import BehavioursError
from core.robot import RobotInterface


class SetHand(py_trees.behaviour.Behaviour):
    """Command the hand aperture once, then wait ``settle_time`` [s] of simulation time.

    Pepper's hand only opens and closes, with no tactile feedback (thesis chapter 3), so the
    leaf cannot know when the fingers are done: it waits a fixed time. ``closed`` is 0 (open)
    ... 1 (closed).

    Status: RUNNING while waiting; SUCCESS after ``settle_time``. ``terminate()`` stops the
    robot's velocity commands (the hand keeps its aperture command). No blackboard keys.
    """

    def __init__(
        self,
        name: str,
        robot: RobotInterface,
        closed: float,
        settle_time: float = 1.0,  # [s] sim time
    ) -> None:
        super().__init__(name)
        if not 0.0 <= closed <= 1.0:
            raise BehavioursError(f"{name}: hand aperture must be in [0, 1], got {closed}")
        self.robot = robot
        self.closed = closed
        self.settle_time = settle_time
        self.start_time: float | None = None  # [s] sim time of the command

    def initialise(self) -> None:
        """Command the hand again at the next tick."""
        self.start_time = None

    def update(self) -> Status:
        """Command the hand on the first tick, then wait."""
        now = self.robot.time
        if self.start_time is None:
            self.robot.set_hand(self.closed)
            self.start_time = now
        waited = now - self.start_time
        verb = "closing" if self.closed >= 0.5 else "opening"
        if waited >= self.settle_time:
            self.feedback_message = f"hand at {self.closed:.2f} after {waited:.2f} s"
            return Status.SUCCESS
        self.feedback_message = f"{verb} hand ({waited:.2f} / {self.settle_time:.2f} s)"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        """Leave the robot at zero velocity."""
        self.robot.stop()
