"""The run's evaluation helpers and the ``[world]`` section's mapping (pepper_task/run_cmd.py,
pepper_task/config.py), on fakes: numbers, not smoke. (The mission's modules are tested in
their own packages: tests/perception, tests/servo.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pepper_task.config import Config, WorldSection
from pepper_task.recorder import GraspWatch
from pepper_task.report import calibration_summary
from servo.kinematics import CalibrationError


def test_grasp_watch_needs_two_seconds_above_five_centimetres() -> None:
    watch = GraspWatch(height=0.05, hold=2.0)
    for k in range(120):  # 6 s at 20 Hz: lifted from 1.0 s to 2.5 s, then from 3.0 s on
        t = 0.05 * k
        watch.update(t, 0.08 if (1.0 <= t < 2.5 or t >= 3.0) else 0.0)
    assert watch.success_at == pytest.approx(3.0)
    short = GraspWatch()
    for k in range(60):
        short.update(0.05 * k, 0.06 if k >= 30 else 0.0)  # only 1.45 s lifted
    assert short.success_at is None


def test_calibration_summary_magnitudes() -> None:
    cal = CalibrationError(
        {"RShoulderPitch": math.radians(-1.5), "HeadYaw": math.radians(0.5)},
        {"RElbowRoll": 0.012},
        (0.003, 0.0, 0.004),
        (0.0, math.radians(2.0), 0.0),
        {"CameraBottom": (-0.02, 3.0, 4.0), "CameraTop": (0.01, 0.0, 1.0)},
    )
    s = calibration_summary(cal)
    assert s["max_joint_offset_deg"] == pytest.approx(1.5, abs=1e-4)
    assert s["max_link_scale_pct"] == pytest.approx(1.2, abs=1e-4)
    assert s["camera_translation_mm"] == pytest.approx(5.0, abs=1e-3)
    assert s["camera_rotation_deg"] == pytest.approx(2.0, abs=1e-4)
    assert s["max_focal_error_pct"] == pytest.approx(2.0, abs=1e-4)
    assert s["max_principal_point_px"] == pytest.approx(5.0, abs=1e-3)


def test_world_section_maps_onto_the_world_config() -> None:
    section = WorldSection(robot_bearing_range_deg=(-10.0, 30.0), person_kinds=("static",))
    wc = section.world_config(5)
    assert wc.seed == 5 and wc.person == "static"
    assert wc.box_x_range == section.box_x_range and wc.light_range == section.light_range
    assert wc.person_yield.enabled
    assert not WorldSection(person_gives_way=False).world_config(5).person_yield.enabled
    if hasattr(wc, "robot_heading_range"):
        np.testing.assert_allclose(wc.robot_heading_range, np.radians([-30.0, 10.0]))
        np.testing.assert_allclose(wc.robot_bearing_range, np.radians([-20.0, 20.0]))
    # the fallback placement: distance and bearing as configured
    start = section.robot_start(5, (0.75, -0.1, 0.0))
    d = math.hypot(0.75 - start["base_x"], -0.1 - start["base_y"])
    assert 0.4 <= d <= 0.8
    los = math.atan2(-0.1 - start["base_y"], 0.75 - start["base_x"])
    off = math.degrees((los - start["base_yaw"] + math.pi) % (2 * math.pi) - math.pi)
    assert -10.0 - 1e-9 <= off <= 30.0 + 1e-9
    # seeded: the same seed draws the same kind and start
    assert Config().world.person_kind(3) == Config().world.person_kind(3)


def test_the_release_check_tracker_gates_position_jumps_only() -> None:
    """The release check compares positions (perception/release_check.py): its box tracker
    re-detects on a position jump as the mission's does, and on no rotation jump."""
    from pepper_task.mission import release_box_tracker
    from perception.box_tracker import BoxTrackerConfig
    from servo.handover import DeliveryConfig

    cfg = release_box_tracker(DeliveryConfig(), "real", None).config
    default = BoxTrackerConfig()
    assert cfg.max_jump_rotation >= math.pi > default.max_jump_rotation
    assert cfg.max_jump_translation == default.max_jump_translation
    assert cfg == BoxTrackerConfig(max_jump_rotation=cfg.max_jump_rotation)
