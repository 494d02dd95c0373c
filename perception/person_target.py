"""The person to deliver to (stage 6, thesis A.5): people perception as one target.

:class:`PersonTarget` (contract ``PersonTracker``) runs each new depth frame through
:class:`~perception.people.PeopleDetector` (base frame) and
:class:`~perception.people_tracker.PeopleTracker` (odometry frame), keeps one target, and
reports it as a :class:`PersonObservation`: its pose in the bottom camera, whether it was
seen in the newest depth frame, its engagement zone (:mod:`perception.engagement`) and
whether it stands still. A target missed for less than ``coast_s`` is still reported
"visible" (its Kalman prediction, ``seen = False``); missed for longer it is "lost".

Frames (``aMb``, core/frames.py): odom odometry frame, b base_footprint, c bottom camera
optical frame, cz depth camera optical frame, p person (floor point). Every transform between
robot frames comes from the controller's own :class:`~core.model.KinematicModel` at the
measured joint angles; nothing here reads the simulator's truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.camera import CameraIntrinsics
from core.frames import PoseHistory, inv, make_pose
from core.model import BASE_FRAME, CAMERA_FRAME, DEPTH_FRAME, KinematicModel, model_q
from core.robot import RobotInterface, odometry_pose
from perception.engagement import EngagementConfig, engagement_zone
from perception.people import PeopleDetectionResult, PeopleDetector
from perception.people_tracker import PeopleTracker, PersonStillDetector, PersonTrack


@dataclass(frozen=True)
class PersonObservation:
    """The followed person (contract ``PersonObservation`` plus what the follow law needs)."""

    status: str  # "visible" | "lost"
    cMp: np.ndarray | None  # (4, 4) person in the bottom camera frame
    reason: str
    speed: float = float("nan")  # [m/s] Kalman speed estimate
    zone: int = 3  # engagement zone (perception/engagement.py)
    still: bool = False  # seen now and standing still for the hold time
    bMp: np.ndarray | None = None  # (4, 4) person in the base frame
    v_b: np.ndarray | None = None  # (2,) person velocity [m/s] in base axes
    seen: bool = False  # detected in the newest processed depth frame
    unseen_s: float = 0.0  # [s] since the last detection


class PersonTarget:
    """People perception as the contract's ``PersonTracker.track``.

    Each new depth frame goes through :class:`PeopleDetector` with ``bMcz`` (depth camera in
    the base) from the controller's model at the measured head/leg angles, then into
    :class:`PeopleTracker` in the odometry frame (``odomMb`` from ``robot.base_odometry()``).
    Both poses are recorded at every call (:class:`core.frames.PoseHistory`), so a frame is
    placed with the poses of its capture time. The target (kept while tracked, else the
    nearest) is reported as ``cMp = (bMc)^-1 bMp``, ``bMp`` a pure translation to the person's
    floor point predicted to now. A confirmed track missed for at most ``coast_s`` [s] stays
    "visible", flagged ``seen = False`` so that the follow law only turns towards it; missed
    for longer it is "lost" (the tree then searches; the tracker drops it after its grace
    period).
    """

    def __init__(
        self,
        robot: RobotInterface,
        model: KinematicModel,
        coast_s: float,
        detector: PeopleDetector | None = None,
        tracker: PeopleTracker | None = None,
        still: PersonStillDetector | None = None,
        engagement: EngagementConfig | None = None,
    ) -> None:
        self.robot = robot
        self.model = model
        self.coast_s = float(coast_s)  # [s]
        self.detector = detector or PeopleDetector()
        self.tracker = tracker or PeopleTracker()
        self.still = still or PersonStillDetector()
        self.engagement = engagement or EngagementConfig()
        self.target_id: int | None = None
        self._depth_seq = -1
        self.last = PersonObservation("lost", None, "no depth frame processed yet")
        #: detections of the depth frame processed in the newest call (None: no new frame)
        self.detection: PeopleDetectionResult | None = None
        self._odom_history = PoseHistory()  # odomMb
        self._depth_history = PoseHistory()  # bMcz

    def camera_in_base(self, frame: str) -> np.ndarray:
        """``bMc`` of a camera frame from the model at the measured posture."""
        return self.model.relative_pose(BASE_FRAME, frame, model_q(self.robot, self.model))

    def _update_people(self, odomMb: np.ndarray) -> None:
        """Record the poses of now; detect and track people on a new depth frame."""
        frame = self.robot.depth_frame()
        now = float(self.robot.time)
        self._odom_history.add(now, odomMb)
        self._depth_history.add(now, self.camera_in_base(DEPTH_FRAME))
        self.detection = None
        if frame is not None and frame.seq != self._depth_seq:
            self._depth_seq = frame.seq
            bMcz = self._depth_history.at(frame.stamp)
            result = self.detector.detect(frame.depth, frame.intrinsics, bMcz, stamp=frame.stamp)
            self.detection = result
            self.tracker.update(result.detections, frame.stamp, self._odom_history.at(frame.stamp))

    def track(
        self, image: np.ndarray, intrinsics: CameraIntrinsics, stamp: float
    ) -> PersonObservation:
        """Update on the newest depth frame (once per frame) and report the target.

        The colour frame the leaf passes only clocks the call: the person is found in the
        robot's newest depth frame.
        """
        odomMb = odometry_pose(self.robot)
        self._update_people(odomMb)
        target = self.tracker.select_target(self.target_id, odomMb)
        recent = target is not None and self.robot.time - target.last_seen <= self.coast_s
        if target is None or not (target.visible or recent):
            self.still.reset()
            why = "nobody in view" if target is None else "person not seen in the newest frame"
            self.last = PersonObservation("lost", None, why)
            return self.last
        self.target_id = target.track_id
        self.last = self._observe(target, odomMb)
        return self.last

    def _observe(self, target: PersonTrack, odomMb: np.ndarray) -> PersonObservation:
        """The kept target as a "visible" observation, predicted to now."""
        seen = bool(target.visible)
        unseen = max(0.0, float(self.robot.time - target.last_seen))
        target = target.at(self.robot.time)  # over the depth frame's latency
        p_b = np.asarray(target.position_in_base(odomMb), dtype=float).ravel()
        v_b = np.asarray(target.velocity_in_base(odomMb), dtype=float).ravel()[:2]
        bMp = make_pose(np.eye(3), [p_b[0], p_b[1], 0.0])
        zone = engagement_zone(p_b[:2], self.engagement)
        still = self.still.update(float(target.speed), self.robot.time)
        cMp = inv(self.camera_in_base(CAMERA_FRAME)) @ bMp
        return PersonObservation(
            "visible",
            cMp,
            "" if seen else f"coasting: not seen for {unseen:.2f} s",
            float(target.speed),
            int(zone),
            bool(still and seen),
            bMp,
            v_b,
            seen,
            unseen,
        )
