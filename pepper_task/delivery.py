"""Stage 6 of the mission: find the person, follow, approach to hand-over distance, hand over.

The modules behind the stage-6 leaves (``behaviours/contracts.py``); the lead wires them into
``build_modules`` with :func:`build_delivery_modules`:

=============================== ===========================================================
:class:`DeliveryPersonTracker`  people perception (``PersonTrackerAdapter``) that says
                                whether the person was seen in the newest depth frame
                                (``seen``) and keeps reporting the Kalman prediction as
                                "visible" for ``coast_s`` after the last sighting
:class:`HandoverFollowLaw`      follow at ``Z* = 1.2 m`` (thesis A.5, visp_naoqi); once the
                                person is in engagement zone 1 and stands still, approach to
                                the hand-over distance (0.75 m) and converge there; looks at
                                the person (head yaw/pitch) so the depth camera keeps them;
                                never drives towards a person who is not seen right now
:class:`GazeTurnSearch`         turn the base in place with the head centred (person search)
:class:`ConfirmedRetract`       retract the empty arm while checking by vision (box tracker)
                                that the box stayed where it was released and did not move
                                with the hand; raises :class:`ReleaseNotConfirmed` otherwise
=============================== ===========================================================

Why (issue #6, measured in ``pepper-task run``): with the head turned to the box
(``HeadYaw = -0.5 rad``) the person at bearing 0 sits on the edge of the depth camera's
+-29 deg field and is lost at once; the box held out at ``Z* = 1.2 m`` is beyond a person's
reach; and coasting on a stale prediction once let the true distance fall to 0.25 m.

Frames (``aMb``, core/frames.py): b base_footprint, c bottom camera optical frame, t top
camera optical frame, g ``r_gripper``, o box, p person (floor point). Nothing here reads
the simulator's truth; every robot transform comes from the controller's
:class:`~servo.kinematics.KinematicModel` at the measured joint angles.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError, PepperTaskError
from core.model import BASE_FRAME
from core.robot import RobotInterface
from pepper_task.modules import (
    CAMERA_FRAME,
    GRIPPER_FRAME,
    PRESENT_POSTURE,
    RETRACT_POSTURE,
    FollowOutput,
    PersonTrackerAdapter,
    model_q,
)
from perception.engagement import EngagementConfig
from servo.follow import FollowConfig, FollowServo
from servo.ik import JointMove, MoveCommand, posture_move
from servo.kinematics import KinematicModel
from trees.mission import MissionModules

HEAD_JOINTS: tuple[str, str] = ("HeadYaw", "HeadPitch")
TOP_CAMERA_FRAME = "CameraTop_optical"


class ReleaseNotConfirmed(PepperTaskError):
    """Vision did not confirm that the box left the hand after the release."""


@dataclass(frozen=True)
class DeliveryConfig:
    """Stage-6 settings (thesis A.5 for following; hand-over figures from the MuJoCo world)."""

    follow: FollowConfig = field(
        default_factory=FollowConfig
    )  # Z* = 1.2 m, safety 0.6 m (visp_naoqi, thesis A.5)
    handover_distance_m: float = 0.75  # [m] base to person for the hand-over (arm ~0.45 m)
    handover_safety_m: float = 0.5  # [m] nearer than this: stop, even during the approach
    handover_tolerance_m: float = 0.06  # [m] |d - d_handover| below this ...
    handover_bearing_deg: float = 6.0  # [deg] ... and |bearing| below this: converged
    handover_max_speed_mps: float = 0.25  # [m/s] slow final approach
    coast_s: float = 1.5  # [s] report the prediction as "visible" this long after a sighting
    gaze: tuple[tuple[str, float], ...] = (("HeadYaw", 0.0), ("HeadPitch", -0.1))  # [rad]
    gaze_gain: float = 2.0  # [1/s] head joint velocity = gain * angle error
    gaze_max_rps: float = 0.8  # [rad/s]
    gaze_track_bearing: bool = True  # turn the head yaw towards the person's bearing
    gaze_max_yaw: float = 0.7  # [rad] |HeadYaw| while looking at the person
    search_wz_rps: float = 0.4  # [rad/s] turn in place while nobody is seen
    search_turns: float = 2.0  # full turns before the search is exhausted
    release_gaze: tuple[tuple[str, float], ...] = (("HeadYaw", 0.0), ("HeadPitch", 0.2))  # [rad]
    release_camera: str = "CameraTop"  # the box, held by the person, is above the bottom view
    release_min_hand_motion_m: float = 0.08  # [m] the gripper must move this far ...
    release_max_box_motion_m: float = 0.05  # [m] ... while the box moves less than this ...
    release_max_follow_ratio: float = 0.5  # ... or less than this fraction of the hand's motion
    release_min_views: int = 2  # box observations needed at the start and at the end

    def __post_init__(self) -> None:
        if not 0.0 < self.handover_safety_m < self.handover_distance_m:
            raise ConfigError(
                "delivery: need 0 < handover_safety_m < handover_distance_m, got "
                f"{self.handover_safety_m}, {self.handover_distance_m}"
            )
        if self.handover_distance_m > self.follow.desired_distance_m:
            raise ConfigError("delivery: the hand-over distance must not exceed the follow Z*")
        positive = (
            self.handover_tolerance_m,
            self.handover_bearing_deg,
            self.handover_max_speed_mps,
            self.gaze_gain,
            self.gaze_max_rps,
            self.search_wz_rps,
            self.search_turns,
            self.release_min_hand_motion_m,
            self.release_max_box_motion_m,
            self.release_max_follow_ratio,
        )
        if min(positive) <= 0.0 or self.coast_s < 0.0 or self.release_min_views < 1:
            raise ConfigError(f"delivery: tolerances, gains, rates must be > 0: {self}")
        if not self.release_max_follow_ratio < 1.0:
            raise ConfigError(f"delivery: release_max_follow_ratio must be < 1: {self}")
        if self.release_camera not in ("CameraTop", "CameraBottom"):
            raise ConfigError(f"delivery: release_camera must be CameraTop or CameraBottom: {self}")
        if {j for j, _ in (*self.gaze, *self.release_gaze)} - set(HEAD_JOINTS):
            raise ConfigError(f"delivery: gaze may only set {HEAD_JOINTS}, got {self.gaze}")

    def approach_config(self) -> FollowConfig:
        """The follow servo of the final approach: Z* = the hand-over distance, slower."""
        from dataclasses import replace

        return replace(
            self.follow,
            desired_distance_m=self.handover_distance_m,
            safety_distance_m=self.handover_safety_m,
            max_linear_mps=min(self.follow.max_linear_mps, self.handover_max_speed_mps),
            converged_distance_m=self.handover_tolerance_m,
            converged_bearing_deg=self.handover_bearing_deg,
        )


def head_velocities(
    q: Mapping[str, float], goal: Mapping[str, float], gain: float, vmax: float
) -> dict[str, float]:
    """Proportional head command ``dq = clip(k (q* - q), -vmax, vmax)`` [rad/s]."""
    return {j: float(np.clip(gain * (float(goal[j]) - float(q[j])), -vmax, vmax)) for j in goal}


# ------------------------------------------------------------------------------- perception


@dataclass(frozen=True)
class DeliveryPersonObservation:
    """The followed person (contract ``PersonObservation`` plus what the laws need)."""

    status: str  # "visible" | "lost"
    cMp: np.ndarray | None  # (4, 4) person in the bottom camera frame
    reason: str
    speed: float = float("nan")  # [m/s] Kalman speed estimate
    zone: int = 3  # engagement zone (perception/engagement.py)
    still: bool = False  # standing still for the hold time
    bMp: np.ndarray | None = None  # (4, 4) person in the base frame
    v_b: np.ndarray | None = None  # (2,) person velocity [m/s] in base axes
    seen: bool = False  # detected in the newest processed depth frame
    unseen_s: float = 0.0  # [s] since the last detection


class DeliveryPersonTracker(PersonTrackerAdapter):
    """:class:`~pepper_task.modules.PersonTrackerAdapter` that tells "seen now" from "coasting".

    A confirmed track missed for less than ``coast_s`` is still reported "visible" (its Kalman
    prediction), flagged ``seen = False`` so that the follow law only turns towards it; a
    track missed for longer is "lost" (the tree then searches; the tracker drops it after its
    grace period).
    """

    def __init__(self, robot: RobotInterface, model: KinematicModel, coast_s: float = 1.5) -> None:
        super().__init__(robot, model)
        self.coast = coast_s  # [s]
        self.last = DeliveryPersonObservation("lost", None, "no depth frame processed yet")

    def track(
        self,
        image: np.ndarray,
        intrinsics: CameraIntrinsics,
        stamp: float,
        depth: np.ndarray | None = None,
    ) -> DeliveryPersonObservation:
        """Update on the newest depth frame (once per frame) and report the target."""
        base = super().track(image, intrinsics, stamp, depth)
        if base.status != "visible":
            self.last = DeliveryPersonObservation("lost", None, base.reason)
            return self.last
        target = self.tracker.track(self.target_id) if self.target_id is not None else None
        seen = bool(target is not None and target.visible)
        unseen = 0.0 if target is None else max(0.0, float(self.robot.time - target.last_seen))
        self.last = DeliveryPersonObservation(
            "visible",
            base.cMp,
            "" if seen else f"coasting: not seen for {unseen:.2f} s",
            base.speed,
            base.zone,
            bool(base.still and seen),
            base.bMp,
            base.v_b,
            seen,
            unseen,
        )
        return self.last


# ------------------------------------------------------------------------------- law


class HandoverFollowLaw:
    """Follow the person, then approach to the hand-over distance once they stand still.

    Two phases of the same 2-feature servo (:class:`servo.follow.FollowServo`,
    ``u = -L^+ (lambda e + ds/dt)``, ``s = (x, log(Z / Z*))``):

    - ``follow``: ``Z* = 1.2 m`` (thesis A.5);
    - ``approach``: entered when the person is seen, in engagement zone 1 and still;
      ``Z* = d_handover`` (0.75 m), speed capped; left again if the person walks off.

    ``converged`` (the leaf's SUCCESS) = approach phase, servo converged, person seen and still.
    Safety: when the person is not seen in the newest frame the translation is kept only if
    it moves away from the predicted position (``(vx, vy) . p_b < 0``), else the twist is
    rotation only; the servos back away from a person nearer than their safety distance or
    walking to within it (:mod:`servo.follow`, status ``too_close`` / ``evading``).
    The head looks at the person:
    ``dq_head = k (q*_head - q_head)`` with ``HeadYaw* = clip(bearing - yaw_0)`` (bearing of the
    person from the neck), ``HeadPitch*`` fixed.
    """

    def __init__(
        self,
        person: DeliveryPersonTracker,
        config: DeliveryConfig | None = None,
    ) -> None:
        self.person = person
        self.config = config or DeliveryConfig()
        self.follow = FollowServo(self.config.follow)
        self.approach = FollowServo(self.config.approach_config())
        self.phase = "follow"
        self.last_status = ""

    def reset(self) -> None:
        """Back to the follow phase."""
        self.phase = "follow"

    def gaze_goal(self, bMp: np.ndarray | None) -> dict[str, float]:
        """Head angles [rad] that look at the person (yaw towards the bearing, clipped)."""
        cfg = self.config
        goal = dict(cfg.gaze)
        if cfg.gaze_track_bearing and bMp is not None and "HeadYaw" in goal:
            p = np.asarray(bMp, dtype=float)[:2, 3]
            bearing = math.atan2(float(p[1]), float(p[0]))
            goal["HeadYaw"] = float(np.clip(bearing, -cfg.gaze_max_yaw, cfg.gaze_max_yaw))
        return goal

    def step(self, cMp: np.ndarray) -> FollowOutput:
        """Base twist and head velocities towards the hand-over pose."""
        cfg = self.config
        bMp = self.person.camera_in_base(CAMERA_FRAME) @ np.asarray(cMp, dtype=float)
        obs = self.person.last
        seen = bool(getattr(obs, "seen", True))
        if self.phase == "follow" and seen and obs.zone == 1 and obs.still:
            self.phase = "approach"
        elif self.phase == "approach" and seen and not obs.still:
            self.phase = "follow"
        servo = self.approach if self.phase == "approach" else self.follow
        cmd = servo.step(bMp[:3, 3], obs.v_b if seen else None)
        vx, vy, wz = (float(v) for v in cmd.base_velocity)
        if not seen and vx * float(bMp[0, 3]) + vy * float(bMp[1, 3]) >= 0.0:
            vx, vy = 0.0, 0.0  # never towards a person who is not seen now; away is allowed
        names = [j for j, _ in cfg.gaze]
        q = dict(zip(names, (float(v) for v in self.person.robot.joint_positions(names))))
        head = head_velocities(q, self.gaze_goal(bMp), cfg.gaze_gain, cfg.gaze_max_rps)
        ready = bool(self.phase == "approach" and cmd.converged and seen and obs.still)
        self.last_status = f"{self.phase}:{cmd.status}{'' if seen else ':coasting'}"
        if ready:
            return FollowOutput((0.0, 0.0, 0.0), cmd.t_norm, cmd.theta, True, {})
        return FollowOutput((vx, vy, wz), cmd.t_norm, cmd.theta, False, head)


# ------------------------------------------------------------------------------- motions


class GazeTurnSearch:
    """Turn the base in place at ``wz`` for ``duration`` [s], the head brought to the gaze."""

    def __init__(
        self,
        wz: float,
        duration: float,
        gaze: Mapping[str, float],
        gain: float = 2.0,
        vmax: float = 0.8,
    ) -> None:
        self.wz = float(wz)  # [rad/s]
        self.duration = float(duration)  # [s]
        self.gaze = dict(gaze)  # [rad]
        self.gain = gain  # [1/s]
        self.vmax = vmax  # [rad/s]

    @property
    def joint_names(self) -> Sequence[str]:
        """The head joints it centres."""
        return tuple(self.gaze)

    def step(self, elapsed: float, q: Mapping[str, float]) -> MoveCommand:
        """Turn and centre the head; exhausted after ``duration``."""
        if elapsed >= self.duration:
            return MoveCommand({}, (0.0, 0.0, 0.0), done=True)
        head = head_velocities(q, self.gaze, self.gain, self.vmax)
        return MoveCommand(head, (0.0, 0.0, self.wz))


@dataclass
class ReleaseEvidence:
    """What the release check saw: (gripper, box) positions in the base frame [m]."""

    gripper_b: list[np.ndarray] = field(default_factory=list)  # (3,) per box sighting
    box_b: list[np.ndarray] = field(default_factory=list)  # (3,) per box sighting
    frames: int = 0  # frames processed
    verdict: str = ""


class ConfirmedRetract:
    """Retract the arm and confirm by vision that the box stayed behind (issue #6).

    The head is brought to ``release_gaze`` (pitched down 0.2 rad: the box the person holds,
    ~0.5 m ahead at 1 m height, is then in the middle of the top camera's view).

    Every new frame of ``camera`` goes to the box tracker; a tracked box (quality >= 0.4) is
    placed in the base frame, ``bMo = bMc(q) cMo``, next to the gripper ``bMg(q)`` (model,
    encoders). With ``k`` the first and last ``min_views`` sightings, the release is confirmed
    when the gripper moved away (``|dg| >= release_min_hand_motion_m``) while the box did not
    follow: ``|do| <= max(release_max_box_motion_m, release_max_follow_ratio |dg|)`` (a box
    still in the hand moves as far as the hand; the tracker's own drift on a box the hand
    uncovers reached 6 cm over a 30 cm retract). The box moving with the gripper, or too
    few sightings, raise :class:`ReleaseNotConfirmed` at the end (the leaf fails with the
    reason).
    """

    def __init__(
        self,
        robot: RobotInterface,
        model: KinematicModel,
        box_tracker: object,
        retract: JointMove,
        config: DeliveryConfig | None = None,
    ) -> None:
        self.robot = robot
        self.model = model
        self.box_tracker = box_tracker
        self.retract = retract
        self.config = config or DeliveryConfig()
        self.evidence = ReleaseEvidence()
        self._seq = -1

    @property
    def joint_names(self) -> Sequence[str]:
        """The arm joints of the retract and the head."""
        return (*self.retract.joint_names, *(j for j, _ in self.config.release_gaze))

    def _camera_frame_name(self) -> str:
        return TOP_CAMERA_FRAME if self.config.release_camera == "CameraTop" else CAMERA_FRAME

    def observe(self) -> None:
        """Feed a new frame to the box tracker; record the sighting in the base frame."""
        frame = self.robot.camera_frame(self.config.release_camera)
        if frame is None or frame.seq == self._seq:
            return
        self._seq = frame.seq
        self.evidence.frames += 1
        obs = self.box_tracker.process(frame.image, frame.intrinsics, frame.stamp)  # type: ignore[attr-defined]
        if obs.status != "tracking" or obs.cMo is None or float(obs.quality) < 0.4:
            return
        q = model_q(self.robot, self.model)
        bMc = self.model.relative_pose(BASE_FRAME, self._camera_frame_name(), q)
        bMg = self.model.relative_pose(BASE_FRAME, GRIPPER_FRAME, q)
        self.evidence.box_b.append((bMc @ np.asarray(obs.cMo, dtype=float))[:3, 3].copy())
        self.evidence.gripper_b.append(bMg[:3, 3].copy())

    def verdict(self) -> str:
        """ "" when confirmed, else why not."""
        cfg, ev = self.config, self.evidence
        k = cfg.release_min_views
        if len(ev.box_b) < 2 * k:
            return f"box seen in {len(ev.box_b)} of {ev.frames} frames (need {2 * k})"
        g0, g1 = np.mean(ev.gripper_b[:k], axis=0), np.mean(ev.gripper_b[-k:], axis=0)
        o0, o1 = np.mean(ev.box_b[:k], axis=0), np.mean(ev.box_b[-k:], axis=0)
        dg, do = float(np.linalg.norm(g1 - g0)), float(np.linalg.norm(o1 - o0))
        if dg < cfg.release_min_hand_motion_m:
            return f"the hand moved only {100 * dg:.1f} cm while the box was seen"
        if do > max(cfg.release_max_box_motion_m, cfg.release_max_follow_ratio * dg):
            return f"box moved {100 * do:.1f} cm with the hand ({100 * dg:.1f} cm)"
        return ""

    def step(self, elapsed: float, q: Mapping[str, float]) -> MoveCommand:
        """One step of the retract; at its end, the verdict (raises if not confirmed)."""
        if elapsed <= 0.0:
            self.evidence = ReleaseEvidence()
            reset = getattr(self.box_tracker, "reset", None)
            if callable(reset):
                reset()
        self.observe()
        cfg = self.config
        cmd = self.retract.step(elapsed, {j: q[j] for j in self.retract.joint_names})
        head = head_velocities(q, dict(cfg.release_gaze), cfg.gaze_gain, cfg.gaze_max_rps)
        if cmd.done:
            why = self.verdict()
            self.evidence.verdict = why or "confirmed"
            if why:
                raise ReleaseNotConfirmed(f"release not confirmed by vision: {why}")
            return cmd
        return MoveCommand({**cmd.joint_velocities, **head}, cmd.base_velocity, False)


# ------------------------------------------------------------------------------- wiring


@dataclass(frozen=True)
class DeliveryModules:
    """The stage-6 modules for :class:`trees.mission.MissionModules` (same field names)."""

    person_tracker: DeliveryPersonTracker  # -> MissionModules.person_tracker
    follow: HandoverFollowLaw  # -> MissionModules.follow
    person_search: GazeTurnSearch  # -> MissionModules.person_search
    present: JointMove  # -> MissionModules.present
    retract: JointMove | ConfirmedRetract  # -> MissionModules.retract
    config: DeliveryConfig

    def into(self, modules: MissionModules, **others: object) -> MissionModules:
        """``modules`` with its stage-6 modules replaced by these (and any ``others`` given)."""
        return replace(
            modules,
            person_tracker=self.person_tracker,
            follow=self.follow,
            person_search=self.person_search,
            present=self.present,
            retract=self.retract,
            **others,
        )


def build_delivery_modules(
    robot: RobotInterface,
    model: KinematicModel,
    box_tracker: object | None = None,
    config: DeliveryConfig | None = None,
    engagement: EngagementConfig | None = None,
) -> DeliveryModules:
    """Every stage-6 module, wired to ``robot`` and the controller's ``model``.

    ``box_tracker`` (contract ``BoxTracker``, with ``reset()``): with it the retract confirms
    the release by vision (:class:`ConfirmedRetract`); without it the retract is a plain
    posture move.
    """
    cfg = config or DeliveryConfig()
    person = DeliveryPersonTracker(robot, model, cfg.coast_s)
    if engagement is not None:
        person.engagement = engagement
    gaze = dict(cfg.gaze)
    search = GazeTurnSearch(
        cfg.search_wz_rps,
        2.0 * math.pi * cfg.search_turns / cfg.search_wz_rps,
        gaze,
        cfg.gaze_gain,
        cfg.gaze_max_rps,
    )
    present = posture_move(model, PRESENT_POSTURE, velocity_fraction=0.2, min_duration=2.0)
    retract_move = posture_move(model, RETRACT_POSTURE, velocity_fraction=0.3, min_duration=1.5)
    retract: JointMove | ConfirmedRetract = retract_move
    if box_tracker is not None:
        retract = ConfirmedRetract(robot, model, box_tracker, retract_move, cfg)
    return DeliveryModules(person, HandoverFollowLaw(person, cfg), search, present, retract, cfg)


def person_in_base(obs: DeliveryPersonObservation) -> np.ndarray | None:
    """(2,) [m] the person's floor point in the base frame, or None."""
    return None if obs.bMp is None else np.asarray(obs.bMp, dtype=float)[:2, 3].copy()


__all__ = [
    "HEAD_JOINTS",
    "ConfirmedRetract",
    "DeliveryConfig",
    "DeliveryModules",
    "DeliveryPersonObservation",
    "DeliveryPersonTracker",
    "GazeTurnSearch",
    "HandoverFollowLaw",
    "ReleaseNotConfirmed",
    "build_delivery_modules",
    "head_velocities",
    "person_in_base",
]
