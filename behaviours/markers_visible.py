"""Condition leaf: are the hand's roundels tracked right now?"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours import keys
from behaviours.common import finite_pose, read, register


class MarkersVisible(py_trees.behaviour.Behaviour):
    """SUCCESS if the newest hand observation is "tracking" with a finite pose, else FAILURE.

    Used by the hand-servo recovery to tell "markers lost" (back the hand off into view)
    from other failures. Never RUNNING, commands nothing.

    Blackboard: READ ``/hand/status``, ``/hand/cMh``, ``/hand/markers_found``.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.bb = register(self, read=(keys.HAND_STATUS, keys.HAND_CMH, keys.HAND_MARKERS))

    def update(self) -> Status:
        """Check the blackboard."""
        if read(self.bb, keys.HAND_STATUS) == "tracking" and finite_pose(
            read(self.bb, keys.HAND_CMH)
        ):
            self.feedback_message = f"{read(self.bb, keys.HAND_MARKERS)} markers tracked"
            return Status.SUCCESS
        self.feedback_message = f"markers lost ({read(self.bb, keys.HAND_MARKERS)} found)"
        return Status.FAILURE
