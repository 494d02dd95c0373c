"""Velocity control of joints and base as pepper_control offers it (thesis chapter 6)."""

import numpy as np
import pytest

from sim.robot import SimRobot
from sim.world import World, WorldConfig


@pytest.fixture()
def robot():
    return SimRobot(World(WorldConfig(seed=0, randomize=False, person="absent")))


def _run(robot, seconds):
    for _ in range(round(seconds / robot.control_dt)):
        robot.advance()


def test_joint_velocities_are_tracked_in_steady_state(robot):
    cmd = {
        "RShoulderPitch": -0.6,
        "RElbowYaw": 0.8,
        "RWristYaw": 1.0,
        "HeadYaw": 0.4,
        "LElbowYaw": -0.5,
    }
    robot.set_joint_velocities(cmd)
    _run(robot, 0.5)
    names = list(cmd)
    q0, t0 = robot.joint_positions(names), robot.time
    _run(robot, 0.5)
    rate = (robot.joint_positions(names) - q0) / (robot.time - t0)
    np.testing.assert_allclose(rate, list(cmd.values()), rtol=0.05)


def test_joint_commands_are_clipped_and_stop_holds(robot):
    robot.set_joint_velocities({"HeadPitch": 100.0})
    assert robot._cmd["HeadPitch"] == pytest.approx(9.22756)
    robot.stop()
    assert robot.is_stopped()
    q0 = robot.joint_positions()
    _run(robot, 0.5)
    np.testing.assert_allclose(robot.joint_positions(), q0, atol=2e-3)


def test_joint_stops_at_its_limit(robot):
    robot.set_joint_velocities({"HeadPitch": 2.0})
    _run(robot, 1.5)
    _lo, hi, _ = robot.joint_limits(["HeadPitch"])
    assert robot.joint_positions(["HeadPitch"])[0] == pytest.approx(hi[0], abs=0.01)


def test_base_twist_is_tracked_in_the_base_frame(robot):
    robot.set_base_velocity(0.3, -0.1, 0.5)
    _run(robot, 1.0)
    x0, y0, yaw0 = robot.base_odometry()
    t0 = robot.time
    _run(robot, 1.0)
    x1, y1, yaw1 = robot.base_odometry()
    dt = robot.time - t0
    assert (yaw1 - yaw0) / dt == pytest.approx(0.5, rel=0.05)
    # mean velocity in the base frame (mid-yaw rotation; chord of the arc)
    ym = 0.5 * (yaw0 + yaw1)
    c, s = np.cos(ym), np.sin(ym)
    v_world = np.array([x1 - x0, y1 - y0]) / dt
    v_base = np.array([c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1]])
    np.testing.assert_allclose(v_base, [0.3, -0.1], rtol=0.05, atol=0.003)


def test_base_is_clipped_and_rate_limited(robot):
    robot.set_base_velocity(2.0, 0.0, 10.0)
    _run(robot, 0.1)
    x, _, yaw = robot.base_odometry()
    # at most 1 m/s^2 and 3 rad/s^2: 0.5 a t^2 = 0.005 m and 0.015 rad after 0.1 s (+ lag)
    assert x < 0.0055 and yaw < 0.0155
    _run(robot, 2.0)
    _x0, _, yaw0 = robot.base_odometry()
    _run(robot, 0.5)
    _x1, _, yaw1 = robot.base_odometry()
    assert (yaw1 - yaw0) / 0.5 == pytest.approx(2.0, rel=0.05)


def test_hand_opens_and_closes(robot):
    robot.set_hand(1.0)
    _run(robot, 1.0)
    q = dict(
        zip(
            ["RHand", "RFinger11", "RThumb1"],
            robot.joint_positions(["RHand", "RFinger11", "RThumb1"]),
        )
    )
    assert q["RHand"] == pytest.approx(0.0, abs=0.02)  # NAOqi: 0 = closed
    assert q["RFinger11"] == pytest.approx(1.6, abs=0.05)
    robot.set_hand(0.0)
    _run(robot, 1.0)
    assert robot.joint_positions(["RHand"])[0] == pytest.approx(1.0, abs=0.02)
    assert robot.joint_positions(["RFinger11"])[0] == pytest.approx(-0.3, abs=0.05)
