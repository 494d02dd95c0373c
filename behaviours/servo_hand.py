"""Leaf: stage 4, the hand PBVS onto the grasp pose, base + right arm (thesis 3.1, 7.2)."""

from __future__ import annotations

from behaviours import keys
from behaviours.common import check_contract, finite_pose, joint_map, read
from behaviours.contracts import HandServoLaw, ServoOutput
from behaviours.servo_step import ServoStep
from core.robot import RobotInterface


class ServoHand(ServoStep):
    """One step of the hand servo per tick on the tracked box and hand poses.

    SUCCESS when the law converges (error inside its stop thresholds, 4 mm / 3 deg by
    default: ``servo.config.StopConfig``, the lambda_inf = 0.07 row of thesis table 7.1);
    RUNNING while servoing; FAILURE when the box or the hand is not tracked, a pose is not
    finite, or the law returns a non-finite command. ``initialise()`` resets the law, so a
    retry starts with a fresh continuity term; the robot is stopped whenever the leaf ends
    (see :mod:`behaviours.servo_step`).

    Blackboard: READ ``/box/status``, ``/box/cMo``, ``/hand/status``, ``/hand/cMh``;
    WRITE ``/servo/hand/t_norm``, ``/servo/hand/theta``.
    """

    def __init__(self, name: str, robot: RobotInterface, law: HandServoLaw) -> None:
        super().__init__(
            name,
            robot,
            law,
            reads=(keys.BOX_STATUS, keys.BOX_CMO, keys.HAND_STATUS, keys.HAND_CMH),
            error_keys=(keys.HAND_SERVO_T, keys.HAND_SERVO_THETA),
        )
        self.law: HandServoLaw = law

    def setup(self, **kwargs: object) -> None:
        """Check that the law fits :class:`~behaviours.contracts.HandServoLaw`."""
        check_contract(self.law, HandServoLaw, self.name)

    def measure_and_step(self) -> ServoOutput | str:
        """``law.step(cMo, cMh, q)``, or why it cannot be called."""
        cMo, cMh = read(self.bb, keys.BOX_CMO), read(self.bb, keys.HAND_CMH)
        if read(self.bb, keys.BOX_STATUS) != "tracking" or not finite_pose(cMo):
            return "box not tracked"
        if read(self.bb, keys.HAND_STATUS) != "tracking" or not finite_pose(cMh):
            return "hand markers not tracked"
        return self.law.step(cMo, cMh, joint_map(self.robot, self.law.joint_names))
