"""A kinematically integrated hand-servo loop for the servo tests (no MuJoCo).

Vision is played by the *true* stand-in model (exact ``cMo``, ``cMh``); the servo's
Jacobian comes from its own (possibly miscalibrated) model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from servo_testmodel import Q_GOAL, StandInPepper, integrate

from core.frames import exp_rot, inv, make_pose
from core.model import ARM_JOINTS, BASE_JOINTS, CAMERA_FRAME, HAND_FRAME
from servo.config import JointServoConfig
from servo.hand_servo import HandServo

#: The box on the table in front of the robot (odometry frame).
W_M_O = make_pose(exp_rot([0.0, 0.0, 0.3]), [0.45, -0.15, 0.75])


@dataclass
class LoopLog:
    """Per-tick history of a loop."""

    errors: list = field(default_factory=list)  # (6,) each
    hand_positions: list = field(default_factory=list)  # (3,) hand origin in the odometry frame
    qdots: list = field(default_factory=list)  # (n,) servo output each tick
    positions: list = field(default_factory=list)  # dict of joint positions
    infos: list = field(default_factory=list)
    goal_position: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def err(self) -> np.ndarray:
        return np.array(self.errors)


def goal_transform(truth: StandInPepper, goal: dict) -> np.ndarray:
    """``oMhd`` such that the hand pose at joint positions ``goal`` is the desired one."""
    return inv(W_M_O) @ truth.frame_pose(HAND_FRAME, truth.q_from(goal))


def run_hand_loop(
    config: JointServoConfig,
    start: dict,
    goal: dict | None = None,
    steps: int = 200,
    truth: StandInPepper | None = None,
    controller: StandInPepper | None = None,
    dt: float = 0.05,
    oMhd: np.ndarray | None = None,
) -> LoopLog:
    """Run ``steps`` ticks of the hand servo from ``start`` towards the hand pose at ``goal``.

    ``oMhd`` overrides the goal (e.g. an unreachable one).
    """
    truth = truth or StandInPepper()
    controller = controller or truth
    goal = dict(Q_GOAL) if goal is None else goal
    if oMhd is None:
        oMhd = goal_transform(truth, goal)
    servo = HandServo(controller, config, oMhd)
    pos = dict(start)
    log = LoopLog()
    log.goal_position = (W_M_O @ oMhd)[:3, 3]
    for k in range(steps):
        q = truth.q_from(pos)
        cMo = inv(truth.frame_pose(CAMERA_FRAME, q)) @ W_M_O
        cMh = truth.relative_pose(CAMERA_FRAME, HAND_FRAME, q)
        cmd = servo.step(cMo, cMh, pos, k * dt)
        qdot = np.array(
            [
                cmd.joint_velocities[j] if j in ARM_JOINTS else cmd.base_twist[BASE_JOINTS.index(j)]
                for j in config.joints
            ]
        )
        log.errors.append(cmd.error)
        log.hand_positions.append(truth.frame_pose(HAND_FRAME, q)[:3, 3])
        log.qdots.append(qdot)
        log.positions.append(dict(pos))
        log.infos.append(cmd.info)
        pos = integrate(pos, dict(zip(config.joints, qdot)), dt)
    return log


def offset(base: dict, **deltas: float) -> dict:
    """``base`` with some joints moved by the given amounts."""
    out = dict(base)
    for k, v in deltas.items():
        out[k] = out.get(k, 0.0) + v
    return out


#: A start 0.25-0.45 rad away from Q_GOAL in every arm joint, base turned and moved.
START = offset(
    Q_GOAL,
    RShoulderPitch=0.15,
    RShoulderRoll=-0.1,
    RElbowYaw=0.2,
    RElbowRoll=-0.15,
    RWristYaw=0.25,
)
