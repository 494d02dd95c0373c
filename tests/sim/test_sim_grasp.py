"""A physical grasp: close the hand around the box, raise 10 cm, the box comes along (no weld)."""

import pytest

from pepper_task.scripted import scripted_grasp
from servo.kinematics import KinematicModel
from sim.ground_truth import GroundTruth
from sim.robot import SimRobot
from sim.world import World, WorldConfig


@pytest.mark.parametrize("seed", range(6))
def test_scripted_grasp_lifts_and_holds_the_box(seed):
    world = World(WorldConfig(seed=seed, person="absent"))
    robot = SimRobot(world)
    gt = GroundTruth(world)
    result = scripted_grasp(robot, gt, KinematicModel(), lift=0.10, hold=2.0)
    assert result.gripper_error < 0.04  # IK misses by ~3.5 cm on seed 1, still grasps
    assert result.lift_height > 0.05
    assert result.min_height_while_held > 0.05  # held for the whole 2 s
    assert world.warnings() == {}


def test_open_hand_does_not_lift_the_box():
    world = World(WorldConfig(seed=0, person="absent"))
    robot = SimRobot(world)
    gt = GroundTruth(world)
    robot.set_hand(0.0)
    # same motion with the hand never closing: the box stays on the table
    from pepper_task import scripted

    original = robot.set_hand
    robot.set_hand = lambda closed: original(0.0)  # type: ignore[method-assign]
    result = scripted.scripted_grasp(robot, gt, KinematicModel(), lift=0.10, hold=0.5)
    assert result.lift_height < 0.01
