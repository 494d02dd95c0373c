"""The seam between controllers and a robot: what a controller may use on a real Pepper.

:class:`RobotInterface` is a Protocol: :class:`sim.robot.SimRobot` implements it for MuJoCo
(:class:`sim.realism.RealisticRobot` puts Pepper's imperfections in front of it), and
:class:`pepper_task.naoqi.robot.NaoqiRobot` for a robot served over NAOqi. It offers
simulation (robot) time, joint positions, joint velocity commands, the base velocity
command, the hand, camera and depth frames with their timestamps and intrinsics, the safety
sensors (sonars, bumpers), and stop. It offers no ground truth.

Joint names are Pepper's own (``RShoulderPitch``, ..., ``RWristYaw``, ``RHand``,
``HeadYaw``, ``HeadPitch``, ``KneePitch``, ``HipPitch``, ``HipRoll``, ``LShoulderPitch`` ...).
The base is omnidirectional and commanded by a twist (vx, vy, wz) in the base frame;
its odometry (``base_x``, ``base_y``, ``base_yaw`` in the odometry frame) is reported as
the wheel odometry of a real robot would be (it drifts on a real robot, and under the
``pepper`` realism profile; it is exact only in the ``ideal`` world).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.frames import planar_pose


@dataclass(frozen=True)
class CameraFrame:
    """One colour image as the camera delivered it.

    ``stamp`` is the simulation time at which the image was *exposed* (the scene it shows);
    it becomes available to the controller ``latency`` seconds later.
    """

    name: str  # "CameraBottom" | "CameraTop"
    image: np.ndarray  # (H, W, 3) uint8 RGB
    stamp: float  # [s] simulation time of exposure
    intrinsics: CameraIntrinsics
    seq: int  # frame counter of this camera, from 0


@dataclass(frozen=True)
class DepthFrame:
    """One depth image: metric depth along the optical axis (z of the optical frame)."""

    name: str  # "CameraDepth"
    depth: np.ndarray  # (H, W) float32 [m]; 0 where nothing was measured (out of range)
    stamp: float  # [s]
    intrinsics: CameraIntrinsics
    seq: int


@dataclass(frozen=True)
class SentFrame:
    """A frame a camera has sent (its ``name``, ``stamp`` and ``seq`` known), whose pixels
    :meth:`load` reads: a simulated camera renders them only then, so a link that carries
    every frame (:class:`sim.realism.RealisticRobot`) renders only those delivered
    (issue #17). ``load`` returns the :class:`CameraFrame` or :class:`DepthFrame`, the same
    object on every call."""

    name: str
    stamp: float  # [s] exposure
    seq: int
    load: Callable[[], CameraFrame | DepthFrame]


def sent_frame(robot: RobotInterface, name: str) -> SentFrame | None:
    """The newest frame of camera ``name`` (``"CameraDepth"``: the depth camera) as a
    :class:`SentFrame`: the robot's own ``sent_frame`` when it offers one (rendering
    deferred), else its ``camera_frame`` / ``depth_frame``, read now."""
    own = getattr(robot, "sent_frame", None)
    if own is not None:
        return own(name)
    frame = robot.depth_frame() if name == "CameraDepth" else robot.camera_frame(name)
    if frame is None:
        return None
    return SentFrame(frame.name, frame.stamp, frame.seq, lambda: frame)


@runtime_checkable
class RobotInterface(Protocol):
    """What a controller may use. All times are simulation time in seconds."""

    @property
    def time(self) -> float:
        """Current robot time [s]."""

    @property
    def control_dt(self) -> float:
        """Period of one control step [s] (advance() moves time by this much)."""

    def joint_names(self) -> Sequence[str]:
        """Names of the commandable joints (arms, head, hands)."""

    def joint_positions(self, names: Sequence[str] | None = None) -> np.ndarray:
        """Measured joint angles [rad] (encoders), in ``names`` order (default: all)."""

    def joint_limits(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lower [rad], upper [rad], max velocity [rad/s]) per joint (robot description)."""

    def set_joint_velocities(self, velocities: Mapping[str, float]) -> None:
        """Command joint velocities [rad/s]; clipped to the joints' limits. Others keep theirs."""

    def set_base_velocity(self, vx: float, vy: float, wz: float) -> None:
        """Command the base twist in the base frame [m/s, m/s, rad/s], clipped and rate-limited."""

    def base_odometry(self) -> np.ndarray:
        """(x [m], y [m], yaw [rad]) of the base in the odometry frame."""

    def set_hand(self, closed: float) -> None:
        """Right hand aperture command: 0 open ... 1 closed."""

    def camera_frame(self, name: str = "CameraBottom") -> CameraFrame | None:
        """Newest frame that has arrived by now (respecting frame rate and latency), or None."""

    def depth_frame(self) -> DepthFrame | None:
        """Newest depth frame that has arrived by now, or None."""

    def camera_intrinsics(self, name: str = "CameraBottom") -> CameraIntrinsics:
        """Intrinsics of a camera."""

    def sonar_ranges(self) -> Mapping[str, float]:
        """Sonar distances [m] by name (``front``, ``back``; Pepper: 0.3-5 m, 5 m = no echo)."""

    def bumpers(self) -> Mapping[str, bool]:
        """Bumpers by name (``front_left``, ``front_right``, ``back``): True while pressed."""

    def advance(self) -> None:
        """Let one control period pass (the simulator steps physics; a real robot sleeps)."""

    def stop(self) -> None:
        """Zero every joint and base velocity command at once (the robot is left safe)."""

    def is_stopped(self) -> bool:
        """True when no joint or base velocity is being commanded."""


def check_joint_names(names: Sequence[str], known: Mapping[str, object]) -> None:
    """ConfigError naming the first of ``names`` that is not a key of ``known``."""
    for n in names:
        if n not in known:
            raise ConfigError(f"unknown joint {n!r}")


def odometry_pose(robot: RobotInterface) -> np.ndarray:
    """``odomMb`` (4, 4): the base in the odometry frame, from ``robot.base_odometry()``."""
    return planar_pose(*(float(v) for v in robot.base_odometry()))


def observed_camera_frame(robot: RobotInterface, name: str = "CameraBottom") -> CameraFrame | None:
    """The newest frame of camera ``name`` as the controller was given it, for recordings.

    A robot whose reads draw randomness (:class:`sim.realism.RealisticRobot`: frames put on
    its link, drops, exposure) offers ``observed_camera_frame``, which samples nothing, so a
    recording (the camera GIF, Rerun) never changes what the controller gets; any other robot
    is read directly, a read has no side effect there.
    """
    peek = getattr(robot, "observed_camera_frame", None)
    return peek(name) if peek is not None else robot.camera_frame(name)


def observed_joint_positions(robot: RobotInterface) -> np.ndarray:
    """Every joint's encoder reading as the controller last got it, for recordings (see
    :func:`observed_camera_frame`: a realistic robot's encoder noise is drawn per read)."""
    peek = getattr(robot, "observed_joint_positions", None)
    return np.asarray(peek() if peek is not None else robot.joint_positions(), dtype=float)
