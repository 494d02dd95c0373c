"""A small hand-built Pinocchio stand-in of Pepper for the servo tests.

Planar base (``base_x``, ``base_y`` prismatic in the odometry frame, ``base_yaw``), a fixed
torso, a head (``HeadYaw``, ``HeadPitch``) carrying the bottom camera pitched down, and a
five-joint right arm with Pepper's joint axes, offsets (URDF) and limits, the hand marker
frame at ``eMh`` of thesis appendix A.2.1. It satisfies ``core.model.KinematicModel``
and can be *miscalibrated* (link lengths, camera and hand offsets scaled) to play the
controller's own model against a "true" one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin

from core.frames import exp_rot, inv, make_pose
from core.model import ARM_JOINTS, BASE_JOINTS

#: Thesis appendix A.2.1, hand markers in the RWristYaw frame.
EMH = np.array(
    [
        [0.9904602583, 0.1154415606, -0.07524442084, 0.065964],
        [-0.1185634218, 0.9922029043, -0.03842019991, -0.041977],
        [0.07022244505, 0.04697491713, 0.9964246913, 0.063426],
        [0, 0, 0, 1],
    ]
)
_U, _, _Vt = np.linalg.svd(EMH[:3, :3])
EMH[:3, :3] = _U @ _Vt

ARM_LIMITS = {  # Pepper right arm: lower, upper [rad], vmax [rad/s] (URDF)
    "RShoulderPitch": (-2.0857, 2.0857, 7.33998),
    "RShoulderRoll": (-1.5621, -0.0087, 9.22756),
    "RElbowYaw": (-2.0857, 2.0857, 7.33998),
    "RElbowRoll": (0.0087, 1.5621, 9.22756),
    "RWristYaw": (-1.8239, 1.8239, 17.3835),
    "HeadYaw": (-2.0857, 2.0857, 7.0),
    "HeadPitch": (-0.7068, 0.6371, 9.0),
}
BASE_VMAX = {"base_x": 0.55, "base_y": 0.55, "base_yaw": 2.0}

#: optical frame (z forward, x right, y down) in a link frame (x forward, y left, z up)
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _se3(M: np.ndarray) -> pin.SE3:
    return pin.SE3(np.asarray(M[:3, :3]), np.asarray(M[:3, 3]))


class StandInPepper:
    """Pinocchio model of a planar base + head camera + 5-DOF right arm."""

    def __init__(
        self,
        length_scale: float = 1.0,
        camera_offset: np.ndarray | None = None,
        hand_offset: np.ndarray | None = None,
        limits: Mapping[str, tuple[float, float, float]] | None = None,
        camera_pitch: float = np.radians(40.0),
    ) -> None:
        m = pin.Model()
        I3 = np.eye(3)

        def add(parent: int, jm: pin.JointModel, placement: np.ndarray, name: str) -> int:
            return m.addJoint(parent, jm, _se3(placement), name)

        jx = add(0, pin.JointModelPX(), np.eye(4), "base_x")
        jy = add(jx, pin.JointModelPY(), np.eye(4), "base_y")
        jyaw = add(jy, pin.JointModelRZ(), np.eye(4), "base_yaw")
        m.addFrame(pin.Frame("base_footprint", jyaw, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        bMt = make_pose(I3, [0.0, 0.0, 0.82])
        m.addFrame(pin.Frame("torso", jyaw, _se3(bMt), pin.FrameType.OP_FRAME))
        jhy = add(jyaw, pin.JointModelRZ(), bMt @ make_pose(I3, [-0.038, 0.0, 0.17]), "HeadYaw")
        jhp = add(jhy, pin.JointModelRY(), np.eye(4), "HeadPitch")
        cam_t = np.array([0.0935, 0.0, -0.06]) if camera_offset is None else camera_offset
        R_cam = exp_rot([0.0, camera_pitch, 0.0]) @ R_LINK_OPTICAL  # pitched down
        m.addFrame(
            pin.Frame(
                "CameraBottom_optical", jhp, _se3(make_pose(R_cam, cam_t)), pin.FrameType.OP_FRAME
            )
        )
        s = length_scale
        j = add(jyaw, pin.JointModelRY(), bMt @ make_pose(I3, [-0.057, -0.14974, 0.08682]),
                "RShoulderPitch")  # fmt: skip
        j = add(j, pin.JointModelRZ(), np.eye(4), "RShoulderRoll")
        j = add(j, pin.JointModelRX(),
                make_pose(exp_rot([0.0, -0.157079, 0.0]), [0.1812 * s, -0.015, 0.00013]),
                "RElbowYaw")  # fmt: skip
        j = add(j, pin.JointModelRZ(), np.eye(4), "RElbowRoll")
        j = add(j, pin.JointModelRX(), make_pose(I3, [0.150 * s, 0.0, 0.0]), "RWristYaw")
        m.addFrame(pin.Frame("r_wrist", j, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        eMh = EMH.copy() if hand_offset is None else hand_offset
        m.addFrame(pin.Frame("r_hand_markers", j, _se3(eMh), pin.FrameType.OP_FRAME))

        self.model = m
        self.data = m.createData()
        self.joint_names: tuple[str, ...] = tuple(m.names[1:])
        self._limits = dict(ARM_LIMITS)
        for name in BASE_JOINTS:
            self._limits[name] = (-np.inf, np.inf, BASE_VMAX[name])
        if limits:
            self._limits.update(limits)

    # --- KinematicModel ------------------------------------------------------------------
    def q_from(self, positions: Mapping[str, float]) -> np.ndarray:
        q = np.zeros(self.model.nq)
        for name, value in positions.items():
            if self.model.existJointName(name):
                q[self.model.joints[self.model.getJointId(name)].idx_q] = value
        return q

    def frame_pose(self, frame: str, q: np.ndarray) -> np.ndarray:
        fid = self.model.getFrameId(frame)
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[fid].homogeneous.copy()

    def relative_pose(self, a: str, b: str, q: np.ndarray) -> np.ndarray:
        return inv(self.frame_pose(a, q)) @ self.frame_pose(b, q)

    def frame_jacobian(self, frame: str, q: np.ndarray, joints: Sequence[str]) -> np.ndarray:
        fid = self.model.getFrameId(frame)
        J = pin.computeFrameJacobian(
            self.model, self.data, np.asarray(q, dtype=float), fid, pin.ReferenceFrame.LOCAL
        )
        cols = [self.model.joints[self.model.getJointId(n)].idx_v for n in joints]
        return np.asarray(J[:, cols])

    def limits(self, joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arr = np.array([self._limits[n] for n in joints], dtype=float).reshape(-1, 3)
        return arr[:, 0].copy(), arr[:, 1].copy(), arr[:, 2].copy()


#: An arm posture in front of the torso, hand in the camera's view.
Q_GOAL = {
    "RShoulderPitch": 0.35,
    "RShoulderRoll": -0.35,
    "RElbowYaw": 1.2,
    "RElbowRoll": 0.9,
    "RWristYaw": 0.3,
    "HeadPitch": 0.15,
}


def integrate(positions: Mapping[str, float], velocities: Mapping[str, float], dt: float) -> dict:
    """Kinematic step: joints ``q += qdot dt``; the base integrates its body twist exactly.

    Base entries of ``velocities`` are ``(vx, vy, wz)`` in base_footprint (as commanded).
    """
    out = dict(positions)
    for name, v in velocities.items():
        if name not in BASE_JOINTS:
            out[name] = out.get(name, 0.0) + v * dt
    vx, vy, wz = (velocities.get(n, 0.0) for n in BASE_JOINTS)
    if vx or vy or wz:
        x, y, yaw = (out.get(n, 0.0) for n in BASE_JOINTS)
        wMb = make_pose(exp_rot([0, 0, yaw]), [x, y, 0.0])
        step = pin.exp6(np.array([vx, vy, 0.0, 0.0, 0.0, wz]) * dt).homogeneous
        wMb = wMb @ step
        out["base_x"], out["base_y"] = float(wMb[0, 3]), float(wMb[1, 3])
        out["base_yaw"] = float(np.arctan2(wMb[1, 0], wMb[0, 0]))
    return out


def arm_joints() -> tuple[str, ...]:
    """The arm's joints (re-exported for the tests)."""
    return ARM_JOINTS
