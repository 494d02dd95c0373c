"""Minimum-jerk arm raise, stop criteria and the servo configuration."""

import math
from dataclasses import replace

import numpy as np
import pytest

from core.errors import ConfigError
from servo.config import (
    SERVO_PRESETS,
    THESIS_BASE_GAIN,
    THESIS_HAND_GAIN,
    TUNED_BASE_GAIN,
    TUNED_HAND_GAIN,
    AdaptiveGainConfig,
    ArmRaiseConfig,
    BaseServoConfig,
    JointServoConfig,
    ServoConfig,
    ServoDofs,
    StopConfig,
    servo_preset,
    thesis_servo_config,
)
from servo.criteria import TABLE_7_1, ConvergenceMonitor, error_norms, within
from servo.trajectory import ArmRaise, MinJerkTrajectory

Q0 = np.array([1.5, -0.1, 0.5, 0.3, 0.0])
QF = np.array([0.55, -0.15, 1.25, 0.85, 0.2])
VMAX = np.array([7.34, 9.23, 7.34, 9.23, 17.38]) * 0.1


def test_min_jerk_boundary_conditions_and_midpoint() -> None:
    traj = MinJerkTrajectory(Q0, QF, t0=2.0, duration=3.0)
    np.testing.assert_allclose(traj.position(2.0), Q0, atol=1e-15)
    np.testing.assert_allclose(traj.position(5.0), QF, atol=1e-15)
    for t in (2.0, 5.0):
        np.testing.assert_allclose(traj.velocity(t), 0.0, atol=1e-15)
        np.testing.assert_allclose(traj.acceleration(t), 0.0, atol=1e-14)
    np.testing.assert_allclose(traj.position(3.5), 0.5 * (Q0 + QF), atol=1e-15)
    np.testing.assert_allclose(traj.velocity(3.5), 1.875 * (QF - Q0) / 3.0, rtol=1e-14)
    np.testing.assert_allclose(traj.position(10.0), QF)  # holds after the end
    assert traj.done(5.0) and not traj.done(4.999)


def test_min_jerk_derivatives_by_finite_differences() -> None:
    traj = MinJerkTrajectory(Q0, QF, t0=0.0, duration=2.0)
    h = 1e-6
    for t in np.linspace(0.1, 1.9, 7):
        np.testing.assert_allclose(
            traj.velocity(t), (traj.position(t + h) - traj.position(t - h)) / (2 * h), atol=1e-8
        )
        np.testing.assert_allclose(
            traj.acceleration(t),
            (traj.velocity(t + h) - traj.velocity(t - h)) / (2 * h),
            atol=1e-7,
        )


def test_planned_trajectory_respects_velocity_limits() -> None:
    traj = MinJerkTrajectory.plan(Q0, QF, 0.0, VMAX, velocity_fraction=0.5, min_duration=0.5)
    ts = np.linspace(0.0, traj.duration, 2001)
    V = np.array([traj.velocity(t) for t in ts])
    ratio = np.abs(V) / (0.5 * VMAX)
    assert ratio.max() <= 1.0 + 1e-12
    assert ratio.max() == pytest.approx(1.0, abs=1e-5)  # the shortest such trajectory
    long = MinJerkTrajectory.plan(Q0, Q0 + 1e-3, 0.0, VMAX, 0.5, min_duration=1.5)
    assert long.duration == 1.5


def test_arm_raise_commands_track_the_reference_on_sim_time() -> None:
    cfg = ArmRaiseConfig(velocity_fraction=0.3, kp=1.0)
    raiser = ArmRaise(cfg)
    pos = dict(zip(raiser.joints, Q0))
    dt, t = 0.05, 10.0
    raiser.start(pos, t, VMAX)
    peak = 0.0
    while not raiser.done(t):
        cmd = raiser.command(t, pos)
        v = np.array([cmd[j] for j in raiser.joints])
        peak = max(peak, float(np.max(np.abs(v) / VMAX)))
        pos = {j: pos[j] + cmd[j] * dt for j in raiser.joints}
        t += dt
    final = np.array([pos[j] for j in raiser.joints])
    np.testing.assert_allclose(final, [v for _, v in cfg.posture], atol=2e-3)
    assert peak <= 0.3 * 1.05  # feed-forward peak 0.3 vmax, small correction on top
    assert raiser.trajectory is not None and raiser.trajectory.t0 == 10.0


def test_stop_criteria_follow_table_7_1() -> None:
    e = np.array([0.003, 0.0, 0.0, 0.0, math.radians(2.0), 0.0])
    assert error_norms(e) == pytest.approx((0.003, math.radians(2.0)))
    assert within(e, TABLE_7_1[0.07]) and within(e, TABLE_7_1[0.1])
    assert not within(e, TABLE_7_1[0.02])  # 1 mm / 1 deg
    mon = ConvergenceMonitor(StopConfig(0.004, math.radians(3.0), hold_ticks=3))
    assert [mon.update(e) for _ in range(3)] == [False, False, True]
    assert not mon.update(np.array([0.01, 0, 0, 0, 0, 0]))  # streak broken
    assert mon.count == 0


def test_defaults_are_the_missions_and_the_thesis_gains_a_preset() -> None:
    cfg = ServoConfig()
    assert cfg.hand.gain == TUNED_HAND_GAIN == AdaptiveGainConfig(1.2, 0.5, 3.0)
    assert cfg.base.gain == TUNED_BASE_GAIN == AdaptiveGainConfig(1.0, 0.5, 3.0)
    thesis = thesis_servo_config()
    assert thesis.hand.gain == THESIS_HAND_GAIN == AdaptiveGainConfig(0.02, 0.07, 3.0)  # 3.1
    assert thesis.base.gain == THESIS_BASE_GAIN == AdaptiveGainConfig(0.02, 0.03, 3.0)  # 7.2
    # only the gains differ
    assert (
        replace(
            thesis,
            hand=replace(thesis.hand, gain=cfg.hand.gain),
            base=replace(thesis.base, gain=cfg.base.gain),
        )
        == cfg
    )
    assert SERVO_PRESETS["tuned"]() == cfg and SERVO_PRESETS["thesis"]() == thesis
    with pytest.raises(ConfigError, match=r"^preset: unknown preset 'x' \(known: tuned, thesis\)"):
        servo_preset("x")


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: AdaptiveGainConfig(-1.0, 0.5, 3.0), "gain_at_zero: must be finite and >= 0"),
        (lambda: AdaptiveGainConfig(math.nan, 0.5, 3.0), "gain_at_zero: must be finite and >= 0"),
        (lambda: AdaptiveGainConfig(1.0, 0.5, 3.0, "x"), "semantics: must be one of"),
        (lambda: JointServoConfig(velocity_fraction=1.5), "velocity_fraction: must be in (0, 1]"),
        (lambda: JointServoConfig(projector="big"), "projector: must be one of"),
        (lambda: BaseServoConfig(cdMo=(1.0,) * 16), "cdMo: last row must be 0 0 0 1"),
        (lambda: StopConfig(hold_ticks=0), "hold_ticks: must be >= 1"),
        (lambda: ArmRaiseConfig(posture=(("RWristYaw", 0.1),) * 2), "posture: repeated joints"),
        (lambda: ServoConfig(head_posture=(("HeadYaw", math.inf),)), "head_posture: angles"),
    ],
)
def test_config_errors_name_the_field(make, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        make()
    assert str(info.value).startswith(message)


def test_servo_dofs_joints() -> None:
    assert ServoDofs.ARM_BASE_YAW.joints[-1] == "base_yaw" and len(ServoDofs.ARM.joints) == 5
