"""Hand and base PBVS driving the physical MuJoCo world, fed by the TEST MODE truth source.

The controller's model is miscalibrated (CalibrationError.sample, scale 1); commands go
through SimRobot at 20 Hz; poses arrive at the bottom camera's 15 Hz with its 50 ms latency.
"""

import math

import numpy as np
import pytest

import pepper_task.bench.servo as bench
from core.frames import inv, pose_error
from servo.config import TUNED_BASE_GAIN, ServoConfig, ServoDofs
from sim.truth_source import TruthPoseSource, project


def test_truth_source_reports_the_pose_at_the_exposure() -> None:
    """A frame exposed at stamp is available latency later and holds the scene at stamp."""
    ep = bench.Episode(0, 0.0, ServoConfig())
    try:
        src, robot = ep.source, ep.robot
        assert src.observe() is None  # t = 0: the first frame (stamp 0) arrives at 0.05 s
        robot.set_base_velocity(0.2, 0.0, 0.0)
        poses = {}
        for _ in range(30):
            robot.advance()
            poses[round(robot.time, 6)] = ep.truth.cMo
        obs = src.observe()
        cam = ep.world.streams["CameraBottom"]
        assert obs.stamp + cam.config.latency <= robot.time + 1e-9
        assert robot.time - obs.stamp < cam.config.latency + cam.period + 1e-9
        now = TruthPoseSource(ep.world, follow_camera=False).observe()
        np.testing.assert_allclose(now.cMo, ep.truth.cMo, atol=1e-12)
        # the base moves at 0.2 m/s: the delayed pose differs from the current one
        assert np.linalg.norm(obs.cMo[:3, 3] - now.cMo[:3, 3]) > 0.01
        K = src.intrinsics
        u, v, inside = project(K, obs.cMo)
        X, Y, Z = obs.cMo[:3, 3]
        np.testing.assert_allclose((u, v), (K.u0 + K.px * X / Z, K.v0 + K.py * Y / Z))
        assert inside == (obs.cMo is not None)
    finally:
        ep.close()


def test_config_defaults_match_the_simulated_top_grasp() -> None:
    """At the base placement where cMo == cdMo and the arm at GRASP_ARM_POSTURE, the true
    hand plate pose relative to the box is oMhd (the scripted grasp's pose)."""
    from servo.motion_config import GRASP_ARM_POSTURE

    cfg = ServoConfig()
    ep = bench.Episode(0, 0.0, cfg)
    try:
        x, y, yaw = ep.goal_base_pose()
        ep.robot.teleport({"base_x": x, "base_y": y, "base_yaw": yaw})  # geometry, no physics
        dt, dr = pose_error(ep.truth.cMo, cfg.base.cdMo_matrix)
        assert dt < 0.003 and dr < math.radians(0.5)  # planar placement of a seeded box
        wMo = ep.truth.wMo  # before the teleported hand touches the box
        ep.robot.teleport(dict(GRASP_ARM_POSTURE))
        ht, hr = pose_error(inv(wMo) @ ep.truth.wMh, cfg.oMhd_matrix)
        assert ht < 0.005 and hr < math.radians(2.0)
    finally:
        ep.close()


def _check_hand(seed: int) -> dict:
    trial = bench.TrialConfig(seed=seed, dofs=ServoDofs.ARM_BASE_YAW, time_limit=15.0)
    r = bench.run_hand_trial(trial)
    assert r["initial_t_m"] > 0.03  # a real move, not a start on the goal
    assert r["converged"], r
    assert r["final_t_m"] < 0.001 and r["final_r_deg"] < 1.0
    assert r["time_to_1mm_1deg_s"] < 8.0  # our target for the 6-DOF servo
    assert r["residual_velocity"] < 2e-3  # [rad/s, m/s] 0.5 s after the servo ended
    assert r["warnings"] == {}
    return r


@pytest.mark.parametrize("seed", [100, 101, 102])
def test_hand_pbvs_in_sim_converges_and_grasps(seed: int) -> None:
    r = _check_hand(seed)
    assert r["grasp"]["success"], r["grasp"]
    assert r["grasp"]["min_height_while_held_m"] >= 0.05


@pytest.mark.slow
def test_hand_pbvs_in_sim_converges_from_twenty_starts() -> None:
    failed = []
    for seed in range(200, 220):
        trial = bench.TrialConfig(seed=seed, dofs=ServoDofs.ARM_BASE_YAW, time_limit=15.0)
        r = bench.run_hand_trial(trial)
        if not (r["converged"] and r["time_to_1mm_1deg_s"] < 8.0 and r["grasp"]["success"]):
            failed.append((seed, r["final_t_m"], r["final_r_deg"], r["time_to_1mm_1deg_s"]))
    # measured 20/20 (1 mm / 1 deg in 3.85-4.80 s, all grasped) since the table fix: the robot
    # at the cdMo placement no longer touches the table (tests/sim/test_sim_table_clearance.py)
    assert failed == []


def test_base_pbvs_in_sim_reaches_cdmo_from_half_a_metre() -> None:
    cfg = ServoConfig()
    ep = bench.Episode(7, 1.0, cfg)
    try:
        x, y, yaw = ep.goal_base_pose()
        # 0.5 m straight back, 5 cm aside and 5 deg off
        c, s = math.cos(yaw), math.sin(yaw)
        ep.place_base(x - 0.5 * c - 0.05 * s, y - 0.5 * s + 0.05 * c, yaw + math.radians(5.0))
        t0, _ = pose_error(ep.truth.cMo, cfg.base.cdMo_matrix)
        assert t0 > 0.45
        tr = bench.run_base_servo(ep, 30.0, TUNED_BASE_GAIN)
        assert tr.converged
        assert tr.final_t < 0.01 and tr.final_r < math.radians(2.0)  # base_stop thresholds
        assert tr.residual_velocity < 2e-3
        assert ep.robot.is_stopped()
    finally:
        ep.close()
