"""The realism models (sim/realism.py), each measured from the simulator with numbers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sim.realism import (
    ARM_PITCH_JOINTS,
    RealismProfile,
    RealisticRobot,
    apply_physical_effects,
    depth_sigma,
    rgb_noise,
)
from sim.robot import SimRobot
from sim.world import World, WorldConfig


def _custom(**values: object) -> RealismProfile:
    return dataclasses.replace(RealismProfile.ideal(), name="custom", **values)


@pytest.fixture
def world():
    w = World(WorldConfig(seed=0, person="absent"))
    yield w
    w.close()


def _two_frames(robot: RealisticRobot, name: str = "CameraBottom"):
    """Two consecutive frames of the static scene (robot at rest)."""
    frames = []
    while len(frames) < 2:
        robot.advance()
        f = robot.camera_frame(name)
        if f is not None and (not frames or f.seq != frames[-1].seq):
            frames.append(f)
    return frames


@pytest.mark.parametrize(("read", "shot"), [(3.0, 0.0), (2.0, 18.0)])
def test_rgb_noise_sigma_from_rendered_frames(world, read: float, shot: float) -> None:
    """sigma of the difference of two frames of a static scene / sqrt(2), in a grey band."""
    robot = RealisticRobot(SimRobot(world), _custom(read_noise_dn=read, shot_gain_e_per_dn=shot))
    a, b = _two_frames(robot)
    raw = world.latest("CameraBottom")[0].astype(float)  # the noise-free render
    band = (raw > 90) & (raw < 150)
    assert band.sum() > 2000
    diff = a.image.astype(float) - b.image.astype(float)
    measured = float(np.std(diff[band])) / math.sqrt(2.0)
    expected = math.sqrt(read**2 + (float(raw[band].mean()) / shot if shot else 0.0))
    np.testing.assert_allclose(measured, expected, rtol=0.10)


def test_depth_sigma_at_1_and_2_m_from_rendered_frames(world) -> None:
    """Residual of the noisy depth against the exact render, in bins at 1 m (the table) and
    2 m (a person standing 2.3 m ahead), normalised by sigma_z of each pixel's depth."""
    from sim.person import PersonPath

    world.use_person_path(PersonPath(((2.3, 0.0, 0.0),)))
    profile = _custom(depth_sigma_a_m=0.0012, depth_sigma_b_per_m=0.0019)
    robot = RealisticRobot(SimRobot(world), profile)
    residuals: dict[float, list[np.ndarray]] = {1.0: [], 2.0: []}
    seen = -1
    for _ in range(80):
        robot.advance()
        f = robot.depth_frame()
        if f is None or f.seq == seen:
            continue
        seen = f.seq
        z = world.latest("CameraDepth")[0]
        for zc in residuals:
            m = (z > zc - 0.1) & (z < zc + 0.1) & (f.depth > 0)
            residuals[zc].append((f.depth - z)[m] / depth_sigma(z[m], profile))
    for zc, parts in residuals.items():
        r = np.concatenate(parts)
        assert r.size > 500, (zc, r.size)
        np.testing.assert_allclose(np.std(r), 1.0, rtol=0.10)  # sigma_z(z) within 10 %
        assert abs(float(np.mean(r))) < 0.1  # unbiased
    assert depth_sigma(1.0, profile) == pytest.approx(0.0012 + 0.0019 * 0.36)  # 1.88 mm
    assert depth_sigma(2.0, profile) == pytest.approx(0.0012 + 0.0019 * 2.56)  # 6.06 mm


def test_depth_quantisation_holes_and_range(world) -> None:
    profile = RealismProfile.pepper()
    robot = RealisticRobot(SimRobot(world), dataclasses.replace(profile, drop_prob=0.0))
    f = None
    while f is None:
        robot.advance()
        f = robot.depth_frame()
    d = f.depth[f.depth > 0]
    assert d.min() >= 0.5 and d.max() <= 4.5
    fb, n = profile.depth_fb_px_m, profile.depth_subpixel
    levels = fb / d * n  # disparity in 1/8 px: integers
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-3)
    z = world.latest("CameraDepth")[0]
    jump = np.abs(np.diff(z, axis=1)) > profile.depth_edge_jump_m
    assert jump.any() and np.all(f.depth[:, 1:][jump] == 0)  # holes at the depth edges


def test_jitter_never_starves_a_slow_poller(world) -> None:
    """Polled every 0.2 s, the 10 Hz depth camera shows a new frame at every poll; each,
    put on the link with up to 20 ms of jitter, must still arrive by the next poll (the
    pending frame used to be replaced by the newer one: stage 6 then got 2 depth frames in
    31 s, issue #14). 20 polls: 19 new deliveries, each at most 0.2 s + 0.1 s latency +
    0.1 s frame period + 20 ms old."""
    robot = RealisticRobot(SimRobot(world), _custom(jitter_s=0.02))
    seqs, ages = [], []
    for _ in range(20):
        for _ in range(4):
            robot.advance()
        f = robot.depth_frame()
        if f is not None:
            seqs.append(f.seq)
            ages.append(robot.time - f.stamp)
    assert len(set(seqs)) >= 19 and seqs == sorted(seqs)
    assert max(ages) <= 0.2 + 0.1 + 0.1 + 0.02 + 1e-9


def test_first_poll_after_a_pause_is_fresh(world) -> None:
    """Not polled for 3 s (a leaf that did not run: the grasp retry's back-off), the next
    poll still gets a frame at most latency + frame period + jitter old (it used to get the
    one from before the pause: 'Box? hand: no new camera frame for 2.95 s', seed 102 at
    calibration scale 1.5)."""
    robot = RealisticRobot(SimRobot(world), _custom(jitter_s=0.02))
    first = None
    while first is None:
        robot.advance()
        first = robot.camera_frame()
    for _ in range(round(3.0 / robot.control_dt)):
        robot.advance()
    f = robot.camera_frame()
    assert f is not None and f.seq > first.seq + 40
    assert robot.time - f.stamp <= 0.05 + 1 / 15 + 0.02 + 1e-9


def test_frame_drops_lose_their_share_of_frames(world) -> None:
    """drop_prob = 0.3, polled every control period: ~70 % of the camera's frames arrive."""
    robot = RealisticRobot(SimRobot(world), _custom(drop_prob=0.3, jitter_s=0.02))
    inner_seqs, delivered = set(), set()
    for _ in range(round(20.0 / robot.control_dt)):
        robot.advance()
        raw = world.latest("CameraBottom")
        if raw is not None:
            inner_seqs.add(raw[2])
        f = robot.camera_frame()
        if f is not None:
            delivered.add(f.seq)
    np.testing.assert_allclose(len(delivered) / len(inner_seqs), 0.7, atol=0.07)  # 300 frames


def test_odometry_drift_over_a_2_m_drive(world) -> None:
    profile = _custom(
        odom_scale_sigma=0.02,
        odom_yaw_scale_sigma=0.02,
        odom_heading_drift_rad_per_m=math.radians(1.0),
    )
    inner = SimRobot(world)
    robot = RealisticRobot(inner, profile, seed=3)
    odo0, true0 = robot.base_odometry(), inner.base_odometry()
    robot.set_base_velocity(-0.4, 0.0, 0.0)  # backwards: the table is ahead
    for _ in range(round(5.0 / robot.control_dt)):
        robot.advance()
    robot.stop()
    for _ in range(20):
        robot.advance()
    true_d = float(np.hypot(*(inner.base_odometry() - true0)[:2]))
    odo_d = float(np.hypot(*(robot.base_odometry() - odo0)[:2]))
    assert true_d > 1.9
    np.testing.assert_allclose(odo_d, robot.odom_scale * true_d, rtol=2e-3)
    heading = float(robot.base_odometry()[2] - odo0[2]) - float(inner.base_odometry()[2] - true0[2])
    np.testing.assert_allclose(heading, robot.odom_drift * true_d, atol=2e-4)
    assert abs(odo_d - true_d) > 0.005 or abs(heading) > 0.005  # they part ways


def _travel_back(profile: RealismProfile, joint: str = "RElbowYaw") -> float:
    """+0.2 rad/s for 1 s, then -0.2 rad/s for 0.5 s: how far [rad] the joint came back."""
    world = World(WorldConfig(seed=0, person="absent"))
    try:
        inner = SimRobot(world)
        robot = RealisticRobot(inner, profile)
        robot.set_joint_velocities({joint: 0.2})
        for _ in range(20):
            robot.advance()
        q_turn = float(inner.joint_positions([joint])[0])
        robot.set_joint_velocities({joint: -0.2})
        for _ in range(10):
            robot.advance()
        return q_turn - float(inner.joint_positions([joint])[0])
    finally:
        world.close()


def test_backlash_dead_zone_on_a_joint_reversal() -> None:
    """The travel back after a reversal falls short by the dead zone b, against the same
    motion without backlash (the position actuator's own lag, ~2 x 0.01 rad, cancels)."""
    b = math.radians(1.0)
    dead_zone = _travel_back(_custom()) - _travel_back(_custom(backlash_rad=b))
    np.testing.assert_allclose(dead_zone, b, rtol=0.10)  # 17.5 mrad


def test_deadband_and_velocity_lag(world) -> None:
    inner = SimRobot(world)
    robot = RealisticRobot(inner, _custom(deadband_rad_s=0.01, lag_tau_s=0.1))
    j = "RShoulderRoll"
    q0 = float(inner.joint_positions([j])[0])
    robot.set_joint_velocities({j: 0.005})  # below the deadband
    for _ in range(20):
        robot.advance()
    assert abs(float(inner.joint_positions([j])[0]) - q0) < 2e-4
    robot.set_joint_velocities({j: 0.2})
    drive = robot._drives[j]
    robot.advance()
    np.testing.assert_allclose(drive.motor_v, 0.2 * (1 - math.exp(-0.05 / 0.1)), rtol=1e-9)
    for _ in range(9):  # 0.5 s = 5 tau
        robot.advance()
    np.testing.assert_allclose(drive.motor_v, 0.2 * (1 - math.exp(-0.5 / 0.1)), rtol=1e-9)


def test_encoders_are_quantised_to_12_bits_with_noise(world) -> None:
    inner = SimRobot(world)
    robot = RealisticRobot(inner, _custom(encoder_bits=12, encoder_noise_rad=0.0008))
    names = list(robot.joint_names())
    step = 2 * math.pi / 4096
    errors = []
    for _ in range(200):
        q = robot.joint_positions(names)
        np.testing.assert_allclose(q / step, np.round(q / step), atol=1e-9)
        errors.append(q - inner.joint_positions(names))
    e = np.concatenate(errors)
    np.testing.assert_allclose(np.std(e), math.sqrt(0.0008**2 + step**2 / 12), rtol=0.10)


def test_auto_exposure_adapts_with_its_lag_after_a_light_change(world) -> None:
    """Light halved: the image darkens at once, then the gain recovers it with tau."""
    robot = RealisticRobot(SimRobot(world), _custom(auto_exposure=True, ae_tau_s=0.5))
    before = float(_two_frames(robot)[1].image.mean())
    t_change = world.time
    world.set_light(0.5 * world.light_factor)
    seen = []  # (stamp, mean) of the frames delivered after the change
    while not seen or seen[-1][0] < t_change:
        robot.advance()
        f = robot.camera_frame()
        if f is not None and (not seen or f.stamp > seen[-1][0]):
            seen.append((f.stamp, float(f.image.mean())))
    first = seen[-1][1]  # the first exposed under the new light: darker at once
    assert first < 0.8 * before
    for _ in range(round(2.0 / robot.control_dt)):  # 4 tau
        robot.advance()
    after = float(robot.camera_frame().image.mean())
    np.testing.assert_allclose(after, before, rtol=0.08)


def test_profile_presets_and_overrides() -> None:
    assert RealismProfile.named("ideal").is_ideal
    pepper = RealismProfile.named("pepper", {"read_noise_dn": 1.0})
    assert pepper.read_noise_dn == 1.0 and not pepper.is_ideal
    assert pepper.to_dict()["name"] == "pepper" and pepper.to_dict()["encoder_bits"] == 12
    from core.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown key"):
        RealismProfile.named("pepper", {"nope": 1})
    with pytest.raises(ConfigError, match="unknown profile"):
        RealismProfile.named("kind")


def _hand_sag_mm(stiffness: float, mass: float = 0.2) -> tuple[float, float]:
    """Grasp and lift the box (seed 0), hold still, then lift its weight off with an external
    force m g: (measured rise of the gripper, predicted J K^-1 J^T m g) [mm], z."""
    import mujoco

    from pepper_task.scripted import scripted_grasp
    from servo.kinematics import KinematicModel
    from sim.ground_truth import GroundTruth

    world = World(WorldConfig(seed=0, person="absent"))
    try:
        profile = _custom(box_mass_kg=(mass, mass), arm_stiffness_scale=stiffness)
        drawn = apply_physical_effects(world, profile, seed=0)
        assert drawn["box_mass_kg"] == mass
        robot, truth = SimRobot(world), GroundTruth(world)
        held = scripted_grasp(robot, truth, KinematicModel(), lift=0.10, hold=1.0)
        assert held.min_height_while_held > 0.05
        m, d = world.model, world.data
        loaded = float(truth.wM("g")[2, 3])
        jac = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jac, None, m.site("r_gripper").id)
        dofs = [int(m.jnt_dofadr[m.joint(j).id]) for j in ARM_PITCH_JOINTS]
        kp = np.array([m.actuator_gainprm[m.actuator(j).id][0] for j in ARM_PITCH_JOINTS])
        J = jac[:, dofs]
        weight = np.array([0.0, 0.0, -mass * 9.81])
        predicted = float((J @ ((J.T @ weight) / kp))[2])
        d.xfrc_applied[m.body("box").id, 2] = mass * 9.81  # the box weighs nothing now
        for _ in range(20):
            robot.advance()
        return 1000.0 * (float(truth.wM("g")[2, 3]) - loaded), -1000.0 * predicted
    finally:
        world.close()


def test_the_compliant_arm_sags_under_the_box() -> None:
    """A 0.2 kg box held still: the pepper profile's arm (a quarter of the MJCF's servo
    stiffness, kp 20 Nm/rad) sags 13.7 mm, the MJCF's arm 3.5 mm; both within 10 % of the
    static J K^-1 J^T m g of the shoulder and elbow servos (13.4 and 3.4 mm)."""
    stiff, stiff_pred = _hand_sag_mm(1.0)
    soft, soft_pred = _hand_sag_mm(RealismProfile.pepper().arm_stiffness_scale)
    np.testing.assert_allclose([stiff, soft], [stiff_pred, soft_pred], rtol=0.10)
    assert 10.0 < soft < 18.0 and 2.5 < stiff < 4.5
    np.testing.assert_allclose(soft / stiff, 4.0, rtol=0.15)  # sag ~ 1 / kp


def test_episode_physics_are_seeded_draws_within_the_ranges(world) -> None:
    pepper = RealismProfile.pepper()
    m = world.model
    hand = m.actuator("RHand").id
    force0 = m.actuator_forcerange[hand].copy()
    kp0 = float(m.actuator_gainprm[m.actuator("RElbowRoll").id][0])
    draws = [apply_physical_effects(world, pepper, seed) for seed in range(40)]
    again = apply_physical_effects(world, pepper, 39)
    assert again == draws[-1]  # seeded; the nominal figures are scaled, not the last draw
    mass = np.array([d["box_mass_kg"] for d in draws])
    friction = np.array([d["box_friction"] for d in draws])
    grip = np.array([d["grip_scale"] for d in draws])
    assert 0.04 <= mass.min() and mass.max() <= 0.20 and np.ptp(mass) > 0.1
    assert 0.6 <= friction.min() and friction.max() <= 1.2 and np.ptp(friction) > 0.4
    assert 0.7 <= grip.min() and grip.max() <= 1.0 and np.ptp(grip) > 0.2
    np.testing.assert_allclose(m.body_mass[m.body("box").id], again["box_mass_kg"], atol=1e-4)
    np.testing.assert_allclose(
        m.geom_friction[m.geom("box").id][0], again["box_friction"], atol=1e-4
    )
    np.testing.assert_allclose(m.actuator_forcerange[hand], force0 * again["grip_scale"], atol=1e-4)
    np.testing.assert_allclose(m.actuator_gainprm[m.actuator("RElbowRoll").id][0], kp0 * 0.25)


def test_the_noise_table_is_a_unit_normal_and_flat_frames_get_its_sigma() -> None:
    """The quantile table behind rgb_noise: zero mean, unit variance, symmetric, tails at
    ~4.3 sigma; a flat 100 DN frame gets sigma^2 = read^2 + 100 / gain within 2 %, zero mean,
    and Gaussian tails (0.27 % beyond 3 sigma); the same generator state gives the same frame."""
    from sim.realism import _normal_table

    z = _normal_table().astype(float)
    assert abs(z.mean()) < 1e-6 and abs(z.var() - 1.0) < 1e-6
    np.testing.assert_allclose(z, -z[::-1], atol=1e-6)
    assert 4.2 < z.max() < 4.4
    profile = RealismProfile.pepper()
    flat = np.full((240, 320, 3), 100.0)
    noisy = rgb_noise(flat, profile, np.random.default_rng(5)).astype(float) - 100.0
    sigma = math.sqrt(profile.read_noise_dn**2 + 100.0 / profile.shot_gain_e_per_dn)
    assert abs(noisy.std() / sigma - 1.0) < 0.02
    assert abs(noisy.mean()) < 0.02
    assert 0.0015 < np.mean(np.abs(noisy) > 3.0 * sigma + 0.5) < 0.0045
    again = rgb_noise(flat, profile, np.random.default_rng(5)).astype(float) - 100.0
    np.testing.assert_array_equal(noisy, again)


@pytest.mark.parametrize("shape", [(240, 320, 3), (120, 160, 3), (7, 5, 3), (1, 1, 1), (3, 2)])
def test_the_16_bit_draws_are_the_generators_own(shape) -> None:
    """``uniform_uint16`` gives a fresh generator's ``integers(0, 2**16, dtype=uint16)``
    value for value (frame sizes a multiple of 4 draws and not), and 16 uniform bits: each
    bit set in half of the draws."""
    from sim.realism import uniform_uint16

    for seq in range(20):
        seed = [3, 14, 2, 0, seq]
        want = np.random.default_rng(seed).integers(0, 1 << 16, shape, dtype=np.uint16)
        got = uniform_uint16(np.random.default_rng(seed), shape)
        assert got.shape == want.shape and got.dtype == np.uint16
        np.testing.assert_array_equal(got, want)
    big = uniform_uint16(np.random.default_rng(1), (240, 320, 3)).astype(np.int64)
    bits = (big[..., None] >> np.arange(16)) & 1
    np.testing.assert_allclose(bits.reshape(-1, 16).mean(axis=0), 0.5, atol=0.005)
