"""Pepper's safety sensors in the MuJoCo world: sonars (rangefinders) and bumpers (touch)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.robot import SONAR_RANGE_M, SimRobot
from sim.world import World, WorldConfig

FRONT = (0.0699, 0.322858)  # URDF: sonar x in the base frame [m], upward pitch [rad]
BACK = (-0.0718, 0.209438)


def _walls(*faces: tuple[float, float]):
    """A spec hook adding walls normal to x: (x of the face [m], +1 facing +x / -1 facing -x)."""

    def hook(spec):
        for x, facing in faces:
            g = spec.worldbody.add_geom()
            g.type = 6  # box
            g.size = [0.05, 1.5, 1.0]
            g.pos = [x - facing * 0.05, 0.0, 1.0]
            g.rgba = [0.5, 0.5, 0.5, 1]

    return hook


def _robot_at(world: World, x: float) -> SimRobot:
    robot = SimRobot(world)
    robot.teleport({"base_x": x, "base_y": 0.0, "base_yaw": 0.0})
    robot.advance()
    return robot


def test_sonars_measure_a_wall_along_their_tilted_rays() -> None:
    """Walls 0.93 m ahead of the front sonar and 0.93 m behind the back one: the readings
    are the distance along each sonar's pitched centre ray, dx / cos p, to 1 mm."""
    world = World(
        WorldConfig(seed=0, randomize=False, person="absent"),
        spec_hook=_walls((-1.0, -1.0), (-3.0, 1.0)),
    )
    try:
        robot = _robot_at(world, -2.0)
        r = robot.sonar_ranges()
        front = (-1.0 - (-2.0 + FRONT[0])) / math.cos(FRONT[1])  # 0.981 m
        back = ((-2.0 + BACK[0]) - (-3.0)) / math.cos(BACK[1])  # 0.949 m
        np.testing.assert_allclose([r["front"], r["back"]], [front, back], atol=1e-3)
        # a wall 0.2 m from the front sonar is inside the 0.3 m blind zone: it reads 0.3
        robot.teleport({"base_x": -1.0 - FRONT[0] - 0.2})
        robot.advance()
        assert robot.sonar_ranges()["front"] == SONAR_RANGE_M[0]
        assert robot.bumpers() == {"front_left": False, "front_right": False, "back": False}
    finally:
        world.close()


def test_sonar_without_an_echo_reads_its_range_and_sees_a_person() -> None:
    """No wall: 5.0 m (Pepper's 'nothing'); a person (a mocap body without contacts) 1.0 m
    ahead is seen at a leg by the 8 deg rays (the centre ray passes between her legs): 0.93 m
    from the sonar, less the leg's near side, along the tilted ray."""
    from sim.person import PersonPath

    world = World(WorldConfig(seed=0, randomize=False, person="absent"))
    try:
        robot = _robot_at(world, -2.0)
        assert robot.sonar_ranges() == {"front": 5.0, "back": 5.0}
        world.use_person_path(PersonPath(((-1.0, 0.0, math.pi),)))
        robot.advance()
        r = robot.sonar_ranges()["front"]
        assert 0.85 < r < 0.98 and robot.sonar_ranges()["back"] == 5.0
    finally:
        world.close()


@pytest.mark.parametrize(
    ("vx", "pressed"), [(0.3, ("front_left", "front_right")), (-0.3, ("back",))]
)
def test_bumpers_press_when_the_base_drives_into_a_wall(vx: float, pressed: tuple) -> None:
    world = World(
        WorldConfig(seed=0, randomize=False, person="absent"),
        spec_hook=_walls((-1.5, -1.0), (-2.5, 1.0)),
    )
    try:
        robot = _robot_at(world, -2.0)
        assert not any(robot.bumpers().values())
        robot.set_base_velocity(vx, 0.0, 0.0)
        seen: set[str] = set()
        for _ in range(60):  # 3 s: the hull reaches the wall 0.28 m away in ~1.2 s
            robot.advance()
            seen |= {k for k, v in robot.bumpers().items() if v}
        assert seen == set(pressed)
    finally:
        world.close()


def test_sensors_read_on_demand_equal_those_computed_in_every_step() -> None:
    """The world computes its sensors when read (``World.sensor_data``), not in every
    ``mj_step``: driving into a wall, every control period's readings equal to the bit
    those of a twin world whose steps compute them (MuJoCo's default), bumper forces and
    sonar echoes included."""
    hook = _walls((-1.5, -1.0), (-2.5, 1.0))
    worlds = [World(WorldConfig(seed=0, randomize=False, person="absent"), spec_hook=hook)]
    worlds.append(World(WorldConfig(seed=0, randomize=False, person="absent"), spec_hook=hook))
    lazy, eager = worlds
    eager.model.opt.disableflags = 0  # mj_step computes the sensors, as by default
    try:
        robots = [_robot_at(w, -2.0) for w in worlds]
        for r in robots:
            r.set_base_velocity(0.3, 0.0, 0.0)
        readings = []
        for _ in range(40):
            for r in robots:
                r.advance()
            got = lazy.sensor_data().copy()
            np.testing.assert_array_equal(got, eager.data.sensordata)
            readings.append(got)
        readings = np.array(readings)
        touch = lazy.model.sensor_type == int(mujoco.mjtSensor.mjSENS_TOUCH)
        assert readings[:, touch].max() > 1.0  # the bumpers pressed (N)
        assert np.ptp(readings[:, ~touch], axis=0).max() > 0.1  # the sonar echoes moved (m)
    finally:
        for w in worlds:
            w.close()
