"""Frame conventions and SE(3) helpers.

Frames are named ``aMb`` as in ViSP and Pinocchio: the pose of frame ``b`` expressed in
frame ``a``, a (4, 4) homogeneous matrix, so ``aMb @ bMc == aMc``.

Frame table
-----------
===== ==============================================================
w     world (simulation only; controllers never see it)
odom  odometry frame: where the base odometry (x, y, yaw) started (``odomMb``)
b     robot base (base_footprint: on the floor, x forward, z up)
t     torso
c     CameraBottom optical frame (z forward, x right, y down)
ct    CameraTop optical frame
cz    CameraDepth optical frame (the head's depth camera)
h     hand frame: the roundel plate on the back of the right hand
g     r_gripper: the grasp centre between the right hand's fingers and thumb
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

#: Below this angle [rad] the log's theta/sin(theta) is taken as 1 (Pinocchio's threshold,
#: ``TaylorSeriesExpansion::precision<3>``: eps^(1/3)).
_LOG_TAYLOR = float(np.finfo(float).eps ** (1.0 / 3.0))
#: Below this angle [rad] exp uses its Taylor series.
_EXP_TAYLOR = 1e-4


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
    r"""Rotation vector theta*u (3,) of a rotation matrix, theta in [0, pi] (SO(3) log).

    .. math:: \theta = \arccos\frac{\operatorname{tr} R - 1}{2},\qquad
              \theta u = \frac{\theta}{2 \sin\theta}\,(R - R^T)^\vee

    Near pi (theta >= pi - 0.01) the axis comes from the diagonal,
    ``u_i^2 theta^2 = (R_ii + cos(theta - pi)) theta^2 / (1 + cos(theta - pi))``, its signs from
    the skew part: Pinocchio's ``log3`` (Sola et al. 2018, eq. 18), which it agrees with to
    1e-13 (tests/core/test_frames.py).
    """
    R = np.asarray(R, dtype=float)
    tr = float(R[0, 0] + R[1, 1] + R[2, 2])
    theta = 0.0 if tr >= 3.0 else math.pi if tr <= -1.0 else math.acos(0.5 * (tr - 1.0))
    if theta >= math.pi - 1e-2:
        cphi = math.cos(theta - math.pi)
        beta = theta * theta / (1.0 + cphi)
        signs = (R[2, 1] > R[1, 2], R[0, 2] > R[2, 0], R[1, 0] > R[0, 1])
        out = np.empty(3)
        for i, positive in enumerate(signs):
            sq = (float(R[i, i]) + cphi) * beta
            out[i] = (1.0 if positive else -1.0) * (math.sqrt(sq) if sq > 0.0 else 0.0)
        return out
    k = 0.5 * (theta / math.sin(theta) if theta > _LOG_TAYLOR else 1.0)
    return np.array([k * (R[2, 1] - R[1, 2]), k * (R[0, 2] - R[2, 0]), k * (R[1, 0] - R[0, 1])])


def exp_rot(w: np.ndarray) -> np.ndarray:
    r"""Rotation matrix of the rotation vector ``w`` (3,) (SO(3) exp, Rodrigues).

    .. math:: R = I + \frac{\sin\theta}{\theta}[w]_\times
              + \frac{1 - \cos\theta}{\theta^2}[w]_\times^2,\qquad \theta = \|w\|
    """
    w = np.asarray(w, dtype=float).reshape(3)
    t2 = float(w @ w)
    if t2 < _EXP_TAYLOR**2:
        a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
        b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    K = skew(w)
    return np.eye(3) + a * K + b * (K @ K)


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
