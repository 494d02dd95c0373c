"""The MuJoCo world: compiles, steps cleanly, matches the controller's model, deterministic."""

import mujoco
import numpy as np
import pytest

from servo.kinematics import KinematicModel
from sim.ground_truth import GroundTruth
from sim.robot import SimRobot
from sim.world import World, WorldConfig

SITES = ("r_wrist", "r_gripper", "r_hand_markers", "CameraBottom_optical", "CameraDepth_optical")


def test_steps_one_second_under_random_commands_without_warnings():
    world = World(WorldConfig(seed=5))
    robot = SimRobot(world)
    rng = np.random.default_rng(5)
    _, _, vmax = robot.joint_limits(robot.joint_names())
    for _ in range(round(1.0 / world.config.control_dt)):
        robot.set_joint_velocities(dict(zip(robot.joint_names(), rng.uniform(-0.3, 0.3) * vmax)))
        robot.set_base_velocity(*rng.uniform(-1, 1, 3))
        robot.advance()
    assert world.time == pytest.approx(1.0, abs=1e-9)
    assert world.warnings() == {}
    assert np.all(np.isfinite(world.data.qpos))


def test_mujoco_and_pinocchio_fk_agree_over_random_configurations():
    world = World(WorldConfig(seed=0, person="absent"))
    m, d = world.model, world.data
    km = KinematicModel()
    rng = np.random.default_rng(1)
    robot_joints = [m.joint(j).name for j in range(m.njnt) if m.joint(j).name in km.joint_names]
    for _ in range(25):
        pos = {}
        for name in robot_joints:
            j = m.joint(name).id
            lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-2.0, 2.0)
            pos[name] = rng.uniform(lo, hi)
            d.qpos[m.jnt_qposadr[j]] = pos[name]
        mujoco.mj_kinematics(m, d)
        q = km.q_from(pos)
        for site in SITES:
            M = km.frame_pose(site, q)
            np.testing.assert_allclose(M[:3, 3], d.site(site).xpos, atol=1e-6)
            np.testing.assert_allclose(M[:3, :3], d.site(site).xmat.reshape(3, 3), atol=1e-6)


def test_same_seed_same_episode_and_different_seeds_differ():
    def run(seed):
        world = World(WorldConfig(seed=seed))
        robot = SimRobot(world)
        robot.set_joint_velocities({"RShoulderPitch": -0.5, "HeadYaw": 0.3})
        robot.set_base_velocity(0.2, 0.0, 0.3)
        for _ in range(10):
            robot.advance()
        return world.data.qpos.copy(), world.episode

    a, ea = run(3)
    b, eb = run(3)
    _c, ec = run(4)
    np.testing.assert_array_equal(a, b)
    assert ea == eb
    assert ec.box_xyyaw != ea.box_xyyaw


def test_box_and_light_randomisation_within_ranges():
    cfg = WorldConfig()
    for seed in range(8):
        world = World(WorldConfig(seed=seed))
        gt = GroundTruth(world)
        x, _y, _ = world.episode.box_xyyaw
        table = world.model.body("table").pos
        assert cfg.box_x_range[0] <= x - table[0] <= cfg.box_x_range[1]
        assert cfg.light_range[0] <= world.light_factor <= cfg.light_range[1]
        # standing on the table, upright
        assert gt.box_height_above_table() == pytest.approx(0.0, abs=2e-4)
        np.testing.assert_allclose(gt.wMo[:3, 2], [0, 0, 1], atol=1e-9)


def test_absolute_start_pose_ranges_and_bad_placement_rejected():
    from core.errors import ConfigError

    cfg = WorldConfig(robot_placement="absolute")
    for seed in range(6):
        world = World(WorldConfig(seed=seed, person="absent", robot_placement="absolute"))
        x, y, yaw = world.episode.robot_xyyaw
        assert cfg.robot_x_range[0] <= x <= cfg.robot_x_range[1]
        assert cfg.robot_y_range[0] <= y <= cfg.robot_y_range[1]
        assert cfg.robot_yaw_range[0] <= yaw <= cfg.robot_yaw_range[1]
        np.testing.assert_allclose(world.data.qpos[:3], [x, y, yaw], atol=1e-12)
        world.close()
    with pytest.raises(ConfigError, match="robot_placement"):
        WorldConfig(robot_placement="nearby")
    with pytest.raises(ConfigError, match="robot_distance_range"):
        WorldConfig(robot_distance_range=(0.0, 0.5))
