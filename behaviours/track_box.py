"""Leaf: feed the newest camera frame to the model-based box tracker (thesis chapter 5)."""

from __future__ import annotations

from py_trees.common import Status

from behaviours import keys
from behaviours.common import read, write
from behaviours.contracts import BOX_STATUSES, BoxTracker
from behaviours.frame_tracker import FrameTrackerLeaf, sanitise
from core.errors import PepperTaskError
from core.robot import CameraFrame

_KEYS = (
    keys.BOX_STATUS,
    keys.BOX_CMO,
    keys.BOX_QUALITY,
    keys.BOX_REASON,
    keys.BOX_STAMP,
    keys.BOX_SEQ,
)


class TrackBox(FrameTrackerLeaf):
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

    CONTRACT = BoxTracker
    KEYS = _KEYS
    SEQ_KEY = keys.BOX_SEQ
    STAMP_KEY = keys.BOX_STAMP

    def _report(self) -> Status:
        status = read(self.bb, keys.BOX_STATUS)
        if status == "tracking":
            self.feedback_message = f"tracking (quality {read(self.bb, keys.BOX_QUALITY):.2f})"
            return Status.SUCCESS
        self.feedback_message = f"{status}: {read(self.bb, keys.BOX_REASON)}"
        return Status.RUNNING if status == "initialising" else Status.FAILURE

    def _process(self, frame: CameraFrame) -> None:
        try:
            obs = self.tracker.track(frame.image, frame.intrinsics, frame.stamp)
            status, cMo, quality, reason = obs.status, obs.cMo, obs.quality, obs.reason
        except PepperTaskError as exc:
            status, cMo, quality, reason = "lost", None, 0.0, f"tracker error: {exc}"
        status, cMo, reason = sanitise(status, cMo, reason, BOX_STATUSES, "tracking")
        write(
            self.bb,
            {
                keys.BOX_STATUS: status,
                keys.BOX_CMO: cMo,
                keys.BOX_QUALITY: float(quality),
                keys.BOX_REASON: str(reason),
                keys.BOX_STAMP: float(frame.stamp),
                keys.BOX_SEQ: int(frame.seq),
            },
        )
