"""Find a person and follow them: depth frames -> detector -> tracker -> follow servo (thesis A.5).

:class:`PersonFollower` composes :class:`perception.people.PeopleDetector`,
:class:`perception.people_tracker.PeopleTracker` and :class:`servo.follow.FollowServo` the way
visp_naoqi's ``vpPepperFollowPeople`` combines ALPeoplePerception and the base servo, and says
at every control step what it is doing and why (``status`` one of ``FOLLOWER_STATUSES``):

==============  ===============================================================================
``searching``   nobody tracked yet: turn in place at ``search_wz_rps``
``following``   servoing on the tracked person (also ``converged``, ``turning``, ``too_close``,
                ``evading``: the follow servo's own statuses, :mod:`servo.follow`; the last
                two back away from a person nearer than, or walking to within, 0.6 m)
``coasting``    the person was missed in the newest frames but is within the tracker's grace
                period: servo on the Kalman prediction, which turns the robot to where the
                person went and so reacquires them
``lost``        the person followed so far was dropped by the tracker (not seen for longer
                than the grace period): zero twist, terminal until :meth:`reset`
``not_found``   nobody was found within ``search_timeout_s`` of searching: zero twist, terminal
==============  ===============================================================================

The follower reads the robot (``depth_frame()``, ``base_odometry()``, ``time``) but does not
command it: the caller applies ``base_velocity``. The depth camera's pose in the base,
``bMc``, comes from the caller (the kinematic model at the measured head angles). Both it and
the odometry are recorded every step (:class:`core.frames.PoseHistory`) so that a depth frame
is placed with the base and camera poses of its capture time, not of the (100 ms later)
control step that processes it.
Time is the simulation clock (``robot.time``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.errors import ConfigError
from core.frames import PoseHistory, planar_pose
from perception.people import PeopleDetectionResult, PeopleDetector
from perception.people_tracker import PeopleTracker
from servo.follow import FollowCommand, FollowServo

FOLLOWER_STATUSES = (
    "searching",
    "following",
    "converged",
    "turning",
    "too_close",
    "evading",
    "coasting",
    "lost",
    "not_found",
)
FAILED_STATUSES = ("lost", "not_found")


@dataclass(frozen=True)
class PersonFollowerConfig:
    """Search behaviour of the follower (thesis A.5: Pepper looks for the person to deliver to)."""

    search_wz_rps: float = 0.6  # turn in place at this rate while nobody is tracked [rad/s]
    search_timeout_s: float = 30.0  # nobody found within this much searching: not_found [s]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.search_wz_rps) and self.search_timeout_s > 0.0):
            raise ConfigError(f"person follower: need a finite search rate and timeout > 0: {self}")


@dataclass(frozen=True)
class FollowerStep:
    """Outcome of one control step of :class:`PersonFollower`."""

    status: str  # one of FOLLOWER_STATUSES
    reason: str
    base_velocity: tuple[float, float, float]  # (vx [m/s], vy [m/s], wz [rad/s]) to apply
    stamp: float  # [s] simulation time of the step
    target_id: int | None = None
    person_b: np.ndarray | None = None  # (3,) [m] tracked body centre on the floor, base frame
    velocity_b: np.ndarray | None = None  # (3,) [m/s] the person's own velocity, base axes
    command: FollowCommand | None = None  # the follow servo's step, when one was made
    detection: PeopleDetectionResult | None = None  # result of a frame processed in this step

    @property
    def failed(self) -> bool:
        """True for the terminal failures ``lost`` and ``not_found``."""
        return self.status in FAILED_STATUSES


def retreat_only(
    base_velocity: tuple[float, float, float], person_b: np.ndarray
) -> tuple[float, float, float]:
    """Keep the translation of ``(vx, vy, wz)`` only if it moves away from ``person_b``.

    ``(vx, vy) . p_b < 0`` (strictly away from the person's position, base frame): kept as is;
    otherwise only the rotation ``wz`` is kept.
    """
    vx, vy, wz = (float(v) for v in base_velocity)
    if vx * float(person_b[0]) + vy * float(person_b[1]) < 0.0:
        return (vx, vy, wz)
    return (0.0, 0.0, wz)


class PersonFollower:
    """Search for, track and follow one person; report status and reason every step.

    Usage::

        follower = PersonFollower(robot)
        while not done:
            out = follower.step(bMc)
            robot.set_base_velocity(*out.base_velocity)
            if out.failed:
                print(out.reason)
            robot.advance()
    """

    def __init__(
        self,
        robot,
        detector: PeopleDetector | None = None,
        tracker: PeopleTracker | None = None,
        servo: FollowServo | None = None,
        config: PersonFollowerConfig | None = None,
    ) -> None:
        self.robot = robot
        self.detector = detector or PeopleDetector()
        self.tracker = tracker or PeopleTracker()
        self.servo = servo or FollowServo()
        self.config = config or PersonFollowerConfig()
        self.reset()

    def reset(self) -> None:
        """Start over: forget the people, the target and any failure; search from now."""
        self.tracker.reset()
        self.target_id: int | None = None
        self._search_since: float | None = None
        self._failure: FollowerStep | None = None
        self._last_seq = -1
        self._last_result: PeopleDetectionResult | None = None
        self._odom_history = PoseHistory()  # odomMb over the last 2 s
        self._camera_history = PoseHistory()  # bMc over the last 2 s
        self.servo.reset()

    @property
    def last_detection(self) -> PeopleDetectionResult | None:
        """Result of the newest processed depth frame."""
        return self._last_result

    def step(self, bMc: np.ndarray) -> FollowerStep:
        """One control step; ``bMc`` (4, 4) is the depth camera's optical frame in the base."""
        now = float(self.robot.time)
        if self._failure is not None:
            f = self._failure
            return FollowerStep(f.status, f.reason, (0.0, 0.0, 0.0), now, f.target_id)
        odomMb = planar_pose(*(float(v) for v in self.robot.base_odometry()))
        self._odom_history.add(now, odomMb)
        self._camera_history.add(now, bMc)
        result = None
        frame = self.robot.depth_frame()
        if frame is not None and frame.seq != self._last_seq:
            self._last_seq = frame.seq
            result = self.detector.detect_frame(frame, self._camera_history.at(frame.stamp))
            self._last_result = result
            self.tracker.update(result.detections, frame.stamp, self._odom_history.at(frame.stamp))

        if self.target_id is not None and self.tracker.track(self.target_id) is None:
            dropped = self.tracker.dropped_track(self.target_id)
            why = dropped.reason if dropped is not None else "no longer tracked"
            return self._fail("lost", f"person {self.target_id} lost: {why}", now, result)

        target = self.tracker.select_target(self.target_id, odomMb)
        if target is None:
            if self._search_since is None:
                self._search_since = now
            searched = now - self._search_since
            seen = self._last_result
            last = "no depth frame yet" if seen is None else f"{seen.status}: {seen.reason}"
            if searched > self.config.search_timeout_s:
                return self._fail(
                    "not_found",
                    f"nobody found in {searched:.1f} s of searching (last frame {last})",
                    now,
                    result,
                )
            return FollowerStep(
                "searching",
                f"nobody tracked for {searched:.1f} s (last frame {last})",
                (0.0, 0.0, float(self.config.search_wz_rps)),
                now,
                detection=result,
            )

        self.target_id = target.track_id
        target = target.at(now)  # over the frame's latency (perception.people_tracker)
        p_b = target.position_in_base(odomMb)
        v_b = target.velocity_in_base(odomMb)
        cmd = self.servo.step(p_b, v_b)
        base_velocity = cmd.base_velocity
        if target.visible:
            status, reason = cmd.status, cmd.reason
            if status == "following":
                reason = f"person {target.track_id} at {cmd.distance_m:.2f} m"
        else:
            # Safety: a person who is not seen now may have walked towards the robot, so the
            # prediction is never driven towards; it is only turned to, or backed away from
            # (the servo's too_close / evading retreat, v . p_b <= 0).
            unseen = now - target.last_seen
            status = cmd.status if cmd.status in ("too_close", "evading") else "coasting"
            reason = (
                f"person {target.track_id} not seen for {unseen:.2f} s (grace "
                f"{self.tracker.config.grace_period_s:.1f} s): turning towards the prediction"
            )
            if status != "coasting":
                reason = f"{reason}; {cmd.reason}"
            base_velocity = retreat_only(cmd.base_velocity, p_b)
        return FollowerStep(
            status,
            reason,
            base_velocity,
            now,
            target.track_id,
            p_b,
            v_b,
            cmd,
            result,
        )

    def _fail(
        self, status: str, reason: str, now: float, result: PeopleDetectionResult | None
    ) -> FollowerStep:
        self._failure = FollowerStep(
            status, reason, (0.0, 0.0, 0.0), now, self.target_id, detection=result
        )
        return self._failure
