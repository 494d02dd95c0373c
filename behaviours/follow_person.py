"""Leaf: stage 6, drive the base to the delivery pose in front of the person (thesis A.5)."""

from __future__ import annotations

from behaviours import keys
from behaviours.common import check_contract, finite_pose, read
from behaviours.contracts import FollowLaw, ServoOutput
from behaviours.servo_step import ServoStep
from core.robot import RobotInterface


class FollowPerson(ServoStep):
    """One step of the follow law per tick on the tracked person pose.

    SUCCESS when the robot has reached the delivery pose (the law's ``converged``);
    RUNNING while following; FAILURE when the person is not visible, the pose is not
    finite, or the law returns a non-finite command. The robot is stopped whenever the
    leaf ends (see :mod:`behaviours.servo_step`).

    Blackboard: READ ``/person/status``, ``/person/cMp``; WRITE ``/servo/follow/t_norm``,
    ``/servo/follow/theta``.
    """

    def __init__(self, name: str, robot: RobotInterface, law: FollowLaw) -> None:
        super().__init__(
            name,
            robot,
            law,
            reads=(keys.PERSON_STATUS, keys.PERSON_CMP),
            error_keys=(keys.FOLLOW_T, keys.FOLLOW_THETA),
        )
        self.law: FollowLaw = law

    def setup(self, **kwargs: object) -> None:
        """Check that the law fits :class:`~behaviours.contracts.FollowLaw`."""
        check_contract(self.law, FollowLaw, self.name)

    def measure_and_step(self) -> ServoOutput | str:
        """``law.step(cMp)``, or why it cannot be called."""
        cMp = read(self.bb, keys.PERSON_CMP)
        if read(self.bb, keys.PERSON_STATUS) != "visible" or not finite_pose(cMp):
            return "person not visible"
        return self.law.step(cMp)
