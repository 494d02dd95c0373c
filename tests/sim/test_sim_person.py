"""Scripted person paths: continuous, at the set speed, pausing, seeded."""

import numpy as np
import pytest

from pepper_task.errors import ConfigError
from sim.person import SCENARIOS, PersonPath, scripted_path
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
