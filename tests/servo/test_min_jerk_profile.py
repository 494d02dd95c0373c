"""One minimum-jerk profile (servo/trajectory.py) for the arm raise and every joint move.

The arm raise (``ArmRaiseMotion``, stage 3) and the hand-into-view recovery (``posture_move``
to the same posture, stage 4) reach one posture; they play the same ``MinJerkTrajectory``,
so with the same velocity fraction, minimum duration and tracking gain they command the
same velocities to the last bit. ``JointMove`` commands what it did when it had its own
copy of the polynomial (the formula is written out below as the reference).
"""

from __future__ import annotations

import numpy as np
from servo_testmodel import StandInPepper

from servo.config import ArmRaiseConfig
from servo.ik import posture_move
from servo.laws import ArmRaiseMotion
from servo.trajectory import PEAK_SPEED_FACTOR, min_jerk

#: Arm hanging at the side, as at the start of stage 3 [rad].
HANGING = {
    "RShoulderPitch": 1.5,
    "RShoulderRoll": -0.12,
    "RElbowYaw": 1.2,
    "RElbowRoll": 0.5,
    "RWristYaw": 0.0,
}


def _lagging(q: dict[str, float], v: dict[str, float], dt: float = 0.05) -> dict[str, float]:
    """The joints follow 90 % of the command (so the tracking term is exercised)."""
    return {j: q[j] + 0.9 * dt * v[j] for j in q}


def test_arm_raise_and_hand_into_view_command_the_same_velocities() -> None:
    model = StandInPepper()
    cfg = ArmRaiseConfig(velocity_fraction=0.05, min_duration=1.0, kp=2.0)
    raise_arm = ArmRaiseMotion.from_model(model, cfg)
    into_view = posture_move(model, cfg.posture_dict, cfg.velocity_fraction, cfg.min_duration)
    assert tuple(into_view.joint_names) == tuple(raise_arm.joint_names)
    q = {j: HANGING[j] for j in raise_arm.joint_names}
    steps = 0
    for k in range(400):
        a = raise_arm.step(0.05 * k, q)
        b = into_view.step(0.05 * k, q)
        if a.done:
            break
        assert a.joint_velocities == b.joint_velocities  # bit for bit
        steps += 1
        q = _lagging(q, dict(a.joint_velocities))
    T = raise_arm.raiser.trajectory.duration
    assert into_view.duration == T and steps == int(np.ceil(T / 0.05 - 1e-9))
    assert T > cfg.min_duration  # planned on the speed limit, not the minimum duration
    np.testing.assert_allclose([q[j] for j in q], [cfg.posture_dict[j] for j in q], atol=0.02)


def test_joint_move_is_the_polynomial_it_always_played() -> None:
    """``v = dq p'(s) / T + kp (q0 + dq p(s) - q)``, clipped, ``p = 10 s^3 - 15 s^4 + 6 s^5``."""
    model = StandInPepper()
    goal = {"RShoulderPitch": 0.25, "RShoulderRoll": -0.15, "RElbowRoll": 0.35}
    move = posture_move(model, goal, velocity_fraction=0.2, min_duration=2.0)
    names = tuple(goal)
    _, _, vmax = model.limits(names)
    q = {j: HANGING[j] for j in names}
    q0 = np.array([q[j] for j in names])
    dq = np.array([goal[j] for j in names]) - q0
    T = max(2.0, float(np.max(1.875 * np.abs(dq) / (0.2 * vmax))))
    for k in range(200):
        t = 0.05 * k
        out = move.step(t, q)
        if t >= T + move.settle:
            assert out.done
            break
        s = min(max(t / T, 0.0), 1.0)
        p, dp = 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4
        now = np.array([q[j] for j in names])
        v = np.clip(dq * dp / T + 2.0 * (q0 + dq * p - now), -vmax, vmax)
        np.testing.assert_array_equal([out.joint_velocities[j] for j in names], v)
        q = _lagging(q, dict(out.joint_velocities))
    assert move.duration == T


def test_profile_peak_and_ends() -> None:
    assert min_jerk(-1.0) == (0.0, 0.0, 0.0) and min_jerk(2.0) == (1.0, 0.0, 0.0)
    p, dp, ddp = min_jerk(0.5)
    assert (p, dp, ddp) == (0.5, PEAK_SPEED_FACTOR, 0.0)
