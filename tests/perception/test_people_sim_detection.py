"""People detection on depth frames rendered by MuJoCo (issue #6, simulation half).

The person (sim/assets/scene.xml) is placed at seeded random distances 1-4 m, bearings inside
the depth camera's field and orientations, and the detector must find the body axis within
10 cm in at least 95 % of the frames. The table, the box, room walls and a screen must never
be reported as a person while the robot turns a full circle.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from perception.people import PeopleDetector
from sim.ground_truth import GroundTruth
from sim.person_scenarios import boxes_hook, walls_hook
from sim.robot import SimRobot
from sim.world import DEPTH_INTRINSICS, World, WorldConfig


def _render_depth(world: World) -> np.ndarray:
    """Depth image as the world's CameraDepth stream delivers it (0 outside the range)."""
    depth = world.render_now("CameraDepth", depth=True)
    lo, hi = world.config.depth_range
    depth[(depth < lo) | (depth > hi) | ~np.isfinite(depth)] = 0.0
    return depth


def test_rendered_person_within_10_cm_at_1_to_4_m() -> None:
    world = World(WorldConfig(seed=0, person="absent", randomize=False))
    try:
        truth = GroundTruth(world)
        wMb, bMc = truth.wM("b"), truth.relative("b", "c_depth")
        half_fov = math.atan(DEPTH_INTRINSICS.u0 / DEPTH_INTRINSICS.px)  # [rad]
        rng = np.random.default_rng(2024)
        detector = PeopleDetector()
        errors = []
        for _ in range(60):
            d = rng.uniform(1.0, 4.0)  # [m]
            margin = math.atan2(0.35, d)  # the body's half width must be in view
            bearing = rng.uniform(-1.0, 1.0) * (half_fov - margin - 0.02)
            yaw = rng.uniform(-math.pi, math.pi)
            p_w = wMb @ np.array([d * math.cos(bearing), d * math.sin(bearing), 0.0, 1.0])
            world.data.mocap_pos[world.person_mocap] = [p_w[0], p_w[1], 0.0]
            world.data.mocap_quat[world.person_mocap] = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
            mujoco.mj_forward(world.model, world.data)
            result = detector.detect(_render_depth(world), DEPTH_INTRINSICS, bMc)
            true_xy = truth.bMp[:2, 3]
            errs = [float(np.hypot(*(p.position_b[:2] - true_xy))) for p in result.detections]
            assert len(result.detections) <= 1, result.reason
            errors.append(min(errs, default=math.inf))
        errors = np.array(errors)
        assert np.mean(errors < 0.10) >= 0.95, np.sort(errors)[-5:]
        assert np.median(errors) < 0.04  # measured: ~0.015 m
    finally:
        world.close()


def test_no_false_person_from_table_box_walls_or_screen_in_a_full_turn() -> None:
    def hook(spec: mujoco.MjSpec) -> None:
        walls_hook(3.5, 3.0)(spec)
        boxes_hook([((-1.5, 1.2, 1.0), (0.02, 0.6, 1.0), 0.6)])(spec)  # a 1.2 m screen, askew

    world = World(WorldConfig(seed=1, person="absent"), spec_hook=hook)
    try:
        robot, truth = SimRobot(world), GroundTruth(world)
        detector = PeopleDetector()
        seq, frames, reasons = -1, 0, set()
        robot.set_base_velocity(0.0, 0.0, 1.0)
        while robot.time < 2.0 * math.pi + 1.0:  # a full turn at 1 rad/s after spin-up
            frame = robot.depth_frame()
            if frame is not None and frame.seq != seq:
                seq = frame.seq
                result = detector.detect_frame(frame, truth.relative("b", "c_depth"))
                assert result.detections == (), (frame.stamp, result.reason)
                assert result.status in ("no_person", "empty_frame")
                frames += 1
                reasons.update(r.reason.split(" ")[0] for r in result.rejected)
            robot.advance()
        assert frames >= 60  # 10 Hz over > 6 s
        assert reasons  # the walls, table and screen were seen and rejected, not missed
    finally:
        world.close()
