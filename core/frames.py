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
from collections.abc import Sequence

import numpy as np

_EPS = float(np.finfo(float).eps)
#: Thresholds of the Taylor branches, Pinocchio's ``TaylorSeriesExpansion::precision<k>()`` =
#: eps^(1/(k+1)): exp below eps^(1/4) [rad], log below eps^(1/3).
_EXP_TAYLOR = _EPS**0.25
_LOG_TAYLOR = _EPS ** (1.0 / 3.0)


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


def _sq3(a: Sequence[float]) -> float:
    """``|a|^2`` of a 3-vector, summed as Eigen sums it (so the log and exp below agree with
    Pinocchio's to the last bit)."""
    return (a[0] * a[0] + a[1] * a[1]) + a[2] * a[2]


def _cross3(a: Sequence[float], b: Sequence[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _renormalized(R: np.ndarray) -> list[list[float]]:
    """``R`` made a rotation again: columns 0 and 1 normalised, ``c2 = c0 x c1``,
    ``c0 = c1 x c2`` (Pinocchio's ``renormalize_rotation_matrix``)."""
    c0 = [float(R[0, 0]), float(R[1, 0]), float(R[2, 0])]
    c1 = [float(R[0, 1]), float(R[1, 1]), float(R[2, 1])]
    n0, n1 = math.sqrt(_sq3(c0)), math.sqrt(_sq3(c1))
    c0 = [x / n0 for x in c0]
    c1 = [x / n1 for x in c1]
    c2 = _cross3(c0, c1)
    c0 = _cross3(c1, c2)
    return [[c0[i], c1[i], c2[i]] for i in range(3)]


def _log_near_pi(R: list[list[float]], tr: float) -> np.ndarray:
    """theta*u for theta near pi: the axis from the largest ``2 R_ii - tr + 1`` (the
    quaternion's largest vector component), theta = 2 atan2(|q_v|, q_w)."""
    vals = [2.0 * R[i][i] - tr + 1.0 for i in range(3)]
    i0 = max(range(3), key=lambda i: (vals[i], -i))  # the first of the largest
    i1, i2 = (i0 + 1) % 3, (i0 + 2) % 3
    s = math.sqrt(vals[i0] + _EPS + _EPS * _EPS) * (1.0 if R[i2][i1] >= R[i1][i2] else -1.0)
    axis = [0.0, 0.0, 0.0]
    axis[i0] = s / 2.0
    axis[i1] = 1.0 / (2.0 * s) * (R[i1][i0] + R[i0][i1])
    axis[i2] = 1.0 / (2.0 * s) * (R[i2][i0] + R[i0][i2])
    w = 1.0 / (2.0 * s) * (R[i2][i1] - R[i1][i2])
    norm = math.sqrt(_sq3(axis))
    theta = 2.0 * math.atan2(norm, w)
    return np.array([theta * (a / norm) for a in axis])


def thetau(R: np.ndarray) -> np.ndarray:
    r"""Rotation vector theta*u (3,) of a rotation matrix, theta in [0, pi] (SO(3) log).

    .. math:: \theta = \arccos\frac{\operatorname{tr} R - 1}{2},\qquad
              \theta u = \frac{\theta}{\sin\theta}\,\tfrac12 (R - R^T)^\vee

    on ``R`` re-orthonormalised first; near theta = 0 the factor is its series
    ``1 + |a|^2/6 + 3|a|^4/40`` (``a = (R - R^T)^vee / 2``), near pi the axis comes from the
    diagonal (:func:`_log_near_pi`). The algorithm and its branches are Pinocchio's ``log3``,
    which this agrees with to the last bit (tests/core/test_frames.py), so that the servo's
    error is the same whether the laws run on this or on Pinocchio.
    """
    Rn = _renormalized(np.asarray(R, dtype=float))
    tr = Rn[0][0] + (Rn[1][1] + Rn[2][2])
    cos_value = (tr - 1.0) / 2.0
    if cos_value < -1.0 + _LOG_TAYLOR:
        return _log_near_pi(Rn, tr)
    series = math.sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)  # theta near 0 or pi
    if tr > 3.0 - _LOG_TAYLOR:
        theta = series
    else:
        theta = math.acos(cos_value) if tr >= -1.0 + _LOG_TAYLOR else math.pi - series
    a = [0.5 * (Rn[2][1] - Rn[1][2]), 0.5 * (Rn[0][2] - Rn[2][0]), 0.5 * (Rn[1][0] - Rn[0][1])]
    n2 = _sq3(a)
    k = theta / math.sin(theta) if theta >= _LOG_TAYLOR else 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
    return np.array([k * a[0], k * a[1], k * a[2]])


def exp_rot(w: np.ndarray) -> np.ndarray:
    r"""Rotation matrix of the rotation vector ``w`` (3,) (SO(3) exp, Rodrigues).

    .. math:: R = \cos\theta\, I + \frac{\sin\theta}{\theta}[w]_\times
              + \frac{1 - \cos\theta}{\theta^2}\, w w^T,\qquad \theta = \|w\|

    with the series of the three factors below eps^(1/4) (Pinocchio's ``exp3``, which this
    agrees with to the last bit).
    """
    v = np.asarray(w, dtype=float).reshape(3)
    v0, v1, v2 = float(v[0]), float(v[1]), float(v[2])
    t2 = _sq3((v0, v1, v2))
    t = math.sqrt(t2)
    if t > _EXP_TAYLOR:
        st, ct = math.sin(t), math.cos(t)
        a_vxvx, a_vx = (1.0 - ct) / t2, st / t
    else:
        a_vxvx, a_vx, ct = 0.5 - t2 / 24.0, 1.0 - t2 / 6.0, 1.0 - t2 / 2.0
    av = (a_vxvx * v0, a_vxvx * v1, a_vxvx * v2)
    R = np.array([[av[i] * vj for vj in (v0, v1, v2)] for i in range(3)])
    R[0, 1] -= a_vx * v2
    R[1, 0] += a_vx * v2
    R[0, 2] += a_vx * v1
    R[2, 0] -= a_vx * v1
    R[1, 2] -= a_vx * v0
    R[2, 1] += a_vx * v0
    R[0, 0] += ct
    R[1, 1] += ct
    R[2, 2] += ct
    return R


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
