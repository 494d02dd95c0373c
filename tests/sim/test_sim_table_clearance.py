"""The robot fits at the table: standing where it grasps (``cMo == cdMo``) for every seeded box
placement, and at every seeded start pose, no robot geom touches the table (issue #2)."""

import math

import mujoco
import numpy as np

from core.frames import inv
from servo.config import ServoConfig
from servo.motion_config import DEFAULT_HEAD_POSTURE, DEFAULT_RAISE_POSTURE, GRASP_ARM_POSTURE
from sim.ground_truth import GroundTruth
from sim.world import World, WorldConfig

CLEARANCE = 0.02  # [m] required gap between any robot collision geom and the table
GOAL_SEEDS = range(60)


def _robot_and_table_geoms(m: mujoco.MjModel) -> tuple[list[int], list[int]]:
    table = m.body("table").id
    robot = [g for g in range(m.ngeom) if m.geom_contype[g] == 2]  # pepper.xml collision class
    return robot, [g for g in range(m.ngeom) if m.geom_bodyid[g] == table]


def table_clearance(world: World) -> float:
    """Smallest distance [m] between a robot collision geom and a table geom (kinematics only)."""
    m, d = world.model, world.data
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)  # not needed for the distances; keeps d consistent
    robot, table = _robot_and_table_geoms(m)
    fromto = np.zeros(6)
    return min(mujoco.mj_geomDistance(m, d, r, t, 0.5, fromto) for r in robot for t in table)


def goal_base_pose(world: World, truth: GroundTruth, cdMo: np.ndarray) -> tuple[float, ...]:
    """(x, y, yaw) of the base where the true ``cMo`` equals ``cdMo``."""
    wMb = truth.wMo @ inv(cdMo) @ inv(truth.relative("b", "c"))
    return float(wMb[0, 3]), float(wMb[1, 3]), math.atan2(wMb[1, 0], wMb[0, 0])


def clearances_at_grasp_placement(seed: int) -> dict[str, float]:
    """Table clearance [m] at the ``cdMo`` base placement, arm at home / raise / grasp."""
    cdMo = ServoConfig().base.cdMo_matrix
    world = World(
        WorldConfig(seed=seed, person="absent", initial_joints=dict(DEFAULT_HEAD_POSTURE))
    )
    truth = GroundTruth(world)
    try:
        x, y, yaw = goal_base_pose(world, truth, cdMo)
        for name, v in (("base_x", x), ("base_y", y), ("base_yaw", yaw)):
            world.set_joint(name, v)
        out = {"home": table_clearance(world)}
        for label, posture in (("raise", DEFAULT_RAISE_POSTURE), ("grasp", GRASP_ARM_POSTURE)):
            for name, v in posture:
                world.set_joint(name, v)
            out[label] = table_clearance(world)
        return out
    finally:
        world.close()


def test_no_table_contact_at_the_grasp_placement_for_every_seeded_box():
    worst = {
        k: min(clearances_at_grasp_placement(s)[k] for s in GOAL_SEEDS)
        for k in ("home", "raise", "grasp")
    }
    for label, gap in worst.items():
        assert gap > CLEARANCE, (label, gap)


def test_start_pose_is_clear_of_the_table_and_within_the_issue_8_ranges():
    cfg = WorldConfig()
    for seed in range(40):
        world = World(WorldConfig(seed=seed, person="absent"))
        try:
            bx, by, _ = world.episode.box_xyyaw
            rx, ry, ryaw = world.episode.robot_xyyaw
            dist = math.hypot(bx - rx, by - ry)
            assert cfg.robot_distance_range[0] - 1e-9 <= dist <= cfg.robot_distance_range[1] + 1e-9
            off = (math.atan2(by - ry, bx - rx) - ryaw + math.pi) % (2 * math.pi) - math.pi
            assert abs(off) <= math.radians(30.0) + 1e-9
            assert table_clearance(world) > CLEARANCE
        finally:
            world.close()
