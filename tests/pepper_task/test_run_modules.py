"""Stage 3-5 modules of the mission (pepper_task/modules.py) and the run's evaluation helpers,
on fakes: numbers, not smoke."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from core.frames import exp_rot, inv, make_pose, pose_error
from core.model import BASE_FRAME, CAMERA_FRAME
from pepper_task.config import Config, WorldSection
from pepper_task.modules import (
    AnchoredBoxTracker,
    BaseTranslate,
    BoxTrackerAdapter,
    VisionGraspMonitor,
    _blend,
)
from pepper_task.run_cmd import _GraspWatch, calibration_summary
from servo.kinematics import CalibrationError, KinematicModel


class OdoRobot:
    """Just enough of a robot: time, odometry (x, y, yaw) and joint angles (all zero)."""

    def __init__(self) -> None:
        self.time = 0.0
        self.odo = np.zeros(3)

    def base_odometry(self) -> np.ndarray:
        return self.odo.copy()

    def joint_positions(self, names: object = None) -> np.ndarray:
        return np.zeros(len(names))  # type: ignore[arg-type]

    def drive(self, vx: float, dt: float) -> None:
        x, y, yaw = self.odo
        self.odo = np.array([x + vx * math.cos(yaw) * dt, y + vx * math.sin(yaw) * dt, yaw])
        self.time += dt


def test_base_translate_drives_the_distance_on_odometry() -> None:
    robot = OdoRobot()
    robot.odo = np.array([0.3, -0.1, 0.4])
    move = BaseTranslate(robot, -0.30, speed=0.2, gain=2.0, tolerance=0.003)  # type: ignore[arg-type]
    elapsed, cmds = 0.0, []
    for _ in range(200):
        cmd = move.step(elapsed, {})
        if cmd.done:
            break
        cmds.append(cmd.base_velocity[0])
        robot.drive(cmd.base_velocity[0], 0.05)
        elapsed += 0.05
    travelled = (robot.odo[:2] - [0.3, -0.1]) @ [math.cos(0.4), math.sin(0.4)]
    np.testing.assert_allclose(travelled, -0.30, atol=0.003)
    assert max(abs(v) for v in cmds) == pytest.approx(0.2)  # saturated at the speed
    assert all(v <= 0 for v in cmds)
    # remaining 0.3 m at 0.2 m/s, then the exponential tail (gain 2/s): ~1.5 s + ~1.7 s
    assert 2.5 < elapsed < 4.0


@dataclass
class Obs:
    status: str
    cMo: np.ndarray | None
    quality: float
    reason: str = ""


class ScriptedTracker:
    def __init__(self) -> None:
        self.next: Obs = Obs("lost", None, 0.0)

    def process(self, image: object, intrinsics: object, stamp: float) -> Obs:
        return self.next

    def reset(self) -> None:
        pass


def test_anchored_box_tracker_predicts_through_the_robot_motion() -> None:
    """Trusted frames fix odomMo; low-quality frames are replaced by the prediction
    ``odomMc(t)^-1 odomMo``, exact for a static box and an exact model."""
    model = KinematicModel()
    robot = OdoRobot()
    inner = ScriptedTracker()
    anchored = AnchoredBoxTracker(BoxTrackerAdapter(inner), robot, model)  # type: ignore[arg-type]
    odomMo = make_pose(exp_rot(np.array([0.0, 0.0, 0.3])), [0.6, -0.2, 0.75])
    bMc = model.relative_pose(BASE_FRAME, CAMERA_FRAME, model.q_from({}))
    rng = np.random.default_rng(4)

    def odomMc() -> np.ndarray:
        x, y, yaw = robot.odo
        return make_pose(exp_rot(np.array([0.0, 0.0, yaw])), [x, y, 0.0]) @ bMc

    # three trusted frames with 1 mm noise
    for _ in range(3):
        noisy = odomMo.copy()
        noisy[:3, 3] += rng.normal(0.0, 0.001, 3)
        inner.next = Obs("tracking", inv(odomMc()) @ noisy, 0.95)
        out = anchored.process(None, None, robot.time)  # type: ignore[arg-type]
        robot.time += 0.05
    assert anchored.count == 3
    # the base turns 0.2 rad; the tracker now reports a 4 cm wrong pose at quality 0.6
    robot.odo = np.array([0.0, 0.0, 0.2])
    wrong = odomMo.copy()
    wrong[:3, 3] += [0.04, 0.0, 0.0]
    inner.next = Obs("tracking", inv(odomMc()) @ wrong, 0.6)
    robot.time += 0.05
    out = anchored.process(None, None, robot.time)  # type: ignore[arg-type]
    t_err, r_err = pose_error(out.cMo, inv(odomMc()) @ odomMo)
    assert out.status == "tracking"
    assert t_err < 0.002 and r_err < 1e-9
    # a trusted frame 5 cm away from the anchor is a jump: not averaged in
    inner.next = Obs("tracking", inv(odomMc()) @ make_pose(np.eye(3), [0.65, -0.2, 0.75]), 0.95)
    robot.time += 0.05
    anchored.process(None, None, robot.time)  # type: ignore[arg-type]
    assert anchored.count == 3
    # not asked for 1 s: the anchor is dropped, the tracker's own observation comes through
    robot.time += 1.0
    inner.next = Obs("lost", None, 0.0)
    out = anchored.process(None, None, robot.time)  # type: ignore[arg-type]
    assert anchored.anchor is None and out.status == "lost"


def test_blend_is_the_geodesic_fraction() -> None:
    A = make_pose(exp_rot(np.array([0.1, 0.0, 0.0])), [0.0, 0.0, 0.0])
    B = make_pose(exp_rot(np.array([0.5, 0.0, 0.0])), [1.0, 2.0, 3.0])
    M = _blend(A, B, 0.25)
    np.testing.assert_allclose(M[:3, 3], [0.25, 0.5, 0.75], atol=1e-12)
    np.testing.assert_allclose(pose_error(A, M)[1], 0.1, atol=1e-9)


def test_vision_grasp_monitor_uses_the_nominal_grasp_and_trusted_frames() -> None:
    oMhd = make_pose(np.eye(3), [-0.01, 0.0, 0.078])
    box = BoxTrackerAdapter(ScriptedTracker())
    monitor = VisionGraspMonitor(max_translation=0.03, oMhd=oMhd, box=box, min_quality=0.75)
    cMh = make_pose(exp_rot(np.array([0.3, -0.2, 0.1])), [0.1, 0.05, 0.35])
    held = cMh @ inv(oMhd)  # the box where the grasp holds it
    box.last = Obs("tracking", held, 0.9)
    assert monitor.check(held, cMh).holding
    # the hand lifted 10 cm, the box stayed: seen well -> slip
    lifted = cMh.copy()
    lifted[:3, 3] += cMh[:3, :3] @ np.array([0.0, 0.0, 0.10])
    slip = monitor.check(held, lifted)
    assert not slip.holding and "100 mm" in slip.reason
    # the same poses at quality 0.6 (hand hiding the box) are no evidence
    box.last = Obs("tracking", held, 0.6)
    assert monitor.check(held, lifted).holding


def test_grasp_watch_needs_two_seconds_above_five_centimetres() -> None:
    watch = _GraspWatch(height=0.05, hold=2.0)
    for k in range(120):  # 6 s at 20 Hz: lifted from 1.0 s to 2.5 s, then from 3.0 s on
        t = 0.05 * k
        watch.update(t, 0.08 if (1.0 <= t < 2.5 or t >= 3.0) else 0.0)
    assert watch.success_at == pytest.approx(3.0)
    short = _GraspWatch()
    for k in range(60):
        short.update(0.05 * k, 0.06 if k >= 30 else 0.0)  # only 1.45 s lifted
    assert short.success_at is None


def test_calibration_summary_magnitudes() -> None:
    cal = CalibrationError(
        {"RShoulderPitch": math.radians(-1.5), "HeadYaw": math.radians(0.5)},
        {"RElbowRoll": 0.012},
        (0.003, 0.0, 0.004),
        (0.0, math.radians(2.0), 0.0),
    )
    s = calibration_summary(cal)
    assert s["max_joint_offset_deg"] == pytest.approx(1.5, abs=1e-4)
    assert s["max_link_scale_pct"] == pytest.approx(1.2, abs=1e-4)
    assert s["camera_translation_mm"] == pytest.approx(5.0, abs=1e-3)
    assert s["camera_rotation_deg"] == pytest.approx(2.0, abs=1e-4)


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
