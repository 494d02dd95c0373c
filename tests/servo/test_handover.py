"""The hand-over follow law and the stage-6 settings (servo/handover.py), on fakes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.errors import ConfigError
from core.frames import make_pose
from perception.person_target import PersonObservation
from servo.handover import DeliveryConfig, HandoverFollowLaw, head_velocities


class _FakeRobot:
    def __init__(self, head: tuple[float, float] = (0.0, 0.0)) -> None:
        self.q = {"HeadYaw": head[0], "HeadPitch": head[1]}
        self.time = 0.0

    def joint_positions(self, names):
        return np.array([self.q[n] for n in names])


class _FakePerson:
    """Stands for the person target: ``camera_in_base`` = identity, so cMp = bMp."""

    def __init__(self, robot: _FakeRobot) -> None:
        self.robot = robot
        self.last = PersonObservation("lost", None, "")

    def camera_in_base(self, frame: str) -> np.ndarray:
        return np.eye(4)

    def see(self, x: float, y: float, zone: int, still: bool, seen: bool = True) -> np.ndarray:
        bMp = make_pose(np.eye(3), [x, y, 0.0])
        self.last = PersonObservation(
            "visible", bMp, "", 0.0, zone, still, bMp, np.zeros(2), seen, 0.0 if seen else 1.0
        )
        return bMp


def test_config_rejects_bad_handover_distances() -> None:
    with pytest.raises(ConfigError):
        DeliveryConfig(handover_distance_m=0.5, handover_safety_m=0.6)
    with pytest.raises(ConfigError):
        DeliveryConfig(handover_distance_m=1.5)  # beyond the follow Z* = 1.2 m
    with pytest.raises(ConfigError):
        DeliveryConfig(gaze=(("RElbowYaw", 0.0),))
    approach = DeliveryConfig().approach_config()
    assert approach.desired_distance_m == 0.75 and approach.safety_distance_m == 0.5
    assert approach.max_linear_mps == 0.25
    # two full turns at 0.4 rad/s
    np.testing.assert_allclose(DeliveryConfig().search_duration_s(), 4.0 * math.pi / 0.4)


def test_head_velocities_are_proportional_and_clipped() -> None:
    v = head_velocities(
        {"HeadYaw": -0.5, "HeadPitch": 0.0}, {"HeadYaw": 0.0, "HeadPitch": -0.1}, gain=2.0, vmax=0.8
    )
    np.testing.assert_allclose([v["HeadYaw"], v["HeadPitch"]], [0.8, -0.2], atol=1e-12)


def test_law_follows_at_z_star_then_approaches_when_still_in_zone_1() -> None:
    robot = _FakeRobot()
    person = _FakePerson(robot)
    law = HandoverFollowLaw(person)  # type: ignore[arg-type]
    # walking, 1.0 m ahead: the follow phase keeps Z* = 1.2 m, so it backs off (vx < 0)
    out = law.step(person.see(1.0, 0.0, zone=1, still=False))
    assert law.phase == "follow" and out.base_velocity[0] < 0.0 and not out.converged
    # still in zone 1: the approach phase (Z* = 0.75 m) drives forward, speed capped
    out = law.step(person.see(1.0, 0.0, zone=1, still=True))
    assert law.phase == "approach"
    lam = DeliveryConfig().follow.gain(abs(math.log(1.0 / 0.75)))
    vx = min(lam * math.log(1.0 / 0.75) * 1.0, 0.25)  # vx = lambda log(Z/Z*) Z, capped [m/s]
    np.testing.assert_allclose(out.base_velocity, (vx, 0.0, 0.0), atol=1e-9)
    # at the hand-over distance, facing the person: converged, zero twist
    out = law.step(person.see(0.76, 0.0, zone=1, still=True))
    assert out.converged and out.base_velocity == (0.0, 0.0, 0.0)
    # the person walks off: back to following at Z*
    law.step(person.see(1.0, 0.0, zone=1, still=False))
    assert law.phase == "follow"


def test_law_never_drives_towards_a_person_not_seen_now() -> None:
    robot = _FakeRobot()
    person = _FakePerson(robot)
    law = HandoverFollowLaw(person)  # type: ignore[arg-type]
    law.step(person.see(1.0, 0.0, zone=1, still=True))
    assert law.phase == "approach"
    seen = law.step(person.see(1.0, 0.3, zone=1, still=True))
    coast = law.step(person.see(1.0, 0.3, zone=1, still=False, seen=False))
    assert seen.base_velocity[0] > 0.05  # seen: approaches
    assert coast.base_velocity[0] == 0.0 and coast.base_velocity[1] == 0.0  # coasting: no
    assert coast.base_velocity[2] > 0.1  # ... but turns towards the predicted bearing
    assert not coast.converged
    assert law.last_status.endswith(":coasting")


def test_law_turns_the_head_towards_the_person() -> None:
    robot = _FakeRobot(head=(-0.5, 0.0))  # head turned to the box (servo.config default)
    person = _FakePerson(robot)
    law = HandoverFollowLaw(person)  # type: ignore[arg-type]
    out = law.step(person.see(1.5, 1.5 * math.tan(0.2), zone=1, still=False))
    # HeadYaw* = bearing 0.2 rad: 2.0 * (0.2 + 0.5) = 1.4 -> clipped to 0.8 rad/s
    np.testing.assert_allclose(out.joint_velocities["HeadYaw"], 0.8, atol=1e-9)
    np.testing.assert_allclose(out.joint_velocities["HeadPitch"], -0.2, atol=1e-9)
