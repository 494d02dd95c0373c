"""Leaf: search for a target by turning the head and the base (an exhaustible motion)."""

from __future__ import annotations

from py_trees.common import Status

from behaviours.contracts import Motion
from behaviours.play_motion import PlayMotion
from core.robot import RobotInterface


class Search(PlayMotion):
    """Play a search pattern; FAILURE when the pattern is exhausted (target not found).

    The leaf never decides that the target was found: it sits under a selector behind the
    tracker leaf (``Selector[TrackBox, Search]``, no memory), which pre-empts the search as
    soon as the tracker sees the target; ``terminate()`` then stops the robot.

    Status: RUNNING while searching; FAILURE when the pattern is exhausted, returns a
    non-finite command or raises. No blackboard keys.
    """

    def __init__(self, name: str, robot: RobotInterface, pattern: Motion, target: str) -> None:
        super().__init__(name, robot, pattern, on_done=Status.FAILURE)
        self.target = target

    def done_message(self, elapsed: float) -> str:
        """Feedback when the pattern is exhausted."""
        return f"{self.target} not found after searching for {elapsed:.2f} s"
