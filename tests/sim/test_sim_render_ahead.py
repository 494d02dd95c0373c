"""Render ahead (sim/render_ahead.py): the worker's frames are the world's own, bit for bit;
only cameras being read are rendered ahead; a failing worker falls back; close stops it."""

import threading

import numpy as np
import pytest

import sim.render_ahead as ra
from sim.render_ahead import HOT_WINDOW
from sim.robot import SimRobot
from sim.world import World, WorldConfig

CAMERAS = ("CameraBottom", "CameraTop", "CameraDepth")


def _world(render_ahead: bool) -> World:
    return World(WorldConfig(seed=3, render_ahead=render_ahead))


def _read_all(world: World, robot: SimRobot, periods: int, light_at: int) -> list:
    """Step ``periods`` control periods, turning the head and changing the light at period
    ``light_at``; every camera's newest frame read each period: [(name, seq, image)]."""
    frames = []
    for k in range(periods):
        robot.set_joint_velocities({"HeadYaw": 0.6, "HeadPitch": -0.2})
        if k == light_at:
            world.set_light(1.4)  # frames exposed before it are read after it
        robot.advance()
        for name in CAMERAS:
            got = world.available(name)
            if got is not None:
                _, seq, image = got
                frames.append((name, seq, image()))
    return frames


@pytest.fixture
def submitted(monkeypatch) -> list:
    """The (camera, stamp) of every job handed to a render-ahead worker."""
    jobs: list = []
    submit = ra.RenderAhead.submit

    def counting(self, job):
        jobs.append((job.camera, job.stamp))
        return submit(self, job)

    monkeypatch.setattr(ra.RenderAhead, "submit", counting)
    return jobs


def test_frames_rendered_ahead_are_the_frames_rendered_on_read(submitted):
    worlds = [_world(True), _world(False)]
    try:
        runs = [_read_all(w, SimRobot(w), 30, light_at=12) for w in worlds]
    finally:
        for w in worlds:
            w.close()
    ahead, in_place = runs
    assert [(n, s) for n, s, _ in ahead] == [(n, s) for n, s, _ in in_place]
    for (name, seq, a), (_, _, b) in zip(ahead, in_place):
        assert a.dtype == b.dtype and np.array_equal(a, b), (name, seq)
    # the frames move (head turning, light change): equal frames were not all one image
    bottoms = [img for n, _, img in ahead if n == "CameraBottom"]
    assert len(bottoms) >= 20
    assert np.abs(bottoms[0].astype(int) - bottoms[-1].astype(int)).mean() > 5.0
    # all three cameras were read every period: after each one's first read, its exposures
    # went to the worker
    for name in CAMERAS:
        n_read = len({s for n, s, _ in ahead if n == name})
        n_ahead = sum(1 for camera, _ in submitted if camera == name)
        assert n_read >= 8 and n_ahead >= n_read - 2, name


def test_only_cameras_being_read_are_rendered_ahead(submitted):
    world = _world(True)
    try:
        robot = SimRobot(world)
        for _ in range(10):
            robot.advance()
        assert world._ahead is None and not submitted  # nothing read: nothing rendered
        bottom = world.streams["CameraBottom"]
        assert all(s.ahead is None and s.image is None for s in bottom.snapshots)
        _, seq, image = world.available("CameraBottom")
        image()
        t_read = world.time
        robot.advance()
        robot.advance()
        # the exposures after the read went to the worker, of that camera only
        newer = [s for s in bottom.snapshots if s.stamp > t_read]
        assert newer and all(s.ahead is not None for s in newer)
        for name in ("CameraTop", "CameraDepth"):
            assert all(s.ahead is None for s in world.streams[name].snapshots)
        # no read for a while: the camera cools down after HOT_WINDOW exposures
        for _ in range(10):
            robot.advance()
        period = bottom.period
        seqs = [round(t / period) for name, t in submitted]
        assert {name for name, _ in submitted} == {"CameraBottom"}
        assert seqs == list(range(seqs[0], seq + HOT_WINDOW + 1)) and seqs[0] > seq
        assert max(s.seq for s in bottom.snapshots) > seq + HOT_WINDOW + 2
        assert all(s.ahead is None and s.image is None for s in bottom.snapshots)
    finally:
        world.close()


def test_a_failing_worker_falls_back_to_rendering_in_place():
    def broken(model, data, renderer, job):
        raise RuntimeError("no GL on this thread")

    world, reference = _world(True), _world(False)
    try:
        world._ahead = ra.RenderAhead(world.model, broken, lambda m: None)
        robots = SimRobot(world), SimRobot(reference)
        got = [_read_all(w, r, 8, light_at=-1) for w, r in zip((world, reference), robots)]
        assert world._ahead.failed is not None
        assert world._ahead.submit(None) is None  # off after the first failure
        assert len(got[0]) == len(got[1]) > 10
        for (_, _, a), (_, _, b) in zip(*got):
            assert np.array_equal(a, b)
    finally:
        world.close()
        reference.close()


def _worker_threads() -> set[threading.Thread]:
    return {t for t in threading.enumerate() if t.name.startswith("render-ahead")}


def test_close_stops_the_worker():
    before = _worker_threads()  # other tests' worlds in this process may keep theirs
    world = _world(True)
    robot = SimRobot(world)
    _read_all(world, robot, 4, light_at=-1)
    mine = _worker_threads() - before
    assert len(mine) == 1
    world.close()
    assert not any(t.is_alive() for t in mine)
    world.close()  # idempotent


@pytest.mark.parametrize(
    ("render_ahead", "env", "on"),
    [(True, None, True), (False, None, False), (True, "0", False), (True, "1", True)],
)
def test_render_ahead_is_a_world_option_the_environment_can_turn_off(
    monkeypatch, render_ahead, env, on
):
    if env is None:
        monkeypatch.delenv(ra.RENDER_AHEAD_VAR, raising=False)
    else:
        monkeypatch.setenv(ra.RENDER_AHEAD_VAR, env)
    world = _world(render_ahead)
    try:
        _read_all(world, SimRobot(world), 4, light_at=-1)
        assert (world._ahead is not None) == on
    finally:
        world.close()
