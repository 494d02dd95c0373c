"""Base of the servo leaves: one control step per tick, mapped to a Status.

Not a leaf by itself: :class:`~behaviours.servo_base.ServoBase`,
:class:`~behaviours.servo_hand.ServoHand` and :class:`~behaviours.follow_person.FollowPerson`
say what to measure and which law to call; this class does the common part:

1. read the measured poses from the blackboard (FAILURE if one is missing or not finite),
2. call the law once (``law.step(...)``; a :class:`PepperTaskError` becomes FAILURE),
3. refuse a non-finite command (FAILURE, the robot is stopped),
4. publish the task error (t_norm [m], theta [rad]) on the blackboard,
5. SUCCESS when the law reports convergence (the robot is stopped), else apply the command
   and stay RUNNING.

``initialise()`` resets the law (``law.reset()``, required by the servo contracts, optional
for the follow law): a retried leaf starts a new task, with a fresh continuity term.
``terminate()`` always stops the robot, whether the leaf succeeded, failed or was
pre-empted by a higher priority branch (status INVALID).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Iterable

import py_trees
from py_trees.common import Status

from behaviours.common import apply_command, finite_command, register, reset_module, write
from behaviours.contracts import ServoOutput
from core.errors import PepperTaskError
from core.robot import RobotInterface


class ServoStep(py_trees.behaviour.Behaviour):
    """Common body of the servo leaves (see the module docstring)."""

    def __init__(
        self,
        name: str,
        robot: RobotInterface,
        law: object,
        reads: Iterable[str],
        error_keys: tuple[str, str],
    ) -> None:
        super().__init__(name)
        self.robot = robot
        self.law = law  # the module this leaf wraps (its contract is the subclass's)
        self.error_keys = error_keys  # (t_norm key, theta key)
        self.bb = register(self, read=reads, write=error_keys)
        self.steps = 0  # control steps since initialise()

    def initialise(self) -> None:
        """A new task: reset the law, count control steps of this activation."""
        reset_module(self.law)
        self.steps = 0

    @abc.abstractmethod
    def measure_and_step(self) -> ServoOutput | str:
        """Read the measurements and call the law once; a str is the reason for FAILURE."""

    def update(self) -> Status:
        """One control step (see the module docstring)."""
        try:
            out = self.measure_and_step()
        except PepperTaskError as exc:
            out = f"servo law error: {exc}"
        if isinstance(out, str):
            self.robot.stop()
            self.feedback_message = out
            return Status.FAILURE
        t_norm, theta = float(out.t_norm), float(out.theta)
        if not (
            finite_command(out.joint_velocities, out.base_velocity)
            and math.isfinite(t_norm)
            and math.isfinite(theta)
        ):
            self.robot.stop()
            self.feedback_message = "servo law returned a non-finite command or error"
            return Status.FAILURE
        write(self.bb, {self.error_keys[0]: t_norm, self.error_keys[1]: theta})
        self.steps += 1
        error = f"|t| = {1000.0 * t_norm:.1f} mm, theta = {math.degrees(theta):.2f} deg"
        if out.converged:
            self.robot.stop()
            self.feedback_message = f"converged after {self.steps} steps: {error}"
            return Status.SUCCESS
        apply_command(self.robot, out.joint_velocities, out.base_velocity)
        self.feedback_message = f"servoing: {error}"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        """Leave the robot at zero velocity, however the leaf ends."""
        self.robot.stop()
