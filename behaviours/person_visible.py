"""Condition leaf: is the person visible right now?"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours import keys
from behaviours.common import finite_pose, read, register


class PersonVisible(py_trees.behaviour.Behaviour):
    """SUCCESS if the newest person observation is "visible" with a finite pose, else FAILURE.

    Never RUNNING, commands nothing.

    Blackboard: READ ``/person/status``, ``/person/cMp``.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.bb = register(self, read=(keys.PERSON_STATUS, keys.PERSON_CMP))

    def update(self) -> Status:
        """Check the blackboard."""
        status = read(self.bb, keys.PERSON_STATUS)
        if status == "visible" and finite_pose(read(self.bb, keys.PERSON_CMP)):
            self.feedback_message = "person visible"
            return Status.SUCCESS
        self.feedback_message = f"person {status}"
        return Status.FAILURE
