"""The leaf-facing laws against the behaviours' contracts."""

import math

import numpy as np
from servo_loop import START, W_M_O, goal_transform
from servo_testmodel import Q_GOAL, StandInPepper, integrate

from behaviours.contracts import BaseServoLaw, HandServoLaw, Motion
from core.frames import inv
from core.model import ARM_JOINTS, CAMERA_FRAME, HAND_FRAME
from servo.config import AdaptiveGainConfig, ArmRaiseConfig, JointServoConfig, StopConfig
from servo.laws import ArmRaiseMotion, BaseLaw, HandLaw


def test_hand_law_converges_and_then_commands_zero() -> None:
    model = StandInPepper()
    cfg = JointServoConfig(gain=AdaptiveGainConfig.constant(1.0))
    law = HandLaw(model, goal_transform(model, Q_GOAL), cfg, StopConfig(0.001, math.radians(1)))
    assert isinstance(law, HandServoLaw)
    assert tuple(law.joint_names[:5]) == ARM_JOINTS and "HeadPitch" in law.joint_names
    pos = dict(START)
    for _ in range(200):
        q = model.q_from(pos)
        cMo = inv(model.frame_pose(CAMERA_FRAME, q)) @ W_M_O
        out = law.step(cMo, model.relative_pose(CAMERA_FRAME, HAND_FRAME, q), pos)
        if out.converged:
            break
        pos = integrate(pos, {**out.joint_velocities, "base_yaw": out.base_velocity[2]}, 0.05)
    assert out.converged and out.t_norm < 1e-3 and out.theta < math.radians(1)
    assert all(v == 0.0 for v in out.joint_velocities.values())
    assert out.base_velocity == (0.0, 0.0, 0.0)


def test_base_law_and_arm_raise_fit_their_contracts() -> None:
    model = StandInPepper()
    base = BaseLaw.from_model(model, Q_GOAL)
    assert isinstance(base, BaseServoLaw)
    cMo = base.servo.cdMo.copy()
    out = base.step(cMo)  # already at the goal
    assert out.converged and out.t_norm < 1e-12
    raise_ = ArmRaiseMotion.from_model(model, ArmRaiseConfig(min_duration=1.0))
    assert isinstance(raise_, Motion)
    q = {j: 0.0 for j in raise_.joint_names}
    first = raise_.step(0.0, q)
    np.testing.assert_allclose(list(first.joint_velocities.values()), 0.0, atol=1e-12)
    T = raise_.raiser.trajectory.duration
    assert not raise_.step(0.5 * T, q).done and raise_.step(T, q).done
