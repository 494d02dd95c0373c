"""The person target places depth frames with the base and camera poses of their capture time.

The depth camera delivers 100 ms late; while the base turns, placing a frame's detections with
the pose of the (later) control step makes a standing person appear to move, and the tracker's
speed follows that fake motion (it kept the mission's hand-over waiting for a "still" person).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.frames import PoseHistory, exp_rot, make_pose, thetau
from pepper_task.bench.person import MissionFollower
from servo.kinematics import KinematicModel
from sim.robot import SimRobot
from sim.world import World, WorldConfig


def _speeds_while_turning(seed: int, wz: float) -> list[float]:
    """Static person; the base turns back and forth at ``wz`` [rad/s] in front of them."""
    world = World(WorldConfig(seed=seed, person="static"))
    try:
        robot = SimRobot(world)
        follower = MissionFollower(robot, KinematicModel())
        people = follower.target.tracker
        speeds, turn_since = [], None
        while robot.time < 14.0:
            out = follower.step()
            robot.set_joint_velocities(out.joint_velocities)  # the head looks at the person
            if out.status == "searching":  # let the search find the person
                robot.set_base_velocity(*out.base_velocity)
            else:
                turn_since = robot.time if turn_since is None else turn_since
                phase = math.sin(2.0 * math.pi * (robot.time - turn_since) / 2.0)
                robot.set_base_velocity(0.0, 0.0, math.copysign(wz, phase))
                if robot.time - turn_since > 1.0 and out.observation.seen:
                    speeds.append(people.track(follower.target.target_id).speed)
            robot.advance()
    finally:
        world.close()
    return speeds


@pytest.mark.parametrize("seed", [0, 1])
def test_standing_person_stays_still_while_the_base_turns(seed: int) -> None:
    speeds = _speeds_while_turning(seed, 0.5)
    assert len(speeds) > 50
    # placed with the control step's pose, seed 0 gave median 0.19 m/s, p95 0.44 m/s (above
    # the hand-over's 0.2 m/s "still" threshold); at the capture time: 0.015 / 0.032 m/s
    assert float(np.median(speeds)) < 0.1, np.median(speeds)
    assert float(np.percentile(speeds, 95)) < 0.2, np.percentile(speeds, 95)


def test_pose_history_interpolates_between_recorded_poses() -> None:
    h = PoseHistory(span_s=1.0)
    with pytest.raises(LookupError):
        h.at(0.0)
    A = make_pose(exp_rot(np.array([0.0, 0.0, 0.2])), [1.0, 0.0, 0.0])
    B = make_pose(exp_rot(np.array([0.0, 0.0, 0.6])), [2.0, 1.0, 0.0])
    h.add(0.0, A)
    h.add(0.1, B)
    M = h.at(0.025)
    np.testing.assert_allclose(M[:3, 3], [1.25, 0.25, 0.0], atol=1e-12)
    np.testing.assert_allclose(thetau(M[:3, :3]), [0.0, 0.0, 0.3], atol=1e-12)
    np.testing.assert_allclose(h.at(-5.0), A)  # before the span: the oldest
    np.testing.assert_allclose(h.at(5.0), B)  # after: the newest
    np.testing.assert_allclose(h.at(math.nan), A)
    for k in range(2, 30):  # only the last span_s is kept: 2.625 ... 3.625 s
        h.add(0.125 * k, B)
    assert len(h) == 9
    h.add(3.0, A)  # time went back: the poses from 3.0 s on are replaced
    assert len(h) == 4
    np.testing.assert_allclose(h.at(10.0), A)
    np.testing.assert_allclose(h.at(2.7), B)
