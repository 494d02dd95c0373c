"""Leaf: the open-loop baseline's reach (thesis 7.3): plan once from the box pose, then move."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from py_trees.common import Status

from behaviours import keys
from behaviours.common import check_contract, finite_pose, read, register
from behaviours.contracts import MotionCommand
from behaviours.play_motion import PlayMotion
from core.robot import RobotInterface


@runtime_checkable
class OpenLoopPlanner(Protocol):
    """A motion that is planned once from the measured box pose ``cMo`` (4, 4)."""

    @property
    def joint_names(self) -> Sequence[str]:
        """Joints whose measured angles :meth:`step` needs."""

    def plan(self, cMo: np.ndarray) -> None:
        """Fix the goal from one box pose (no visual feedback afterwards)."""

    def step(self, elapsed: float, q: Mapping[str, float]) -> MotionCommand:
        """Command at ``elapsed`` [s] since the motion started."""


class ReachOpenLoop(PlayMotion):
    """On the first tick read the box pose once and plan; then play the joint motion.

    Status: FAILURE when no finite box pose is on the blackboard at the first tick, or as
    :class:`~behaviours.play_motion.PlayMotion`; SUCCESS when the motion is done. The robot
    is stopped however the leaf ends.

    Blackboard: READ ``/box/status``, ``/box/cMo``.
    """

    def __init__(self, name: str, robot: RobotInterface, planner: OpenLoopPlanner) -> None:
        super().__init__(name, robot, planner)
        self.planner = planner
        self.bb = register(self, read=(keys.BOX_STATUS, keys.BOX_CMO))
        self.planned = False

    def setup(self, **kwargs: object) -> None:
        """Check that the planner fits :class:`OpenLoopPlanner`."""
        check_contract(self.planner, OpenLoopPlanner, self.name)

    def initialise(self) -> None:
        """Plan again at the next tick."""
        super().initialise()
        self.planned = False

    def update(self) -> Status:
        """Plan on the first tick, then one step of the motion."""
        if not self.planned:
            cMo = read(self.bb, keys.BOX_CMO)
            if read(self.bb, keys.BOX_STATUS) != "tracking" or not finite_pose(cMo):
                self.robot.stop()
                self.feedback_message = "no box pose to plan the reach from"
                return Status.FAILURE
            self.planner.plan(np.asarray(cMo, dtype=float))
            self.planned = True
        return super().update()
