"""Base of the tracking leaves: feed each new camera frame to a tracker exactly once.

:class:`FrameTrackerLeaf` holds what :class:`~behaviours.track_box.TrackBox`,
:class:`~behaviours.track_hand.TrackHand` and :class:`~behaviours.track_person.TrackPerson`
share: the frame bookkeeping (the frame counter lives on the blackboard, so several leaves
on the same keys never process a frame twice), the wait for the first frame, the stale-camera
failure, and the sanitising of a tracker's answer (unknown status, non-finite pose). The
subclasses say which keys they write, how they call their tracker and how they map the
observation to a Status.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import py_trees
from py_trees.common import Status

from behaviours.common import check_contract, finite_pose, read, register
from core.robot import CameraFrame, RobotInterface


def sanitise(
    status: str, pose: Any, reason: str, known: frozenset[str] | tuple[str, ...], good: str
) -> tuple[str, Any, str]:
    """``(status, pose, reason)`` with an unknown status or a non-finite pose turned into "lost".

    The pose is kept only with the ``good`` status (it is None otherwise).
    """
    if status not in known:
        return "lost", None, f"unknown tracker status {status!r}"
    if status == good and not finite_pose(pose):
        return "lost", None, "tracker returned a non-finite pose"
    return status, (pose if status == good else None), reason


class FrameTrackerLeaf(py_trees.behaviour.Behaviour, ABC):
    """Run a tracker on each new camera frame; the subclass maps the result to a Status.

    Subclasses set ``CONTRACT`` (the tracker's Protocol), ``KEYS`` (blackboard keys written),
    ``SEQ_KEY`` and ``STAMP_KEY``, and implement :meth:`_process` and :meth:`_report`.
    It commands nothing, so it has nothing to stop.
    """

    CONTRACT: ClassVar[type]
    KEYS: ClassVar[tuple[str, ...]]
    SEQ_KEY: ClassVar[str]
    STAMP_KEY: ClassVar[str]

    def __init__(
        self,
        name: str,
        robot: RobotInterface,
        tracker: Any,
        camera: str = "CameraBottom",
        max_age: float = 1.0,  # [s] sim time
    ) -> None:
        super().__init__(name)
        self.robot = robot
        self.tracker = tracker
        self.camera = camera
        self.max_age = max_age
        self.bb = register(self, write=self.KEYS)

    def setup(self, **kwargs: object) -> None:
        """Check that the tracker fits the subclass's contract."""
        check_contract(self.tracker, self.CONTRACT, self.name)

    def update(self) -> Status:
        """Process a new frame if there is one, then report the newest observation."""
        frame = self.robot.camera_frame(self.camera)
        if frame is not None and frame.seq != read(self.bb, self.SEQ_KEY):
            self._process(frame)
        if read(self.bb, self.SEQ_KEY) < 0:
            self.feedback_message = "waiting for the first camera frame"
            return Status.RUNNING
        age = self.robot.time - read(self.bb, self.STAMP_KEY)
        if age > self.max_age:
            self.feedback_message = f"no new camera frame for {age:.2f} s"
            return Status.FAILURE
        return self._report()

    @abstractmethod
    def _process(self, frame: CameraFrame) -> None:
        """Run the tracker on ``frame`` and write the observation to the blackboard."""

    @abstractmethod
    def _report(self) -> Status:
        """The Status (and feedback message) of the newest observation on the blackboard."""
