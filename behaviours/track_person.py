"""Leaf: clock the person tracker with the newest camera frame (thesis A.5)."""

from __future__ import annotations

from py_trees.common import Status

from behaviours import keys
from behaviours.common import read, write
from behaviours.contracts import PERSON_STATUSES, PersonTracker
from behaviours.frame_tracker import FrameTrackerLeaf, sanitise
from core.errors import PepperTaskError
from core.robot import CameraFrame

_KEYS = (
    keys.PERSON_STATUS,
    keys.PERSON_CMP,
    keys.PERSON_REASON,
    keys.PERSON_STAMP,
    keys.PERSON_SEQ,
)


class TrackPerson(FrameTrackerLeaf):
    """Run the person tracker on each new frame; SUCCESS while the person is visible.

    Each frame is processed once (frame counter shared on the blackboard; the tracker reads
    the robot's newest depth frame itself). A tick without a new frame reports the last
    observation again.

    Status: SUCCESS "visible" with a finite ``cMp``; RUNNING before the first frame;
    FAILURE when the person is lost, the pose is not finite, the tracker raised a
    :class:`PepperTaskError`, or the newest processed frame is older than ``max_age``.
    It commands nothing.

    Blackboard (WRITE, also read back): ``/person/status``, ``/person/cMp``,
    ``/person/reason``, ``/person/stamp``, ``/person/seq``.
    """

    CONTRACT = PersonTracker
    KEYS = _KEYS
    SEQ_KEY = keys.PERSON_SEQ
    STAMP_KEY = keys.PERSON_STAMP

    def _report(self) -> Status:
        if read(self.bb, keys.PERSON_STATUS) == "visible":
            self.feedback_message = "person visible"
            return Status.SUCCESS
        self.feedback_message = f"lost: {read(self.bb, keys.PERSON_REASON)}"
        return Status.FAILURE

    def _process(self, frame: CameraFrame) -> None:
        try:
            obs = self.tracker.track(frame.image, frame.intrinsics, frame.stamp)
            status, cMp, reason = obs.status, obs.cMp, obs.reason
        except PepperTaskError as exc:
            status, cMp, reason = "lost", None, f"tracker error: {exc}"
        status, cMp, reason = sanitise(status, cMp, reason, PERSON_STATUSES, "visible")
        write(
            self.bb,
            {
                keys.PERSON_STATUS: status,
                keys.PERSON_CMP: cMp,
                keys.PERSON_REASON: str(reason),
                keys.PERSON_STAMP: float(frame.stamp),
                keys.PERSON_SEQ: int(frame.seq),
            },
        )
