"""Cameras: thesis intrinsics reproduced by rendering, depth along z, frame rate and latency."""

import dataclasses

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.frames import inv
from sim.ground_truth import GroundTruth
from sim.robot import SimRobot
from sim.world import World, WorldConfig

# points in the bottom camera's optical frame at the robot's nominal start (m)
POINTS_C = np.array([[0.0, 0.0, 0.6], [0.12, -0.06, 0.5], [-0.15, 0.1, 0.7], [0.2, 0.14, 0.55]])
COLOURS = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1)]  # marker 0 is red


def _world_with_markers():
    base = World(WorldConfig(seed=0, randomize=False, person="absent"))
    wMc = GroundTruth(base).wMc
    base.close()
    pts_w = (wMc @ np.c_[POINTS_C, np.ones(len(POINTS_C))].T).T[:, :3]

    def hook(spec):
        for p, rgb in zip(pts_w, COLOURS):
            g = spec.worldbody.add_geom()
            g.type = 2  # sphere
            g.size = [0.003, 0, 0]
            g.pos = p
            g.rgba = [*rgb, 1]
            g.contype = 0
            g.conaffinity = 0

    return World(WorldConfig(seed=0, randomize=False, person="absent"), spec_hook=hook)


def test_projection_with_thesis_intrinsics_matches_rendering():
    world = _world_with_markers()
    robot = SimRobot(world)
    robot.advance()
    robot.advance()
    frame = robot.camera_frame()
    assert frame is not None and frame.intrinsics == CameraIntrinsics()
    cMw = inv(GroundTruth(world).wMc)
    markers = [
        i
        for i in range(world.model.ngeom)
        if any(np.allclose(world.model.geom_rgba[i], [*c, 1]) for c in COLOURS)
    ]
    assert len(markers) == len(POINTS_C)
    rgba = world.model.geom_rgba.copy()
    for geom in markers:
        world.model.geom_rgba[markers, 3] = 0.0
        world.model.geom_rgba[geom, 3] = 1.0
        shown = world.render_now("CameraBottom").astype(int)
        world.model.geom_rgba[geom, 3] = 0.0
        hidden = world.render_now("CameraBottom").astype(int)
        vs, us = np.nonzero(np.abs(shown - hidden).sum(axis=2) > 60)
        assert len(us) >= 4
        p_c = (cMw @ np.r_[world.data.geom_xpos[geom], 1.0])[:3]
        uv = frame.intrinsics.project(p_c)[0]
        np.testing.assert_allclose([us.mean(), vs.mean()], uv, atol=1.0)
    world.model.geom_rgba[:] = rgba
    # the delivered frame is the same camera: the first marker is drawn where projected too
    img = frame.image.astype(int)
    p_c = (cMw @ np.r_[world.data.geom_xpos[markers[0]], 1.0])[:3]
    u, v = np.round(frame.intrinsics.project(p_c)[0]).astype(int)
    assert img[v, u, 0] > 150 and img[v, u, 1] < 100 and img[v, u, 2] < 100


def _marker_pixels(world) -> tuple[np.ndarray, np.ndarray]:
    """(4, 2) rendered centre [px] of each marker sphere, and (4, 3) its position in the
    bottom camera's optical frame [m]."""
    cMw = inv(GroundTruth(world).wMc)
    markers = [
        i
        for i in range(world.model.ngeom)
        if any(np.allclose(world.model.geom_rgba[i], [*c, 1]) for c in COLOURS)
    ]
    rgba = world.model.geom_rgba.copy()
    centres, points = [], []
    for geom in markers:
        world.model.geom_rgba[markers, 3] = 0.0
        world.model.geom_rgba[geom, 3] = 1.0
        shown = world.render_now("CameraBottom").astype(int)
        world.model.geom_rgba[geom, 3] = 0.0
        hidden = world.render_now("CameraBottom").astype(int)
        vs, us = np.nonzero(np.abs(shown - hidden).sum(axis=2) > 60)
        centres.append([us.mean(), vs.mean()])
        points.append((cMw @ np.r_[world.data.geom_xpos[geom], 1.0])[:3])
    world.model.geom_rgba[:] = rgba
    return np.array(centres), np.array(points)


def test_the_rendering_camera_has_the_true_intrinsics_not_the_nominal():
    """Issue #14: the world renders with the calibration error's true intrinsics (focal
    +2 %, principal point (+3, -4) px) while the robot reports the nominal ones; the
    rendered markers sit where the true intrinsics project them (within 1 px) and away from
    the nominal projection by the configured error: 3-7 px here."""
    from servo.kinematics import CalibrationError
    from sim.camera_intrinsics import apply_calibration, rendered_intrinsics
    from sim.world import INTRINSICS

    world = _world_with_markers()
    nominal = INTRINSICS["CameraBottom"]
    np.testing.assert_allclose(  # the MJCF's camera is the nominal one
        np.array(dataclasses.astuple(rendered_intrinsics(world, "CameraBottom"))),
        np.array(dataclasses.astuple(nominal)),
        atol=1e-4,
    )
    cal = CalibrationError(intrinsics={"CameraBottom": (0.02, 3.0, -4.0)})
    apply_calibration(world, cal, INTRINSICS)
    true = cal.true_intrinsics("CameraBottom", nominal)
    np.testing.assert_allclose(
        [true.px, true.py, true.u0, true.v0],
        [nominal.px * 1.02, nominal.py * 1.02, nominal.u0 + 3.0, nominal.v0 - 4.0],
    )
    assert SimRobot(world).camera_intrinsics("CameraBottom") == nominal  # what the robot says
    uv, p_c = _marker_pixels(world)
    np.testing.assert_allclose(uv, true.project(p_c), atol=1.0)
    expected = true.project(p_c) - nominal.project(p_c)  # the configured error [px]
    assert np.all(np.linalg.norm(expected, axis=1) > 3.0)
    np.testing.assert_allclose(uv - nominal.project(p_c), expected, atol=1.0)


def test_sampled_intrinsics_errors_scale_with_the_calibration_scale():
    """CalibrationError.sample: focal 1.5 %, principal point 3 px (1.5 px at 160x120), std,
    times the scale; drawn after the joint, link and mount errors, which stay as before."""
    from servo.kinematics import CalibrationError

    draws = [CalibrationError.sample(np.random.default_rng([s, 11]), 1.0) for s in range(300)]
    df = np.array([c.intrinsics["CameraBottom"][0] for c in draws])
    pp = np.array([c.intrinsics["CameraBottom"][1:] for c in draws])
    pp_depth = np.array([c.intrinsics["CameraDepth"][1:] for c in draws])
    np.testing.assert_allclose(np.std(df), 0.015, rtol=0.15)
    np.testing.assert_allclose(np.std(pp), 3.0, rtol=0.15)
    np.testing.assert_allclose(np.std(pp_depth), 1.5, rtol=0.15)
    big = CalibrationError.sample(np.random.default_rng([0, 11]), 1.5)
    np.testing.assert_allclose(
        big.intrinsics["CameraTop"], 1.5 * np.array(draws[0].intrinsics["CameraTop"])
    )
    old = np.random.default_rng([0, 11])  # the draws before issue #14, in their order
    np.testing.assert_allclose(
        draws[0].joint_offsets["KneePitch"], old.normal(0.0, np.radians(1.0))
    )


def test_depth_is_metric_along_the_optical_axis():
    world = World(
        WorldConfig(seed=0, randomize=False, person="absent", initial_joints={"HeadPitch": 0.5})
    )
    robot = SimRobot(world)
    for _ in range(4):
        robot.advance()
    frame = robot.depth_frame()
    assert frame is not None and frame.depth.dtype == np.float32
    gt = GroundTruth(world)
    wMc = gt.wM("c_depth")
    K = frame.intrinsics
    v, u = np.mgrid[0 : K.height : 7, 0 : K.width : 7]
    z = frame.depth[v, u]
    valid = z > 0
    xy = K.to_normalized(np.c_[u[valid], v[valid]])
    p_c = np.c_[xy * z[valid][:, None], z[valid]]
    p_w = (wMc @ np.c_[p_c, np.ones(len(p_c))].T).T[:, :3]
    # pixels hitting the floor land on z = 0, pixels hitting the table top on z = 0.70
    on_plane = np.minimum(np.abs(p_w[:, 2]), np.abs(p_w[:, 2] - 0.70))
    assert valid.mean() > 0.5
    assert np.median(on_plane) < 0.005
    assert np.mean(on_plane < 0.02) > 0.9


def test_frame_rate_latency_and_lazy_frames():
    cfg = WorldConfig(seed=0, person="absent")
    world = World(cfg)
    robot = SimRobot(world)
    fps, lat = cfg.bottom_camera.fps, cfg.bottom_camera.latency
    assert robot.camera_frame() is None  # nothing has arrived at t = 0
    seqs = []
    for _ in range(20):
        robot.advance()
        f = robot.camera_frame()
        assert f is not None
        assert f.stamp + lat <= robot.time + 1e-9
        assert robot.time - (f.stamp + lat) < 1.0 / fps + 1e-9  # it is the newest one
        assert f.seq == pytest.approx(f.stamp * fps)
        seqs.append(f.seq)
    assert seqs == sorted(seqs) and seqs[-1] == int(np.floor((robot.time - lat) * fps + 1e-9))


def test_a_sent_frame_renders_on_load_with_the_light_of_its_exposure(monkeypatch):
    """``sent_frame`` renders nothing until loaded, then once; a frame loaded after a light
    change still shows the light it was exposed under, the next exposure the new one."""
    world = World(WorldConfig(seed=0, randomize=False, person="absent"))
    robot = SimRobot(world)
    renders = []
    draw = World._render_scene

    def counted(self, stream, snap):
        renders.append(snap.seq)
        return draw(self, stream, snap)

    monkeypatch.setattr(World, "_render_scene", counted)
    for _ in range(3):
        robot.advance()
    sent = robot.sent_frame("CameraBottom")
    assert sent is not None and sent.stamp + world.config.bottom_camera.latency <= world.time
    bright = float(world.render_now("CameraBottom").mean())
    t_change = world.time
    world.set_light(0.5 * world.light_factor)
    assert renders == []  # not rendered yet
    frame = sent.load()
    assert sent.load() is frame and renders == [sent.seq]  # rendered once
    assert frame.seq == sent.seq and frame.stamp == sent.stamp
    assert abs(float(frame.image.mean()) - bright) < 0.01 * bright
    later = None
    while later is None or later.stamp < t_change:
        robot.advance()
        later = robot.sent_frame("CameraBottom")
    assert float(later.load().image.mean()) < 0.8 * bright
    assert world.light_factor == pytest.approx(0.5)  # the old light was only borrowed
    depth = robot.sent_frame("CameraDepth")
    assert depth is not None and depth.load().depth.shape == (120, 160)
    with pytest.raises(ConfigError, match="unknown camera"):
        robot.sent_frame("CameraSide")


def test_culled_frames_equal_full_ones_pixel_for_pixel(monkeypatch):
    """Out-of-view geoms and a sky the floor hides are not drawn (sim.world
    _cull_out_of_view); over 24 seeded random postures, base poses and head pitches, every
    frame of the three robot cameras equals the full render bit for bit, while most of the
    ~60 geoms are culled and the sky is skipped in most bottom-camera frames."""
    import mujoco

    import sim.world as sw

    world = World(WorldConfig(seed=3, person="static"))
    robot = SimRobot(world)
    rng = np.random.default_rng(1)
    names = robot.joint_names()
    lo, hi, _ = robot.joint_limits(names)
    cull = sw._cull_out_of_view

    def full(scene, model, data, floor, aspect):
        scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 1

    culled, sky_skipped, frames = [], 0, 0
    for trial in range(24):
        q = dict(zip(names, rng.uniform(lo, hi)))
        q["HeadPitch"] = rng.uniform(-0.7, 0.64) if trial % 3 == 0 else rng.uniform(0.0, 0.5)
        base = {"base_x": rng.uniform(-0.5, 0.7), "base_y": rng.uniform(-0.5, 0.5)}
        robot.teleport(q | base | {"base_yaw": rng.uniform(-3.0, 3.0)})
        world.step_control()
        for name, stream in world.streams.items():
            snap = stream.snapshots[-1]
            monkeypatch.setattr(sw, "_cull_out_of_view", full)
            world._render_snapshot(stream, snap)  # the floor is placed from the last camera
            want = world._render_snapshot(stream, snap)
            monkeypatch.setattr(sw, "_cull_out_of_view", cull)
            got = world._render_snapshot(stream, snap)
            np.testing.assert_array_equal(got, want, err_msg=f"{name}, posture {trial}")
            intr = sw.INTRINSICS[name]
            scene = world._renderer.scene((intr.width, intr.height, stream.depth))
            culled.append(
                sum(g.type == mujoco.mjtGeom.mjGEOM_NONE for g in scene.geoms[: scene.ngeom])
            )
            if name == "CameraBottom":
                frames += 1
                sky_skipped += not scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX]
    assert np.mean(culled) > 30  # of ~60 geoms
    assert sky_skipped > frames / 2


def test_the_sky_is_drawn_where_the_view_reaches_past_the_floor_edge(monkeypatch):
    """The floor is finite (sim/assets/scene.xml: 40 x 40 m): with the robot near its edge,
    looking out, the bottom camera's upper corner rays land beyond it, so the sky is drawn
    (and the frame equals the full render); looking back in, they land on it and the sky is
    skipped, the frame again equal to the full render."""
    import mujoco

    import sim.world as sw

    world = World(WorldConfig(seed=3, person="static"))
    robot = SimRobot(world)
    half = float(world.model.geom_size[world.model.geom("floor").id, 0])
    cull = sw._cull_out_of_view

    def full(scene, model, data, floor, aspect):
        scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 1

    skipped = {}
    for label, yaw in (("yaw 0", 0.0), ("yaw pi", np.pi)):
        robot.teleport({"base_x": half - 1.0, "base_y": 0.0, "base_yaw": yaw, "HeadPitch": 0.3})
        for _ in range(3):  # a frame exposed in this pose (15 fps, 0.05 s a period)
            world.step_control()
        stream = world.streams["CameraBottom"]
        snap = stream.snapshots[-1]
        monkeypatch.setattr(sw, "_cull_out_of_view", full)
        world._render_snapshot(stream, snap)
        want = world._render_snapshot(stream, snap)
        monkeypatch.setattr(sw, "_cull_out_of_view", cull)
        got = world._render_snapshot(stream, snap)
        np.testing.assert_array_equal(got, want, err_msg=label)
        scene = world._renderer.scene((320, 240, False))
        cam = world.model.camera("CameraBottom").id
        pos, fwd = world.data.cam_xpos[cam], -world.data.cam_xmat[cam].reshape(3, 3)[:, 2]
        outwards = "out" if fwd[0] * np.sign(pos[0]) > 0 else "in"
        skipped[outwards] = not scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX]
        assert abs(pos[0]) > half - 3.0
    assert skipped == {"out": False, "in": True}
