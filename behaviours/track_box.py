"""Leaf: feed the newest camera frame to the model-based box tracker (thesis chapter 5)."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours import keys
from behaviours.common import (
    check_contract,
    finite_pose,
    read,
    register,
    write,
)
from behaviours.contracts import BOX_STATUSES, BoxTracker
from pepper_task.errors import PepperTaskError
from sim.interface import RobotInterface

_KEYS = (
    keys.BOX_STATUS,
    keys.BOX_CMO,
    keys.BOX_QUALITY,
    keys.BOX_REASON,
    keys.BOX_STAMP,
    keys.BOX_SEQ,
)


class TrackBox(py_trees.behaviour.Behaviour):
    """Run the box tracker on each new frame; SUCCESS while the box is tracked.

    Each camera frame is processed once (the frame counter is shared on the blackboard, so
    several TrackBox leaves in one tree never feed the tracker the same frame twice); on a
    tick without a new frame the last observation is reported again.

    Status: SUCCESS "tracking" with a finite ``cMo``; RUNNING while the tracker initialises
    or before the first frame; FAILURE when the box is lost or not in view, the pose is not
    finite (NaN), the tracker raised a :class:`PepperTaskError`, or the newest processed
    frame is older than ``max_age``. It commands nothing, so it has nothing to stop.

    Blackboard (WRITE, also read back): ``/box/status``, ``/box/cMo``, ``/box/quality``,
    ``/box/reason``, ``/box/stamp``, ``/box/seq``.
    """

    def __init__(
        self,
        name: str,
        robot: RobotInterface,
        tracker: BoxTracker,
        camera: str = "CameraBottom",
        max_age: float = 1.0,  # [s] sim time
    ) -> None:
        super().__init__(name)
        self.robot = robot
        self.tracker = tracker
        self.camera = camera
        self.max_age = max_age
        self.bb = register(self, write=_KEYS)

    def setup(self, **kwargs: object) -> None:
        """Check that the tracker fits :class:`~behaviours.contracts.BoxTracker`."""
        check_contract(self.tracker, BoxTracker, self.name)

    def update(self) -> Status:
        """Process a new frame if there is one, then report the newest observation."""
        frame = self.robot.camera_frame(self.camera)
        if frame is not None and frame.seq != read(self.bb, keys.BOX_SEQ):
            self._process(frame.image, frame.intrinsics, frame.stamp, frame.seq)
        if read(self.bb, keys.BOX_SEQ) < 0:
            self.feedback_message = "waiting for the first camera frame"
            return Status.RUNNING
        age = self.robot.time - read(self.bb, keys.BOX_STAMP)
        if age > self.max_age:
            self.feedback_message = f"no new camera frame for {age:.2f} s"
            return Status.FAILURE
        status = read(self.bb, keys.BOX_STATUS)
        if status == "tracking":
            self.feedback_message = f"tracking (quality {read(self.bb, keys.BOX_QUALITY):.2f})"
            return Status.SUCCESS
        self.feedback_message = f"{status}: {read(self.bb, keys.BOX_REASON)}"
        return Status.RUNNING if status == "initialising" else Status.FAILURE

    def _process(self, image: object, intrinsics: object, stamp: float, seq: int) -> None:
        try:
            obs = self.tracker.process(image, intrinsics, stamp)  # type: ignore[arg-type]
            status, cMo, quality, reason = obs.status, obs.cMo, obs.quality, obs.reason
        except PepperTaskError as exc:
            status, cMo, quality, reason = "lost", None, 0.0, f"tracker error: {exc}"
        if status not in BOX_STATUSES:
            status, cMo, reason = "lost", None, f"unknown tracker status {status!r}"
        elif status == "tracking" and not finite_pose(cMo):
            status, cMo, reason = "lost", None, "tracker returned a non-finite pose"
        elif status != "tracking":
            cMo = None
        write(
            self.bb,
            {
                keys.BOX_STATUS: status,
                keys.BOX_CMO: cMo,
                keys.BOX_QUALITY: float(quality),
                keys.BOX_REASON: str(reason),
                keys.BOX_STAMP: float(stamp),
                keys.BOX_SEQ: int(seq),
            },
        )
