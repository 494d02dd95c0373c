"""Pinhole camera intrinsics shared by the simulator, the trackers and the servo.

Image convention (OpenCV/ViSP): u to the right, v down, pixel centres at integer
coordinates; the optical frame ``c`` has z forward, x right, y down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Perspective projection without distortion (ViSP's ``vpCameraParameters``).

    Defaults: Pepper's CameraBottom at 320x240, thesis appendix A.1.
    """

    px: float = 273.4914551  # focal length / pixel width [px]
    py: float = 275.7431335  # focal length / pixel height [px]
    u0: float = 155.1124547  # principal point [px]
    v0: float = 126.0573575  # principal point [px]
    width: int = 320
    height: int = 240

    def __post_init__(self) -> None:
        if not (self.px > 0 and self.py > 0 and self.width > 0 and self.height > 0):
            raise ValueError(f"invalid camera intrinsics: {self}")

    @property
    def K(self) -> np.ndarray:
        """(3, 3) calibration matrix."""
        return np.array([[self.px, 0.0, self.u0], [0.0, self.py, self.v0], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view of an ideal pinhole with this ``py`` and ``height``."""
        return float(np.degrees(2.0 * np.arctan(0.5 * self.height / self.py)))

    def project(self, p_c: np.ndarray) -> np.ndarray:
        """Project points (N, 3) in the optical frame to pixels (N, 2)."""
        p = np.atleast_2d(np.asarray(p_c, dtype=float))
        z = p[:, 2]
        return np.stack([self.px * p[:, 0] / z + self.u0, self.py * p[:, 1] / z + self.v0], 1)

    def to_normalized(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) to normalized image coordinates (N, 2) (x = X/Z, y = Y/Z)."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        return np.stack([(uv[:, 0] - self.u0) / self.px, (uv[:, 1] - self.v0) / self.py], 1)

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The same camera resampled to another resolution (e.g. 640x480 = 2x)."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(
            self.px * sx, self.py * sy, self.u0 * sx, self.v0 * sy, width, height
        )


def plane_view_distance(wMc: np.ndarray, K: CameraIntrinsics, plane_z: float) -> float:
    """Farthest horizontal distance [m] from the camera at which it sees the plane ``z = plane_z``.

    The image's top row is the view's far edge: its centre pixel ``(u0, 0)`` back-projects to
    the ray ``d_c = (0, -v0 / py, 1)`` in the optical frame (``wMc`` (4, 4): the camera in the
    world, z up). The ray meets the plane at ``s = (plane_z - c_z) / d_z`` and the distance is
    ``s * ||d_xy||``; ``inf`` when that ray does not descend to the plane (it sees the plane
    out to the horizon), 0 when the camera is not above the plane.
    """
    c = wMc[:3, 3]
    if c[2] <= plane_z:
        return 0.0
    d = wMc[:3, :3] @ np.array([0.0, -K.v0 / K.py, 1.0])
    if d[2] >= 0.0:
        return float("inf")
    s = (plane_z - c[2]) / d[2]
    return float(s * np.hypot(d[0], d[1]))
