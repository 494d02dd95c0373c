"""Follow safety in the MuJoCo world (issue #6), on rendered depth frames; the simulator's
truth only measures the distance.

The ``leave_and_return`` person walks back along the line on which the robot followed them
out, i.e. through the robot's position, at up to 1 m/s against the base's 0.55 m/s. The
world's person gives way as pedestrians do (:class:`sim.person.Pedestrian`); with that the
follower must keep the true distance above the 0.6 m safety distance on every seed. A
*blind* walker (``YieldConfig(enabled=False)``) who walks straight through the robot is the
worst case: the robot must step aside on its own (the evasion of :mod:`servo.follow`); a
walker faster than the base can still come nearer than 0.6 m, but never by the robot's doing:
it does not move towards a person who is nearer than the safety distance.

The follower is the mission's stage-6 pipeline (:class:`pepper_task.bench.person.
MissionFollower`: person target, hand-over law, person search).
"""

from __future__ import annotations

import numpy as np
import pytest

from pepper_task.bench.person import MissionFollower
from servo.follow import FollowConfig
from servo.kinematics import KinematicModel
from sim.ground_truth import GroundTruth
from sim.person import YieldConfig
from sim.robot import SimRobot
from sim.world import World, WorldConfig

SAFETY = FollowConfig().safety_distance_m  # [m]


def _follow(seed: int, yields: bool = True) -> tuple[float, set[str], float]:
    """Follow ``leave_and_return`` of ``seed`` until the walk ends (+5 s).

    Returns the smallest true distance [m] once a person is tracked, the statuses seen (the
    hand-over law's phase and servo status, ``searching``, ``not_found``) and
    the largest ``v . p / |p|`` [m/s] commanded while the person (true position ``p`` in the
    base frame) was nearer than the safety distance (> 0: moving towards them; -inf if never
    that near).
    """
    cfg = WorldConfig(seed=seed, person="leave_and_return", person_yield=YieldConfig(yields))
    world = World(cfg)
    try:
        robot, truth = SimRobot(world), GroundTruth(world)
        follower = MissionFollower(robot, KinematicModel())
        duration = world.person_path.duration + 5.0  # [s]
        d_min, statuses, towards = np.inf, set(), -np.inf
        while robot.time < duration:
            out = follower.step()
            robot.set_joint_velocities(out.joint_velocities)
            robot.set_base_velocity(*out.base_velocity)
            statuses.update(out.status.split(":"))
            p = truth.bMp[:2, 3]
            d = float(np.linalg.norm(p))
            if follower.target.target_id is not None:
                d_min = min(d_min, d)
            if d < SAFETY:
                towards = max(towards, float(np.array(out.base_velocity[:2]) @ p) / d)
            robot.advance()
        robot.stop()
    finally:
        world.close()
    return float(d_min), statuses, towards


def test_blind_walker_through_the_robot_is_evaded() -> None:
    # seed 5 (walks back at 0.76 m/s) reached 0.27 m before the evasion (issue #6)
    d_min, statuses, towards = _follow(5, yields=False)
    assert d_min >= SAFETY, d_min  # 0.98 m
    assert "evading" in statuses  # it was the evasion, not luck, that kept the distance
    assert towards <= 0.0, towards


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(12))
def test_leave_and_return_keeps_the_safety_distance(seed: int) -> None:
    d_min, statuses, _ = _follow(seed)
    assert d_min >= SAFETY, (seed, d_min)  # seeds 0-29: >= 0.87 m
    assert "not_found" not in statuses, statuses  # reacquired after leaving the view


@pytest.mark.slow
@pytest.mark.parametrize("seed", [12, 18, 23, 27])
def test_robot_never_moves_towards_a_blind_walker_nearer_than_the_safety_distance(
    seed: int,
) -> None:
    # blind walkers at up to 1 m/s straight through the robot: on seeds 0-29, 5 got nearer
    # than 0.6 m (these four among them: the base is slower than they are)
    d_min, _, towards = _follow(seed, yields=False)
    assert d_min >= SAFETY or towards <= 0.0, (seed, d_min, towards)
