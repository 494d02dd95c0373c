"""Condition leaf: is the box tracked right now?"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours import keys
from behaviours.common import finite_pose, read, register


class BoxTracked(py_trees.behaviour.Behaviour):
    """SUCCESS if the newest box observation is "tracking" with a finite pose, else FAILURE.

    Used by the recovery branches to tell "the tracker lost the box" from other failures.
    Never RUNNING, commands nothing.

    Blackboard: READ ``/box/status``, ``/box/cMo``.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.bb = register(self, read=(keys.BOX_STATUS, keys.BOX_CMO))

    def update(self) -> Status:
        """Check the blackboard."""
        status = read(self.bb, keys.BOX_STATUS)
        if status == "tracking" and finite_pose(read(self.bb, keys.BOX_CMO)):
            self.feedback_message = "box tracked"
            return Status.SUCCESS
        self.feedback_message = f"box {status}"
        return Status.FAILURE
