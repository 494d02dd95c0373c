"""Build the mission's :class:`~trees.mission.MissionModules` from the configuration.

Adapters between the perception/servo packages and the leaves' contracts
(``behaviours/contracts.py``), and the open-loop motions of the mission:

============================ ===============================================================
:class:`BoxTrackerAdapter`   ``BoxTracker.process``; keeps the last observation (video)
:class:`HandTrackerAdapter`  the roundel tracker's ``update`` as the contract's ``track``
:class:`PersonTrackerAdapter` depth -> PeopleDetector (base frame, ``bMc`` of the depth camera
                             from the controller's model) -> PeopleTracker (odometry frame)
                             -> the target's pose ``cMp`` in the bottom camera
:class:`FollowLawAdapter`    ``FollowServo`` on ``bMp = bMc cMp``; "converged" only when the
                             person is in engagement zone 1 and stands still (issue #6)
:class:`VisionGraspMonitor`  ``hMo = cMh^-1 cMo`` stays within tolerance of its reference
:class:`TurnSearch`          turn the base left and right (box search, person search)
============================ ===============================================================

Frames (``aMb``, core/frames.py): b base_footprint, c bottom camera optical frame,
d depth camera optical frame, h hand roundel plate, o box, p person (on the floor).
Nothing here reads the simulator's truth: every pose comes from a tracker, every
transform between robot frames from the controller's own :class:`KinematicModel`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from core.camera import CameraIntrinsics
from core.frames import PoseHistory, inv, make_pose, planar_pose, pose_error
from core.model import ARM_JOINTS, BASE_FRAME, CAMERA_FRAME, HAND_FRAME
from core.robot import RobotInterface
from perception.engagement import EngagementConfig, engagement_zone
from perception.people import PeopleDetector
from perception.people_tracker import PeopleTracker, PersonStillDetector
from servo.config import JointServoConfig, ServoConfig, ServoDofs
from servo.follow import FollowConfig, FollowServo
from servo.ik import CartesianMove, JointMove, MoveCommand, posture_move, solve_ik
from servo.kinematics import KinematicModel
from servo.laws import POSTURE_JOINTS, ArmRaiseMotion, BaseLaw, HandLaw
from trees.mission import MissionModules

DEPTH_FRAME = "CameraDepth_optical"
GRIPPER_FRAME = "r_gripper"
#: Joints besides the arm that place the cameras in the model (legs, head).
BODY_JOINTS: tuple[str, ...] = POSTURE_JOINTS
METHODS = ("pbvs6", "pbvs5", "openloop")
#: r_gripper above the box centre in the top grasp [m]: palm on the top face (sim/assets
#: geometry, the same figure as pepper_task/scripted.py's scripted grasp).
GRIPPER_ABOVE_BOX_CENTRE = 0.027


def body_posture(robot: RobotInterface) -> dict[str, float]:
    """Measured leg and head angles [rad] (what the model needs for its camera frames)."""
    return dict(zip(BODY_JOINTS, (float(v) for v in robot.joint_positions(BODY_JOINTS))))


def model_q(robot: RobotInterface, model: KinematicModel) -> np.ndarray:
    """Model configuration from the encoders; the base at the model origin (odometry unused)."""
    names = [*ARM_JOINTS, *BODY_JOINTS]
    pos = dict(zip(names, (float(v) for v in robot.joint_positions(names))))
    return model.q_from(pos)


def odometry_pose(robot: RobotInterface) -> np.ndarray:
    """``odomMb`` (4, 4) from the base odometry (x, y, yaw)."""
    return planar_pose(*(float(v) for v in robot.base_odometry()))


def top_grasp_oMhd(model: KinematicModel) -> np.ndarray:
    """Desired hand-plate pose in the box frame for the top grasp.

    ``oMg`` puts ``r_gripper`` 2.7 cm above the box centre, hand axes along the box's
    (x forward along the box's +x face normal, z up); ``gMh`` is the plate on the hand,
    rigid, from the model: ``oMhd = oMg gMh``.
    """
    oMg = make_pose(np.eye(3), [0.0, 0.0, GRIPPER_ABOVE_BOX_CENTRE])
    gMh = model.relative_pose(GRIPPER_FRAME, HAND_FRAME, model.q_from({}))
    return oMg @ gMh


# ------------------------------------------------------------------------------- perception


@dataclass
class BoxTrackerAdapter:
    """The model-based box tracker as the contract's ``process``; keeps ``last``."""

    tracker: object
    last: object | None = None

    def process(self, image: np.ndarray, intrinsics: CameraIntrinsics, stamp: float) -> object:
        """Process one frame and remember the observation."""
        self.last = self.tracker.process(image, intrinsics, stamp)  # type: ignore[attr-defined]
        return self.last

    def reset(self) -> None:
        """Forget the track."""
        self.tracker.reset()  # type: ignore[attr-defined]


@dataclass(frozen=True)
class AnchoredBoxObservation:
    """The box pose predicted from its odometry-frame anchor (contract ``BoxObservation``)."""

    status: str
    cMo: np.ndarray | None
    quality: float
    reason: str = ""


class AnchoredBoxTracker:
    r"""Stage 4: the box stands still on the table while the hand comes down onto it.

    The hand occludes the box as it approaches, and the model-based tracker's estimate
    degrades (quality 0.95 -> 0.6, errors up to 4 cm / 14 deg in the MuJoCo world, seed 0).
    The box does not move, so its pose is anchored in the odometry frame from the frames
    the tracker trusts (quality >= ``anchor_quality``) and predicted through the robot's
    own motion for the others:

    .. math:: {}^{odom}M_o = {}^{odom}M_c(t_k)\,{}^{c}M_o(t_k),\qquad
              {}^{c}\hat M_o(t) = {}^{odom}M_c(t)^{-1}\,{}^{odom}M_o

    with ``odomMc = odomMb bMc``: odometry times the camera in the base from the
    controller's model at the measured head and leg angles (the same model error at both
    times, so it mostly cancels). Trusted frames are averaged (running mean over at most
    ``window`` frames, translation and rotation); one that disagrees with the anchor by
    more than ``max_jump`` is not trusted. The anchor is dropped when the tracker has not
    been asked for ``idle_reset`` s (a new attempt of stage 4 starts from fresh frames).
    Before the first trusted frame the tracker's own observation is passed through.
    """

    def __init__(
        self,
        box: BoxTrackerAdapter,
        robot: RobotInterface,
        model: KinematicModel,
        anchor_quality: float = 0.85,
        window: int = 10,
        max_jump: tuple[float, float] = (0.02, math.radians(8.0)),
        idle_reset: float = 0.5,
    ) -> None:
        self.box = box
        self.robot = robot
        self.model = model
        self.anchor_quality = anchor_quality
        self.window = window
        self.max_jump = max_jump  # ([m], [rad])
        self.idle_reset = idle_reset  # [s]
        self.anchor: np.ndarray | None = None  # (4, 4) odomMo
        self.count = 0
        self._history: list[tuple[float, np.ndarray]] = []
        self._last_call = -math.inf
        self.last: AnchoredBoxObservation | None = None

    def odomMc(self) -> np.ndarray:
        """(4, 4) bottom camera in the odometry frame now (odometry and the model)."""
        bMc = self.model.relative_pose(BASE_FRAME, CAMERA_FRAME, model_q(self.robot, self.model))
        return odometry_pose(self.robot) @ bMc

    def _camera_at(self, stamp: float) -> np.ndarray:
        """``odomMc`` recorded at the latest time <= ``stamp`` (the exposure)."""
        best = self._history[-1][1]
        for t, M in reversed(self._history):
            best = M
            if t <= stamp + 1e-9:
                break
        return best

    def reset(self) -> None:
        """Forget the anchor (the tracker itself keeps its track)."""
        self.anchor = None
        self.count = 0
        self._history.clear()

    def process(
        self, image: np.ndarray, intrinsics: CameraIntrinsics, stamp: float
    ) -> AnchoredBoxObservation | object:
        """Track one frame; the box pose from the anchor once there is one."""
        now = self.robot.time
        if now - self._last_call > self.idle_reset:
            self.reset()
        self._last_call = now
        self._history.append((now, self.odomMc()))
        del self._history[:-20]
        obs = self.box.process(image, intrinsics, stamp)
        wMc = self._camera_at(stamp)
        cMo = getattr(obs, "cMo", None)
        trusted = (
            getattr(obs, "status", "") == "tracking"
            and cMo is not None
            and bool(np.all(np.isfinite(cMo)))
            and float(getattr(obs, "quality", 0.0)) >= self.anchor_quality
        )
        if trusted:
            wMo = wMc @ np.asarray(cMo, dtype=float)
            if self.anchor is None:
                self.anchor, self.count = wMo, 1
            else:
                t_err, r_err = pose_error(wMo, self.anchor)
                if t_err <= self.max_jump[0] and r_err <= self.max_jump[1]:
                    self.count = min(self.count + 1, self.window)
                    self.anchor = _blend(self.anchor, wMo, 1.0 / self.count)
        if self.anchor is None:
            return obs
        self.last = AnchoredBoxObservation(
            "tracking", inv(wMc) @ self.anchor, float(getattr(obs, "quality", 0.0))
        )
        return self.last


def _blend(A: np.ndarray, B: np.ndarray, w: float) -> np.ndarray:
    """Pose a fraction ``w`` of the way from ``A`` to ``B``: translation linear, rotation
    along the geodesic, ``R = R_A exp(w log(R_A^T R_B))``."""
    from core.frames import exp_rot, thetau

    R = A[:3, :3] @ exp_rot(w * thetau(A[:3, :3].T @ B[:3, :3]))
    return make_pose(R, (1.0 - w) * A[:3, 3] + w * B[:3, 3])


@dataclass
class HandTrackerAdapter:
    """The roundel tracker's ``update(image, intrinsics, stamp)`` as the contract's ``track``."""

    tracker: object
    last: object | None = None

    def track(self, image: np.ndarray, intrinsics: CameraIntrinsics, stamp: float) -> object:
        """Track the hand in one frame and remember the observation."""
        call = getattr(self.tracker, "track", None) or self.tracker.update  # type: ignore[attr-defined]
        self.last = call(image, intrinsics, stamp)
        return self.last

    def reset(self) -> None:
        """Forget the track."""
        self.tracker.reset()  # type: ignore[attr-defined]


@dataclass(frozen=True)
class PersonObservation:
    """The followed person as the leaves see it (contract ``PersonObservation``)."""

    status: str  # "visible" | "lost"
    cMp: np.ndarray | None  # (4, 4) person in the bottom camera frame
    reason: str
    speed: float = float("nan")  # [m/s] the Kalman filter's speed estimate
    zone: int = 3  # engagement zone (perception/engagement.py)
    still: bool = False  # standing still for the hold time
    bMp: np.ndarray | None = None  # (4, 4) person in the base frame
    v_b: np.ndarray | None = None  # (2,) person velocity [m/s] in base axes


class PersonTrackerAdapter:
    """People perception as the contract's ``PersonTracker.track``.

    Each new depth frame goes through :class:`PeopleDetector` with ``bMd`` (depth camera in
    the base) from the controller's model at the measured head/leg angles, then into
    :class:`PeopleTracker` in the odometry frame (``odomMb`` from ``robot.base_odometry()``).
    The target (kept while tracked, else the nearest) is reported as
    ``cMp = (bMc)^-1 bMp``, ``bMp`` a pure translation to the person's floor point.
    """

    def __init__(
        self,
        robot: RobotInterface,
        model: KinematicModel,
        detector: PeopleDetector | None = None,
        tracker: PeopleTracker | None = None,
        still: PersonStillDetector | None = None,
        engagement: EngagementConfig | None = None,
    ) -> None:
        self.robot = robot
        self.model = model
        self.detector = detector or PeopleDetector()
        self.tracker = tracker or PeopleTracker()
        self.still = still or PersonStillDetector()
        self.engagement = engagement or EngagementConfig()
        self.target_id: int | None = None
        self._depth_seq = -1
        self.coast = 0.6  # [s] a confirmed track missed for less than this stays "visible"
        self.last = PersonObservation("lost", None, "no depth frame processed yet")
        # base and depth camera poses of the recent steps: a frame is placed with the poses
        # of its capture time (core.frames.PoseHistory)
        self._odom_history = PoseHistory()
        self._depth_history = PoseHistory()

    def camera_in_base(self, frame: str) -> np.ndarray:
        """``bMc`` of a camera frame from the model at the measured posture."""
        return self.model.relative_pose(BASE_FRAME, frame, model_q(self.robot, self.model))

    def track(
        self,
        image: np.ndarray,
        intrinsics: CameraIntrinsics,
        stamp: float,
        depth: np.ndarray | None = None,
    ) -> PersonObservation:
        """Update on the newest depth frame (once per frame) and report the target."""
        frame = self.robot.depth_frame()
        odomMb = odometry_pose(self.robot)
        now = float(self.robot.time)
        self._odom_history.add(now, odomMb)
        self._depth_history.add(now, self.camera_in_base(DEPTH_FRAME))
        if frame is not None and frame.seq != self._depth_seq:
            self._depth_seq = frame.seq
            bMd = self._depth_history.at(frame.stamp)
            result = self.detector.detect(frame.depth, frame.intrinsics, bMd, stamp=frame.stamp)
            self.tracker.update(result.detections, frame.stamp, self._odom_history.at(frame.stamp))
        target = self.tracker.select_target(self.target_id, odomMb)
        recent = target is not None and self.robot.time - target.last_seen <= self.coast
        if target is None or not (target.visible or recent):
            self.still.reset()
            why = "nobody in view" if target is None else "person not seen in the newest frame"
            self.last = PersonObservation("lost", None, why)
            return self.last
        self.target_id = target.track_id
        target = target.at(self.robot.time)  # over the depth frame's latency
        p_b = np.asarray(target.position_in_base(odomMb), dtype=float).ravel()
        v_b = np.asarray(target.velocity_in_base(odomMb), dtype=float).ravel()[:2]
        bMp = make_pose(np.eye(3), [p_b[0], p_b[1], 0.0])
        zone = engagement_zone(p_b[:2], self.engagement)
        still = self.still.update(float(target.speed), self.robot.time)
        cMp = inv(self.camera_in_base(CAMERA_FRAME)) @ bMp
        self.last = PersonObservation(
            "visible", cMp, "", float(target.speed), int(zone), bool(still), bMp, v_b
        )
        return self.last


# ------------------------------------------------------------------------------- laws


@dataclass(frozen=True)
class FollowOutput:
    """One step of the follow law (contract ``ServoOutput``)."""

    base_velocity: tuple[float, float, float]
    t_norm: float  # [m] |distance - desired|
    theta: float  # [rad] |bearing|
    converged: bool
    joint_velocities: Mapping[str, float] = field(default_factory=dict)


class FollowLawAdapter:
    """Follow the person; converged = in front at the delivery distance, zone 1, standing still.

    ``bMp = bMc cMp`` with ``bMc`` from the model; the person's velocity (Kalman filter)
    feeds the servo's feed-forward. The handover condition of issue #6: the follow servo
    has converged, the person is in engagement zone 1 and stands still.
    """

    def __init__(self, person: PersonTrackerAdapter, servo: FollowServo | None = None) -> None:
        self.person = person
        self.servo = servo or FollowServo()

    def step(self, cMp: np.ndarray) -> FollowOutput:
        """Base twist towards the delivery pose."""
        bMp = self.person.camera_in_base(CAMERA_FRAME) @ np.asarray(cMp, dtype=float)
        obs = self.person.last
        cmd = self.servo.step(bMp[:3, 3], obs.v_b)
        ready = bool(cmd.converged and obs.zone == 1 and obs.still)
        if ready:
            return FollowOutput((0.0, 0.0, 0.0), cmd.t_norm, cmd.theta, True)
        return FollowOutput(
            tuple(float(v) for v in cmd.base_velocity), cmd.t_norm, cmd.theta, False
        )  # type: ignore[arg-type]


@dataclass(frozen=True)
class GraspCheckResult:
    """Result of :class:`VisionGraspMonitor` (contract ``GraspCheck``)."""

    holding: bool
    reason: str = ""


class VisionGraspMonitor:
    r"""The box moves with the hand: ``hMo = cMh^-1 cMo`` stays near its reference.

    .. math:: \|t(hMo_{ref}^{-1} hMo)\| \le t_{tol},\quad
              \theta(hMo_{ref}^{-1} hMo) \le \theta_{tol}

    The reference is the grasp the hand servo converged to, ``hMo_ref = oMhd^-1``, when
    ``oMhd`` is given (else the first pose pair compared). The hand hides much of the box
    once it holds it and the box tracker's estimate then degrades (errors of 2-6 cm at
    quality ~0.6 in the MuJoCo world), so only box poses the tracker trusts
    (``box.last.quality >= min_quality``) are compared; a failed grasp leaves the box on the
    table, visible and well tracked, 10 cm away from where the lifted hand expects it.
    """

    def __init__(
        self,
        max_translation: float = 0.03,
        max_rotation_deg: float = 15.0,
        oMhd: np.ndarray | None = None,
        box: BoxTrackerAdapter | None = None,
        min_quality: float = 0.75,
    ) -> None:
        self.max_translation = max_translation  # [m]
        self.max_rotation = math.radians(max_rotation_deg)  # [rad]
        self.nominal = None if oMhd is None else inv(np.asarray(oMhd, dtype=float))
        self.box = box
        self.min_quality = min_quality
        self.reference: np.ndarray | None = self.nominal

    def reset(self) -> None:
        """The next check starts from the nominal grasp (or takes the reference)."""
        self.reference = self.nominal

    def check(self, cMo: np.ndarray, cMh: np.ndarray) -> GraspCheckResult:
        """Compare ``hMo`` with the reference (untrusted box poses are no evidence)."""
        if self.box is not None:
            quality = float(getattr(self.box.last, "quality", 1.0))
            if quality < self.min_quality:
                return GraspCheckResult(True)
        hMo = inv(np.asarray(cMh, dtype=float)) @ np.asarray(cMo, dtype=float)
        if self.reference is None:
            self.reference = hMo
            return GraspCheckResult(True)
        t, r = pose_error(hMo, self.reference)
        if t > self.max_translation or r > self.max_rotation:
            return GraspCheckResult(
                False, f"box moved {1000 * t:.0f} mm / {math.degrees(r):.0f} deg in the hand"
            )
        return GraspCheckResult(True)


# ------------------------------------------------------------------------------- motions


class TurnSearch:
    """Turn the base in place: ``pattern`` of (wz [rad/s], duration [s]); exhausted after it."""

    def __init__(self, pattern: Sequence[tuple[float, float]]) -> None:
        self.pattern = tuple(pattern)
        self.total = sum(d for _, d in self.pattern)

    @property
    def joint_names(self) -> Sequence[str]:
        """No joints."""
        return ()

    def step(self, elapsed: float, q: Mapping[str, float]) -> MoveCommand:
        """The twist of the current segment."""
        t = 0.0
        for wz, d in self.pattern:
            if elapsed < t + d:
                return MoveCommand({}, (0.0, 0.0, float(wz)))
            t += d
        return MoveCommand({}, (0.0, 0.0, 0.0), done=True)


class BaseTranslate:
    r"""Drive the base straight along its heading by ``distance`` [m] on odometry.

    .. math:: v_x = \operatorname{sign}(d)\,\min(v_{max},\ k\,(|d| - s)),\quad
              s = (p - p_0) \cdot (\cos\psi_0, \sin\psi_0)

    with ``p`` the odometry position, ``p0``/``psi0`` the odometry at the start; done when
    the remaining distance is below ``tolerance`` (or after ``timeout`` s). Stage 3 uses it
    to step back from the table before the arm is raised (the hanging hand is under the
    table top at the base servo's goal) and to come back with the hand above the table.
    """

    def __init__(
        self,
        robot: RobotInterface,
        distance: float,
        speed: float = 0.2,
        gain: float = 2.0,
        tolerance: float = 0.003,
        timeout: float = 6.0,
    ) -> None:
        self.robot = robot
        self.distance = float(distance)  # [m] > 0 forward, < 0 backward
        self.speed = float(speed)  # [m/s]
        self.gain = float(gain)  # [1/s]
        self.tolerance = float(tolerance)  # [m]
        self.timeout = float(timeout)  # [s]
        self._start: np.ndarray | None = None

    @property
    def joint_names(self) -> Sequence[str]:
        """No joints."""
        return ()

    def step(self, elapsed: float, q: Mapping[str, float]) -> MoveCommand:
        """The forward velocity towards the remaining distance."""
        odo = np.asarray(self.robot.base_odometry(), dtype=float)
        if self._start is None or elapsed <= 0.0:
            self._start = odo
        x0, y0, yaw0 = self._start
        travelled = (odo[0] - x0) * math.cos(yaw0) + (odo[1] - y0) * math.sin(yaw0)  # [m]
        remaining = abs(self.distance) - math.copysign(1.0, self.distance) * travelled
        if remaining <= self.tolerance or elapsed >= self.timeout:
            self._start = None
            return MoveCommand({}, (0.0, 0.0, 0.0), done=True)
        v = math.copysign(min(self.speed, self.gain * remaining), self.distance)
        return MoveCommand({}, (float(v), 0.0, 0.0))


class OpenLoopReach:
    """The open-loop baseline (thesis 7.3, MoveIt as it would run on our robot).

    ``plan(cMo, q)``: the box in the model world ``wMo = wMc(q) cMo`` (the camera through
    the miscalibrated model), the hand goal ``wMhd = wMo oMhd``, joint goal by damped
    least-squares IK (:func:`servo.ik.solve_ik`); the arm then moves without visual
    feedback (a :class:`~servo.ik.JointMove`).
    """

    def __init__(self, model: KinematicModel, oMhd: np.ndarray, robot: RobotInterface) -> None:
        self.model = model
        self.oMhd = oMhd
        self.robot = robot
        _, _, vmax = model.limits(ARM_JOINTS)
        self.goal: dict[str, float] | None = None
        self.ik_error = float("nan")
        self.move = JointMove(ARM_JOINTS, vmax, self._goal, velocity_fraction=0.3)

    def plan(self, cMo: np.ndarray) -> None:
        """Solve the arm goal once from the measured box pose."""
        q = model_q(self.robot, self.model)
        wMo = self.model.frame_pose(CAMERA_FRAME, q) @ np.asarray(cMo, dtype=float)
        wMhd = wMo @ self.oMhd
        best = None
        for seed in ((1.1, -0.05, 1.6, 0.95, -1.55), (0.5, -0.2, 1.3, 1.0, -1.0), None):
            q0 = q.copy()
            if seed is not None:
                for j, v in zip(ARM_JOINTS, seed):
                    q0[self.model.joint_names.index(j)] = v
            qg, err = solve_ik(self.model, HAND_FRAME, wMhd, q0, ARM_JOINTS)
            if best is None or err < best[1]:
                best = (qg, err)
        qg, self.ik_error = best  # type: ignore[misc]
        self.goal = {j: float(qg[self.model.joint_names.index(j)]) for j in ARM_JOINTS}
        self.move.reset()

    def _goal(self, q: Mapping[str, float]) -> Mapping[str, float]:
        return self.goal if self.goal is not None else dict(q)

    @property
    def joint_names(self) -> Sequence[str]:
        """The arm."""
        return ARM_JOINTS

    def step(self, elapsed: float, q: Mapping[str, float]) -> MoveCommand:
        """Play the planned move (nothing before :meth:`plan`)."""
        if self.goal is None:
            return MoveCommand(dict.fromkeys(ARM_JOINTS, 0.0), done=True)
        return self.move.step(elapsed, q)


#: Step back [m] before raising the arm: at the base servo's goal the hanging right hand is
#: under the table top's edge (measured in the MuJoCo world, seeds 0-9: the direct raise
#: sweeps the wrist 13-17 cm under the table top); 0.3 m back, every raise path clears it.
RAISE_CLEARANCE = 0.30

#: Follow servo for the delivery: 1.2 m from the person (visp_naoqi; engagement zone 1)
#: (at 0.9 m the head depth camera loses the person); the held-out box is ~0.9 m from them.
DELIVERY_FOLLOW = FollowConfig()
#: Arm held out in front of the robot at chest height for the handover (box kept upright).
PRESENT_POSTURE: dict[str, float] = {
    "RShoulderPitch": 0.25,
    "RShoulderRoll": -0.15,
    "RElbowRoll": 0.35,
}
#: Arm back at the side after the handover.
RETRACT_POSTURE: dict[str, float] = {
    "RShoulderPitch": 1.5,
    "RShoulderRoll": -0.15,
    "RElbowYaw": 1.2,
    "RElbowRoll": 0.5,
    "RWristYaw": 0.0,
}


@dataclass
class Mission:
    """The modules plus the pieces the run command reports on."""

    modules: MissionModules
    box: BoxTrackerAdapter
    hand: HandTrackerAdapter
    person: PersonTrackerAdapter
    open_loop: OpenLoopReach
    model: KinematicModel
    servo: ServoConfig
    retract: JointMove
    look: JointMove | None


def hand_servo_config(servo: ServoConfig, method: str) -> JointServoConfig:
    """The hand servo of ``method``: pbvs6 = arm + base yaw (thesis 7.2), pbvs5 = arm only."""
    dofs = ServoDofs.ARM if method == "pbvs5" else ServoDofs.ARM_BASE_YAW
    if servo.hand.dofs == dofs:
        return servo.hand
    from dataclasses import replace

    return replace(servo.hand, dofs=dofs)


def build_modules(
    robot: RobotInterface,
    model: KinematicModel,
    servo: ServoConfig,
    box_tracker: object,
    hand_tracker: object,
    person_tracker: PersonTrackerAdapter | None = None,
    method: str = "pbvs6",
    oMhd: np.ndarray | None = None,
    follow: FollowConfig | None = None,
    lift_height: float = 0.10,
    raise_clearance: float = RAISE_CLEARANCE,
    anchor_box: bool = True,
) -> Mission:
    """Every module of the mission, wired to ``robot`` (see the module docstring)."""
    clock = lambda: robot.time  # noqa: E731 - simulation time for the laws' task clock
    if oMhd is None:
        oMhd = getattr(servo, "oMhd_matrix", None)
    oMhd = oMhd if oMhd is not None else top_grasp_oMhd(model)
    head = dict(getattr(servo, "head_posture", ()))
    box = (
        box_tracker
        if isinstance(box_tracker, BoxTrackerAdapter)
        else BoxTrackerAdapter(box_tracker)
    )
    hand = (
        hand_tracker
        if isinstance(hand_tracker, HandTrackerAdapter)
        else HandTrackerAdapter(hand_tracker)
    )
    person = person_tracker or PersonTrackerAdapter(robot, model)
    posture = {**body_posture(robot), **head}
    base_law = BaseLaw.from_model(model, posture, servo.base, servo.base_stop, clock)
    hand_law = HandLaw(model, oMhd, hand_servo_config(servo, method), servo.hand_stop, clock)
    raise_arm = ArmRaiseMotion.from_model(model, servo.arm_raise)
    lift = CartesianMove(
        model, GRIPPER_FRAME, (0.0, 0.0, lift_height), ARM_JOINTS, lambda: body_posture(robot)
    )
    back_off = CartesianMove(
        model, GRIPPER_FRAME, (-0.03, 0.0, 0.06), ARM_JOINTS, lambda: body_posture(robot)
    )
    hand_into_view = posture_move(model, servo.arm_raise.posture_dict)
    present = posture_move(model, PRESENT_POSTURE, velocity_fraction=0.2, min_duration=2.0)
    retract = posture_move(model, RETRACT_POSTURE, velocity_fraction=0.3, min_duration=1.5)
    modules = MissionModules(
        robot=robot,
        box_tracker=box,  # type: ignore[arg-type]
        hand_tracker=hand,  # type: ignore[arg-type]
        person_tracker=person,  # type: ignore[arg-type]
        base_servo=base_law,
        hand_servo=hand_law,
        follow=FollowLawAdapter(person, FollowServo(follow or DELIVERY_FOLLOW)),
        grasp_monitor=VisionGraspMonitor(oMhd=oMhd, box=box),
        box_search=TurnSearch(((0.3, 3.0), (-0.3, 6.0), (0.3, 3.0))),
        raise_arm=raise_arm,
        lift=lift,
        back_off=back_off,
        hand_into_view=hand_into_view,
        person_search=TurnSearch(((0.6, 2 * math.pi / 0.6 * 2),)),
        present=present,
        box_tracker_hand=AnchoredBoxTracker(box, robot, model) if anchor_box else None,
        raise_retreat=BaseTranslate(robot, -raise_clearance) if raise_clearance > 0 else None,
        raise_return=BaseTranslate(robot, raise_clearance) if raise_clearance > 0 else None,
    )
    look = posture_move(model, head, 0.3, 1.0) if head else None
    return Mission(
        modules, box, hand, person, OpenLoopReach(model, oMhd, robot), model, servo, retract, look
    )
