"""Closed-loop hand PBVS on a kinematically integrated stand-in model."""

import numpy as np
import pytest
from servo_loop import START, offset, run_hand_loop
from servo_testmodel import Q_GOAL, StandInPepper

from core.frames import exp_rot, make_pose
from servo.config import AdaptiveGainConfig, JointServoConfig, ServoDofs
from servo.criteria import error_norms
from servo.hand_servo import hand_task_jacobian

DT = 0.05  # [s] 20 Hz


def _line_deviation(log) -> tuple[float, float]:
    """Largest distance of the hand origin from the start-goal line, and that line's length."""
    P = np.array(log.hand_positions)
    p0, g = P[0], log.goal_position
    d = (g - p0) / np.linalg.norm(g - p0)
    r = P - p0
    perp = r - np.outer(r @ d, d)
    return float(np.max(np.linalg.norm(perp, axis=1))), float(np.linalg.norm(g - p0))


@pytest.mark.parametrize("dofs", [ServoDofs.ARM_BASE_YAW, ServoDofs.ARM_BASE])
def test_error_decays_at_the_constant_gain_rate_on_a_straight_line(dofs: ServoDofs) -> None:
    lam = 0.5
    cfg = JointServoConfig(dofs=dofs, gain=AdaptiveGainConfig.constant(lam), continuity=False)
    start = offset(START, base_yaw=0.05, base_x=-0.03, base_y=0.02)
    log = run_hand_loop(cfg, start, steps=200)
    E = log.err()
    k = np.arange(len(E))
    # every component of e decays as (1 - lambda dt)^k (exact model, Euler steps)
    predicted = E[0][None, :] * ((1 - lam * DT) ** k)[:, None]
    np.testing.assert_allclose(E[:150], predicted[:150], rtol=0, atol=1e-3 * np.abs(E[0]).max())
    norms = np.linalg.norm(E, axis=1)
    np.testing.assert_allclose(norms[:150] / norms[0], (1 - lam * DT) ** k[:150], rtol=2e-3)
    deviation, length = _line_deviation(log)
    assert length > 0.05  # a real motion of several cm
    assert deviation < 2e-3 * length  # straight line (thesis figure 7.17)
    t_norm, theta = error_norms(E[-1])
    assert t_norm < 1e-3 and theta < np.radians(0.2)


def test_adaptive_gain_sets_the_per_step_decay() -> None:
    """||e_{k+1}|| / ||e_k|| = 1 - lambda(||J+ e_k||_inf) dt with the gain of fig. 7.17's kind."""
    cfg = JointServoConfig(
        dofs=ServoDofs.ARM_BASE_YAW, gain=AdaptiveGainConfig(0.6, 0.1, 3.0), continuity=False
    )
    log = run_hand_loop(cfg, START, steps=120)
    norms = np.linalg.norm(log.err(), axis=1)
    gains = np.array([i.gain for i in log.infos])
    assert gains[0] < 0.2 and gains[-1] > 0.45  # rises towards lambda_0 = 0.6 as e shrinks
    assert np.all(np.diff(gains) > 0)
    np.testing.assert_allclose(norms[1:] / norms[:-1], 1 - gains[:-1] * DT, rtol=0, atol=1e-3)


def test_five_dof_arm_converges_to_a_reachable_goal() -> None:
    cfg = JointServoConfig(
        dofs=ServoDofs.ARM, gain=AdaptiveGainConfig.constant(0.8), continuity=False
    )
    log = run_hand_loop(cfg, START, steps=200)
    t_norm, theta = error_norms(log.errors[-1])
    assert t_norm < 1e-4 and theta < np.radians(0.05)
    final = log.positions[-1]
    np.testing.assert_allclose([final[j] for j in Q_GOAL], list(Q_GOAL.values()), atol=1e-3)


def test_five_dof_arm_cannot_reach_a_pose_set_by_the_base() -> None:
    """Section 7.1: with the base moved the pose is off the arm's 5-D manifold; 6 DOF fix it."""
    start = offset(START, base_yaw=0.1, base_x=-0.04)
    five = run_hand_loop(
        JointServoConfig(dofs=ServoDofs.ARM, gain=AdaptiveGainConfig.constant(0.8)), start
    )
    six = run_hand_loop(
        JointServoConfig(dofs=ServoDofs.ARM_BASE_YAW, gain=AdaptiveGainConfig.constant(0.8)),
        start,
    )
    assert np.linalg.norm(five.errors[-1]) > 5e-3
    assert np.linalg.norm(six.errors[-1]) < 1e-3


def test_miscalibrated_model_still_converges() -> None:
    """Jacobian from a model with 6 % longer links and offset camera/hand; vision is exact."""
    truth = StandInPepper()
    wrong = StandInPepper(
        length_scale=1.06,
        camera_offset=np.array([0.10, 0.01, -0.05]),
        camera_pitch=np.radians(37.0),
    )
    cfg = JointServoConfig(
        dofs=ServoDofs.ARM_BASE_YAW, gain=AdaptiveGainConfig(0.6, 0.1, 3.0), continuity=True
    )
    log = run_hand_loop(cfg, START, steps=300, truth=truth, controller=wrong)
    norms = np.linalg.norm(log.err(), axis=1)
    assert np.all(np.diff(norms[5:]) < 0)  # monotone decrease after the start
    t_norm, theta = error_norms(log.errors[-1])
    assert t_norm < 5e-4 and theta < np.radians(0.1)


def test_continuity_term_starts_from_zero_velocity() -> None:
    lam = 0.5
    jumpy = run_hand_loop(
        JointServoConfig(gain=AdaptiveGainConfig.constant(lam), continuity=False), START, steps=60
    )
    smooth = run_hand_loop(
        JointServoConfig(gain=AdaptiveGainConfig.constant(lam), continuity=True), START, steps=60
    )
    q_s, q_j = np.array(smooth.qdots), np.array(jumpy.qdots)
    np.testing.assert_allclose(q_s[0], 0.0, atol=1e-15)  # no jump at t = 0
    first_jump = np.abs(q_j[0]).max()
    assert np.abs(np.diff(q_s, axis=0)).max() < 0.2 * first_jump
    # after 59 ticks (2.95 s, mu = 4) the term is down to exp(-11.8) = 7.5e-6 of its start:
    # the command is the plain law -lambda J+ e
    i = smooth.infos[-1]
    assert i.elapsed == pytest.approx(59 * DT)
    np.testing.assert_allclose(
        q_s[-1], -lam * np.linalg.pinv(_task_jacobian(smooth)) @ smooth.errors[-1], atol=1e-5
    )


def _task_jacobian(log) -> np.ndarray:
    """The last tick's task Jacobian, rebuilt from the logged error (exact model)."""
    model = StandInPepper()
    e = log.errors[-1]
    hdMh = make_pose(exp_rot(e[3:]), e[:3])
    q = model.q_from(log.positions[-1])
    return hand_task_jacobian(model, q, ServoDofs.ARM_BASE_YAW.joints, hdMh)
