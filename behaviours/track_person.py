"""Leaf: feed the newest camera (and depth) frame to the person tracker (thesis A.5)."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours import keys
from behaviours.common import check_contract, finite_pose, read, register, write
from behaviours.contracts import PERSON_STATUSES, PersonTracker
from pepper_task.errors import PepperTaskError
from sim.interface import RobotInterface

_KEYS = (
    keys.PERSON_STATUS,
    keys.PERSON_CMP,
    keys.PERSON_REASON,
    keys.PERSON_STAMP,
    keys.PERSON_SEQ,
)


class TrackPerson(py_trees.behaviour.Behaviour):
    """Run the person tracker on each new frame; SUCCESS while the person is visible.

    Each frame is processed once (frame counter shared on the blackboard); the newest depth
    frame, if the robot has one, is passed along. A tick without a new frame reports the
    last observation again.

    Status: SUCCESS "visible" with a finite ``cMp``; RUNNING before the first frame;
    FAILURE when the person is lost, the pose is not finite, the tracker raised a
    :class:`PepperTaskError`, or the newest processed frame is older than ``max_age``.
    It commands nothing.

    Blackboard (WRITE, also read back): ``/person/status``, ``/person/cMp``,
    ``/person/reason``, ``/person/stamp``, ``/person/seq``.
    """

    def __init__(
        self,
        name: str,
        robot: RobotInterface,
        tracker: PersonTracker,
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
        """Check that the tracker fits :class:`~behaviours.contracts.PersonTracker`."""
        check_contract(self.tracker, PersonTracker, self.name)

    def update(self) -> Status:
        """Process a new frame if there is one, then report the newest observation."""
        frame = self.robot.camera_frame(self.camera)
        if frame is not None and frame.seq != read(self.bb, keys.PERSON_SEQ):
            depth = self.robot.depth_frame()
            self._process(
                frame.image,
                frame.intrinsics,
                frame.stamp,
                frame.seq,
                None if depth is None else depth.depth,
            )
        if read(self.bb, keys.PERSON_SEQ) < 0:
            self.feedback_message = "waiting for the first camera frame"
            return Status.RUNNING
        age = self.robot.time - read(self.bb, keys.PERSON_STAMP)
        if age > self.max_age:
            self.feedback_message = f"no new camera frame for {age:.2f} s"
            return Status.FAILURE
        if read(self.bb, keys.PERSON_STATUS) == "visible":
            self.feedback_message = "person visible"
            return Status.SUCCESS
        self.feedback_message = f"lost: {read(self.bb, keys.PERSON_REASON)}"
        return Status.FAILURE

    def _process(
        self, image: object, intrinsics: object, stamp: float, seq: int, depth: object
    ) -> None:
        try:
            obs = self.tracker.track(image, intrinsics, stamp, depth)  # type: ignore[arg-type]
            status, cMp, reason = obs.status, obs.cMp, obs.reason
        except PepperTaskError as exc:
            status, cMp, reason = "lost", None, f"tracker error: {exc}"
        if status not in PERSON_STATUSES:
            status, cMp, reason = "lost", None, f"unknown tracker status {status!r}"
        elif status == "visible" and not finite_pose(cMp):
            status, cMp, reason = "lost", None, "tracker returned a non-finite pose"
        elif status != "visible":
            cMp = None
        write(
            self.bb,
            {
                keys.PERSON_STATUS: status,
                keys.PERSON_CMP: cMp,
                keys.PERSON_REASON: str(reason),
                keys.PERSON_STAMP: float(stamp),
                keys.PERSON_SEQ: int(seq),
            },
        )
