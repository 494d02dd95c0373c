"""Frame conventions and SE(3) helpers.

Frames are named ``aMb`` as in ViSP and Pinocchio: the pose of frame ``b`` expressed in
frame ``a``, a (4, 4) homogeneous matrix, so ``aMb @ bMc == aMc``.

Frame table
-----------
===== ==============================================================
w     world (simulation only; controllers never see it)
b     robot base (base_footprint: on the floor, x forward, z up)
t     torso
c     CameraBottom optical frame (z forward, x right, y down)
h     hand frame: the roundel plate on the back of the right hand
e     RWristYaw frame (``eMh``: hand relative to the wrist, appendix A.2.1)
o     object (the box): centre of the box, axes along its edges
p     person
hd    desired hand pose (``oMhd`` is constant; ``hdMh`` the servo error)
cd    desired camera pose for the base servo (``cdMo``, appendix A.2.3)
===== ==============================================================

Twists are ordered (v, w) and name their frame (``v_c`` is a twist of the camera frame
expressed in the camera frame). Quaternions, where used, are (w, x, y, z) as in MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


def make_pose(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) pose from a rotation (3, 3) and a translation (3,)."""
    M = np.eye(4)
    if R is not None:
        M[:3, :3] = R
    if t is not None:
        M[:3, 3] = t
    return M


def planar_pose(x: float, y: float, yaw: float) -> np.ndarray:
    """(4, 4) pose of a planar (x [m], y [m], yaw [rad]) frame, e.g. ``odomMb`` from odometry."""
    c, s = math.cos(yaw), math.sin(yaw)
    M = np.eye(4)
    M[0, 0], M[0, 1], M[1, 0], M[1, 1] = c, -s, s, c
    M[0, 3], M[1, 3] = x, y
    return M


def inv(aMb: np.ndarray) -> np.ndarray:
    """``bMa`` from ``aMb``."""
    R, t = aMb[:3, :3], aMb[:3, 3]
    return make_pose(R.T, -R.T @ t)


def thetau(R: np.ndarray) -> np.ndarray:
    """Rotation vector theta*u (3,) of a rotation matrix, theta in [0, pi]."""
    return np.asarray(pin.log3(np.asarray(R, dtype=float)))


def exp_rot(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` (3,)."""
    return np.asarray(pin.exp3(np.asarray(w, dtype=float)))


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x, the (3, 3) cross-product matrix."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def twist_transform(aMb: np.ndarray) -> np.ndarray:
    """(6, 6) ``aVb`` mapping a twist (v, w) expressed in b to the same motion in a.

    ``aVb = [[R, [t]x R], [0, R]]`` (ViSP ``vpVelocityTwistMatrix``).
    """
    R, t = aMb[:3, :3], aMb[:3, 3]
    V = np.zeros((6, 6))
    V[:3, :3] = R
    V[:3, 3:] = skew(t) @ R
    V[3:, 3:] = R
    return V


def pose_error(aMb: np.ndarray, aMb_ref: np.ndarray) -> tuple[float, float]:
    """Translation error [m] and rotation error [rad] between two poses of the same frame."""
    d = inv(aMb_ref) @ aMb
    return float(np.linalg.norm(d[:3, 3])), float(np.linalg.norm(thetau(d[:3, :3])))


def interpolate_pose(aMb0: np.ndarray, aMb1: np.ndarray, s: float) -> np.ndarray:
    """Pose a fraction ``s`` in [0, 1] of the way from ``aMb0`` to ``aMb1``.

    Translation linear, rotation along the geodesic: ``R(s) = R0 exp(s thetau(R0^T R1))``.
    """
    R0, R1 = aMb0[:3, :3], aMb1[:3, :3]
    R = R0 @ exp_rot(float(s) * thetau(R0.T @ R1))
    return make_pose(R, (1.0 - s) * aMb0[:3, 3] + s * aMb1[:3, 3])


class PoseHistory:
    """The recent poses of a moving frame, to look one up at a sensor's capture time.

    A camera frame describes the scene at its capture time, which lags the control time
    (our depth camera: 100 ms); moving its detections with the pose of *now* turns the robot's
    own motion over the latency into apparent motion of what was seen. ``add(t, aMb)`` at
    every control step, ``at(t_capture)`` interpolates between the two poses around it
    (:func:`interpolate_pose`); outside the recorded span it returns the nearest end.
    """

    def __init__(self, span_s: float = 2.0) -> None:
        self.span_s = float(span_s)  # [s] poses older than this (from the newest) are dropped
        self._t: list[float] = []
        self._M: list[np.ndarray] = []

    def clear(self) -> None:
        """Forget every pose."""
        self._t.clear()
        self._M.clear()

    def __len__(self) -> int:
        return len(self._t)

    def add(self, t: float, aMb: np.ndarray) -> None:
        """Record ``aMb`` at time ``t`` [s]; a time not after the newest replaces the history
        from that time on (a clock reset starts over)."""
        t = float(t)
        while self._t and self._t[-1] >= t:
            self._t.pop()
            self._M.pop()
        self._t.append(t)
        self._M.append(np.array(aMb, dtype=float))
        while self._t[-1] - self._t[0] > self.span_s:
            self._t.pop(0)
            self._M.pop(0)

    def at(self, t: float) -> np.ndarray:
        """``aMb`` at time ``t`` [s] (NaN: the oldest); ``LookupError`` if none was recorded."""
        if not self._t:
            raise LookupError("pose history is empty")
        ts = self._t
        if not t > ts[0]:  # also NaN
            return self._M[0].copy()
        if t >= ts[-1]:
            return self._M[-1].copy()
        k = int(np.searchsorted(ts, t))  # ts[k - 1] < t <= ts[k]
        s = (t - ts[k - 1]) / (ts[k] - ts[k - 1])
        return interpolate_pose(self._M[k - 1], self._M[k], s)
