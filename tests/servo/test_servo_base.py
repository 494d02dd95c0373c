"""Eye-in-hand base PBVS on a kinematic base + head-camera model."""

import math

import numpy as np
import pytest
from servo_testmodel import Q_GOAL, StandInPepper, integrate

from core.frames import inv
from core.model import BASE_FRAME, CAMERA_FRAME
from servo.base_servo import BaseServo, base_task_jacobian
from servo.config import THESIS_BASE_GAIN, THESIS_CDMO, AdaptiveGainConfig, BaseServoConfig
from servo.pbvs import camera_pose_error, pose_to_error

DT = 0.05
GOAL_BASE = {"base_x": 1.2, "base_y": 0.3, "base_yaw": 0.4}


def _setup(model: StandInPepper, config: BaseServoConfig):
    """Box placed so that cdMo is met with the base at GOAL_BASE; start 0.5 m away."""
    goal = {**Q_GOAL, **GOAL_BASE}
    wMo = model.frame_pose(CAMERA_FRAME, model.q_from(goal)) @ config.cdMo_matrix
    yaw = GOAL_BASE["base_yaw"]
    back = np.array([math.cos(yaw), math.sin(yaw)])
    side = np.array([-math.sin(yaw), math.cos(yaw)])
    xy = np.array([GOAL_BASE["base_x"], GOAL_BASE["base_y"]]) - 0.45 * back + 0.218 * side
    start = {**Q_GOAL, "base_x": xy[0], "base_y": xy[1], "base_yaw": yaw - 0.3}
    return wMo, start


def _run(config: BaseServoConfig, steps: int):
    model = StandInPepper()
    wMo, pos = _setup(model, config)
    servo = BaseServo(config)
    start_dist = math.dist(
        (pos["base_x"], pos["base_y"]), (GOAL_BASE["base_x"], GOAL_BASE["base_y"])
    )
    errors, twists = [], []
    for k in range(steps):
        q = model.q_from(pos)
        cMo = inv(model.frame_pose(CAMERA_FRAME, q)) @ wMo
        cMb = model.relative_pose(CAMERA_FRAME, BASE_FRAME, q)
        cmd = servo.step(cMo, cMb, k * DT)
        errors.append(cmd.error)
        twists.append(cmd.twist)
        pos = integrate(pos, dict(zip(("base_x", "base_y", "base_yaw"), cmd.twist)), DT)
    return np.array(errors), np.array(twists), pos, start_dist


def test_base_servo_converges_from_half_a_metre_within_speed_limits() -> None:
    cfg = BaseServoConfig(gain=AdaptiveGainConfig(0.6, 0.3, 3.0))
    E, U, final, start_dist = _run(cfg, 400)
    assert start_dist == pytest.approx(0.5, abs=1e-3)
    assert np.linalg.norm(E[0, :3]) > 0.3
    assert np.all(np.hypot(U[:, 0], U[:, 1]) <= 0.55 + 1e-12)
    assert np.all(np.abs(U[:, 2]) <= 2.0 + 1e-12)
    np.testing.assert_allclose(U[0], 0.0, atol=1e-15)  # continuity: starts at rest
    assert np.linalg.norm(E[-1, :3]) < 1e-3 and np.linalg.norm(E[-1, 3:]) < math.radians(0.1)
    for name, value in GOAL_BASE.items():
        assert final[name] == pytest.approx(value, abs=2e-3)


def test_base_servo_with_the_thesis_gain_and_saturation() -> None:
    """Thesis gain (0.02, 0.03, 3) converges slowly; a fast gain is held at 0.55 m/s."""
    E, _, _, _ = _run(BaseServoConfig(gain=THESIS_BASE_GAIN), 3000)  # 150 s at 20 Hz
    norms = np.linalg.norm(E, axis=1)
    assert norms[-1] < 0.02 * norms[0]
    fast = BaseServoConfig(gain=AdaptiveGainConfig.constant(5.0), continuity=False)
    _, U, _, _ = _run(fast, 40)
    speeds = np.hypot(U[:, 0], U[:, 1])
    assert speeds.max() == pytest.approx(0.55, rel=1e-9)  # saturated, direction kept


def test_base_task_jacobian_by_finite_differences() -> None:
    """d e / d u for a base twist u = (vx, vy, wz), integrated exactly over a tiny step."""
    model = StandInPepper()
    cfg = BaseServoConfig()
    wMo, pos = _setup(model, cfg)
    q = model.q_from(pos)
    cMb = model.relative_pose(CAMERA_FRAME, BASE_FRAME, q)
    cMo = inv(model.frame_pose(CAMERA_FRAME, q)) @ wMo
    cdMc = camera_pose_error(cfg.cdMo_matrix, cMo)
    J = base_task_jacobian(cdMc, cMb)
    h = 1e-6
    for i in range(3):
        u = np.zeros(3)
        u[i] = 1.0
        es = []
        for sgn in (1, -1):
            p2 = integrate(pos, dict(zip(("base_x", "base_y", "base_yaw"), sgn * u)), h)
            cMo2 = inv(model.frame_pose(CAMERA_FRAME, model.q_from(p2))) @ wMo
            es.append(pose_to_error(camera_pose_error(cfg.cdMo_matrix, cMo2)))
        np.testing.assert_allclose(J[:, i], (es[0] - es[1]) / (2 * h), atol=1e-6)


def test_thesis_cdmo_is_forty_centimetres_ahead() -> None:
    M = BaseServoConfig(cdMo=THESIS_CDMO).cdMo_matrix
    assert M[2, 3] == pytest.approx(0.40209)
    np.testing.assert_allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(M[:3, :3]) == pytest.approx(1.0, abs=1e-12)
