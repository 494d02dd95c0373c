"""TEST MODE pose source: the simulator's true ``cMo`` and ``cMh`` in place of perception.

:class:`TruthPoseSource` stands in for the two trackers (box: model-based tracker, hand:
roundel tracker) when a test or benchmark wants to measure the *servo* alone. It has the
shape a tracker-based source has: :meth:`TruthPoseSource.observe` returns the newest
:class:`PoseObservation` of the bottom camera (poses of the box and of the hand plate in the
camera optical frame, the exposure ``stamp`` and frame ``seq``), or ``None`` while no frame
has arrived yet.

By default it honours the camera's timing exactly as :meth:`sim.world.World.latest` does: a
frame exposed at ``stamp`` becomes available ``latency`` seconds later, at the camera's frame
rate (15 Hz, 50 ms by default), and the poses it reports are those *at the exposure*, computed
from the scene state the world recorded then. So a servo fed by this source sees the same
delay and sampling as one fed by the trackers, without their noise. ``follow_camera=False``
returns the current truth every call (no delay), for unit checks.

This module reads the simulator's truth on purpose; controllers never import it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.frames import inv, make_pose
from sim.world import INTRINSICS, World

CAMERA_SITES = {"CameraBottom": "CameraBottom_optical", "CameraTop": "CameraTop_optical"}
HAND_SITE = "r_hand_markers"


@dataclass(frozen=True)
class PoseObservation:
    """Box and hand poses seen in one camera frame (test mode: exact)."""

    cMo: np.ndarray | None  # (4, 4) box in the camera optical frame; None when out of view
    cMh: np.ndarray | None  # (4, 4) hand roundel plate in the camera frame; None when out of view
    stamp: float  # [s] simulation time of the exposure
    seq: int  # frame counter of the camera
    box_pixel: tuple[float, float]  # (u, v) [px] projection of the box centre
    hand_pixel: tuple[float, float]  # (u, v) [px] projection of the plate centre


def project(K: CameraIntrinsics, cMx: np.ndarray) -> tuple[float, float, bool]:
    """Pinhole projection of the origin of ``x``: ``u = u0 + px X / Z``, ``v = v0 + py Y / Z``.

    Returns ``(u [px], v [px], inside)``; ``inside`` is True when ``Z > 0`` and the pixel is in
    the image.
    """
    X, Y, Z = (float(v) for v in cMx[:3, 3])
    if Z <= 1e-6:
        return float("nan"), float("nan"), False
    u = K.u0 + K.px * X / Z
    v = K.v0 + K.py * Y / Z
    return u, v, bool(0.0 <= u < K.width and 0.0 <= v < K.height)


class TruthPoseSource:
    """TEST MODE: true ``cMo``/``cMh`` at the camera's exposures (see the module docstring).

    ``margin_px``: a pose is reported only when its origin projects at least this far inside
    the image (a tracker cannot see a target at the border); negative disables the check.
    """

    def __init__(
        self,
        world: World,
        camera: str = "CameraBottom",
        follow_camera: bool = True,
        margin_px: float = 0.0,
    ) -> None:
        if camera not in CAMERA_SITES:
            raise ConfigError(f"unknown colour camera {camera!r}; choose from {list(CAMERA_SITES)}")
        self.world = world
        self.camera = camera
        self.follow_camera = follow_camera
        self.margin_px = float(margin_px)
        self.intrinsics = INTRINSICS[camera]
        m = world.model
        self._cam_site = m.site(CAMERA_SITES[camera]).id
        self._hand_site = m.site(HAND_SITE).id
        self._box = m.body("box").id
        self._data = mujoco.MjData(m)
        self._cache: tuple[int, PoseObservation] | None = None

    def _poses(self, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        wMc = make_pose(d.site_xmat[self._cam_site].reshape(3, 3), d.site_xpos[self._cam_site])
        wMh = make_pose(d.site_xmat[self._hand_site].reshape(3, 3), d.site_xpos[self._hand_site])
        wMo = make_pose(d.xmat[self._box].reshape(3, 3), d.xpos[self._box])
        cMw = inv(wMc)
        return cMw @ wMo, cMw @ wMh

    def _observation(self, cMo: np.ndarray, cMh: np.ndarray, stamp: float, seq: int):
        K = self.intrinsics
        uo, vo, _ = project(K, cMo)
        uh, vh, _ = project(K, cMh)
        return PoseObservation(
            cMo if self._visible(uo, vo) else None,
            cMh if self._visible(uh, vh) else None,
            float(stamp),
            int(seq),
            (uo, vo),
            (uh, vh),
        )

    def _visible(self, u: float, v: float) -> bool:
        if self.margin_px < 0:
            return True
        K, m = self.intrinsics, self.margin_px
        return bool(m <= u < K.width - m and m <= v < K.height - m)

    def observe(self) -> PoseObservation | None:
        """Newest observation available now, or None before the first frame has arrived."""
        w = self.world
        if not self.follow_camera:
            cMo, cMh = self._poses(w.data)
            return self._observation(cMo, cMh, w.time, -1)
        stream = w.streams[self.camera]
        now = w.time + 1e-9
        for snap in reversed(stream.snapshots):
            if snap.stamp + stream.config.latency <= now:
                if self._cache is not None and self._cache[0] == snap.seq:
                    return self._cache[1]
                d = self._data
                d.qpos[:] = snap.qpos
                d.mocap_pos[:] = snap.mocap_pos
                d.mocap_quat[:] = snap.mocap_quat
                mujoco.mj_kinematics(w.model, d)
                cMo, cMh = self._poses(d)
                obs = self._observation(cMo, cMh, snap.stamp, snap.seq)
                self._cache = (snap.seq, obs)
                return obs
        return None

    def reset(self) -> None:
        """Forget the cached frame (after the world was reset)."""
        self._cache = None
