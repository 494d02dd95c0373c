"""The box pose anchored in the odometry frame while the hand comes down onto it (stage 4).

:class:`AnchoredBoxTracker` wraps the model-based box tracker (contract ``BoxTracker``): the
box stands still on the table, so the poses the tracker trusts fix it in the odometry frame
and the others are predicted through the robot's own motion (odometry and the controller's
model at the measured head and leg angles).

Frames (``aMb``, core/frames.py): odom odometry frame, b base_footprint, c bottom camera
optical frame, o box. Nothing here reads the simulator's truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics
from core.frames import interpolate_pose, inv, pose_error
from core.model import BASE_FRAME, CAMERA_FRAME, KinematicModel, model_q
from core.robot import RobotInterface, odometry_pose


@dataclass(frozen=True)
class AnchoredBoxObservation:
    """The box pose predicted from its odometry-frame anchor (contract ``BoxObservation``)."""

    status: str
    cMo: np.ndarray | None  # (4, 4) box in the bottom camera frame
    quality: float  # the wrapped tracker's quality of this frame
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
    ``window`` frames, translation and rotation: the anchor moves ``1 / count`` of the way
    to each new pose, :func:`core.frames.interpolate_pose`); one that disagrees with the
    anchor by more than ``max_jump`` is not trusted. The anchor is dropped when the tracker
    has not been asked for ``idle_reset`` s (a new attempt of stage 4 starts from fresh
    frames). Before the first trusted frame the tracker's own observation is passed through.
    """

    def __init__(
        self,
        box: Any,
        robot: RobotInterface,
        model: KinematicModel,
        anchor_quality: float = 0.85,
        window: int = 10,
        max_jump: tuple[float, float] = (0.02, math.radians(8.0)),
        idle_reset: float = 0.5,
    ) -> None:
        self.box = box  # contract BoxTracker: track(image, intrinsics, stamp), reset()
        self.robot = robot
        self.model = model
        self.anchor_quality = anchor_quality
        self.window = window
        self.max_jump = max_jump  # ([m], [rad])
        self.idle_reset = idle_reset  # [s]
        self.anchor: np.ndarray | None = None  # (4, 4) odomMo
        self.count = 0
        self._history: list[tuple[float, np.ndarray]] = []  # (time [s], odomMc)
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

    def _trusted(self, obs: Any) -> bool:
        """A tracked, finite pose of at least ``anchor_quality``."""
        cMo = getattr(obs, "cMo", None)
        return (
            getattr(obs, "status", "") == "tracking"
            and cMo is not None
            and bool(np.all(np.isfinite(cMo)))
            and float(getattr(obs, "quality", 0.0)) >= self.anchor_quality
        )

    def track(self, image: np.ndarray, intrinsics: CameraIntrinsics, stamp: float) -> Any:
        """Track one frame; the box pose from the anchor once there is one."""
        now = self.robot.time
        if now - self._last_call > self.idle_reset:
            self.reset()
        self._last_call = now
        self._history.append((now, self.odomMc()))
        del self._history[:-20]
        obs = self.box.track(image, intrinsics, stamp)
        odomMc = self._camera_at(stamp)
        if self._trusted(obs):
            odomMo = odomMc @ np.asarray(obs.cMo, dtype=float)
            if self.anchor is None:
                self.anchor, self.count = odomMo, 1
            else:
                t_err, r_err = pose_error(odomMo, self.anchor)
                if t_err <= self.max_jump[0] and r_err <= self.max_jump[1]:
                    self.count = min(self.count + 1, self.window)
                    self.anchor = interpolate_pose(self.anchor, odomMo, 1.0 / self.count)
        if self.anchor is None:
            return obs
        self.last = AnchoredBoxObservation(
            "tracking", inv(odomMc) @ self.anchor, float(getattr(obs, "quality", 0.0))
        )
        return self.last
