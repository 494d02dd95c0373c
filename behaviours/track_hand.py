"""Leaf: feed the newest camera frame to the roundel hand tracker (thesis chapter 4)."""

from __future__ import annotations

from py_trees.common import Status

from behaviours import keys
from behaviours.common import read, write
from behaviours.contracts import HAND_STATUSES, HandTracker
from behaviours.frame_tracker import FrameTrackerLeaf, sanitise
from core.errors import PepperTaskError
from core.robot import CameraFrame

_KEYS = (
    keys.HAND_STATUS,
    keys.HAND_CMH,
    keys.HAND_REASON,
    keys.HAND_MARKERS,
    keys.HAND_REPROJECTION,
    keys.HAND_STAMP,
    keys.HAND_SEQ,
)


class TrackHand(FrameTrackerLeaf):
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

    CONTRACT = HandTracker
    KEYS = _KEYS
    SEQ_KEY = keys.HAND_SEQ
    STAMP_KEY = keys.HAND_STAMP

    def _report(self) -> Status:
        if read(self.bb, keys.HAND_STATUS) == "tracking":
            self.feedback_message = (
                f"tracking ({read(self.bb, keys.HAND_MARKERS)} markers, "
                f"{read(self.bb, keys.HAND_REPROJECTION):.2f} px)"
            )
            return Status.SUCCESS
        self.feedback_message = f"lost: {read(self.bb, keys.HAND_REASON)}"
        return Status.FAILURE

    def _process(self, frame: CameraFrame) -> None:
        try:
            obs = self.tracker.track(frame.image, frame.intrinsics, frame.stamp)
            status, cMh, reason = obs.status, obs.cMh, obs.reason
            markers, reprojection = int(obs.markers_found), float(obs.reprojection_error_px)
        except PepperTaskError as exc:
            status, cMh, reason = "lost", None, f"tracker error: {exc}"
            markers, reprojection = 0, float("nan")
        status, cMh, reason = sanitise(status, cMh, reason, HAND_STATUSES, "tracking")
        write(
            self.bb,
            {
                keys.HAND_STATUS: status,
                keys.HAND_CMH: cMh,
                keys.HAND_REASON: str(reason),
                keys.HAND_MARKERS: markers,
                keys.HAND_REPROJECTION: reprojection,
                keys.HAND_STAMP: float(frame.stamp),
                keys.HAND_SEQ: int(frame.seq),
            },
        )
