"""The hand PBVS (thesis sections 3.1, 7.1, 7.2): vision poses in, joint velocities out.

Per tick a leaf passes the measured ``cMo`` (box tracker) and ``cMh`` (hand tracker), the
joint positions and the simulation time; :class:`HandServo` forms

* the error ``e = (hd_t_h, theta u)`` of ``hdMh = (cMo oMhd)^-1 cMh`` (eq. 3.1-3.3),
* ``L`` of eq. 3.4 (sign corrected, see :mod:`servo.pbvs`),
* the task Jacobian ``J = L [ hJh_arm | hVb B ]`` from the controller's own model: the arm
  columns are the LOCAL frame Jacobian of the hand (the camera sits on the held head, so
  arm joints move the hand relative to the camera and to the static box alike); the base
  columns map the base twist ``(vx, vy, wz)`` in ``base_footprint`` to the hand through
  the twist transform ``hVb = hVc cVb``: base motion moves the hand relative to the box
  (and the camera with it, which changes ``cMo`` rather than ``cMh``).

and calls :class:`servo.joint_servo.JointServo`. The base entries of the velocity vector
are the base twist command, not odometry rates.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from core.frames import twist_transform
from core.model import BASE_FRAME, BASE_JOINTS, HAND_FRAME, KinematicModel
from servo.config import JointServoConfig
from servo.errors import ServoError
from servo.joint_servo import JointServo, JointStepInfo
from servo.pbvs import hand_pose_error, interaction_matrix, pose_to_error

#: Column of the (6,) twist (v, w) of base_footprint driven by each base DOF.
BASE_TWIST_INDEX = {"base_x": 0, "base_y": 1, "base_yaw": 5}


def frame_jacobian_with_base(
    model: KinematicModel,
    q: np.ndarray,
    joints: Sequence[str],
    frame: str = HAND_FRAME,
    base: str = BASE_FRAME,
) -> np.ndarray:
    """(6, n) twist of ``frame`` in itself per unit joint velocity / base twist component.

    Arm joints: ``model.frame_jacobian`` (LOCAL). Base DOF ``base_x, base_y, base_yaw``:
    columns 0, 1, 5 of ``fVb = twist_transform(fMb)``, i.e. the base twist
    ``(vx, vy, 0, 0, 0, wz)`` in ``base`` carried to ``frame``.
    """
    joints = tuple(joints)
    arm = [j for j in joints if j not in BASE_JOINTS]
    J = np.zeros((6, len(joints)))
    if arm:
        Ja = np.asarray(model.frame_jacobian(frame, q, arm), dtype=float)
        if Ja.shape != (6, len(arm)):
            raise ServoError(f"frame_jacobian returned {Ja.shape}, expected (6, {len(arm)})")
        for col, name in zip(Ja.T, arm):
            J[:, joints.index(name)] = col
    if len(arm) < len(joints):
        fVb = twist_transform(model.relative_pose(frame, base, q))
        for name in joints:
            if name in BASE_TWIST_INDEX:
                J[:, joints.index(name)] = fVb[:, BASE_TWIST_INDEX[name]]
    return J


def hand_task_jacobian(
    model: KinematicModel, q: np.ndarray, joints: Sequence[str], hdMh: np.ndarray
) -> np.ndarray:
    """(6, n) ``J = L(hdMh) hJ(q)``: ``de/dt = J qdot`` for the hand error."""
    return interaction_matrix(hdMh) @ frame_jacobian_with_base(model, q, joints)


@dataclass(frozen=True)
class HandCommand:
    """One tick of the hand servo."""

    joint_velocities: dict[str, float]  # arm joints [rad/s]
    base_twist: np.ndarray  # (3,) (vx [m/s], vy [m/s], wz [rad/s]) in base_footprint
    error: np.ndarray  # (6,) (hd_t_h [m], theta u [rad])
    info: JointStepInfo


class HandServo:
    """Eye-to-hand PBVS of the right hand towards ``cMhd = cMo oMhd``."""

    def __init__(self, model: KinematicModel, config: JointServoConfig, oMhd: np.ndarray) -> None:
        self.model = model
        self.config = config
        self.oMhd = np.asarray(oMhd, dtype=float)
        if self.oMhd.shape != (4, 4):
            raise ServoError(f"oMhd must be (4, 4), got {self.oMhd.shape}")
        self.servo = JointServo.from_model(model, config)

    @property
    def joints(self) -> tuple[str, ...]:
        """Servoed DOF in velocity-vector order."""
        return self.config.joints

    def reset(self) -> None:
        """Start a new task at the next step."""
        self.servo.reset()

    def step(
        self,
        cMo: np.ndarray,
        cMh: np.ndarray,
        positions: Mapping[str, float],
        t: float,
    ) -> HandCommand:
        """Velocities for this tick from measured poses, joint positions and sim time [s].

        ``positions`` must hold every servoed arm joint (and the head joints the model
        needs for its camera frame); base odometry entries are optional.
        """
        missing = [j for j in self.joints if j not in BASE_JOINTS and j not in positions]
        if missing:
            raise ServoError(f"joint positions missing for {missing}")
        hdMh = hand_pose_error(cMo, self.oMhd, cMh)
        e = pose_to_error(hdMh)
        known = set(self.model.joint_names)
        q_model = self.model.q_from({k: v for k, v in positions.items() if k in known})
        J = hand_task_jacobian(self.model, q_model, self.joints, hdMh)
        q = np.array([float(positions.get(j, 0.0)) for j in self.joints])
        qdot = self.servo.step(e, J, q, t)
        info = self.servo.last
        if info is None:  # step() always records its info
            raise ServoError("joint servo produced no step info")
        arm = {j: float(v) for j, v in zip(self.joints, qdot) if j not in BASE_JOINTS}
        twist = np.zeros(3)
        for j, v in zip(self.joints, qdot):
            if j in BASE_JOINTS:
                twist[BASE_JOINTS.index(j)] = v
        return HandCommand(arm, twist, e, info)
