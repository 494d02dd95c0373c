"""The third-person video camera (sim/video_camera.py): on the sim clock, never touching the
physics."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import ConfigError
from sim.video_camera import FollowCamera, FollowCameraConfig
from sim.world import World, WorldConfig


def test_rendering_leaves_the_physics_bit_for_bit_unchanged() -> None:
    plain, filmed = World(WorldConfig(seed=3)), World(WorldConfig(seed=3))
    camera = FollowCamera(filmed, FollowCameraConfig(width=160, height=120, period=0.1))
    frames = []
    for _ in range(10):  # 0.5 s in control periods of 0.05 s
        if camera.due():
            frames.append(camera.frame())
        plain.step_control()
        filmed.step_control()
    for name in ("qpos", "qvel", "ctrl", "mocap_pos", "mocap_quat", "act"):
        np.testing.assert_array_equal(getattr(plain.data, name), getattr(filmed.data, name))
    assert plain.time == filmed.time
    assert len(frames) == 5  # t = 0, 0.1, 0.2, 0.3, 0.4 s: every 0.1 s of SIM time
    assert frames[0].shape == (120, 160, 3) and frames[0].dtype == np.uint8
    assert float(frames[0].std()) > 10.0  # a scene, not a blank
    plain.close()
    filmed.close()


def test_heading_follows_the_robot_low_passed() -> None:
    world = World(WorldConfig(seed=0))
    camera = FollowCamera(world, FollowCameraConfig(width=64, height=48, heading_tau=1.0))
    camera.frame()
    yaw0 = camera._heading
    world.set_joint("base_yaw", yaw0 + 1.0)  # the base turns by 1 rad
    world.step_control()  # 0.05 s later: the view has swung 0.05 / 1.0 of the way
    camera.frame()
    np.testing.assert_allclose(camera._heading - yaw0, 0.05, rtol=1e-6)
    world.close()


@pytest.mark.parametrize(
    "bad", [{"width": 100}, {"height": 0}, {"period": 0.0}, {"distance": float("nan")}]
)
def test_bad_video_settings_are_one_clear_error(bad: dict) -> None:
    with pytest.raises(ConfigError, match="video"):
        FollowCameraConfig(**bad)


def test_a_shot_rendered_from_a_pickled_model_is_the_worlds_own_frame() -> None:
    """The mission video renders in a worker process from a copy of the model
    (pepper_task/video.py): its pixels must be the run's own, lights changed or not."""
    import pickle

    from sim.world import ShotRenderer

    world = World(WorldConfig(seed=2))
    camera = FollowCamera(world, FollowCameraConfig(width=160, height=120))
    copy = ShotRenderer(pickle.loads(pickle.dumps(world.model)))
    for light in (1.0, 0.4):
        world.set_light(light)
        for _ in range(4):
            world.step_control()
        shot = camera.shot()
        here = world.render_shot(shot)
        assert float(here.std()) > 10.0
        np.testing.assert_array_equal(copy.render(shot), here)
    dark, bright = copy.render(shot), None
    world.set_light(1.0)
    bright = copy.render(camera.shot())  # the shot carries the lights, not the copy's model
    assert float(bright.mean()) > float(dark.mean()) + 5.0
    copy.close()
    world.close()
