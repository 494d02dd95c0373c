"""Leaf: play an open-loop motion on simulation time (arm raise, lift, back off)."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours.common import (
    apply_command,
    check_contract,
    finite_command,
    joint_map,
    reset_module,
)
from behaviours.contracts import Motion
from core.errors import PepperTaskError
from core.robot import RobotInterface


class PlayMotion(py_trees.behaviour.Behaviour):
    """Send ``motion.step(elapsed, q)`` every tick until the motion says it is done.

    ``elapsed`` [s] is simulation time since this activation started (``robot.time`` at
    the first tick). The thesis's stage 3 is such a motion: "an open loop motion process is
    applied to the right arm, so it goes inside the camera frame" (section 7, step 3).

    Status: RUNNING while the motion plays; ``on_done`` (SUCCESS by default) once it is
    done; FAILURE if it returns a non-finite command or raises a :class:`PepperTaskError`.
    ``initialise()`` resets the motion (optional ``reset()``: a motion also plans afresh at
    ``elapsed == 0``). ``terminate()`` stops the robot however the leaf ends. No blackboard
    keys.
    """

    def __init__(
        self,
        name: str,
        robot: RobotInterface,
        motion: Motion,
        on_done: Status = Status.SUCCESS,
    ) -> None:
        super().__init__(name)
        self.robot = robot
        self.motion = motion
        self.on_done = on_done
        self.start_time: float | None = None  # [s] sim time of the first tick

    def setup(self, **kwargs: object) -> None:
        """Check that the motion fits :class:`~behaviours.contracts.Motion`."""
        check_contract(self.motion, Motion, self.name)

    def initialise(self) -> None:
        """Restart the motion clock at the next tick; reset the motion if it has ``reset()``."""
        reset_module(self.motion)
        self.start_time = None

    def done_message(self, elapsed: float) -> str:
        """Feedback once the motion is done."""
        return f"done after {elapsed:.2f} s"

    def update(self) -> Status:
        """Send one step of the motion."""
        now = self.robot.time
        if self.start_time is None:
            self.start_time = now
        elapsed = now - self.start_time
        try:
            cmd = self.motion.step(elapsed, joint_map(self.robot, self.motion.joint_names))
            joints, base, done = cmd.joint_velocities, cmd.base_velocity, bool(cmd.done)
        except PepperTaskError as exc:
            self.robot.stop()
            self.feedback_message = f"motion error: {exc}"
            return Status.FAILURE
        if done:
            self.robot.stop()
            self.feedback_message = self.done_message(elapsed)
            return self.on_done
        if not finite_command(joints, base):
            self.robot.stop()
            self.feedback_message = "motion returned a non-finite command"
            return Status.FAILURE
        apply_command(self.robot, joints, base)
        self.feedback_message = f"moving ({elapsed:.2f} s)"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        """Leave the robot at zero velocity, however the leaf ends."""
        self.robot.stop()
