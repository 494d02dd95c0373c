"""Scripted person paths (continuous, at the set speed, pausing, seeded) and the pedestrian
who walks them and gives way to the robot."""

import math

import numpy as np
import pytest

from core.errors import ConfigError
from sim.person import SCENARIOS, Pedestrian, PersonPath, YieldConfig, scripted_path
from sim.world import World, WorldConfig


def test_walks_at_speed_and_pauses():
    path = PersonPath(((0.0, 0.0, 0.0), (2.0, 0.0, 1.5), (2.0, 1.0, 0.0)), speed=0.5)
    assert path.duration == pytest.approx(4.0 + 1.5 + 2.0)
    np.testing.assert_allclose(path.position(2.0), [1.0, 0.0])
    assert path.speed_at(2.0) == pytest.approx(0.5, rel=1e-6)
    assert path.speed_at(4.7) == pytest.approx(0.0, abs=1e-9)  # pausing
    np.testing.assert_allclose(path.position(100.0), [2.0, 1.0])
    assert path.yaw(1.0) == pytest.approx(0.0)
    # the heading turns towards +y at <= 2 rad/s after the pause
    assert path.yaw(5.5 + 0.25) == pytest.approx(0.5, abs=1e-9)
    assert path.yaw(7.0) == pytest.approx(np.pi / 2, abs=1e-9)


@pytest.mark.parametrize("kind", SCENARIOS)
def test_scenarios_are_seeded_and_continuous(kind):
    a = scripted_path(kind, np.random.default_rng(4))
    b = scripted_path(kind, np.random.default_rng(4))
    assert a == b
    ts = np.arange(0.0, a.duration + 2.0, 0.01)
    pts = np.array([a.position(t) for t in ts])
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert steps.max() <= a.speed * 0.01 + 1e-9


def test_bad_paths_are_rejected():
    with pytest.raises(ConfigError):
        PersonPath(())
    with pytest.raises(ConfigError):
        PersonPath(((0.0, 0.0, -1.0),))
    with pytest.raises(ConfigError):
        WorldConfig(person="dancing")


def test_world_moves_the_person_mocap():
    world = World(WorldConfig(seed=1, person="straight"))
    p0 = world.data.mocap_pos[world.person_mocap].copy()
    for _ in range(20):
        world.step_control()
    p1 = world.data.mocap_pos[world.person_mocap]
    np.testing.assert_allclose(
        p1[:2], world.person_path.position(world.time - world.config.physics_dt), atol=1e-9
    )
    assert np.linalg.norm(p1 - p0) > 0.0 or world.person_path.waypoints[0][2] > 1.0

    np.testing.assert_allclose(p1[:2], world.person_pose()[:2], atol=1e-12)


DT = 0.002  # [s] physics step


def _walk(walker: Pedestrian, robot_xy, t_end: float) -> np.ndarray:
    """Advance ``walker`` to ``t_end`` [s] past a robot standing at ``robot_xy``; (N, 2)."""
    ts = np.arange(DT, t_end, DT)
    return np.array([walker.advance(t, robot_xy)[:2] for t in ts])


def test_blind_walker_and_walker_with_a_clear_way_follow_the_path():
    path = PersonPath(((0.0, 0.0, 0.0), (4.0, 0.0, 0.0)), speed=1.0)
    ts = np.arange(DT, 6.0, DT)
    want = np.array([path.position(t) for t in ts])
    blind = _walk(Pedestrian(path, YieldConfig(enabled=False)), np.array([2.0, 0.0]), 6.0)
    np.testing.assert_allclose(blind, want, atol=1e-12)  # walks through the robot
    clear = _walk(Pedestrian(path), np.array([2.0, 1.5]), 6.0)  # 1.5 m beside the line
    np.testing.assert_allclose(clear, want, atol=1e-12)
    behind = _walk(Pedestrian(path), np.array([-1.0, 0.0]), 6.0)
    np.testing.assert_allclose(behind, want, atol=1e-12)


@pytest.mark.parametrize("lateral", [0.0, 0.3, -0.3])
def test_walker_gives_way_to_a_robot_on_the_path_and_rejoins_it(lateral):
    cfg = YieldConfig()
    path = PersonPath(((0.0, 0.0, 0.0), (5.0, 0.0, 0.0)), speed=1.0)
    robot = np.array([2.5, lateral])
    walker = Pedestrian(path, cfg)
    pts = _walk(walker, robot, 15.0)
    d = np.linalg.norm(pts - robot, axis=1)
    assert d.min() >= cfg.stop_m - 0.01, d.min()  # never walks into the robot
    # steps away from the robot's side (to the right when it is dead ahead)
    side = pts[np.argmin(np.abs(pts[:, 0] - robot[0])), 1]
    assert side * (1.0 if lateral < 0.0 else -1.0) > 0.4, side
    np.testing.assert_allclose(pts[-1], [5.0, 0.0], atol=1e-6)  # back on the path, arrived
    speeds = np.linalg.norm(np.diff(pts, axis=0), axis=1) / DT
    assert speeds.max() <= math.hypot(1.0, cfg.sidestep_mps) + 1e-6


def test_standing_person_does_not_move_for_the_robot_and_walker_is_deterministic():
    path = PersonPath(((0.0, 0.0, 3.0), (3.0, 0.0, 0.0)), speed=0.8)
    pts = _walk(Pedestrian(path), np.array([0.5, 0.0]), 3.0)  # robot 0.5 m ahead
    np.testing.assert_allclose(pts, 0.0, atol=1e-12)  # pausing at the start: stays
    again = _walk(Pedestrian(path), np.array([0.5, 0.0]), 3.0)
    np.testing.assert_array_equal(pts, again)
    with pytest.raises(ConfigError):
        YieldConfig(stop_m=1.5, slow_m=1.0)


def test_world_person_gives_way_by_default_and_walks_blind_on_request():
    assert WorldConfig().person_yield.enabled
    world = World(WorldConfig(seed=3, person="straight", person_yield=YieldConfig(enabled=False)))
    try:
        for _ in range(10):
            world.step_control()
        t = world.time - world.config.physics_dt
        np.testing.assert_allclose(world.person_pose()[:2], world.person_path.position(t))
    finally:
        world.close()


def test_standing_person_turns_to_face_a_robot_that_comes_near():
    path = PersonPath(((0.0, 0.0, 0.0),), initial_yaw=0.0, turn_rate=2.0)  # faces +x
    robot = np.array([0.0, 1.5])  # beside them (+y), within face_m
    walker = Pedestrian(path)
    yaws = [walker.advance(t, robot)[2] for t in np.arange(DT, 2.0, DT)]
    assert yaws[-1] == pytest.approx(math.pi / 2, abs=1e-9)  # facing the robot
    assert np.max(np.abs(np.diff(yaws))) <= 2.0 * DT + 1e-12  # at the path's turn rate
    np.testing.assert_allclose(walker.pose()[:2], [0.0, 0.0], atol=1e-12)  # without moving
    far = Pedestrian(path)
    assert far.advance(1.0, np.array([0.0, 2.5]))[2] == pytest.approx(0.0)  # beyond face_m
    blind = Pedestrian(path, YieldConfig(enabled=False))
    assert blind.advance(1.0, robot)[2] == pytest.approx(0.0)
