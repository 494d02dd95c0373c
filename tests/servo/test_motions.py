"""The mission's scripted motions (servo/motions.py), on fakes: numbers, not smoke."""

from __future__ import annotations

import math

import numpy as np
import pytest

from servo.handover import DeliveryConfig
from servo.ik import JointMove
from servo.motions import BaseTranslate, ConfirmedRetract


class OdoRobot:
    """Just enough of a robot: time and odometry (x, y, yaw), driven along its heading."""

    def __init__(self) -> None:
        self.time = 0.0
        self.odo = np.zeros(3)

    def base_odometry(self) -> np.ndarray:
        return self.odo.copy()

    def drive(self, vx: float, dt: float) -> None:
        x, y, yaw = self.odo
        self.odo = np.array([x + vx * math.cos(yaw) * dt, y + vx * math.sin(yaw) * dt, yaw])
        self.time += dt


def test_base_translate_drives_the_distance_on_odometry() -> None:
    robot = OdoRobot()
    robot.odo = np.array([0.3, -0.1, 0.4])
    move = BaseTranslate(robot, -0.30, speed=0.2, gain=2.0, tolerance=0.003)  # type: ignore[arg-type]
    elapsed, cmds = 0.0, []
    for _ in range(200):
        cmd = move.step(elapsed, {})
        if cmd.done:
            break
        cmds.append(cmd.base_velocity[0])
        robot.drive(cmd.base_velocity[0], 0.05)
        elapsed += 0.05
    travelled = (robot.odo[:2] - [0.3, -0.1]) @ [math.cos(0.4), math.sin(0.4)]
    np.testing.assert_allclose(travelled, -0.30, atol=0.003)
    assert max(abs(v) for v in cmds) == pytest.approx(0.2)  # saturated at the speed
    assert all(v <= 0 for v in cmds)
    # remaining 0.3 m at 0.2 m/s, then the exponential tail (gain 2/s): ~1.5 s + ~1.7 s
    assert 2.5 < elapsed < 4.0


class RecordingCheck:
    """A release check that records its calls; ``confirmed`` False makes conclude raise."""

    def __init__(self, confirmed: bool) -> None:
        self.confirmed = confirmed
        self.calls: list[str] = []
        self.evidence = "seen"

    def reset(self) -> None:
        self.calls.append("reset")

    def observe(self) -> None:
        self.calls.append("observe")

    def conclude(self) -> None:
        self.calls.append("conclude")
        if not self.confirmed:
            raise ValueError("box moved with the hand")


def test_confirmed_retract_runs_its_check_and_turns_the_head() -> None:
    move = JointMove(("RElbowRoll",), [1.0], lambda q: {"RElbowRoll": 0.5}, min_duration=0.1)
    check = RecordingCheck(confirmed=True)
    retract = ConfirmedRetract(move, check, DeliveryConfig())
    assert tuple(retract.joint_names) == ("RElbowRoll", "HeadYaw", "HeadPitch")
    q = {"RElbowRoll": 0.0, "HeadYaw": -0.5, "HeadPitch": 0.0}
    first = retract.step(0.0, q)
    # head: 2.0 (0 - (-0.5)) = 1.0 -> clipped to 0.8 rad/s; pitch 2.0 * 0.2 = 0.4 rad/s
    np.testing.assert_allclose(
        [first.joint_velocities["HeadYaw"], first.joint_velocities["HeadPitch"]], [0.8, 0.4]
    )
    assert not first.done and check.calls == ["reset", "observe"]
    done = retract.step(10.0, q)
    assert done.done and check.calls[-2:] == ["observe", "conclude"]
    assert retract.evidence == "seen"
    failing = ConfirmedRetract(move, RecordingCheck(confirmed=False), DeliveryConfig())
    failing.step(0.0, q)
    with pytest.raises(ValueError, match="box moved"):
        failing.step(10.0, q)
