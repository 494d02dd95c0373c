"""Leaf: stage 2, the base PBVS towards the saved box pose ``cdMo`` (thesis 7.2)."""

from __future__ import annotations

from behaviours import keys
from behaviours.common import check_contract, finite_pose, read
from behaviours.contracts import BaseServoLaw, ServoOutput
from behaviours.servo_step import ServoStep
from core.robot import RobotInterface


class ServoBase(ServoStep):
    """One step of the base servo per tick on the tracked box pose.

    SUCCESS when the law converges; RUNNING while servoing; FAILURE when the box is not
    tracked, its pose is not finite, or the law returns a non-finite command. The robot is
    stopped whenever the leaf ends (see :mod:`behaviours.servo_step`).

    Blackboard: READ ``/box/status``, ``/box/cMo``; WRITE ``/servo/base/t_norm``,
    ``/servo/base/theta``.
    """

    def __init__(self, name: str, robot: RobotInterface, law: BaseServoLaw) -> None:
        super().__init__(
            name,
            robot,
            law,
            reads=(keys.BOX_STATUS, keys.BOX_CMO),
            error_keys=(keys.BASE_SERVO_T, keys.BASE_SERVO_THETA),
        )
        self.law: BaseServoLaw = law

    def setup(self, **kwargs: object) -> None:
        """Check that the law fits :class:`~behaviours.contracts.BaseServoLaw`."""
        check_contract(self.law, BaseServoLaw, self.name)

    def measure_and_step(self) -> ServoOutput | str:
        """``law.step(cMo)``, or why it cannot be called."""
        cMo = read(self.bb, keys.BOX_CMO)
        if read(self.bb, keys.BOX_STATUS) != "tracking" or not finite_pose(cMo):
            return "box not tracked"
        return self.law.step(cMo)
