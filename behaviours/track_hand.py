"""Leaf: feed the newest camera frame to the roundel hand tracker (thesis chapter 4)."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours import keys
from behaviours.common import check_contract, finite_pose, read, register, write
from behaviours.contracts import HAND_STATUSES, HandTracker
from pepper_task.errors import PepperTaskError
from sim.interface import RobotInterface

_KEYS = (
    keys.HAND_STATUS,
    keys.HAND_CMH,
    keys.HAND_REASON,
    keys.HAND_MARKERS,
    keys.HAND_REPROJECTION,
    keys.HAND_STAMP,
    keys.HAND_SEQ,
)


class TrackHand(py_trees.behaviour.Behaviour):
    """Run the hand tracker on each new frame; SUCCESS while the roundels are tracked.

    Each frame is processed once (frame counter shared on the blackboard); a tick without a
    new frame reports the last observation again.

    Status: SUCCESS "tracking" with a finite ``cMh``; RUNNING before the first frame;
    FAILURE when the markers are lost, the pose is not finite, the tracker raised a
    :class:`PepperTaskError`, or the newest processed frame is older than ``max_age``.
    It commands nothing.

    Blackboard (WRITE, also read back): ``/hand/status``, ``/hand/cMh``, ``/hand/reason``,
    ``/hand/markers_found``, ``/hand/reprojection_error_px``, ``/hand/stamp``, ``/hand/seq``.
    """

    def __init__(
        self,
        name: str,
        robot: RobotInterface,
        tracker: HandTracker,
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
        """Check that the tracker fits :class:`~behaviours.contracts.HandTracker`."""
        check_contract(self.tracker, HandTracker, self.name)

    def update(self) -> Status:
        """Process a new frame if there is one, then report the newest observation."""
        frame = self.robot.camera_frame(self.camera)
        if frame is not None and frame.seq != read(self.bb, keys.HAND_SEQ):
            self._process(frame.image, frame.intrinsics, frame.stamp, frame.seq)
        if read(self.bb, keys.HAND_SEQ) < 0:
            self.feedback_message = "waiting for the first camera frame"
            return Status.RUNNING
        age = self.robot.time - read(self.bb, keys.HAND_STAMP)
        if age > self.max_age:
            self.feedback_message = f"no new camera frame for {age:.2f} s"
            return Status.FAILURE
        if read(self.bb, keys.HAND_STATUS) == "tracking":
            self.feedback_message = (
                f"tracking ({read(self.bb, keys.HAND_MARKERS)} markers, "
                f"{read(self.bb, keys.HAND_REPROJECTION):.2f} px)"
            )
            return Status.SUCCESS
        self.feedback_message = f"lost: {read(self.bb, keys.HAND_REASON)}"
        return Status.FAILURE

    def _process(self, image: object, intrinsics: object, stamp: float, seq: int) -> None:
        try:
            obs = self.tracker.track(image, intrinsics, stamp)  # type: ignore[arg-type]
            status, cMh, reason = obs.status, obs.cMh, obs.reason
            markers, reprojection = int(obs.markers_found), float(obs.reprojection_error_px)
        except PepperTaskError as exc:
            status, cMh, reason = "lost", None, f"tracker error: {exc}"
            markers, reprojection = 0, float("nan")
        if status not in HAND_STATUSES:
            status, cMh, reason = "lost", None, f"unknown tracker status {status!r}"
        elif status == "tracking" and not finite_pose(cMh):
            status, cMh, reason = "lost", None, "tracker returned a non-finite pose"
        elif status != "tracking":
            cMh = None
        write(
            self.bb,
            {
                keys.HAND_STATUS: status,
                keys.HAND_CMH: cMh,
                keys.HAND_REASON: str(reason),
                keys.HAND_MARKERS: markers,
                keys.HAND_REPROJECTION: reprojection,
                keys.HAND_STAMP: float(stamp),
                keys.HAND_SEQ: int(seq),
            },
        )
